"""Time the report of a full-size study: 22 synthetic participants x 192 trials, in a fresh
interpreter (imports included), as `moodcross report` runs it.

    python scripts/bench_report.py [--repeats N]

The last line printed is one JSON object: report_s (median wall time), report_max_s,
reference_s (scripts/machine.py's fixed workload), report_per_reference (the ratio that
transfers between machines), machine.
"""

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from machine import machine, reference_s  # scripts/machine.py: which machine a figure came from

from moodcross.analysis.synth import write_synthetic_run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = write_synthetic_run(Path(tmp) / "run", participants=22, seed=0)
        times = []
        for _ in range(args.repeats):
            start = time.perf_counter()
            subprocess.run([sys.executable, "-m", "moodcross.cli", "report", str(run_dir)],
                           check=True, capture_output=True)
            times.append(time.perf_counter() - start)
    reference = reference_s()
    ratio = statistics.median(times) / reference
    print(f"report of a 22-participant study: median {statistics.median(times):.2f} s, "
          f"worst {max(times):.2f} s over {args.repeats} runs (goal <= 10 s); "
          f"{ratio:.1f}x the reference workload ({reference:.3f} s, scripts/machine.py)")
    print(json.dumps({"machine": machine(),
                      "report_s": round(statistics.median(times), 2),
                      "report_max_s": round(max(times), 2),
                      "reference_s": round(reference, 4), "report_per_reference": round(ratio, 1)}))


if __name__ == "__main__":
    main()
