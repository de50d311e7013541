"""The study application: configuration, protocol, runner, records, analysis, report, CLI."""
