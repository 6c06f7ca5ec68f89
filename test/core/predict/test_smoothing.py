"""Causal history smoothing (core/predict/smoothing.py) against exact cases and its derived
variance factors, and its use by the scene encoder, the dataset and the online predictor."""

from __future__ import annotations

import numpy as np
import pytest

from reach_risk_ros.core.predict.config import PredictorConfig
from reach_risk_ros.core.predict.errors import PredictError
from reach_risk_ros.core.predict.features import LaneGeometry, Scene, encode_scene
from reach_risk_ros.core.predict.smoothing import HistorySmoothing, parse_smoothing

CFG = PredictorConfig()
T = CFG.history_points
H = CFG.history_dt_s
LANES = LaneGeometry((-5.625, -1.875, 1.875, 5.625))


def _line_scene(v: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """v vehicles on straight constant-velocity tracks (x 20..35 m/s, y drifting), (V, T, 2)."""
    t = H * (np.arange(T) - CFG.history_steps)
    vx = np.linspace(20.0, 35.0, v)
    vy = np.linspace(-0.4, 0.6, v)
    pos = np.stack([10.0 * np.arange(v)[:, None] + vx[:, None] * t,
                    1.3 - 0.5 * np.arange(v)[:, None] + vy[:, None] * t], axis=2)
    return pos, np.stack([vx, vy], axis=1)


@pytest.mark.parametrize(("window", "degree"), [(3, 1), (5, 1), (7, 1), (4, 2), (6, 2)])
def test_straight_constant_velocity_track_is_unchanged(window: int, degree: int) -> None:
    pos, vel = _line_scene()
    valid = np.ones(pos.shape[:2], bool)
    valid[0, :4] = False  # a vehicle that entered 1.2 s ago
    out, v = HistorySmoothing(window, degree).smooth(pos, valid, H)
    np.testing.assert_allclose(out[valid], pos[valid], atol=1e-9)
    # velocity: the fit's slope wherever there are >= 2 valid samples in the window
    has_prev = np.zeros_like(valid)
    has_prev[:, 1:] = valid[:, :-1] & valid[:, 1:]
    np.testing.assert_allclose(v[has_prev], np.broadcast_to(vel[:, None], v.shape)[has_prev],
                               atol=1e-8)
    np.testing.assert_array_equal(out[~valid], pos[~valid])  # missing samples untouched


def test_quadratic_track_is_unchanged_by_degree_2_and_lagged_by_degree_1() -> None:
    t = H * (np.arange(T) - CFG.history_steps)
    a = 1.0  # lateral acceleration [m/s^2]
    pos = np.zeros((1, T, 2))
    pos[0, :, 1] = 0.5 * a * t**2 + 0.2 * t
    valid = np.ones((1, T), bool)
    quad, _ = HistorySmoothing(5, 2).smooth(pos, valid, H)
    np.testing.assert_allclose(quad[0, 4:], pos[0, 4:], atol=1e-9)
    line, _ = HistorySmoothing(5, 1).smooth(pos, valid, H)
    # degree 1 lags by -a h^2 (k - 1)(k - 2) / 12 at full windows (module docstring)
    np.testing.assert_allclose(line[0, 4:, 1] - pos[0, 4:, 1], -a * H**2 * 4 * 3 / 12, atol=1e-9)


def test_causal_later_samples_do_not_change_earlier_ones() -> None:
    rng = np.random.default_rng(3)
    pos = rng.normal(0.0, 1.0, (4, T, 2))
    valid = rng.random((4, T)) > 0.2
    valid[:, -1] = True
    smoothing = HistorySmoothing(5, 1)
    base, base_v = smoothing.smooth(pos, valid, H)
    for j in range(T - 1):
        changed = pos.copy()
        changed[:, j + 1 :] += rng.normal(0.0, 5.0, changed[:, j + 1 :].shape)
        out, v = smoothing.smooth(changed, valid, H)
        np.testing.assert_array_equal(out[:, : j + 1], base[:, : j + 1])
        np.testing.assert_array_equal(v[:, : j + 1], base_v[:, : j + 1])


@pytest.mark.parametrize("window", [3, 5, 7])
def test_variance_reduction_matches_the_derived_factors(window: int) -> None:
    # line: velocity variance reduced by k (k^2 - 1) / 6 against the backward difference,
    # end position variance (4k - 2) / (k (k + 1)) of the raw one (module docstring)
    smoothing = HistorySmoothing(window, 1)
    pos_factor, vel_factor = smoothing.variance_factors()
    k = window
    assert pos_factor == pytest.approx((4 * k - 2) / (k * (k + 1)), rel=1e-12)
    assert vel_factor == pytest.approx(6.0 / (k * (k * k - 1)), rel=1e-12)
    # Monte Carlo on a straight track with i.i.d. N(0, sigma^2) noise
    sigma, n = 0.05, 20000
    rng = np.random.default_rng(window)
    truth, vel = _line_scene(1)
    noisy = truth + rng.normal(0.0, sigma, (n, T, 2))
    valid = np.ones((n, T), bool)
    out, v = smoothing.smooth(noisy, valid, H)
    j = T - 1
    raw_vel = (noisy[:, j] - noisy[:, j - 1]) / H
    raw_var = np.var(raw_vel - vel[0], axis=0)
    np.testing.assert_allclose(raw_var, 2.0 * sigma**2 / H**2, rtol=0.05)
    ratio = np.var(v[:, j] - vel[0], axis=0) / raw_var
    np.testing.assert_allclose(ratio, vel_factor, rtol=0.06)
    pos_ratio = np.var(out[:, j] - truth[0, j], axis=0) / sigma**2
    np.testing.assert_allclose(pos_ratio, pos_factor, rtol=0.06)
    np.testing.assert_allclose(np.mean(out[:, j] - truth[0, j], axis=0), 0.0, atol=3e-3)


def test_degree_2_factors_are_those_of_its_weights() -> None:
    # quadratic over 5: e^T (X^T X)^-1 e, computed here by hand for tau = 0, -1, .., -4
    pos_factor, vel_factor = HistorySmoothing(5, 2).variance_factors()
    tau = -np.arange(5.0)
    x = np.stack([np.ones(5), tau, tau**2], axis=1)
    weights = np.linalg.pinv(x)  # rows: the fit's coefficient weights on the samples
    assert pos_factor == pytest.approx(float(np.sum(weights[0] ** 2)))
    assert vel_factor == pytest.approx(float(np.sum(weights[1] ** 2)) / 2.0)
    assert pos_factor == pytest.approx(31.0 / 35.0)  # 0.886: less than a line's 0.6


def test_short_windows_at_the_start_of_a_history() -> None:
    # first sample: kept; second: backward difference, position kept; from the third a fit
    pos = np.zeros((1, T, 1))
    pos[0, :, 0] = [0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0]
    out, v = HistorySmoothing(5, 1).smooth(pos, np.ones((1, T), bool), H)
    assert out[0, 0, 0] == 0.0
    assert out[0, 1, 0] == 1.0
    assert v[0, 0, 0] == 0.0
    assert v[0, 1, 0] == pytest.approx(1.0 / H)
    assert out[0, 2, 0] == pytest.approx(1.0 / 3.0)  # line through (0, 1, 0): flat at 1/3
    assert v[0, 2, 0] == pytest.approx(0.0, abs=1e-12)
    assert np.ptp(out[0, 4:, 0]) < np.ptp(pos[0, 4:, 0])


@pytest.mark.parametrize(("window", "degree"), [(3, 1), (7, 1), (4, 2), (7, 2)])
def test_against_a_per_sample_polyfit_reference(window: int, degree: int) -> None:
    # the vectorised fit (fixed weights for full windows, normal equations otherwise) equals
    # numpy's polyfit over each sample's valid window, sample by sample
    rng = np.random.default_rng(window * 10 + degree)
    v_count = 6
    values = rng.normal(0.0, 1.0, (v_count, T, 2)) + np.arange(T)[None, :, None]
    valid = rng.random((v_count, T)) > 0.25
    valid[:, -1] = True
    valid[0] = True
    out, vel = HistorySmoothing(window, degree).smooth(values, valid, H)
    for i in range(v_count):
        for j in range(T):
            if not valid[i, j]:
                np.testing.assert_array_equal(out[i, j], values[i, j])
                continue
            lo = max(0, j - window + 1)
            rows = [r for r in range(lo, j + 1) if valid[i, r]]
            deg = degree if len(rows) >= degree + 2 else 1 if len(rows) >= 3 else None
            if deg is None:
                np.testing.assert_array_equal(out[i, j], values[i, j])
                continue
            tau = np.array(rows, float) - j
            for d in range(2):
                c = np.polyfit(tau, values[i, rows, d], deg)  # highest power first
                assert out[i, j, d] == pytest.approx(c[-1], abs=1e-9)
                assert vel[i, j, d] == pytest.approx(c[-2] / H, abs=1e-8)


@pytest.mark.parametrize(("window", "degree"), [(2, 1), (3, 2), (5, 3), (5, 0)])
def test_bad_settings_raise(window: int, degree: int) -> None:
    with pytest.raises(PredictError, match="smoothing"):
        HistorySmoothing(window, degree)


def test_parse_smoothing() -> None:
    assert parse_smoothing(0) is None
    assert parse_smoothing(5, 2) == HistorySmoothing(5, 2)
    with pytest.raises(PredictError, match="0 = off"):
        parse_smoothing(-1)


def test_encode_scene_smooths_every_vehicle_and_leaves_straight_tracks_alone() -> None:
    pos, vel = _line_scene(3)
    pos[:, :, 1] += np.array([0.0, 3.75, -3.75])[:, None] - pos[:, -1:, 1]
    scene = Scene(pos, np.zeros_like(pos), np.ones(pos.shape[:2], bool), vel)
    targets = np.array([0, 1, 2])
    raw, _ = encode_scene(scene, targets, LANES, CFG)
    same, _ = encode_scene(scene, targets, LANES, CFG, HistorySmoothing(5, 1))
    for name in ("target_pos", "maneuver_features", "grid_pos"):
        np.testing.assert_allclose(getattr(same, name), getattr(raw, name), atol=1e-5)
    rng = np.random.default_rng(0)
    err = {"raw": [], "smooth": [], "grid_raw": [], "grid_smooth": []}
    for _ in range(40):
        noisy = Scene(pos + rng.normal(0.0, 0.05, pos.shape), scene.acc, scene.valid, vel)
        a, _ = encode_scene(noisy, targets, LANES, CFG)
        b, _ = encode_scene(noisy, targets, LANES, CFG, HistorySmoothing(5, 1))
        # the implied velocity of the last 6 samples (what the models difference), [m/s]
        true_v = np.diff(raw.target_pos[:, 5:], axis=1) / H
        err["raw"].append(np.diff(a.target_pos[:, 5:], axis=1) / H - true_v)
        err["smooth"].append(np.diff(b.target_pos[:, 5:], axis=1) / H - true_v)
        err["grid_raw"].append((a.grid_pos - raw.grid_pos)[raw.grid_mask])
        err["grid_smooth"].append((b.grid_pos - raw.grid_pos)[raw.grid_mask])
    var = {k: float(np.var(np.concatenate(v))) for k, v in err.items()}
    assert var["raw"] == pytest.approx(2 * 0.05**2 / H**2, rel=0.15)
    assert var["smooth"] < 0.3 * var["raw"]
    assert var["grid_smooth"] < 0.8 * var["grid_raw"]  # neighbours are smoothed too
