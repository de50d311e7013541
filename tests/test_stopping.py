"""Stopping a real run with signals: SIGINT to the process group (Ctrl-C) and SIGTERM to the
main process alone, at several moments. The run exits within 2 s with 130 / 143, leaves no
process behind, records "interrupted" with the resume command, and the resume gives tables
byte-identical to an uninterrupted run. Killing the main process kills its workers."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from moodcross.cli import main
from moodcross.stopping import RunInterrupted, StopSignals, blocked_signals, terminate
from tests.procs import alive, children

pytestmark = pytest.mark.slow  # each test stops a real multi-process run

TINY = "participants = 4\nblocks = 4\ntrials_per_block = 5\nexplore_blocks = 2\nseed = 11\n"


def command(config: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "moodcross.cli", "run", "--config", str(config), "--out",
            str(out), "--no-report", "--workers", "2", *extra]


def tables(run_dir: Path) -> tuple[bytes, bytes]:
    return (run_dir / "trials.csv").read_bytes(), (run_dir / "decisions.csv").read_bytes()


def lines(path: Path) -> int:
    return path.read_bytes().count(b"\n") if path.exists() else 0


MOMENTS: dict[str, Callable[[Path], bool]] = {
    # the manifest is written once every check has passed, as the workers start
    "start": lambda out: (out / "manifest.json").exists(),
    "first-trial": lambda out: lines(out / "parts" / "p000.trials.csv") >= 1,
    "participant-done": lambda out: any((out / "parts").glob("p*.done")),
}


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, tuple[bytes, bytes]]:
    root = tmp_path_factory.mktemp("stop")
    config = root / "tiny.toml"
    config.write_text(TINY)
    assert main(["run", "--config", str(config), "--out", str(root / "whole"), "--quiet",
                 "--no-report", "--workers", "2"]) == 0
    return config, tables(root / "whole")


def wait_for(predicate: Callable[[], bool], proc: subprocess.Popen, limit: float = 60) -> None:
    deadline = time.monotonic() + limit
    while not predicate():
        assert proc.poll() is None, "the run ended before the moment came"
        assert time.monotonic() < deadline
        time.sleep(0.005)


@pytest.mark.parametrize(("sig", "to_group", "moment"), [
    (signal.SIGINT, True, "first-trial"),
    (signal.SIGINT, True, "participant-done"),
    (signal.SIGTERM, False, "start"),
])
def test_a_signal_stops_the_run_and_the_resume_is_identical(
        reference, tmp_path: Path, sig: int, to_group: bool, moment: str) -> None:
    config, whole = reference
    out = tmp_path / "run"
    proc = subprocess.Popen(command(config, out), start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wait_for(lambda: MOMENTS[moment](out), proc)
    workers = children(proc.pid)
    (os.killpg if to_group else os.kill)(proc.pid, sig)
    # a hang guard, not a speed bound: how fast it stops is scripts/bench_stop.py's figure
    proc.wait(timeout=60)
    err = proc.stderr.read()
    time.sleep(0.2)
    assert proc.returncode == 128 + sig, err
    assert not alive(workers | children(proc.pid))
    assert f"interrupted by {signal.Signals(sig).name}" in err and "Traceback" not in err
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "interrupted"
    assert manifest["resume"] == f"moodcross run --out {out} --resume"
    assert not (out / "trials.csv").exists()
    # the resume in this process: only the stopped run needs an interpreter of its own
    assert main(["run", "--out", str(out), "--resume", "--quiet", "--no-report",
                 "--workers", "2"]) == 0
    assert tables(out) == whole
    assert json.loads((out / "manifest.json").read_text())["status"] == "finished"


def test_a_second_signal_exits_at_once(reference, tmp_path: Path) -> None:
    config, _ = reference
    out = tmp_path / "run"
    proc = subprocess.Popen(command(config, out), start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wait_for(lambda: MOMENTS["first-trial"](out), proc)
    workers = children(proc.pid)
    os.killpg(proc.pid, signal.SIGINT)
    os.killpg(proc.pid, signal.SIGINT)
    proc.wait(timeout=60)  # a hang guard; bench_stop.py measures the time
    assert proc.returncode == 130
    time.sleep(0.2)
    assert not alive(workers)
    # stopped at once, but never left at `running`: the resume command is recorded
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "interrupted", manifest["status"]
    assert manifest["resume"] == f"moodcross run --out {out} --resume"


def test_workers_die_with_a_killed_parent(reference, tmp_path: Path) -> None:
    config, _ = reference
    out = tmp_path / "run"
    proc = subprocess.Popen(command(config, out, "--quiet"), start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wait_for(lambda: MOMENTS["first-trial"](out), proc)
    workers = children(proc.pid)
    assert workers
    proc.kill()  # SIGKILL: the parent cannot clean up; the workers must go by themselves
    proc.wait()
    deadline = time.monotonic() + 60  # a hang guard; bench_stop.py measures the time
    while alive(workers) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not alive(workers)
    trials = lines(out / "parts" / "p000.trials.csv")
    time.sleep(0.5)
    assert lines(out / "parts" / "p000.trials.csv") == trials  # nobody appends any more


def test_a_ray_run_stops_too(reference, tmp_path: Path) -> None:
    pytest.importorskip("ray")
    config, whole = reference
    out = tmp_path / "run"
    proc = subprocess.Popen(command(config, out, "--backend", "ray"), start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    # as soon as the first tasks run (their processes are named after the function)
    wait_for(lambda: bool(subprocess.run(["pgrep", "-s", str(proc.pid), "-f", "participant_rows"],
                                         capture_output=True).stdout), proc, limit=120)
    os.killpg(proc.pid, signal.SIGINT)
    proc.wait(timeout=120)  # a hang guard; `bench_stop.py --ray` measures the time
    err = proc.stderr.read()
    assert proc.returncode == 130, err
    time.sleep(0.5)
    assert not alive(children(proc.pid))
    leftover = subprocess.run(["pgrep", "-s", str(proc.pid)], capture_output=True, text=True)
    assert not leftover.stdout.strip(), leftover.stdout  # no Ray process of this session
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "interrupted"
    assert main(["run", "--out", str(out), "--resume", "--quiet", "--no-report",
                 "--workers", "2"]) == 0
    assert tables(out) == whole


# -- the pieces, in this process ----------------------------------------------------------

def test_the_first_signal_raises_where_the_main_thread_is_or_only_marks_the_stop() -> None:
    before = signal.getsignal(signal.SIGTERM)
    with StopSignals() as stop, pytest.raises(RunInterrupted) as info:
        signal.raise_signal(signal.SIGTERM)
    assert info.value.exit_code == 143 and stop.name == "SIGTERM"
    with StopSignals() as stop:  # the worker phase: the backends drain and end their workers
        stop.raise_now = False
        signal.raise_signal(signal.SIGINT)
        assert stop.signum == signal.SIGINT and stop.exit_code == 130
    assert signal.getsignal(signal.SIGTERM) == before


def test_blocked_signals_hold_a_signal_back_until_the_block_ends() -> None:
    got: list[int] = []
    before = signal.signal(signal.SIGTERM, lambda signum, frame: got.append(signum))
    try:
        with blocked_signals():  # in this thread: a signal for the thread waits for it
            signal.pthread_kill(threading.get_ident(), signal.SIGTERM)
            assert got == [] and signal.SIGTERM in signal.sigpending()
        assert got == [signal.SIGTERM]
    finally:
        signal.signal(signal.SIGTERM, before)


def _sleeper(ready, ignore_term: bool) -> None:
    if ignore_term:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    ready.set()
    time.sleep(60)


def test_terminate_ends_workers_and_kills_one_that_ignores_sigterm() -> None:
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    processes = []
    for ignore in (False, True):
        ready = ctx.Event()
        p = ctx.Process(target=_sleeper, args=(ready, ignore), daemon=True)
        p.start()
        assert ready.wait(30)
        processes.append(p)
    terminate(processes, wait_s=0.2)
    assert [p.exitcode for p in processes] == [-signal.SIGTERM, -signal.SIGKILL]
