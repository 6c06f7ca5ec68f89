"""The constant-heading crossing case (offline/brs/crossing.py): its bounds against the aligned
exact value, brute force over the surrounding's controls, and dense sampling of the segment."""

from __future__ import annotations

import math

import numpy as np

from reach_risk_ros.offline.brs.crossing import (
    SpeedLimits,
    _segment_min,
    crossing_bounds,
    distance_driven,
)
from reach_risk_ros.offline.brs.dynamics import box_overlap_distance
from reach_risk_ros.offline.brs.longitudinal import aligned_following_value

EGO = SpeedLimits(-5.0, 3.0, 26.0, 36.0)
SUR = SpeedLimits(-5.0, 3.0, 14.0, 38.0)


def test_distance_driven_saturates_at_the_face() -> None:
    # 30 m/s braking at 5 m/s^2 to a 26 m/s floor: 0.8 s of braking, then 26 m/s
    s = distance_driven(np.array([30.0]), np.array([2.0]), -5.0, 26.0)
    assert float(s[0]) == 30.0 * 0.8 - 2.5 * 0.64 + 26.0 * 1.2


def test_segment_minimum_matches_dense_sampling() -> None:
    rng = np.random.default_rng(3)
    n = 400
    xs, ys = rng.uniform(-12, 12, n), rng.uniform(-6, 6, n)
    psi = rng.uniform(-0.8, 0.8, n)
    lo = rng.uniform(-10, 5, n)
    hi = lo + rng.uniform(0, 15, n)
    value, s_star = _segment_min(xs, ys, lo, hi, cos_psi=np.cos(psi), sin_psi=np.sin(psi),
                                 psi=psi, length_m=4.0, width_m=2.0)
    s = lo[None] + np.linspace(0, 1, 20001)[:, None] * (hi - lo)[None]
    dense = box_overlap_distance(xs + s * np.cos(psi), ys + s * np.sin(psi), psi, 4.0, 2.0)
    assert np.all(value <= dense.min(axis=0) + 1e-9)
    assert np.all(value >= dense.min(axis=0) - 2e-3)
    assert np.all((s_star >= lo) & (s_star <= hi))


def test_zero_heading_on_the_lane_is_the_aligned_exact_value() -> None:
    rng = np.random.default_rng(1)
    n = 300
    x = rng.uniform(4.5, 40.0, n)
    ve, vs = rng.uniform(26, 36, n), rng.uniform(24, 32, n)
    lower, upper = crossing_bounds(x, 0 * x, 0 * x, ve, vs, horizon_s=2.0, ego=EGO, sur=SUR)
    exact = aligned_following_value(x, ve, vs, horizon_s=2.0, brake_mps2=5.0, v_ego_floor=26.0,
                                    v_sur_floor=14.0, dt_s=1e-3)
    assert np.abs(lower - exact).max() < 0.01
    assert np.all(upper >= lower - 1e-12)
    contact = exact <= 0.0
    assert contact.sum() > 30
    assert np.abs(upper - lower)[contact].max() < 0.01  # tight wherever the pursuer reaches


def test_no_surrounding_control_beats_the_lower_bound_and_some_reach_it() -> None:
    # against the braking ego the surrounding's open-loop controls cannot do better than V_lo,
    # and the best of many random bang-bang profiles comes close to it
    rng = np.random.default_rng(7)
    states = np.array([[20.0, -3.0, math.radians(9), 34.0, 26.0],
                       [12.0, -2.5, math.radians(9), 30.0, 28.0],
                       [30.0, -3.6, math.radians(9), 36.0, 24.0]])
    lower, upper = crossing_bounds(*states.T, horizon_s=2.0, ego=EGO, sur=SUR)
    dt = 2e-3
    steps = round(2.0 / dt)
    for k, (x0, y0, psi, ve0, vs0) in enumerate(states):
        m = 3000
        switch = rng.uniform(0, 2.0, (m, 2))
        best = np.inf
        x, y = np.full(m, x0), np.full(m, y0)
        ve, vs = np.full(m, ve0), np.full(m, vs0)
        first = rng.integers(0, 2, m)
        smallest = box_overlap_distance(x, y, np.full(m, psi), 4.0, 2.0)
        for i in range(steps):
            t = i * dt
            phase = (t >= switch.min(axis=1)).astype(int) + (t >= switch.max(axis=1))
            accel = np.where((first + phase) % 2 == 0, SUR.a_min, SUR.a_max)
            vs_next = np.clip(vs + accel * dt, SUR.v_floor, SUR.v_ceiling)
            ve_next = np.maximum(ve - 5.0 * dt, EGO.v_floor)
            x = x + 0.5 * ((vs + vs_next) * math.cos(psi) - (ve + ve_next)) * dt
            y = y + 0.5 * (vs + vs_next) * math.sin(psi) * dt
            ve, vs = ve_next, vs_next
            smallest = np.minimum(smallest, box_overlap_distance(x, y, np.full(m, psi), 4.0, 2.0))
        best = float(smallest.min())
        assert best >= lower[k] - 0.02, (k, best, lower[k])
        assert best <= lower[k] + 0.3, (k, best, lower[k])
    assert np.all(upper >= lower - 1e-12)
