"""IDM and the quintic lateral profile against their analytic properties."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reach_risk_ros.offline.sim.errors import SimulationError
from reach_risk_ros.offline.sim.idm import IdmParams, idm_accel, idm_accel_params
from reach_risk_ros.offline.sim.lateral import quintic_lane_change


def test_idm_free_road_and_equilibrium() -> None:
    params = IdmParams(desired_speed_mps=36.1)
    # free road: a (1 - (v/v0)^4)
    assert idm_accel_params(params, 25.0, math.inf, 0.0, False) == pytest.approx(
        1.0 - (25.0 / 36.1) ** 4, rel=1e-12
    )
    # equilibrium: with dv = 0 the gap s_e = s*(v) / sqrt(1 - (v/v0)^4) gives a = 0
    v = 20.0
    s_star = 6.0 + v * 0.8
    s_e = s_star / math.sqrt(1.0 - (v / 36.1) ** 4)
    assert idm_accel_params(params, v, s_e, 0.0, True) == pytest.approx(0.0, abs=1e-12)
    assert idm_accel_params(params, v, 0.9 * s_e, 0.0, True) < 0.0
    assert idm_accel_params(params, v, 1.1 * s_e, 0.0, True) > 0.0
    # hard closing on a short gap saturates at a_min
    assert idm_accel_params(params, 30.0, 2.0, 10.0, True) == -5.0


def test_idm_vectorised_matches_scalar() -> None:
    rng = np.random.default_rng(1)
    v = rng.uniform(0, 40, 50)
    gap = rng.uniform(0.5, 100, 50)
    dv = rng.uniform(-5, 5, 50)
    lead = rng.uniform(size=50) < 0.5
    vec = idm_accel(v, gap, dv, lead, desired_speed_mps=33.0)
    params = IdmParams(desired_speed_mps=33.0)
    ref = [idm_accel_params(params, *args) for args in zip(v, gap, dv, lead, strict=True)]
    np.testing.assert_allclose(vec, ref, rtol=1e-12, atol=1e-12)


def test_idm_rejects_bad_parameters() -> None:
    with pytest.raises(SimulationError, match="invalid IDM parameters"):
        IdmParams(desired_speed_mps=30.0, min_accel_mps2=1.0)


def test_quintic_profile_is_smooth_and_consistent() -> None:
    t = np.linspace(0.0, 10.0, 10001)
    y, vy, ay = quintic_lane_change(t, 1.0, 7.5, 3.75)
    assert y[0] == 0.0
    assert y[-1] == pytest.approx(3.75)
    assert vy[0] == 0.0
    assert vy[-1] == 0.0
    assert ay[0] == 0.0
    assert ay[-1] == 0.0
    h = t[1] - t[0]
    np.testing.assert_allclose(np.gradient(y, h)[1:-1], vy[1:-1], atol=2e-3)
    np.testing.assert_allclose(np.gradient(vy, h)[1:-1], ay[1:-1], atol=2e-3)
    assert vy.max() == pytest.approx(1.875 * 3.75 / 7.5, rel=1e-6)
    assert np.abs(ay).max() == pytest.approx(5.7735 * 3.75 / 7.5**2, rel=1e-3)
    mid = quintic_lane_change(np.array([1.0 + 3.75]), 1.0, 7.5, 3.75)[0]
    assert mid[0] == pytest.approx(3.75 / 2)
