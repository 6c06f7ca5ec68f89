"""The fast mean-offset kernel (core/sfrs/mean_kernel.py) gives the reference kernel's bits."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from reach_risk_ros.core.sfrs.config import Axis, SfrsConfig, load_sfrs_config
from reach_risk_ros.core.sfrs.estimator import SfrsEstimator
from reach_risk_ros.core.sfrs.mean_kernel import cell_moments_compiled
from reach_risk_ros.core.sfrs.moments import (
    MeanPropagation,
    MeanPropagator,
    _bounded_edges,
    cell_moments,
    mean_start,
    mixture_moment_tables,
    propagate_means_torch,
    region_table,
)

BETAS5 = (1 / 3, 0.5, 1.0, 2.0, 3.0)


@pytest.fixture(scope="module")
def shipped() -> SfrsConfig:
    return load_sfrs_config()


def _params(rng: np.random.Generator, wide: bool) -> torch.Tensor:
    """[6, 3, 5]: three modes, per-step values (a trained predictor's are not constant)."""
    t = torch.empty(6, 3, 5, dtype=torch.float64)
    lam = torch.from_numpy(rng.dirichlet(np.ones(3), size=5).T.copy())
    t[0] = lam
    t[1] = torch.from_numpy(rng.uniform(-3.0, 2.0, (3, 5)))
    t[2] = torch.from_numpy(rng.uniform(-1.0, 1.0, (3, 5)))
    scale = 3.0 if wide else 1.0
    t[3] = torch.from_numpy(rng.uniform(0.02, 1.2, (3, 5)) * scale)
    t[4] = torch.from_numpy(rng.uniform(0.01, 0.5, (3, 5)) * scale)
    t[5] = torch.from_numpy(rng.uniform(-0.9, 0.9, (3, 5)))
    return t


def _same(a: MeanPropagation, b: MeanPropagation) -> None:
    assert torch.equal(a.positions, b.positions)
    assert torch.equal(a.left_grid, b.left_grid)
    assert torch.equal(a.step_probabilities, b.step_probabilities)
    assert np.array_equal(a.mean_xy, b.mean_xy)
    assert np.array_equal(a.std_xy, b.std_xy)


def _cases(estimator: SfrsEstimator, seed: int, count: int) -> list[tuple[object, ...]]:
    """(start, tables, region): random predictions and beliefs, velocities up to the grid's
    edges (inputs leave the velocity axes), the ego near (P_col > 0) and far (the skipped
    shares), HSRS tables (cell-centre inputs) and an all-fallback prediction."""
    grid = estimator.grid
    c = grid.config
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        belief = torch.from_numpy(rng.dirichlet(np.ones(5)))
        if i % 7 == 5:
            tables = estimator.hsrs_tables(float(rng.uniform(-2, 1)), float(rng.uniform(-1, 1)))
        elif i % 7 == 6:  # no admissible mass at all: the nearest-input fallback
            params = _params(rng, wide=False)
            params[1] = -9.0
            params[3:5] = 0.01
            tables = estimator.psrs_tables(params, BETAS5, belief)
            assert tables.fallback_steps
        else:
            tables = estimator.psrs_tables(_params(rng, wide=i % 2 == 1), BETAS5, belief)
        edge = i % 3 == 0
        vx = float(c.vx_mps.min + 0.3 if i % 6 == 0 else c.vx_mps.max - 0.3 if edge
                   else rng.uniform(c.vx_mps.min + 1, c.vx_mps.max - 1))
        vy = float(c.vy_mps.max - 0.1 if edge else rng.uniform(-1.5, 1.5))
        if i % 4 == 3:
            ego = [(float(rng.uniform(-60, -30)), 0.0)] * grid.steps  # far behind: P_col 0
        else:
            ego = [(vx * c.dt_s * (k + 1) + float(rng.uniform(-6, 6)),
                    float(rng.uniform(-2.5, 2.5))) for k in range(grid.steps)]
        out.append((mean_start(grid, vx, vy), tables, region_table(grid, ego, 4.0, 2.0)))
    return out


def test_fast_kernel_is_bit_identical_to_the_reference_kernel(shipped: SfrsConfig) -> None:
    estimator = SfrsEstimator(shipped)
    grid = estimator.grid
    fast, reference = MeanPropagator(grid), MeanPropagator(grid, reference=True)
    hits = 0
    for start, tables, region in _cases(estimator, seed=5, count=28):
        a = fast.propagate(start, tables, region)  # type: ignore[arg-type]
        b = reference.propagate(start, tables, region)  # type: ignore[arg-type]
        _same(a, b)
        hits += int(float(a.step_probabilities.max()) > 1e-6)
        # scratch restored: the next vehicle starts from zero accumulators and empty slots
        assert not fast.acc.any()
        assert bool((fast.slot == -1).all())
    assert hits >= 5  # the P_col branch itself was exercised, not only its skip


def test_fast_kernel_with_non_power_of_two_position_steps(shipped: SfrsConfig) -> None:
    # the division path of the position cell (a 2 m / 1 m step is multiplied by its inverse)
    grid_config = dataclasses.replace(shipped.grid, x_m=Axis(-4.5, 79.5, 1.5),
                                      y_m=Axis(-4.2, 4.2, 0.7))
    estimator = SfrsEstimator(dataclasses.replace(shipped, grid=grid_config))
    grid = estimator.grid
    fast, reference = MeanPropagator(grid), MeanPropagator(grid, reference=True)
    for start, tables, region in _cases(estimator, seed=9, count=8):
        a = fast.propagate(start, tables, region)  # type: ignore[arg-type]
        _same(a, reference.propagate(start, tables, region))  # type: ignore[arg-type]
        ref = propagate_means_torch(grid, start, tables, region)  # type: ignore[arg-type]
        torch.testing.assert_close(a.positions, ref.positions, rtol=0, atol=1e-12)
        # the reference kernel itself is 1.6e-12 from torch here (summation order of P_col)
        torch.testing.assert_close(a.step_probabilities, ref.step_probabilities, rtol=0,
                                   atol=1e-11)


def test_estimator_runs_the_fast_kernel(shipped: SfrsConfig) -> None:
    estimator = SfrsEstimator(shipped)
    assert estimator.means is not None
    assert not estimator.means.reference


def test_compiled_cell_moments_equal_the_numpy_ones(shipped: SfrsConfig) -> None:
    grid = SfrsEstimator(shipped).grid
    ex, ey = _bounded_edges(grid)
    rng = np.random.default_rng(2)
    for trial in range(6):
        params = _params(rng, wide=trial % 2 == 1).numpy()
        if trial == 5:
            params[1] = -9.0  # most cells without mass: the cell-centre branch
            params[3:5] = 0.01
        tables = [np.empty((5, grid.nu)) for _ in range(5)]
        means = np.empty(5), np.empty(5)
        mixture_moment_tables(np.ascontiguousarray(params), np.asarray(BETAS5),
                              rng.dirichlet(np.ones(5)), ex, ey, *tables, *means)
        expected = cell_moments(grid, *tables)
        got = [np.empty((5, grid.nu)) for _ in range(4)]
        cell_moments_compiled(ex, ey, grid.input_ax, grid.input_ay, *tables, *got)
        for a, b in zip(got, expected, strict=True):
            assert np.array_equal(a, b)
        if trial == 5:  # the branch of cells without mass was met
            assert int((tables[0] <= 1e-300).sum()) > 0
