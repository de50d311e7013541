"""Which machine a benchmark figure came from, and a reference workload to divide by.

Every benchmark's last JSON line carries `machine` (CPU model, cores, 1-minute load average at
the start), so a figure in the docs can name its machine; `reference_s` times a fixed
numpy/scipy workload in the same process, so a figure divided by it transfers between machines
better than seconds do.
"""

from __future__ import annotations

import os
import platform
import statistics
import time

import numpy as np
from scipy import stats


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def machine() -> dict[str, object]:
    try:
        load = round(os.getloadavg()[0], 2)
    except OSError:  # not on every platform
        load = None
    return {"cpu": cpu_model(), "cores": os.cpu_count(), "load_1min": load}


def reference_s(repeats: int = 5) -> float:
    """Median wall time of a fixed workload: 200 Welch t-tests and Mann-Whitney U tests on
    seeded samples of 500 (the kind of work a report does)."""
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(200, 500)), rng.normal(0.1, 1.0, size=(200, 500))
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for x, y in zip(a, b, strict=True):
            stats.ttest_ind(x, y, equal_var=False)
            stats.mannwhitneyu(x, y)
        times.append(time.perf_counter() - start)
    return statistics.median(times)
