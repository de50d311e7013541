"""Reading a study: run directory records -> statistics -> figures -> report (no SUMO, no torch).

One-way flow: `load` (read + validate) -> `study`, `participant`, `actions`, `power`
(statistics as plain dicts) -> `claims` (verdicts) -> `figures` / `markdown` -> `report`.
The other half of the application, `moodcross.runner` and friends, writes what this reads.
"""
