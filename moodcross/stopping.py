"""Stopping a run on SIGINT / SIGTERM, and workers that never outlive the run.

The first signal only sets a flag: the runner then stops handing out participants,
terminates its workers (every finished trial is already on disk) and records the run as
interrupted. A second signal kills the workers and exits at once. Ctrl-C reaches the whole
process group, so workers ignore SIGINT and leave the decision to the runner; they die with
their parent through PR_SET_PDEATHSIG on Linux and a parent-pid watchdog everywhere.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from types import FrameType
from typing import Any

from moodcross.errors import MoodcrossError

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_PR_SET_PDEATHSIG = 1


class RunInterrupted(MoodcrossError):
    """The run was stopped by a signal; `exit_code` is 128 + the signal's number."""

    def __init__(self, message: str, exit_code: int) -> None:
        super().__init__(message)
        self.exit_code = exit_code


class StopSignals:
    """Catch SIGINT and SIGTERM while a run is in progress (main thread only).

    The first signal sets `signum`; while `raise_now` is set it also raises RunInterrupted
    where the main thread is (outside the worker phase there is nothing to drain). A second
    signal calls `on_second` (kill the workers), then `on_abort` (record the run as
    interrupted: the manifest must not stay at `running`) and exits with 128 + signal.
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self.raise_now = True
        self.on_second: Callable[[], None] = lambda: None
        self.on_abort: Callable[[], None] = lambda: None
        self._saved: dict[int, object] = {}

    @property
    def exit_code(self) -> int:
        return 128 + (self.signum or signal.SIGINT)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum or signal.SIGINT).name

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            for sig in _SIGNALS:
                self._saved[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, handler in self._saved.items():
            signal.signal(sig, handler)  # type: ignore[arg-type]
        self._saved.clear()

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.signum is not None:
            try:
                self.on_second()
                self.on_abort()
            finally:
                os.write(2, f"moodcross: {signal.Signals(signum).name} again: stopped at "
                            "once\n".encode())
                os._exit(128 + signum)
        self.signum = signum
        if self.raise_now:
            raise RunInterrupted(f"interrupted by {self.name}", self.exit_code)


# -- in each worker process ----------------------------------------------------------------

@contextlib.contextmanager
def blocked_signals() -> Iterator[None]:
    """SIGINT and SIGTERM held back in this thread (and in processes forked meanwhile)."""
    if not hasattr(signal, "pthread_sigmask"):  # Windows: workers are spawned, not forked
        yield
        return
    before = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


def init_worker(parent: int, tmp_dir: str | None) -> None:
    """Worker initializer: ignore Ctrl-C, die on SIGTERM and with the parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if hasattr(signal, "pthread_sigmask"):  # forked with them blocked (blocked_signals)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _SIGNALS)
    die_with_parent(parent)  # and, where prctl is missing, the watchdog below
    threading.Thread(target=_watchdog, args=(parent,), daemon=True,
                     name="moodcross-parent-watchdog").start()
    if tmp_dir is not None:
        # the simulation's scratch files go into the run directory, so a killed worker
        # leaves them where the next resume cleans up, not in the system's temp folder
        own = os.path.join(tmp_dir, str(os.getpid()))
        os.makedirs(own, exist_ok=True)
        tempfile.tempdir = own


def die_with_parent(parent: int) -> None:
    """A forked child of `parent` is killed when it dies (Linux: PR_SET_PDEATHSIG), and
    exits at once if it has died already."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)


def _watchdog(parent: int) -> None:
    while True:
        time.sleep(0.5)
        if os.getppid() != parent:
            os._exit(1)


# -- in the parent -------------------------------------------------------------------------

def terminate(processes: Iterable[Any], wait_s: float = 1.0) -> None:
    """SIGTERM each multiprocessing.Process, wait up to `wait_s` for all, SIGKILL the rest."""
    processes = [p for p in processes if p.pid]
    for p in processes:
        _send(p.pid, signal.SIGTERM)
    deadline = time.monotonic() + wait_s
    for p in processes:
        p.join(max(0.0, deadline - time.monotonic()))
    for p in processes:
        if p.exitcode is None:
            _send(p.pid, signal.SIGKILL)
            p.join(1.0)


def kill_now(pids: Iterable[int]) -> None:
    """SIGKILL, without waiting (a second signal)."""
    for pid in pids:
        _send(pid, signal.SIGKILL)


def _send(pid: int, sig: int) -> None:
    try:
        os.kill(pid, sig)
    except (ProcessLookupError, PermissionError):
        pass
