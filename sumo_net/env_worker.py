"""Worker processes: a `Trial` running in a process of its own, behind the same methods.

libsumo holds one simulation per process (a second start silently replaces the first), so
the first env of a process keeps its simulation in-process and every further one gets a
worker. The worker is a fresh interpreter (`python -m sumo_net.env_worker FD`), not a
multiprocessing child: it never inherits the parent's open simulation (as a forked child
would) and never re-imports the user's `__main__` (as spawn and forkserver do, running an
unguarded script's top level again). It talks pickles over a socket pair; one call is one
AV decision (or one simulation step for PettingZoo), so the round trip stays small.

Errors raised in the worker arrive in the parent as the same exception type with the same
message. The worker exits when asked to close, when its parent's end of the socket closes,
or when the parent process dies.
"""

from __future__ import annotations

import os
import pickle
import signal
import socket
import subprocess
import sys
import traceback
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from drivers.registry import driver_label
from sumo_net.errors import NetworkError
from sumo_net.trial import Trial, TrialSummary
from sumo_net.world import Snapshot, WorldAlreadyOpen, open_world

SIMULATIONS = ("auto", "local", "worker")
_STARTUP_TIMEOUT = 120.0  # s; a loaded machine can take long to import numpy and libsumo


def open_trial(simulation: str, **kwargs: Any) -> Trial | RemoteTrial:
    """A `Trial` in this process (`local`), in a worker (`worker`), or in this process
    unless one is already open here (`auto`)."""
    if simulation not in SIMULATIONS:
        raise NetworkError(f"simulation must be one of {', '.join(SIMULATIONS)} "
                           f"(got {simulation!r})")
    if simulation == "worker" or (simulation == "auto" and open_world() is not None):
        check_sendable(kwargs.get("driver"))
        return RemoteTrial(**kwargs)
    try:
        return Trial(**kwargs)
    except WorldAlreadyOpen:
        raise NetworkError(
            "simulation='local' but another CrossingEnv (or World) is already open in this "
            "process, and libsumo runs one simulation per process: close it, or use "
            "simulation='auto' or 'worker' to run this env in a worker process") from None


def check_sendable(driver: Any) -> None:
    """A driver factory given as a value reaches a worker pickled, by reference: refuse, in
    one line, one that cannot get there (a lambda, a closure, one defined in `__main__`, one
    holding a live input), rather than let the worker die unpickling it."""
    if driver is None or isinstance(driver, str):
        return
    label = driver_label(driver)
    why = None
    if label.startswith("__main__:"):
        why = "it is defined in __main__, which a worker process does not import"
    else:
        try:
            pickle.dumps(driver)
        except Exception as exc:
            why = f"it does not pickle ({type(exc).__name__}: {exc})"
    if why is not None:
        raise NetworkError(
            f"driver {label!r} cannot be sent to this env's worker process: {why}; give it "
            "by name ('package.module:factory' of a module a worker can import), or run the "
            "env in this process (simulation='local', the process's first env)")


