"""The same-run machine calibration that every ``reach-risk bench`` area prints."""

from __future__ import annotations

import json
import math
import subprocess
import sys

from reach_risk_ros.bench.machine import _numpy_workload, _python_workload, calibration
from reach_risk_ros.commands.bench import areas


def test_workloads_are_fixed_and_the_calibration_is_timed() -> None:
    # fixed workloads: the same result every time (what is timed does not change)
    assert _numpy_workload() == _numpy_workload()
    assert _python_workload() == _python_workload()
    figures = calibration()
    assert set(figures) == {"calib_numpy_ms", "calib_python_ms", "calib_load_average_1min"}
    for key in ("calib_numpy_ms", "calib_python_ms"):
        assert math.isfinite(figures[key])
        assert 0.0 < figures[key] < 5000.0
    assert "machine" not in areas()


def test_every_bench_run_starts_with_the_calibration() -> None:
    out = subprocess.run([sys.executable, "-m", "reach_risk_ros.cli", "bench", "brs",
                          "--json"], capture_output=True, text=True, timeout=600, check=True)
    figures = json.loads(out.stdout)
    assert figures["calib_numpy_ms"] > 0.0
    assert figures["calib_python_ms"] > 0.0
    assert any(not k.startswith("calib") for k in figures)  # the area's own figures too
