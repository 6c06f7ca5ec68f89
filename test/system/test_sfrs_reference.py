"""``reach-risk sfrs-reference``: the real nodes replay a bag, the recording is checked against
the Monte Carlo reference: the plumbing (keys, row count, outputs) and the accuracy target of
issue 13 (mean |P_published - P_reference| <= 0.03, max <= 0.15 over the ESTIMATED frames;
measured 0.0044 / 0.054 with 20000 samples, split rounding 0.17 / 0.35)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from rosbags.rosbag2 import Reader

from reach_risk_ros.offline.bagio.msgdefs import build_typestore

from .conftest import BAGS, REPO


def _estimated_psrs(recording: Path) -> int:
    """ESTIMATED (1) risks with a psrs* method in the recorded /collision_risk."""
    store = build_typestore()
    count = 0
    with Reader(recording) as reader:
        conns = [c for c in reader.connections if c.topic == "/collision_risk"]
        for con, _, raw in reader.messages(connections=conns):
            msg = store.deserialize_cdr(raw, con.msgtype)
            count += sum(1 for r in msg.risks
                         if int(r.status) == 1 and str(r.method).startswith("psrs"))
    return count


def _sfrs_reference(bag: Path, out: Path, env: dict[str, str], *extra: str) -> dict[str, Any]:
    """``reach-risk sfrs-reference BAG --out OUT --samples 8000 --json EXTRA...`` through the
    real nodes; exit status 0 and its printed JSON object."""
    proc = subprocess.run(
        [sys.executable, "-m", "reach_risk_ros.cli", "sfrs-reference", str(bag), "--out",
         str(out), "--samples", "8000", "--json", *extra],
        capture_output=True, text=True, timeout=600, cwd=REPO, env=env, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    payload: dict[str, Any] = json.loads(proc.stdout)
    return payload


@pytest.mark.slow
def test_sfrs_reference_on_the_risky_cut_in(tmp_path: Path, ros_env: dict[str, str]) -> None:
    out = tmp_path / "ref"
    payload = _sfrs_reference(BAGS / "cutin_30_25", out, ros_env,
                              "--schemes", "mean_offset,split")
    assert {"frames", "rows", "mean_abs_diff", "max_abs_diff", "schemes"} <= set(payload)
    assert set(payload["schemes"]) == {"mean_offset", "split"}
    for scheme in payload["schemes"].values():
        assert {"mean_abs_diff", "max_abs_diff", "within_0_05"} <= set(scheme)
    assert payload["frames"] == 122  # bags/README.md
    rows = _estimated_psrs(out / "recording")
    assert rows > 0
    assert payload["rows"] == rows
    assert (out / "reference.png").stat().st_size > 0
    report = json.loads((out / "reference.json").read_text())
    assert len(report["row_details"]) == rows
    assert report["skipped"] == []
    # the target, with margin for the reference's own noise (stderr <= 0.006 at 8000 samples)
    assert payload["mean_abs_diff"] <= 0.03, payload
    assert payload["max_abs_diff"] <= 0.15, payload
    # per-step position moments: 5 steps, the last equal to the last-step summary
    mean_offset = payload["schemes"]["mean_offset"]
    per_step = mean_offset["per_step_mean_abs_diff_m"]
    assert len(per_step) == 5
    assert per_step[-1]["std_x"] == pytest.approx(
        mean_offset["last_step"]["std_x"]["mean_abs_diff_m"], rel=1e-9)
    # the previous scheme fails it: the check can tell
    assert payload["schemes"]["split"]["mean_abs_diff"] > 0.1, payload


def _reference(bag: Path, out: Path, env: dict[str, str], *extra: str) -> dict[str, Any]:
    """``reach-risk sfrs-reference`` on ``bag`` (8000 samples); its reference.json."""
    _sfrs_reference(bag, out, env, *extra)
    report: dict[str, Any] = json.loads((out / "reference.json").read_text())
    return report


@pytest.mark.slow
def test_near_miss_against_independent_and_correlated_errors(
        tmp_path: Path, ros_env: dict[str, str]) -> None:
    """bags/cutin_30_25.2 (bumper gap 0.64 m, no crash): the published P_col against the
    Monte Carlo of the same model (independent steps) and of correlated acceleration errors
    (AR(1), r = 0.8, each sample's beta and maneuver kept; docs/sfrs/step_correlation.md).
    Measured 2026-12-21: independent mean / max |diff| 0.0012 / 0.011, peaks 0.0375 published,
    0.045 reference; correlated reference peak 0.065, 9 of 67 rows >= the 0.05 alert threshold.
    """
    bag = BAGS / "cutin_30_25.2"
    independent = _reference(bag, tmp_path / "independent", ros_env)
    assert independent["rows"] >= 40
    assert independent["mean_abs_diff"] <= 0.005, independent["mean_abs_diff"]
    assert independent["max_abs_diff"] <= 0.03, independent["max_abs_diff"]
    published = max(r["published"] for r in independent["row_details"])
    assert 0.02 <= published < 0.05  # the near miss does not alert (test_regression_bags.py)
    correlated = _reference(bag, tmp_path / "r08", ros_env, "--step-correlation", "0.8")
    assert correlated["step_correlation"] == 0.8
    assert [r["published"] for r in correlated["row_details"]] == [
        r["published"] for r in independent["row_details"]]  # same nodes, same answers
    peak = max(r["reference"] for r in correlated["row_details"])
    # the correlated model alerts (5 standard errors above 0.05 at 8000 samples)
    assert peak >= 0.06, peak
    alerts = [r for r in correlated["row_details"] if r["published"] >= 0.05]
    if not alerts:  # what the package publishes: no alert
        pytest.xfail(f"known: independent steps give a peak P_col of {published:.4f} where "
                     f"correlated errors give {peak:.4f} (no alert at 0.05); "
                     "docs/sfrs/step_correlation.md")
    raise AssertionError("the near miss alerts now: update docs/sfrs/step_correlation.md, "
                         "the README and test_regression_bags.py, and make this a plain test")
