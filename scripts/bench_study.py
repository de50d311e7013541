"""Benchmark: the full default study (22 participants x 192 trials, both models trained as
the paper says) with 1 and with 2 worker processes: wall time, time per participant, and
peak memory of a worker.

    python scripts/bench_study.py [--participants 22]

Each measurement runs in a fresh process, so that the peak resident memory of its worker
processes (getrusage of the children) belongs to that measurement alone.
Last line: {"wall_s_1_worker", "wall_s_2_workers", "per_participant_s", "peak_rss_mb"}.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from machine import machine  # scripts/machine.py: which machine a figure came from


def measure(participants: int, workers: int) -> dict[str, float]:
    """In this (fresh) process: run the study, report wall time and the workers' peak RSS."""
    from moodcross.config import RunSettings, StudyConfig
    from moodcross.runner import run_study

    with tempfile.TemporaryDirectory() as tmp:
        config = StudyConfig(participants=participants)
        settings = RunSettings(workers=workers, out=Path(tmp) / "run", quiet=True)
        t0 = time.perf_counter()
        run_study(config, settings)
        wall = time.perf_counter() - t0
    peak_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss  # KiB on Linux
    return {"wall_s": wall, "peak_rss_mb": peak_kb / 1024}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=22)
    parser.add_argument("--probe", type=int, metavar="WORKERS", help=argparse.SUPPRESS)
    opts = parser.parse_args()
    if opts.probe:
        print(json.dumps(measure(opts.participants, opts.probe)))
        return
    results = {}
    for workers in (1, 2):
        out = subprocess.run([sys.executable, __file__, "--participants",
                              str(opts.participants), "--probe", str(workers)],
                             capture_output=True, text=True, check=True).stdout
        results[workers] = json.loads(out.strip().splitlines()[-1])
        r = results[workers]
        print(f"{workers} worker(s)   wall {r['wall_s']:7.2f} s   "
              f"peak worker RSS {r['peak_rss_mb']:6.0f} MB")
    per = results[1]["wall_s"] / opts.participants
    print(f"per participant    {per:.2f} s (1 worker)")
    print("goal               <= 30 s with 2 workers, <= 600 MB per worker")
    print(json.dumps({"machine": machine(),
                      "wall_s_1_worker": round(results[1]["wall_s"], 2),
                      "wall_s_2_workers": round(results[2]["wall_s"], 2),
                      "per_participant_s": round(per, 3),
                      "peak_rss_mb": round(max(r["peak_rss_mb"] for r in results.values()), 1)}))


if __name__ == "__main__":
    main()
