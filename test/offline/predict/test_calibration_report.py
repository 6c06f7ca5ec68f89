"""Calibration report pieces (offline/predict/calibration_report.py) and the two CLI commands."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from reach_risk_ros.cli import main
from reach_risk_ros.core.predict.checkpoint import load_checkpoint
from reach_risk_ros.offline.predict.calibration_report import (
    axis_coverage,
    independent_position_coverage,
)
from reach_risk_ros.offline.predict.coverage import CalibrationData

SHIPPED = Path(__file__).resolve().parents[3] / "reach_risk_ros" / "data" / "models"
BAGS = Path(__file__).resolve().parents[3] / "bags"


def _data(n: int, correlated: bool, seed: int = 0) -> CalibrationData:
    """One-mode predictions N(0, 0.5^2) per step and axis; observations drawn from it,
    independent across steps or the same draw at every step (fully correlated)."""
    rng = np.random.default_rng(seed)
    data = CalibrationData("synthetic")
    params = np.zeros((1, 6, 5))
    params[0, 0] = 1.0
    params[0, 3:5] = 0.5
    for _ in range(n):
        z = rng.normal(0.0, 0.5, size=(1, 2)) if correlated else None
        obs = np.repeat(z, 5, axis=0) if z is not None else rng.normal(0.0, 0.5, size=(5, 2))
        data.add(params.copy(), obs)
    return data


def test_axis_coverage_is_nominal_for_draws_of_the_prediction() -> None:
    data = _data(4000, correlated=False)
    params, observed = data.arrays()
    c = axis_coverage(params[:, :, :, 0], observed[:, 0])
    assert c.worst_miss_pp() < 2.5
    assert sum(c.pit_hist[0]) / len(c.pit_hist[0]) == pytest.approx(1.0, abs=1e-9)
    wide = params.copy()
    wide[:, :, 3:5] *= 3.0  # three times too wide: the 68 % interval covers ~97.5 %
    assert axis_coverage(wide[:, :, :, 0], observed[:, 0]).central[0][0] > 0.95


def test_independent_composition_is_nominal_only_for_independent_steps() -> None:
    independent = independent_position_coverage(_data(3000, correlated=False))
    for k in range(5):
        for axis in (0, 1):
            assert independent[k][axis][0] == pytest.approx(0.6827, abs=0.03)
            assert independent[k][axis][1] == pytest.approx(0.9545, abs=0.02)
    # the same error at every step: the composed displacement is too narrow from step 1 on
    correlated = independent_position_coverage(_data(3000, correlated=True))
    assert correlated[0][0][0] == pytest.approx(0.6827, abs=0.03)  # one step: exact
    assert correlated[4][0][0] < 0.55
    assert correlated[4][1][1] < 0.85


@pytest.mark.slow
def test_calibrate_then_report_from_the_command_line(tmp_path: Path) -> None:
    models = tmp_path / "models"
    models.mkdir()
    shutil.copy(SHIPPED / "tlstma.pt", models / "tlstma.pt")
    assert main(["predict", "calibrate", "--models-dir", str(models), "--models", "tlstma",
                 "--remove"]) == 0
    assert load_checkpoint(models / "tlstma.pt").calibration is None
    assert main(["predict", "calibrate", "--models-dir", str(models), "--models", "tlstma",
                 "--recordings", "1", "--duration", "20", "--max-rows", "400",
                 "--no-progress"]) == 0
    calibration = load_checkpoint(models / "tlstma.pt").calibration
    assert calibration is not None
    assert len(calibration.weights) == 5
    assert "seeds 2001..2001" in calibration.fitted_on
    out = tmp_path / "report"
    assert main(["predict", "calibration", "--models-dir", str(models), "--models", "tlstma",
                 "--recordings", "1", "--duration", "20", "--bag", str(BAGS / "cutin_30_25"),
                 "--out", str(out), "--json"]) == 0
    payload = json.loads((out / "calibration.json").read_text())
    names = {(r["scheme"], r["data"]) for r in payload["rows"]}
    assert names == {("fitted", "held-out traffic"), ("fitted", "bag cutin_30_25"),
                     ("paper", "held-out traffic"), ("paper", "bag cutin_30_25")}
    by = {(r["scheme"], r["data"]): r for r in payload["rows"]}
    # the paper's rule is far too wide from step 1 on; the fitted scheme is not
    assert by[("paper", "held-out traffic")]["steps"][4]["ax_68_95_pct"][0] > 95.0
    assert by[("fitted", "held-out traffic")]["steps"][4]["ax_68_95_pct"][0] < 85.0
    assert (out / "calibration_pit.png").stat().st_size > 10_000
    assert "| tlstma | fitted |" in (out / "calibration.md").read_text()
    # tracking noise on the calibration / held-out recordings is named where it is used
    assert main(["predict", "calibrate", "--models-dir", str(models), "--models", "tlstma",
                 "--recordings", "1", "--duration", "20", "--max-rows", "400",
                 "--noise-sigma", "0.05", "--no-progress"]) == 0
    noisy = load_checkpoint(models / "tlstma.pt").calibration
    assert noisy is not None
    assert "position noise 0.05 m" in noisy.fitted_on
    assert noisy.to_dict() != calibration.to_dict()
    assert main(["predict", "calibration", "--models-dir", str(models), "--models", "tlstma",
                 "--schemes", "fitted", "--recordings", "1", "--duration", "20",
                 "--noise-sigma", "0.05", "--bag", str(BAGS / "cutin_30_25"),
                 "--out", str(tmp_path / "noisy"), "--json"]) == 0
    payload = json.loads((tmp_path / "noisy" / "calibration.json").read_text())
    assert payload["noise_sigma_m"] == 0.05
    assert {r["data"] for r in payload["rows"]} == {"held-out traffic, noise 0.05 m",
                                                    "bag cutin_30_25"}


def test_calibration_runs_a_checkpoint_with_its_recorded_smoothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # issue 18: the default follows the checkpoint's record; an explicit contradiction fails
    from reach_risk_ros.core.predict.checkpoint import save_checkpoint

    loaded = load_checkpoint(SHIPPED / "tlstma.pt")
    models = tmp_path / "models"
    save_checkpoint(models / "tlstma.pt", "tlstma", loaded.model, loaded.config,
                    metrics=loaded.metrics, info=loaded.info, calibration=loaded.calibration,
                    trained_smoothing=(7, 1))
    base = ["predict", "calibration", "--models-dir", str(models), "--models", "tlstma",
            "--schemes", "fitted", "--recordings", "1", "--duration", "12", "--bag",
            str(BAGS / "cutin_30_25"), "--json"]
    assert main([*base, "--out", str(tmp_path / "raw"), "--smoothing-window", "0"]) == 1
    err = capsys.readouterr().err
    assert "history_smoothing_window 0" in err
    assert str(models / "tlstma.pt") in err
    assert main([*base, "--out", str(tmp_path / "default")]) == 0
    assert main([*base, "--out", str(tmp_path / "k7"), "--smoothing-window", "7"]) == 0
    default = json.loads((tmp_path / "default" / "calibration.json").read_text())
    k7 = json.loads((tmp_path / "k7" / "calibration.json").read_text())
    assert default["smoothing"] == "as each checkpoint records"
    assert default["rows"] == k7["rows"]
