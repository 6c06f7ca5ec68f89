"""Predictor coverage measures (offline/predict/coverage.py) on synthetic normals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reach_risk_ros.core.predict.errors import PredictError
from reach_risk_ros.offline.highd.road_frame import road_frame_tracks
from reach_risk_ros.offline.predict.coverage import (
    NOMINAL_1,
    NOMINAL_2,
    CalibrationData,
    observed_accelerations,
    step_calibration,
    summarize,
)
from reach_risk_ros.offline.sim.cutin import CUT_IN_ID, CutInConfig, simulate_cutin

MU = (0.3, -0.1)
SIGMA = (0.5, 0.2)
RHO = 0.6


def _samples(n: int, seed: int = 0) -> np.ndarray:
    cov = np.array([[SIGMA[0] ** 2, RHO * SIGMA[0] * SIGMA[1]],
                    [RHO * SIGMA[0] * SIGMA[1], SIGMA[1] ** 2]])
    return np.random.default_rng(seed).multivariate_normal(MU, cov, size=n)


def _params(n: int, sigma_factor: float, weights: tuple[float, float, float]) -> np.ndarray:
    """(n, 3, 6): mode 0 the true normal (sigmas times ``sigma_factor``), modes 1, 2 far off."""
    modes = [(weights[0], *MU, SIGMA[0] * sigma_factor, SIGMA[1] * sigma_factor, RHO),
             (weights[1], 3.0, 1.0, 0.1, 0.1, 0.0),
             (weights[2], -3.0, -1.0, 0.1, 0.1, 0.0)]
    return np.broadcast_to(np.array(modes, dtype=np.float64), (n, 3, 6)).copy()


def test_calibrated_normal_has_nominal_coverage() -> None:
    n = 40000
    obs = _samples(n)
    s = step_calibration(_params(n, 1.0, (1.0, 0.0, 0.0)), obs)
    assert s.n == n
    for share, nominal in ((s.ellipse_1, NOMINAL_1), (s.ellipse_2, NOMINAL_2),
                           (s.ax_1, NOMINAL_1), (s.ax_2, NOMINAL_2), (s.ay_1, NOMINAL_1),
                           (s.ay_2, NOMINAL_2), (s.mix_ax_1, NOMINAL_1),
                           (s.mix_ax_2, NOMINAL_2), (s.mix_ay_1, NOMINAL_1),
                           (s.mix_ay_2, NOMINAL_2)):
        assert share == pytest.approx(nominal, abs=0.01)
    assert s.sigma_scale_68 == pytest.approx(1.0, abs=0.02)
    assert s.sigma_scale_95 == pytest.approx(1.0, abs=0.02)
    # mean NLL of a bivariate normal = log(2 pi s1 s2 sqrt(1 - rho^2)) + 1 (E d^2 / 2 = 1)
    expected = math.log(2 * math.pi * SIGMA[0] * SIGMA[1] * math.sqrt(1 - RHO**2)) + 1.0
    assert s.nll == pytest.approx(expected, abs=0.02)
    assert s.mix_nll == pytest.approx(s.nll, abs=1e-9)  # zero-weight modes add nothing
    assert s.sigma_ax_median == pytest.approx(SIGMA[0])


def test_too_wide_sigmas_over_cover_and_the_factor_finds_them() -> None:
    n = 40000
    obs = _samples(n, seed=1)
    s = step_calibration(_params(n, 2.0, (0.9, 0.05, 0.05)), obs)
    # d^2 under doubled sigmas is d^2 / 4: P(d^2 <= 4 c) = 1 - exp(-2 c) for a 2-D normal
    assert s.ellipse_1 == pytest.approx(1 - math.exp(-2 * 2.2958), abs=0.005)
    assert s.sigma_scale_68 == pytest.approx(0.5, abs=0.01)
    assert s.ax_1 == pytest.approx(math.erf(2 / math.sqrt(2)), abs=0.01)  # |z| <= 1 at 2 sigma
    # the far modes carry 10 % of the mixture, one wholly below and one wholly above the
    # observations: F = 0.05 + 0.9 Phi(z / 2), so |2F - 1| <= 0.6827 for |z| <= 2.343
    assert s.mix_ax_1 == pytest.approx(math.erf(2.3428 / math.sqrt(2)), abs=0.01)


def test_summarize_pools_steps_and_handles_no_data() -> None:
    data = CalibrationData("x")
    per_step, pooled = summarize(data)
    assert len(per_step) == 5
    assert pooled.n == 0
    assert math.isnan(pooled.ellipse_1)
    n = 2000
    for k in range(n):
        params = np.repeat(_params(1, 1.0, (1.0, 0.0, 0.0))[0][:, :, None], 5, axis=2)
        data.add(params, _samples(5, seed=k))
    per_step, pooled = summarize(data)
    assert [s.n for s in per_step] == [n] * 5
    assert pooled.n == 5 * n
    assert pooled.ellipse_1 == pytest.approx(NOMINAL_1, abs=0.02)


def test_observed_accelerations_are_velocity_differences_per_step() -> None:
    result = simulate_cutin(CutInConfig())
    track = road_frame_tracks(result.recording)[CUT_IN_ID]
    frame0 = int(track.frame[0])
    obs = observed_accelerations(track, frame0 + 5, 0.4, 25.0)
    assert obs is not None
    assert obs.shape == (5, 2)
    for j in range(5):
        a = 5 + 10 * j
        assert obs[j, 0] == pytest.approx((track.vx[a + 10] - track.vx[a]) / 0.4)
        assert obs[j, 1] == pytest.approx((track.vy[a + 10] - track.vy[a]) / 0.4)
    last = frame0 + track.frame.shape[0] - 1
    assert observed_accelerations(track, last - 50, 0.4, 25.0) is not None  # 5 steps of 10
    assert observed_accelerations(track, last - 49, 0.4, 25.0) is None
    assert observed_accelerations(track, frame0 - 1, 0.4, 25.0) is None
    with pytest.raises(PredictError, match="whole number of frames"):
        observed_accelerations(track, frame0, 0.41, 25.0)
