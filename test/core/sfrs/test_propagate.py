"""Sparse propagation against the dense Phi(k) p(k) reference; determinism; mass bookkeeping."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from reach_risk_ros.core.sfrs.config import Axis, GridConfig
from reach_risk_ros.core.sfrs.grid import SfrsGrid
from reach_risk_ros.core.sfrs.inputs import (
    mixture_input_probabilities,
    mixture_mean,
    mode_cell_probabilities,
    normalised_input_table,
    prediction_tensor,
)
from reach_risk_ros.core.sfrs.kernel import CompiledPropagator
from reach_risk_ros.core.sfrs.propagate import (
    SparsePropagator,
    initial_distribution,
    propagate_dense,
)
from reach_risk_ros.core.types import AccelPrediction, Maneuver, ManeuverAccel

from .conftest import COARSE, make_prediction


def _tables(grid: SfrsGrid, pred: AccelPrediction, betas: tuple[float, ...],
            belief: torch.Tensor) -> torch.Tensor:
    params = prediction_tensor(pred, grid.steps, grid.dt_s, grid.device)
    ptilde = mixture_input_probabilities(params, mode_cell_probabilities(params, grid, betas),
                                         belief)
    return normalised_input_table(grid, ptilde, *mixture_mean(params))


def _check_against_dense(grid: SfrsGrid, tables: torch.Tensor, vx: float, vy: float) -> None:
    prop = SparsePropagator(grid)
    start = initial_distribution(grid, grid.initial_state(vx, vy))
    full = prop.propagate(start, tables, full_final=True)
    fast = prop.propagate(start, tables)
    dense, left = propagate_dense(grid, start.to_dense(grid.n_states), tables)
    for k in range(grid.steps):
        diff = (full.states[k].to_dense(grid.n_states) - dense[k]).abs().max()
        assert float(diff) <= 1e-12
        marg = dense[k].reshape(grid.nx, grid.ny, -1).sum(-1)
        assert float((fast.positions[k] - marg).abs().max()) <= 1e-12
    torch.testing.assert_close(full.left_grid, left, rtol=0, atol=1e-12)
    torch.testing.assert_close(fast.left_grid, left, rtol=0, atol=1e-12)
    # the compiled CPU kernel (the estimator's default path) gives the same numbers
    compiled = CompiledPropagator(prop).propagate(start, tables)
    torch.testing.assert_close(compiled.positions, fast.positions, rtol=0, atol=1e-12)
    torch.testing.assert_close(compiled.left_grid, left, rtol=0, atol=1e-12)
    # mass conservation: what stays plus what left is 1
    kept = fast.positions.sum(dim=(1, 2))
    assert float((kept + torch.cumsum(fast.left_grid, 0) - 1).abs().max()) <= 1e-12


def test_sparse_equals_dense_on_the_paper_grid(paper_grid: SfrsGrid) -> None:
    betas = (1 / 3, 0.5, 1.0, 2.0, 3.0)
    belief = torch.tensor([0.3, 0.1, 0.2, 0.25, 0.15], dtype=torch.float64)
    # lateral drift near the edge of the lateral range: some mass leaves the grid
    pred = make_prediction(modes=((Maneuver.LEFT, 0.8, 0.5, 1.2, 1.2, 0.6, 0.3),
                                  (Maneuver.KEEP, 0.2, -1.0, 0.0, 1.5, 0.4, -0.5)))
    tables = _tables(paper_grid, pred, betas, belief)
    _check_against_dense(paper_grid, tables, 33.3, 2.1)


@st.composite
def predictions(draw: st.DrawFn, steps: int = 3) -> AccelPrediction:
    n_modes = draw(st.integers(1, 3))
    modes = []
    for m in range(n_modes):
        def floats(lo: float, hi: float) -> tuple[float, ...]:
            return tuple(draw(st.lists(st.floats(lo, hi), min_size=steps, max_size=steps)))
        modes.append(ManeuverAccel(
            Maneuver(m), floats(0.05, 1.0), floats(-6.0, 4.0), floats(-2.0, 2.0),
            floats(0.0, 3.0), floats(0.0, 1.5), floats(-0.99, 0.99)))
    return AccelPrediction(1, 0.4, tuple(modes))


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    pred=predictions(),
    vx=st.floats(20.0, 30.0),
    vy=st.floats(-1.1, 1.1),
    belief=st.lists(st.floats(0.01, 1.0), min_size=3, max_size=3),
)
def test_sparse_equals_dense_on_random_predictions(
    coarse_grid: SfrsGrid, pred: AccelPrediction, vx: float, vy: float, belief: list[float]
) -> None:
    b = torch.tensor(belief, dtype=torch.float64)
    tables = _tables(coarse_grid, pred, (0.5, 1.0, 2.0), b / b.sum())
    assert float((tables.sum(dim=2) - 1).abs().max()) <= 1e-12
    _check_against_dense(coarse_grid, tables, vx, vy)


def _deterministic_path(
    grid: SfrsGrid, vx: float, vy: float, accels: list[tuple[float, float]]
) -> list[tuple[float, float, float, float]]:
    """docs/design.md equations: v' = v + a dt; p' = p + (v + v') dt / 2 snapped to the grid."""
    x = y = 0.0
    out = []
    dt = grid.dt_s
    for ax, ay in accels:
        vxn, vyn = vx + ax * dt, vy + ay * dt
        x = math.floor((x + (vx + vxn) * dt / 2 + 4.0) / 2.0 + 0.5) * 2.0 - 4.0
        y = math.floor((y + (vy + vyn) * dt / 2 + 4.0) / 1.0 + 0.5) * 1.0 - 4.0
        vx, vy = vxn, vyn
        out.append((x, y, vx, vy))
    return out


@pytest.mark.parametrize(
    ("vx", "vy", "accels"),
    [
        (30.0, 0.1, [(1.0, 0.5), (0.0, 1.0), (-2.0, 1.5), (-5.0, 0.0), (2.0, -1.5)]),
        (20.4, -1.3, [(3.0, -1.0), (3.0, 0.5), (1.0, 0.0), (-1.0, 0.5), (0.0, 1.5)]),
        (39.6, 0.9, [(0.0, 0.0)] * 5),
    ],
)
def test_zero_variance_reproduces_the_deterministic_equations(
    paper_grid: SfrsGrid, vx: float, vy: float, accels: list[tuple[float, float]]
) -> None:
    steps = len(accels)
    pred = AccelPrediction(7, 0.4, (ManeuverAccel(
        Maneuver.KEEP, (1.0,) * steps, tuple(a for a, _ in accels), tuple(b for _, b in accels),
        (0.0,) * steps, (0.0,) * steps, (0.0,) * steps),))
    tables = _tables(paper_grid, pred, (1.0,), torch.ones(1, dtype=torch.float64))
    prop = SparsePropagator(paper_grid)
    start = initial_distribution(paper_grid, paper_grid.initial_state(vx, vy))
    result = prop.propagate(start, tables, full_final=True)
    for k, (x, y, vxk, vyk) in enumerate(_deterministic_path(paper_grid, vx, vy, accels)):
        dist = result.states[k]
        assert dist.index.numel() == 1
        assert float(dist.prob[0]) == 1.0
        ix, iy, ivx, ivy = (int(v) for v in paper_grid.decompose(dist.index))
        assert paper_grid.x_values[ix] == pytest.approx(x, abs=1e-9)
        assert paper_grid.y_values[iy] == pytest.approx(y, abs=1e-9)
        assert paper_grid.vx_values[ivx] == pytest.approx(vxk, abs=1e-9)
        assert paper_grid.vy_values[ivy] == pytest.approx(vyk, abs=1e-9)
    assert float(result.left_grid.sum()) == 0.0


def test_mass_leaving_sideways_is_reported(paper_grid: SfrsGrid) -> None:
    steps = 5
    pred = AccelPrediction(7, 0.4, (ManeuverAccel(
        Maneuver.LEFT, (1.0,) * steps, (0.0,) * steps, (1.5,) * steps, (0.0,) * steps,
        (0.0,) * steps, (0.0,) * steps),))
    tables = _tables(paper_grid, pred, (1.0,), torch.ones(1, dtype=torch.float64))
    prop = SparsePropagator(paper_grid)
    start = initial_distribution(paper_grid, paper_grid.initial_state(36.0, 2.1))
    result = prop.propagate(start, tables)
    path = _deterministic_path(paper_grid, 36.0, 2.1, [(0.0, 1.5), (0.0, 1.5), (0.0, 0.0),
                                                       (0.0, 0.0), (0.0, 0.0)])
    first_out = next(k for k, (_, y, _, _) in enumerate(path) if y > 4.0)
    assert float(result.left_grid[first_out]) == 1.0
    assert float(result.positions[first_out:].sum()) == 0.0


@pytest.mark.parametrize(
    "modes",
    [
        ((Maneuver.KEEP, 0.6, -0.5, 0.1, 1.0, 0.4, 0.3), (Maneuver.LEFT, 0.4, 0.5, 0.9, 0.8, 0.3,
                                                           -0.2)),
        # zero variance, mean 3 m/s^2: inadmissible at high speed -> explicit fallback rows
        ((Maneuver.KEEP, 1.0, 3.0, 0.0, 0.0, 0.0, 0.0),),
    ],
)
def test_factored_tables_give_the_same_propagation(
    coarse_settings: object, modes: tuple[tuple[Maneuver, float, float, float, float, float,
                                                float], ...]
) -> None:
    from reach_risk_ros.core.sfrs.estimator import SfrsEstimator

    est = SfrsEstimator(coarse_settings)  # type: ignore[arg-type]
    grid = est.grid
    params = prediction_tensor(make_prediction(steps=3, modes=modes), 3, 0.4, grid.device)
    factored = est.psrs_tables(params, (0.5, 1.0, 2.0),
                               torch.tensor([0.2, 0.5, 0.3], dtype=torch.float64))
    full = factored.dense(grid)
    if modes[0][4] == 0.0:
        assert factored.fallback_steps  # the fallback was needed somewhere
    for vx in (20.0, 26.3, 29.6):
        a = est.propagate(vx, 0.3, factored)
        b = est.propagate(vx, 0.3, full)
        torch.testing.assert_close(a.positions, b.positions, rtol=0, atol=1e-13)
        torch.testing.assert_close(a.left_grid, b.left_grid, rtol=0, atol=1e-13)
    _check_against_dense(grid, full, 29.6, 0.3)


SPLIT = dataclasses.replace(COARSE, position_rounding="split")


@pytest.mark.slow
@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(pred=predictions(), vx=st.floats(20.0, 30.0), vy=st.floats(-1.1, 1.1))
def test_split_rounding_sparse_equals_dense(
    pred: AccelPrediction, vx: float, vy: float
) -> None:
    grid = _split_grid()
    tables = _tables(grid, pred, (0.5, 1.0, 2.0), torch.full((3,), 1 / 3, dtype=torch.float64))
    _check_against_dense(grid, tables, vx, vy)


_SPLIT_GRID: list[SfrsGrid] = []


def _split_grid() -> SfrsGrid:
    if not _SPLIT_GRID:
        _SPLIT_GRID.append(SfrsGrid(SPLIT))
    return _SPLIT_GRID[0]


def test_split_rounding_keeps_the_mean_position() -> None:
    """With "split" the expected position follows p' = p + (v + v') dt / 2 exactly (the mass
    spreads by at most one cell per step and axis: numerical diffusion, no bias)."""
    wide = GridConfig(y_m=Axis(-10.0, 10.0, 1.0), position_rounding="split")  # nothing leaves
    grid = SfrsGrid(wide)
    accels = [(1.0, 0.5), (0.0, 0.0), (-2.0, -0.5), (0.0, -0.5), (1.0, 0.0)]
    steps = len(accels)
    pred = AccelPrediction(7, 0.4, (ManeuverAccel(
        Maneuver.KEEP, (1.0,) * steps, tuple(a for a, _ in accels), tuple(b for _, b in accels),
        (0.0,) * steps, (0.0,) * steps, (0.0,) * steps),))
    tables = _tables(grid, pred, (1.0,), torch.ones(1, dtype=torch.float64))
    result = SparsePropagator(grid).propagate(
        initial_distribution(grid, grid.initial_state(26.8, 0.9)), tables)
    x = y = 0.0
    vx, vy = 26.8, 0.9
    for k, (ax, ay) in enumerate(accels):
        vxn, vyn = vx + ax * 0.4, vy + ay * 0.4
        x += (vx + vxn) * 0.2
        y += (vy + vyn) * 0.2
        vx, vy = vxn, vyn
        pos = result.positions[k]
        mean_x = float((pos.sum(1) * torch.as_tensor(grid.x_values)).sum())
        mean_y = float((pos.sum(0) * torch.as_tensor(grid.y_values)).sum())
        assert float(pos.sum()) == pytest.approx(1.0, abs=1e-12)
        assert mean_x == pytest.approx(x, abs=1e-9)
        assert mean_y == pytest.approx(y, abs=1e-9)
    # nearest rounding would have kept the vehicle in its lateral cell
    nearest = SfrsGrid()
    near = SparsePropagator(nearest).propagate(
        initial_distribution(nearest, nearest.initial_state(26.8, 0.9)),
        _tables(nearest, pred, (1.0,), torch.ones(1, dtype=torch.float64)))
    assert float(near.positions[-1].sum(0)[4]) == 1.0  # all mass at y = 0
