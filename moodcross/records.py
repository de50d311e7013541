"""Trial and decision records: their columns, their CSV form, and how they reach disk.

Each participant writes its own part files under `RUN_DIR/parts/` as it goes: a trial's
decision rows first, then its trial row, each in one write and flushed, so a process killed
at any moment (even `kill -9`) leaves every finished trial on disk and at most one torn line,
which `repair_parts` cuts away. A participant is finished when its `.done` marker exists.
The final `trials.csv` / `decisions.csv` merge the parts once every participant is done.
Floats are written as the shortest text that reads back to the same value (float32 values,
what the agent observed, as float32), so tables compare bit for bit.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

TRIAL_COLUMNS = (
    "participant", "trial", "block", "song", "mood", "phase", "av_time", "human_time",
    "crashed", "timed_out", "av_timed_out", "human_timed_out", "av_mean_speed", "human_mean_speed", "reward", "n_decisions",
)
DECISION_COLUMNS = (
    "participant", "trial", "index", "point", "action", "model", "time", "av_pos",
    "human_pos", "av_speed", "human_speed", "q_fast", "q_slow", "q_brake",
)
Row = Sequence[object]


def format_value(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(int(value))
    if isinstance(value, np.floating):
        return str(value)  # numpy's shortest text that reads back to the same float32
    if isinstance(value, float):
        return repr(value)
    return str(value)


def format_rows(rows: Iterable[Row]) -> str:
    return "".join(",".join(format_value(v) for v in row) + "\n" for row in rows)


def part_paths(run_dir: Path, participant: int) -> tuple[Path, Path, Path]:
    """(trials part, decisions part, done marker) of one participant."""
    stem = run_dir / "parts" / f"p{participant:03d}"
    return (stem.with_suffix(".trials.csv"), stem.with_suffix(".decisions.csv"),
            stem.with_suffix(".done"))


def checkpoint_path(run_dir: Path, participant: int) -> Path:
    return run_dir / "checkpoints" / f"p{participant:03d}.pt"


class PartWriter:
    """Appends one participant's rows to its part files, flushing after every trial."""

    def __init__(self, run_dir: Path, participant: int) -> None:
        trials, decisions, _ = part_paths(run_dir, participant)
        trials.parent.mkdir(parents=True, exist_ok=True)
        self._trials = open(trials, "a", encoding="utf-8", newline="")
        self._decisions = open(decisions, "a", encoding="utf-8", newline="")

    def write_trial(self, trial_row: Row, decision_rows: Iterable[Row]) -> None:
        self._decisions.write(format_rows(decision_rows))
        self._decisions.flush()
        self._trials.write(format_rows([trial_row]))
        self._trials.flush()

    def close(self) -> None:
        for f in (self._decisions, self._trials):
            f.flush()
            os.fsync(f.fileno())
            f.close()


def read_lines(path: Path) -> list[str]:
    """The complete lines of a part file (a torn last line is left out)."""
    if not path.exists():
        return []
    text = path.read_text(encoding="utf-8")
    lines = text.split("\n")
    return lines[:-1]  # after the last "\n" there is either nothing or a torn line


def repair_parts(run_dir: Path, participant: int) -> tuple[list[str], list[str]]:
    """Cut a participant's part files back to its last complete trial; return the kept trial
    and decision lines. Decision rows of a trial whose trial row never got written are
    dropped too."""
    trials_path, decisions_path, _ = part_paths(run_dir, participant)
    trials = read_lines(trials_path)
    last = int(trials[-1].split(",")[1]) if trials else None
    decisions = [line for line in read_lines(decisions_path)
                 if last is not None and int(line.split(",")[1]) <= last]
    for path, lines in ((trials_path, trials), (decisions_path, decisions)):
        if path.exists():
            _atomic_write(path, "".join(line + "\n" for line in lines))
    return trials, decisions


def mark_done(run_dir: Path, participant: int, n_trials: int, n_decisions: int) -> None:
    _atomic_write(part_paths(run_dir, participant)[2],
                  json.dumps({"trials": n_trials, "decisions": n_decisions}) + "\n")


def is_done(run_dir: Path, participant: int, expected_trials: int) -> bool:
    trials, decisions, done = part_paths(run_dir, participant)
    if not done.exists():
        return False
    try:
        marker = json.loads(done.read_text(encoding="utf-8"))
    except json.JSONDecodeError:
        return False
    return (marker.get("trials") == expected_trials == len(read_lines(trials))
            and marker.get("decisions") == len(read_lines(decisions)))


def merge_parts(run_dir: Path, participants: int | Iterable[int]) -> None:
    """Write the final trials.csv and decisions.csv from the parts of participants
    0..N-1 (or of the listed participants, e.g. the people recorded by `moodcross play`)."""
    numbers = list(range(participants) if isinstance(participants, int) else participants)
    for index, (name, columns) in enumerate((("trials.csv", TRIAL_COLUMNS),
                                             ("decisions.csv", DECISION_COLUMNS))):
        chunks = [",".join(columns) + "\n"]
        for p in numbers:
            chunks.extend(line + "\n" for line in read_lines(part_paths(run_dir, p)[index]))
        _atomic_write(run_dir / name, "".join(chunks))


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8", newline="") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
