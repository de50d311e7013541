"""How fast a run stops: SIGINT to the process group (Ctrl-C) and SIGTERM to the main
process, sent while the first trials run and once a participant has finished; and how fast
the workers die when the main process is SIGKILLed.

    python scripts/bench_stop.py [--repeats 3] [--ray]

Last line: one JSON object with the worst and median exit times (s), the worst time for
the workers to die after a SIGKILL of their parent, and the processes left behind (must be 0);
with --ray also one SIGINT of a Ray run, once its first tasks run.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from machine import machine  # scripts/machine.py: which machine a figure came from

STUDY = "participants = 6\nblocks = 4\ntrials_per_block = 10\nexplore_blocks = 2\nseed = 3\n"


def children(pid: int) -> set[int]:
    found = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    found.add(int(entry.name))
            except (OSError, IndexError, ValueError):
                pass
    return found


def alive(pids: set[int]) -> set[int]:
    left = set()
    for pid in pids:
        try:
            if Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z":
                left.add(pid)
        except OSError:
            pass
    return left


def moment_reached(out: Path, moment: str) -> bool:
    if moment == "first-trial":
        part = out / "parts" / "p000.trials.csv"
        return part.exists() and part.read_bytes().count(b"\n") >= 1
    return any((out / "parts").glob("p*.done")) if (out / "parts").exists() else False


def moment_reached_ray(pid: int) -> bool:
    """Ray's task processes are named after the function they run."""
    found = subprocess.run(["pgrep", "-s", str(pid), "-f", "participant_rows"],
                           capture_output=True)
    return bool(found.stdout)


def one(root: Path, k: int, sig: int, moment: str, *extra: str) -> tuple[float, int]:
    """Seconds from the signal to the exit (SIGKILL: to the last worker's death), orphans."""
    out = root / f"run{k}"
    proc = subprocess.Popen([sys.executable, "-m", "moodcross.cli", "run", "--config",
                             str(root / "study.toml"), "--out", str(out), "--quiet",
                             "--no-report", "--workers", "2", *extra], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    if moment == "ray-tasks":
        while not moment_reached_ray(proc.pid):
            time.sleep(0.01)
        moment = "started"
    while moment != "started" and not moment_reached(out, moment):
        if proc.poll() is not None:
            raise SystemExit(f"the run ended before {moment}")
        time.sleep(0.002)
    workers = children(proc.pid)
    sent = time.monotonic()
    if sig == signal.SIGINT:
        os.killpg(proc.pid, sig)
    else:
        os.kill(proc.pid, sig)
    proc.wait()
    if sig == signal.SIGKILL:
        while alive(workers) and time.monotonic() - sent < 5:
            time.sleep(0.001)
    took = time.monotonic() - sent
    time.sleep(0.3)
    return took, len(alive(workers))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--ray", action="store_true", help="also stop one Ray run")
    args = parser.parse_args()
    times: dict[str, list[float]] = {"SIGINT": [], "SIGTERM": [], "SIGKILL": []}
    orphans = 0
    ray_took = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        (root / "study.toml").write_text(STUDY)
        k = 0
        for _ in range(args.repeats):
            for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
                for moment in ("first-trial", "participant-done"):
                    k += 1
                    took, left = one(root, k, sig, moment)
                    times[signal.Signals(sig).name].append(took)
                    orphans += left
                    print(f"{signal.Signals(sig).name:7s} at {moment:16s} {took:.3f} s, "
                          f"{left} process(es) left", flush=True)
        if args.ray:
            k += 1
            ray_took, left = one(root, k, signal.SIGINT, "ray-tasks", "--backend", "ray")
            orphans += left
            print(f"SIGINT  of a Ray run {ray_took:.3f} s, {left} process(es) left", flush=True)
    result = {
        "sigint_exit_s_max": round(max(times["SIGINT"]), 3),
        "sigint_exit_s_median": round(statistics.median(times["SIGINT"]), 3),
        "sigterm_exit_s_max": round(max(times["SIGTERM"]), 3),
        "sigterm_exit_s_median": round(statistics.median(times["SIGTERM"]), 3),
        "workers_dead_after_sigkill_s_max": round(max(times["SIGKILL"]), 3),
        "ray_sigint_exit_s": round(ray_took, 3) if args.ray else None,
        "processes_left": orphans,
        "runs": k,
    }
    print(json.dumps(result | {"machine": machine()}))


if __name__ == "__main__":
    main()
