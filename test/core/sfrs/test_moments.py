"""Mean-offset SFRS (core/sfrs/moments.py): cell moments, kernel vs torch, exact means, limits."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from reach_risk_ros.core.sfrs.config import GridConfig, SfrsConfig, load_sfrs_config
from reach_risk_ros.core.sfrs.estimator import SfrsEstimator
from reach_risk_ros.core.sfrs.grid import SfrsGrid
from reach_risk_ros.core.sfrs.inputs import normalised_input_table, prediction_tensor
from reach_risk_ros.core.sfrs.moments import (
    MeanPropagator,
    mean_start,
    moment_tables,
    propagate_means_torch,
    region_table,
)
from test.core.sfrs.conftest import make_prediction

BETAS5 = (1 / 3, 0.5, 1.0, 2.0, 3.0)


@pytest.fixture(scope="module")
def mean_grid_settings() -> SfrsConfig:
    return load_sfrs_config()  # the shipped file: mean_offset, bounded input cells


@pytest.fixture(scope="module")
def estimator(mean_grid_settings: SfrsConfig) -> SfrsEstimator:
    return SfrsEstimator(mean_grid_settings)


def _params(modes: tuple[tuple[float, float, float, float, float, float], ...],
            steps: int = 5) -> torch.Tensor:
    """[6, modes, steps] from (probability, mu_ax, mu_ay, sigma_ax, sigma_ay, rho) rows."""
    t = torch.tensor(modes, dtype=torch.float64).T[:, :, None].repeat(1, 1, steps)
    t[0] = t[0] / t[0].sum(0)
    return t


def _quadrature_moments(lo: tuple[float, float], hi: tuple[float, float], mu: tuple[float, float],
                        sd: tuple[float, float], rho: float, *, n: int = 1200,
                        ) -> tuple[float, float, float]:
    """Midpoint rule of P, E[a1; cell], E[a2; cell] for a bivariate normal (independent of the
    closed form under test)."""
    a1 = lo[0] + (np.arange(n) + 0.5) * (hi[0] - lo[0]) / n
    a2 = lo[1] + (np.arange(n) + 0.5) * (hi[1] - lo[1]) / n
    x, y = np.meshgrid(a1, a2, indexing="ij")
    z1, z2 = (x - mu[0]) / sd[0], (y - mu[1]) / sd[1]
    q = (z1**2 - 2 * rho * z1 * z2 + z2**2) / (1 - rho**2)
    f = np.exp(-q / 2) / (2 * math.pi * sd[0] * sd[1] * math.sqrt(1 - rho**2))
    da = (hi[0] - lo[0]) / n * (hi[1] - lo[1]) / n
    return float(f.sum() * da), float((f * x).sum() * da), float((f * y).sum() * da)


def _quadrature_variances(lo: tuple[float, float], hi: tuple[float, float],
                          mu: tuple[float, float], sd: tuple[float, float],
                          n: int = 1200) -> tuple[float, float]:
    """Within-cell variances of an uncorrelated bivariate normal (midpoint rule)."""
    out = []
    for axis in (0, 1):
        a = lo[axis] + (np.arange(n) + 0.5) * (hi[axis] - lo[axis]) / n
        f = np.exp(-0.5 * ((a - mu[axis]) / sd[axis]) ** 2)
        m = (f * a).sum() / f.sum()
        out.append(float((f * (a - m) ** 2).sum() / f.sum()))
    return out[0], out[1]


@pytest.mark.parametrize("rho", [0.0, 0.6, -0.9])
def test_cell_moments_match_quadrature(rho: float) -> None:
    grid = SfrsGrid(dataclasses.replace(GridConfig(), input_cells="bounded",
                                        position_rounding="mean_offset"))
    mu, sd = (-0.3, 0.35), (0.9, 0.4)
    params = _params(((1.0, mu[0], mu[1], sd[0], sd[1], rho),), steps=1)
    ptilde, abar_x, abar_y, _var_x, _var_y, _, _ = moment_tables(grid, params, (1.0,),
                                                               np.ones(1))
    for iax, iay in ((5, 3), (5, 4), (4, 2), (8, 6), (0, 0)):
        u = iax * grid.nay + iay
        ax, ay = grid.ax_values[iax], grid.ay_values[iay]
        lo, hi = (ax - 0.5, ay - 0.25), (ax + 0.5, ay + 0.25)
        p, m1, m2 = _quadrature_moments(lo, hi, mu, sd, rho)
        assert ptilde[0, u] == pytest.approx(p, abs=1e-7)
        if p > 1e-6:
            assert abar_x[0, u] == pytest.approx(m1 / p, abs=1e-5)
            assert abar_y[0, u] == pytest.approx(m2 / p, abs=1e-5)
        assert lo[0] <= abar_x[0, u] <= hi[0]
        assert lo[1] <= abar_y[0, u] <= hi[1]
    # bounded cells: the total is the mass inside the input range, not 1
    inside = _quadrature_moments((-5.5, -1.75), (3.5, 1.75), mu, sd, rho, n=1500)[0]
    assert float(ptilde.sum()) == pytest.approx(inside, abs=1e-6)


def test_compiled_kernel_equals_torch_path(estimator: SfrsEstimator) -> None:
    rng = np.random.default_rng(3)
    grid = estimator.grid
    for _trial in range(6):
        modes = tuple((float(rng.uniform(0.1, 1)), float(rng.uniform(-2, 1.5)),
                       float(rng.uniform(-0.8, 0.8)), float(rng.uniform(0.02, 1.5)),
                       float(rng.uniform(0.01, 0.6)), float(rng.uniform(-0.8, 0.8)))
                      for _ in range(3))
        belief = torch.from_numpy(rng.dirichlet(np.ones(5)))
        tables = estimator.psrs_tables(_params(modes), BETAS5, belief)
        vx, vy = float(rng.uniform(21, 39)), float(rng.uniform(-1.5, 1.5))
        ego = [(float(rng.uniform(0, 40)), float(rng.uniform(-3, 3))) for _ in range(5)]
        region = region_table(grid, ego, 4.0, 2.0)
        start = mean_start(grid, vx, vy)
        fast = MeanPropagator(grid).propagate(start, tables, region)
        ref = propagate_means_torch(grid, start, tables, region)
        torch.testing.assert_close(fast.positions, ref.positions, rtol=0, atol=1e-12)
        torch.testing.assert_close(fast.left_grid, ref.left_grid, rtol=0, atol=1e-12)
        torch.testing.assert_close(fast.step_probabilities, ref.step_probabilities,
                                   rtol=0, atol=1e-12)
        np.testing.assert_allclose(fast.mean_xy, ref.mean_xy, rtol=0, atol=1e-9)
        kept = fast.positions.sum(dim=(1, 2)) + torch.cumsum(fast.left_grid, 0)
        assert float((kept - 1).abs().max()) <= 1e-12


def _analytic_mean(params: torch.Tensor, vx0: float, vy0: float, dt: float) -> np.ndarray:
    """Eq. (propagate) on the mixture mean acceleration of every step, [steps, 2]."""
    lam = params[0].numpy()
    acc = np.stack([(lam * params[1].numpy()).sum(0), (lam * params[2].numpy()).sum(0)], 1)
    v = np.array([vx0, vy0])
    p = np.zeros(2)
    out = []
    for a in acc:
        vn = v + a * dt
        p = p + (v + vn) * dt / 2
        v = vn
        out.append(p.copy())
    return np.array(out)


def test_mean_position_is_exact_where_nothing_is_truncated(estimator: SfrsEstimator) -> None:
    # narrow lateral prediction between two input cells (0.3 m/s^2: the old grids moved it to
    # 0.5 m/s^2, 0.4 m of lateral error at 2 s) and a mixture along x
    params = _params(((0.7, -0.3, 0.3, 0.4, 0.02, 0.1), (0.3, 0.6, 0.3, 0.5, 0.02, -0.2)))
    belief = torch.tensor([0.0, 0.0, 1.0, 0.0, 0.0], dtype=torch.float64)
    est = estimator.estimate(28.3, 0.13, estimator.psrs_tables(params, BETAS5, belief),
                             [(100.0, 0.0)] * 5)
    assert est.mean_xy is not None
    assert est.std_xy is not None
    expected = _analytic_mean(params, 28.3, 0.13, 0.4)
    np.testing.assert_allclose(est.mean_xy, expected, atol=2e-6)
    # y spread: the model's lateral sd at 2 s is 0.02 dt^2 sqrt(sum_j (j - 1/2)^2) = 0.0206 m
    # (independent steps, eq. propagate); split had about 1 m, a cells-only scheme 0
    expected_sd = 0.02 * 0.4**2 * math.sqrt(sum((j - 0.5) ** 2 for j in range(1, 6)))
    assert float(est.std_xy[-1, 1]) == pytest.approx(expected_sd, rel=0.05)


def test_deterministic_prediction_moves_like_eq_propagate(estimator: SfrsEstimator) -> None:
    params = _params(((1.0, -1.3, 0.37, 0.0, 0.0, 0.0),))
    one = torch.ones(1, dtype=torch.float64)
    est = estimator.estimate(31.1, -0.4, estimator.psrs_tables(params, (1.0,), one),
                             [(200.0, 0.0)] * 5)
    assert est.mean_xy is not None
    assert est.std_xy is not None
    np.testing.assert_allclose(est.mean_xy, _analytic_mean(params, 31.1, -0.4, 0.4), atol=1e-9)
    assert float(np.abs(est.std_xy).max()) < 1e-9


def test_collision_mass_follows_the_geometry(estimator: SfrsEstimator) -> None:
    # a certain trajectory: P is 1 exactly while the ego's box overlaps the other's centre
    # position, 0 outside, wherever the ego stands relative to the 2 m cells
    params = _params(((1.0, 0.0, 0.0, 0.0, 0.0, 0.0),))
    tables = estimator.psrs_tables(params, (1.0,), torch.ones(1, dtype=torch.float64))
    for gap in (3.0, 3.9, 3.99, 4.01, 4.6, 7.3):
        ego = [(25.0 * 0.4 * k + gap, 1.2) for k in range(1, 6)]  # lateral 1.2 < 2 m
        p = estimator.estimate(25.0, 0.0, tables, ego).collision_probability
        assert p == (1.0 if gap < 4.0 else 0.0), gap
    ego = [(25.0 * 0.4 * k, 2.01) for k in range(1, 6)]  # side by side, 1 cm apart
    assert estimator.estimate(25.0, 0.0, tables, ego).collision_probability == 0.0


def test_collision_probability_rises_monotonically_as_the_ego_closes_in(
    estimator: SfrsEstimator,
) -> None:
    pred = prediction_tensor(make_prediction(), 5, 0.4, torch.device("cpu"))
    belief = torch.full((5,), 0.2, dtype=torch.float64)
    tables = estimator.psrs_tables(pred, BETAS5, belief)
    values = []
    for i in range(41):
        offset = -6.0 + 0.1 * i  # ego from 6 m behind the mean path to 2 m behind it
        values.append(estimator.estimate(
            28.0, 0.0, tables, [(28.0 * 0.4 * k + offset, 0.0) for k in range(1, 6)],
        ).collision_probability)
    assert values[0] < 0.5 < values[-1]
    # closing in on a unimodal distribution only adds overlap: monotone, with no plateaus
    # of a 2 m cell (the cross stayed flat for 2 m, then jumped)
    diffs = np.diff(values)
    assert float(diffs.min()) >= -1e-12
    assert int((diffs[:20] > 0).sum()) >= 18


def test_beta_limits_on_bounded_cells(mean_grid_settings: SfrsConfig) -> None:
    grid = SfrsGrid(mean_grid_settings.grid, mean_grid_settings.constraints)
    params = _params(((1.0, 2.2, 0.9, 0.8, 0.3, 0.4),), steps=1)
    wide, *_ = moment_tables(grid, params, (1e4,), np.ones(1))
    table = normalised_input_table(grid, torch.from_numpy(wide), torch.zeros(1),
                                   torch.zeros(1))[0]
    adm = grid.admissible_np
    for w in (0, grid.nw // 2, grid.nw - 1, 700):
        row = table[w].numpy()
        n = int(adm[w].sum())
        np.testing.assert_allclose(row[adm[w]], 1.0 / n, rtol=1e-3)
    # beta -> 0: all mass on the cell of the mean (2.2, 0.9 -> inputs 2 and 1.0)
    narrow, *_ = moment_tables(grid, params, (1e-4,), np.ones(1))
    u = int(np.argmax(narrow[0]))
    assert (grid.input_ax[u], grid.input_ay[u]) == (2.0, 1.0)
    assert float(narrow[0, u]) == pytest.approx(1.0, abs=1e-12)


def test_mean_outside_the_input_range_takes_the_nearest_admissible_input(
    estimator: SfrsEstimator,
) -> None:
    # -9 m/s^2 with a tiny sigma: no admissible mass inside the bounded range -> the
    # nearest-input fallback (-5 m/s^2), as the beta -> 0 limit
    params = _params(((1.0, -9.0, 0.0, 0.01, 0.01, 0.0),))
    tables = estimator.psrs_tables(params, (1.0,), torch.ones(1, dtype=torch.float64))
    assert tables.fallback_steps == (0, 1, 2, 3, 4)
    est = estimator.estimate(35.0, 0.0, tables, [(200.0, 0.0)] * 5)
    assert est.mean_xy is not None
    np.testing.assert_allclose(est.mean_xy[:, 0], [35 * 0.4 * k - 5.0 * (0.4 * k) ** 2 / 2
                                                   for k in range(1, 6)], atol=1e-9)


def test_out_of_reach_is_conservative(estimator: SfrsEstimator) -> None:
    rng = np.random.default_rng(11)
    pred = prediction_tensor(make_prediction(), 5, 0.4, torch.device("cpu"))
    wide = pred.clone()
    wide[3:5] *= 4.0
    belief = torch.full((5,), 0.2, dtype=torch.float64)
    tables = estimator.psrs_tables(wide, BETAS5, belief)
    misses = hits = 0
    for _ in range(60):
        vx = float(rng.uniform(20.5, 39.5))
        ex, ey = float(rng.uniform(-10, 60)), float(rng.uniform(-7, 7))
        ego = [(ex + k * float(rng.uniform(-1, 1)), ey) for k in range(1, 6)]
        est = estimator.estimate(vx, 0.0, tables, ego)
        if estimator.out_of_reach(vx, 0.0, ego):
            misses += 1
            assert est.collision_probability == 0.0
        elif est.collision_probability > 0:
            hits += 1
    assert misses > 10
    assert hits > 3
