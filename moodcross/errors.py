"""The study application's errors.

`MoodcrossError` means the user asked for something the study cannot do (a bad setting, a
missing file, a resume with a different configuration). The CLI prints its message as one
line and exits with code 2; anything else is a bug and keeps its traceback.
"""

from __future__ import annotations


class MoodcrossError(Exception):
    """A user mistake in the study application; the message is the whole explanation."""


class ConfigError(MoodcrossError):
    """A study configuration (TOML file, CLI override or constructor call) is invalid."""
