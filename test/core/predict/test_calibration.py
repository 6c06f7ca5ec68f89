"""Sigma calibration (core/predict/calibration.py): application, densities, fit, checkpoint."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.stats import multivariate_normal, norm

from reach_risk_ros.core.predict.calibration import (
    NOMINAL_LEVELS,
    SigmaCalibration,
    resolve,
)
from reach_risk_ros.core.predict.checkpoint import (
    load_checkpoint,
    save_checkpoint,
    write_calibration,
)
from reach_risk_ros.core.predict.config import PredictorConfig
from reach_risk_ros.core.predict.errors import CheckpointError, PredictError
from reach_risk_ros.core.predict.models import Predictor
from reach_risk_ros.core.predict.online import OnlinePredictor
from reach_risk_ros.core.types import Frame, Maneuver, RoadGeometry, Track
from reach_risk_ros.offline.predict.calibration_fit import expand_params, fit_step
from reach_risk_ros.offline.predict.coverage import mixture_log_density, mixture_pit

TWO = SigmaCalibration(weights=((0.8, 0.2), (0.7, 0.3)),
                       scales=(((0.5, 0.4), (2.0, 3.0)), ((0.3, 0.2), (1.5, 1.1))))


def _table(batch: int = 4, modes: int = 3, steps: int = 3, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    t = torch.rand(batch, modes, 6, steps, generator=g, dtype=torch.float64)
    t[:, :, 0] = t[:, :, 0] / t[:, :, 0].sum(dim=1, keepdim=True)
    t[:, :, 1:3] -= 0.5
    t[:, :, 3:5] += 0.1
    t[:, :, 5] = 1.6 * t[:, :, 5] - 0.8
    return t


def test_apply_splits_every_maneuver_and_keeps_means_and_probability() -> None:
    table = _table()
    out = TWO.apply(table)
    assert out.shape == (4, 6, 6, 3)
    torch.testing.assert_close(out[:, :, 0].sum(dim=1), table[:, :, 0].sum(dim=1))
    for c in range(2):
        part = out[:, 3 * c: 3 * c + 3]
        torch.testing.assert_close(part[:, :, 1:3], table[:, :, 1:3])
        torch.testing.assert_close(part[:, :, 5], table[:, :, 5])
        for j in range(3):
            jj = min(j, 1)  # steps past the fit use the last fitted step
            torch.testing.assert_close(part[:, :, 0, j], table[:, :, 0, j] * TWO.weights[jj][c])
            torch.testing.assert_close(part[:, :, 3, j], table[:, :, 3, j] * TWO.scales[jj][c][0])
            torch.testing.assert_close(part[:, :, 4, j], table[:, :, 4, j] * TWO.scales[jj][c][1])
    # the numpy twin used by the fit gives the same rows
    w, s = TWO.step_arrays(3)
    for j in range(3):
        np.testing.assert_allclose(expand_params(table[:, :, :, j].numpy(), w[j], s[j]),
                                   out[:, :, :, j].numpy(), rtol=0, atol=1e-15)


def test_identity_calibration_changes_nothing() -> None:
    table = _table()
    ident = SigmaCalibration(weights=((1.0,),), scales=(((1.0, 1.0),),))
    torch.testing.assert_close(ident.apply(table), table, rtol=0, atol=0)


@pytest.mark.parametrize("bad", [
    {"weights": ((0.5, 0.4),), "scales": (((1.0, 1.0), (1.0, 1.0)),)},  # weights sum 0.9
    {"weights": ((1.0,),), "scales": (((0.0, 1.0),),)},  # zero scale
    {"weights": ((1.0,),), "scales": (((1.0, 1.0), (1.0, 1.0)),)},  # count mismatch
    {"weights": (), "scales": ()},
])
def test_invalid_calibration_is_refused(bad: dict[str, object]) -> None:
    with pytest.raises(PredictError):
        SigmaCalibration(**bad)  # type: ignore[arg-type]


def test_dict_round_trip_and_malformed() -> None:
    assert SigmaCalibration.from_dict(TWO.to_dict()) == TWO
    with pytest.raises(PredictError, match="malformed"):
        SigmaCalibration.from_dict({"weights": [[1.0]]})


def test_mixture_density_and_pit_equal_scipy() -> None:
    rng = np.random.default_rng(3)
    params = _table(batch=50, steps=1, seed=3)[:, :, :, 0].numpy()
    observed = rng.normal(0.0, 0.6, size=(50, 2))
    logp = mixture_log_density(params, observed)
    pit = mixture_pit(params, observed)
    for i in range(50):
        dens, cdf_x, cdf_y = 0.0, 0.0, 0.0
        for m in range(3):
            w, mx, my, sx, sy, r = params[i, m]
            cov = [[sx * sx, r * sx * sy], [r * sx * sy, sy * sy]]
            dens += w * multivariate_normal([mx, my], cov).pdf(observed[i])
            cdf_x += w * norm.cdf(observed[i, 0], mx, sx)
            cdf_y += w * norm.cdf(observed[i, 1], my, sy)
        assert logp[i] == pytest.approx(math.log(dens), abs=1e-9)
        assert pit[i] == pytest.approx([cdf_x, cdf_y], abs=1e-12)


def test_fit_recovers_a_known_scale_mixture_and_calibrates_coverage() -> None:
    """Observations drawn from a core/tail scale mixture around one-mode predictions whose
    sigmas are 3x too wide: the fit finds the mixture and the coverage comes out nominal."""
    rng = np.random.default_rng(7)
    n = 6000
    sigma = rng.uniform(0.2, 1.0, size=(n, 2))
    tail = rng.random(n) < 0.25
    true_scale = np.where(tail[:, None], [[2.0, 4.0]], [[0.3, 0.25]])
    observed = rng.normal(0.0, 1.0, size=(n, 2)) * sigma * true_scale
    params = np.zeros((n, 1, 6))
    params[:, 0, 0] = 1.0
    params[:, 0, 3:5] = sigma
    w, s = fit_step(params, observed)
    assert w == pytest.approx([0.75, 0.25], abs=0.03)
    np.testing.assert_allclose(s, [[0.3, 0.25], [2.0, 4.0]], rtol=0.1)
    fresh_tail = rng.random(n) < 0.25
    fresh = rng.normal(0.0, 1.0, size=(n, 2)) * sigma * np.where(
        fresh_tail[:, None], [[2.0, 4.0]], [[0.3, 0.25]])
    central = np.abs(2.0 * mixture_pit(expand_params(params, w, s), fresh) - 1.0)
    for axis in (0, 1):
        for level in NOMINAL_LEVELS:
            assert float(np.mean(central[:, axis] <= level)) == pytest.approx(level, abs=0.02)
    # the raw sigmas are far off: a test that could not fail would not show this
    raw = np.abs(2.0 * mixture_pit(params, fresh) - 1.0)
    assert float(np.mean(raw[:, 1] <= NOMINAL_LEVELS[0])) > 0.75


def test_fit_needs_data() -> None:
    with pytest.raises(PredictError, match=">= 100"):
        fit_step(np.ones((10, 1, 6)), np.zeros((10, 2)))


def test_resolve_schemes() -> None:
    assert resolve("paper", TWO, "x.pt") is None
    assert resolve("fitted", TWO, "x.pt") is TWO
    with pytest.raises(PredictError, match=r"x\.pt has no sigma calibration.*predict calibrate"):
        resolve("fitted", None, "x.pt")
    with pytest.raises(PredictError, match="choose one of"):
        resolve("wide", TWO, "x.pt")


def test_checkpoint_stores_replaces_and_removes_the_calibration(tmp_path: Path) -> None:
    torch.manual_seed(0)
    model = Predictor("tlstma", PredictorConfig()).eval()
    path = tmp_path / "tlstma.pt"
    save_checkpoint(path, "tlstma", model, model.config, info={"epochs": 3})
    assert load_checkpoint(path).calibration is None
    write_calibration(path, TWO)
    loaded = load_checkpoint(path)
    assert loaded.calibration == TWO
    assert loaded.info == {"epochs": 3}
    for key, value in model.state_dict().items():
        torch.testing.assert_close(loaded.model.state_dict()[key], value, rtol=0, atol=0)
    write_calibration(path, None)
    assert load_checkpoint(path).calibration is None
    payload = torch.load(path, weights_only=True)
    payload["calibration"] = {"weights": "nonsense"}
    torch.save(payload, path)
    with pytest.raises(CheckpointError, match="incompatible"):
        load_checkpoint(path)


def test_online_predictor_publishes_the_calibrated_modes() -> None:
    torch.manual_seed(0)
    model = Predictor("tlstma", PredictorConfig()).eval()
    road = RoadGeometry(0, "road", (-5.625, -1.875, 1.875, 5.625))
    ego = Track(id=100_000, x=-1e4, y=1e3, vx=30.0, vy=0.0)
    raw, cal = OnlinePredictor(model), OnlinePredictor(model, calibration=TWO)
    for p in (raw, cal):
        p.set_road(road)
    for k in range(51):
        t = k / 25.0
        frame = Frame(round(t * 1e9), "road", ego,
                      (Track(id=1, x=30.0 * t, y=0.0, vx=30.0, vy=0.0, ax=0.1),))
        a, b = raw.update(frame), cal.update(frame)
    (pa,), (pb,) = a.predictions.predictions, b.predictions.predictions
    assert len(pb.modes) == 2 * len(pa.modes) == 6
    assert [m.maneuver for m in pb.modes] == [Maneuver(i % 3) for i in range(6)]
    for j in range(5):
        assert sum(m.probability[j] for m in pb.modes) == pytest.approx(
            sum(m.probability[j] for m in pa.modes), abs=1e-6)  # float32 table
    jj = 1  # steps >= 1 use the second (last) fitted step
    assert pb.modes[3].sigma_ax[2] == pytest.approx(pa.modes[0].sigma_ax[2] * TWO.scales[jj][1][0])
    assert pb.modes[0].mu_ay == pa.modes[0].mu_ay