class RemoteTrial:
    """A `Trial` in a worker process. `rng` is the worker's generator after the last call
    (the parent's env adopts it, so its `np_random` advances as an in-process env's would)."""

    def __init__(self, **kwargs: Any) -> None:
        self._proc: subprocess.Popen[bytes] | None = None
        self._conn: Connection | None = None
        self._owner = os.getpid()  # a forked copy of this object must not close the worker
        self.rng: np.random.Generator | None = None
        ours, theirs = socket.socketpair()
        env = dict(os.environ)
        # the worker imports what this process can (a plugin on a test's sys.path, a checkout)
        env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "sumo_net.env_worker", str(theirs.fileno())],
                pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL, env=env)
        finally:
            theirs.close()
        self._conn = Connection(ours.detach())
        try:
            if not self._conn.poll(_STARTUP_TIMEOUT):
                raise NetworkError(f"the env's worker process did not start within "
                                   f"{_STARTUP_TIMEOUT:g} s")
            try:
                self._conn.recv()  # "ready"
            except (EOFError, OSError):
                raise NetworkError("the env's worker process failed to start (exit code "
                                   f"{self._proc.wait()})") from None
            self._call("init", kwargs)
        except BaseException:
            self.close()
            raise

    def _call(self, name: str, *args: Any) -> Any:
        if self._conn is None:
            raise NetworkError("the env's worker process is closed")
        try:
            self._conn.send((name, args))
            status, value, rng = self._conn.recv()
        except (EOFError, OSError):
            code = None
            if self._proc is not None:
                try:
                    code = self._proc.wait(timeout=5.0)
                except subprocess.TimeoutExpired:
                    pass
            self.close()
            raise NetworkError(f"the env's worker process died (exit code {code})") from None
        if rng is not None:
            self.rng = rng
        if status == "err":
            raise value
        return value

    def reset(self, rng: np.random.Generator, mood: str | None,
              new_participant: bool) -> tuple[Snapshot, str, int]:
        return self._call("reset", rng, mood, new_participant)  # type: ignore[no-any-return]

    def step(self, action: int, record: bool
             ) -> tuple[Snapshot, str, list[Snapshot] | None, TrialSummary | None]:
        """Like `Trial.step`, plus (with `record`) every simulation step's snapshot and (at
        the end) the trial's summary, in one round trip."""
        return self._call("step", action, record)  # type: ignore[no-any-return]

    def decide(self, action: int) -> None:
        self._call("decide", action)

    def advance_snap(self, human: Any = None) -> tuple[Snapshot, str | None]:
        return self._call("advance_snap", human)  # type: ignore[no-any-return]

    def summary(self) -> TrialSummary:
        return self._call("summary")  # type: ignore[no-any-return]

    def close(self) -> None:
        conn, proc = self._conn, self._proc
        self._conn = self._proc = None
        if os.getpid() != self._owner:
            return
        if conn is not None:
            try:
                conn.send(("close", ()))
                conn.poll(10.0)
            except OSError:
                pass
            conn.close()
        if proc is not None:
            try:
                proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def _portable(exc: BaseException) -> BaseException:
    """The exception itself if it survives pickling (same type, same message), else a
    RuntimeError naming it; unexpected types carry the worker's traceback as a note."""
    if not isinstance(exc, NetworkError | ValueError | TypeError) and \
            type(exc).__module__.split(".")[0] not in ("drivers", "gymnasium"):
        exc.add_note("in the env's worker process:\n" + "".join(
            traceback.format_exception(exc)).rstrip())
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:
        return RuntimeError(f"{type(exc).__name__}: {exc}")


def serve(conn: Connection) -> None:
    """The worker's loop: build the trial, then answer calls until told to close."""
    _, (kwargs,) = conn.recv()
    try:
        trial = Trial(**kwargs)
    except Exception as exc:
        conn.send(("err", _portable(exc), None))
        return
    conn.send(("ok", None, None))
    while True:
        try:
            name, args = conn.recv()
        except (EOFError, OSError):
            break
        if name == "close":
            trial.close()
            conn.send(("ok", None, None))
            break
        # the generator goes back only when it moved (a reset, a BRAKE's wait): ~50 us saved
        state = None if name == "reset" else trial.rng.bit_generator.state
        try:
            if name == "step":
                action, record = args
                snaps: list[Snapshot] | None = [] if record else None
                snap, point = trial.step(action, None if snaps is None else snaps.append)
                value: Any = (snap, point, snaps, trial.summary() if snap.over else None)
            else:
                value = getattr(trial, name)(*args)
            moved = state is None or trial.rng.bit_generator.state != state
            conn.send(("ok", value, trial.rng if moved else None))
        except Exception as exc:
            conn.send(("err", _portable(exc), trial.rng))
    trial.close()


def main() -> None:
    # Ctrl-C is for the parent (a notebook's interrupt must not kill its envs' workers); the
    # worker ends when the parent closes it or goes away.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    conn = Connection(int(sys.argv[1]))
    conn.send(("ready", None, None))  # the parent waits for this before its first call
    try:
        serve(conn)
    finally:
        conn.close()


if __name__ == "__main__":
    main()
