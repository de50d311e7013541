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

import contextlib
import json
import math
import os
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import numpy as np

from moodcross.errors import MoodcrossError

TRIAL_COLUMNS = (
    "participant", "trial", "block", "song", "mood", "phase", "av_time", "human_time",
    "crashed", "timed_out", "av_timed_out", "human_timed_out", "av_mean_speed",
    "human_mean_speed", "reward", "n_decisions",
)
DECISION_COLUMNS = (
    "participant", "trial", "index", "point", "action", "model", "time", "av_pos",
    "human_pos", "av_speed", "human_speed", "q_fast", "q_slow", "q_brake",
)
Row = Sequence[object]


class PartFileError(MoodcrossError):
    """A part file holds something that is not this run's records (corruption, an edit)."""


def check_finite(trial_row: Row, decision_rows: Iterable[Row]) -> None:
    """Refuse to record a NaN or infinity (a table with one cannot be analysed)."""
    for columns, rows in ((TRIAL_COLUMNS, [trial_row]), (DECISION_COLUMNS, decision_rows)):
        for row in rows:
            for name, value in zip(columns, row, strict=False):
                if isinstance(value, (float, np.floating)) and not math.isfinite(value):
                    raise MoodcrossError(f"the recorded value {name} is not finite ({value}); "
                                         "a driver or the simulation produced it")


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


@contextlib.contextmanager
def _naming(path: Path | str) -> Iterator[None]:
    """An OSError of a write or flush (a full disk) with the file's name, which a failed
    flush does not carry."""
    try:
        yield
    except OSError as exc:
        if exc.filename is not None:
            raise
        raise OSError(exc.errno, exc.strerror, str(path)) from None


class PartWriter:
    """Appends one participant's rows to its part files, flushing after every trial."""

    def __init__(self, run_dir: Path, participant: int) -> None:
        trials, decisions, _ = part_paths(run_dir, participant)
        trials.parent.mkdir(parents=True, exist_ok=True)
        self._trials = open(trials, "a", encoding="utf-8", newline="")
        self._decisions = open(decisions, "a", encoding="utf-8", newline="")

    def write_trial(self, trial_row: Row, decision_rows: Sequence[Row]) -> None:
        check_finite(trial_row, decision_rows)
        with _naming(self._decisions.name):
            self._decisions.write(format_rows(decision_rows))
            self._decisions.flush()
        with _naming(self._trials.name):
            self._trials.write(format_rows([trial_row]))
            self._trials.flush()

    def close(self) -> None:
        for f in (self._decisions, self._trials):
            with _naming(f.name):
                try:
                    f.flush()
                    os.fsync(f.fileno())
                finally:
                    f.close()


def read_lines(path: Path) -> list[str]:
    """The complete lines of a part file (a torn last line is left out); `PartFileError`
    names the file and line of anything that is not one of this run's records."""
    if not path.exists():
        return []
    data = path.read_bytes()
    complete = data[:data.rfind(b"\n") + 1]  # after the last newline: nothing or a torn line
    columns = DECISION_COLUMNS if path.name.endswith(".decisions.csv") else TRIAL_COLUMNS
    try:
        lines = complete.decode("utf-8").split("\n")[:-1]
    except UnicodeDecodeError as exc:
        bad = complete[:exc.start].count(b"\n") + 1
        raise _corrupt(path, bad, "not text") from None
    for n, text in enumerate(lines, start=1):
        fields = text.split(",")
        if len(fields) != len(columns) or not (fields[0].isdigit() and fields[1].isdigit()):
            raise _corrupt(path, n, f"not a record with {len(columns)} columns")
    return lines


def _corrupt(path: Path, line: int, what: str) -> PartFileError:
    return PartFileError(f"{path}:{line}: {what}; the part file is damaged: delete this "
                         f"participant's {path.name.split('.')[0]}.* part files to run it again")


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
    """Finished: the marker, the counts it names, and the checkpoint (a deleted checkpoint
    makes the participant run again, which regenerates it and checks its records)."""
    trials, decisions, done = part_paths(run_dir, participant)
    if not done.exists() or not checkpoint_path(run_dir, participant).is_file():
        return False
    try:
        marker = json.loads(done.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError):
        return False
    if not isinstance(marker, dict):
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
    with _naming(tmp), open(tmp, "w", encoding="utf-8", newline="") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
