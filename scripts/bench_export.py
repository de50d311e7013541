"""Time `moodcross export` and `moodcross check-net NET`: re-simulating one participant of a
default study up to its first and its last trial (in a fresh interpreter, imports included),
and listing the junctions of a netgenerate grid.

    python scripts/bench_export.py

The last line printed is one JSON object: export_first_s, export_last_s (wall time to
export trial 1 / the participant's last trial), check_net_grid_s (a 5x5 grid of 100 m).
"""

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from machine import machine  # scripts/machine.py: which machine a figure came from

from sumo_net.netbuild import netconvert_binary


def _timed(cmd: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - start


def main() -> None:
    at_start = machine()
    cli = [sys.executable, "-m", "moodcross.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp) / "run"
        subprocess.run([*cli, "run", "--participants", "1", "--out", str(run), "--quiet",
                        "--no-report", "--workers", "1"], check=True, capture_output=True)
        last = (run / "trials.csv").read_text().strip().splitlines()[-1].split(",")[1]
        first_s = _timed([*cli, "export", str(run), "--fcd", f"{tmp}/a", "--participant", "0",
                          "--trial", "1"])
        last_s = _timed([*cli, "export", str(run), "--fcd", f"{tmp}/b", "--participant", "0",
                         "--trial", last])
        grid = Path(tmp) / "grid.net.xml"
        subprocess.run([str(Path(netconvert_binary()).with_name("netgenerate")), "--grid",
                        "--grid.number", "5", "--grid.length", "100", "-o", str(grid)],
                       check=True, capture_output=True)
        check_s = _timed([*cli, "check-net", str(grid)])
    print(f"export trial 1: {first_s:.2f} s, trial {last}: {last_s:.2f} s; check-net on a 5x5 "
          f"grid: {check_s:.2f} s")
    print(json.dumps({"machine": at_start, "export_first_s": round(first_s, 2),
                      "export_last_s": round(last_s, 2), "check_net_grid_s": round(check_s, 2)}))


if __name__ == "__main__":
    main()
