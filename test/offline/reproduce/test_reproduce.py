"""reach-risk reproduce: the report writer's contract and one real --quick run."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from reach_risk_ros.offline.reproduce.report import (
    Claim,
    Section,
    Table,
    claims_json,
    write_report,
)

REPO = Path(__file__).resolve().parents[3]


def test_table_needs_paper_and_ours_columns() -> None:
    with pytest.raises(ValueError, match="needs a paper and an ours column"):
        Table("t", ("quantity", "value"), (("a", "1"),))
    with pytest.raises(ValueError, match="wrong length"):
        Table("t", ("quantity", "paper", "ours"), (("a", "1"),))


def test_report_lists_tables_claims_and_json(tmp_path: Path) -> None:
    section = Section("S", tables=[Table("T", ("q", "paper", "ours"), (("x", "1.00", "2.00"),))],
                      claims=[Claim("c1", "a claim", False, {"value": float("nan"), "n": 3})])
    path = write_report(tmp_path, [section], "# header")
    text = path.read_text()
    assert "| q | paper | ours |" in text
    assert "**does not hold**" in text
    assert claims_json([section]) == {"c1": {"holds": False, "value": None, "n": 3}}
    assert json.loads((tmp_path / "claims.json").read_text())["claims"]["c1"]["holds"] is False


def _tables(text: str) -> list[list[str]]:
    """Header cells of every markdown table in ``text``."""
    headers = []
    lines = text.splitlines()
    for i, line in enumerate(lines[:-1]):
        if line.startswith("|") and re.match(r"^\|(---\|)+$", lines[i + 1]):
            headers.append([c.strip().lower() for c in line.strip("|").split("|")])
    return headers


@pytest.mark.slow
def test_quick_run_writes_a_complete_report(tmp_path: Path) -> None:
    """The real --quick run (all experiments, small sets): report, figures, claims, and the
    comparison with the committed report's claims (--previous)."""
    out = tmp_path / "repro"
    previous = REPO / "docs" / "reproduction" / "claims.json"
    proc = subprocess.run(
        [sys.executable, "-m", "reach_risk_ros.cli", "reproduce", "--out", str(out), "--quick",
         "--json", "--previous", str(previous)], capture_output=True, text=True, timeout=390,
        cwd=REPO, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    claims = json.loads(proc.stdout)["claims"]
    text = (out / "REPORT.md").read_text()
    assert "FAILED" not in text, text[:4000]
    headers = _tables(text)
    assert len(headers) >= 8
    for cells in headers:
        assert any("paper" in c for c in cells), cells
        assert any("ours" in c for c in cells), cells
    expected = {"psrs5_highest_early_30_25", "psrs5_below_threshold_30_27_hsrs_above",
                "all_methods_detect_30_25_crash", "safe_cutin_never_builds_sfrs",
                "confidence_aware_larger_timeliness", "brs_inside_frs",
                "confidence_raises_accuracy", "confidence_gain_largest_in_lane_changes",
                "tlstma_best_overall", "sweep_crash_band", "predictor_calibrated_within_5pp"}
    assert expected <= set(claims), sorted(claims)
    assert "## Changes against the previous report" in text
    assert "## Predictor calibration (no paper counterpart)" in text
    assert {"first_unverified_s_margin_0", "first_unverified_s_margin_shipped"} <= set(
        claims["risky_cutin_alert_before_crash"])
    assert {"unverified_frames_margin_0", "unverified_frames_margin_shipped"} <= set(
        claims["safe_cutin_never_builds_sfrs"])
    assert (out / "calibration.png").stat().st_size > 5000
    for name, claim in claims.items():
        assert isinstance(claim["holds"], bool), name
        assert f"`{name}`" in text
    for png in re.findall(r"\]\(([^)]+\.png)\)", text):
        assert (out / png).stat().st_size > 5000, png
