"""Progress of a run: a bar on a terminal; on a file or pipe, one plain line per finished
participant (a bar's carriage returns would fill a log file with redraws)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO


class Progress:
    """`advance`, if given, replaces the output (a sweep's one bar over all its runs): it is
    called once with the trials already done, then with 1 for each finished trial."""

    def __init__(self, total_trials: int, done_trials: int, participants: int,
                 done_participants: int, *, quiet: bool, stream: TextIO | None = None,
                 advance: Callable[[int], None] | None = None,
                 unit: str = "participant") -> None:
        self._advance = advance
        if advance is not None:
            advance(done_trials)
            quiet = True
        self._unit = unit
        self._stream = stream or sys.stderr
        self._quiet = quiet
        self._participants, self._done = participants, done_participants
        self._trials, self._total = done_trials, total_trials
        self._start = time.monotonic()
        self._bar = None
        if not quiet and _is_terminal(self._stream):
            from tqdm import tqdm

            self._bar = tqdm(total=total_trials, initial=done_trials, unit="trial",
                             desc="trials", dynamic_ncols=True, smoothing=0.1,
                             file=self._stream)

    def trial(self, n: int = 1) -> None:
        self._trials += n
        if self._advance is not None:
            self._advance(n)
        if self._bar is not None:
            self._bar.update(n)

    def participant_done(self, participant: int | str) -> None:
        self._done += 1
        if self._quiet or self._bar is not None:
            return
        print(f"moodcross: {self._unit} {participant} done ({self._done}/{self._participants} "
              f"{self._unit}s, {self._trials}/{self._total} trials, "
              f"{time.monotonic() - self._start:.0f} s)", file=self._stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def _is_terminal(stream: TextIO) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False
