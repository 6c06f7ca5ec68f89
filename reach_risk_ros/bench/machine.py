"""Same-run machine calibration for every ``reach-risk bench`` area (issue 14, item 5).

This machine's speed varies by about 2x from day to day, so a figure is only comparable across
days next to a measure of the machine taken in the same run. Two fixed workloads, timed before
the area runs (median of 5; a few tens of ms in all):

* ``calib_numpy_ms``: a fixed numpy workload (a 160 x 160 float64 matrix product and an
  element-wise exp over 2e5 values; numpy's default threads);
* ``calib_python_ms``: a fixed pure-Python loop (integer and float arithmetic, dict and list
  operations; what the nodes' message conversions and bookkeeping look like).

Divide a figure by the calibration of its own run to compare days (``figure / calib``); the
README's tables quote both.
"""

from __future__ import annotations

import os
import statistics
import time

import numpy as np


def _numpy_workload() -> float:
    rng = np.random.default_rng(0)
    a = rng.standard_normal((160, 160))
    b = rng.standard_normal((160, 160))
    x = rng.standard_normal(200_000)
    return float((a @ b).sum() + np.exp(-x * x).sum())


def _python_workload() -> float:
    total = 0.0
    table: dict[int, float] = {}
    items: list[float] = []
    for i in range(60_000):
        v = (i * 7919) % 1013 / 17.0
        table[i % 512] = table.get(i % 512, 0.0) + v
        items.append(v * 0.5)
        total += v if i % 3 else -v
    return total + sum(items) + len(table)


def _median_ms(work: object, repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        work()  # type: ignore[operator]
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def calibration() -> dict[str, float]:
    """``calib_numpy_ms``, ``calib_python_ms`` (medians of 5) and the 1-minute load average."""
    _numpy_workload()  # warm caches and BLAS
    return {
        "calib_numpy_ms": _median_ms(_numpy_workload),
        "calib_python_ms": _median_ms(_python_workload),
        "calib_load_average_1min": os.getloadavg()[0],
    }
