"""The compiled CPU kernel against the torch sparse path and the dense reference.

``test_propagate.py`` checks all three on random predictions through ``_check_against_dense``;
here: the factored tables of the estimator with the explicit fallback rows, velocity leaving
the axes (constraint switched off), repeated calls (the shared accumulator returns to zero) and
the estimator's choice of path.
"""

from __future__ import annotations

import dataclasses

import pytest
import torch

from reach_risk_ros.core.sfrs.config import ConstraintConfig, GridConfig, SfrsConfig
from reach_risk_ros.core.sfrs.estimator import SfrsEstimator
from reach_risk_ros.core.sfrs.inputs import input_tables, prediction_tensor
from reach_risk_ros.core.sfrs.kernel import CompiledPropagator
from reach_risk_ros.core.sfrs.propagate import initial_distribution, propagate_dense
from reach_risk_ros.core.types import Maneuver

from .conftest import COARSE, make_prediction

BETAS = (1 / 3, 0.5, 1.0, 2.0, 3.0)
PAPER_SPLIT = SfrsConfig(grid=GridConfig(position_rounding="split"))
BELIEF = torch.tensor([0.1, 0.2, 0.4, 0.2, 0.1], dtype=torch.float64)


def _both(settings: SfrsConfig, modes: tuple, vx: float, vy: float):  # type: ignore[no-untyped-def]
    est = SfrsEstimator(settings)
    assert est.compiled is not None  # CPU: the compiled path is the default
    grid = est.grid
    params = prediction_tensor(make_prediction(steps=grid.steps, modes=modes), grid.steps,
                               grid.dt_s, grid.device)
    tables = est.psrs_tables(params, BETAS, BELIEF)
    start = initial_distribution(grid, grid.initial_state(vx, vy))
    return est, tables, start, est.compiled.propagate(start, tables), \
        est.propagator.propagate(start, tables)


def test_paper_grid_split_with_fallback_rows() -> None:
    """Zero-variance modes at the power limit need the nearest-input rows: the kernel
    evaluates them itself (no explicit tables built), the torch path from the full tables
    (built on demand, and given explicitly): all three agree."""
    for modes, fallback in (
        (((Maneuver.KEEP, 1.0, 3.0, 0.0, 0.0, 0.0, 0.0),), True),
        (((Maneuver.KEEP, 0.7, 3.0, 0.0, 0.0, 0.0, 0.0),
          (Maneuver.LEFT, 0.3, -1.0, 1.5, 1.0, 0.6, 0.5)), False),
    ):
        est, tables, start, compiled, torch_path = _both(PAPER_SPLIT, modes, 31.7, 0.9)
        assert est.grid.split_positions
        assert bool(tables.fallback_steps) == fallback
        assert not tables.explicit  # the compiled path does not build them
        with_explicit = input_tables(est.grid, tables.ptilde, tables.mean_ax, tables.mean_ay)
        assert set(with_explicit.explicit) == set(tables.fallback_steps)
        given = est.propagator.propagate(start, with_explicit)
        for other in (torch_path, given):
            torch.testing.assert_close(compiled.positions, other.positions, rtol=0, atol=1e-12)
            torch.testing.assert_close(compiled.left_grid, other.left_grid, rtol=0, atol=1e-12)
        assert float(compiled.positions[-1].sum()) > 0.5
        assert float(compiled.left_grid.sum() + compiled.positions[-1].sum()) == \
            pytest.approx(1.0, abs=1e-12)  # the fallback rows lose no mass


def test_velocity_leaving_the_axes_is_counted() -> None:
    """With ``next_velocity_in_grid`` off, inputs may leave the velocity axes: that mass is
    reported as left the grid, the same as the torch path and the dense reference."""
    settings = SfrsConfig(grid=dataclasses.replace(COARSE, position_rounding="split"),
                            constraints=ConstraintConfig(next_velocity_in_grid=False))
    modes = ((Maneuver.KEEP, 1.0, 2.0, 0.8, 1.5, 0.6, 0.2),)
    est, tables, start, compiled, torch_path = _both(settings, modes, 29.2, 0.9)
    assert not est.grid.admissible_keeps_velocity
    dense, left = propagate_dense(est.grid, start.to_dense(est.grid.n_states),
                                  tables.dense(est.grid))
    assert float(left.sum()) > 0.05
    torch.testing.assert_close(compiled.left_grid, left, rtol=0, atol=1e-12)
    torch.testing.assert_close(compiled.left_grid, torch_path.left_grid, rtol=0, atol=1e-12)
    marg = dense[-1].reshape(est.grid.nx, est.grid.ny, -1).sum(-1)
    torch.testing.assert_close(compiled.positions[-1], marg, rtol=0, atol=1e-12)


def test_repeated_calls_are_bit_identical() -> None:
    """The accumulator is reused between calls; every call must leave it at zero."""
    modes = ((Maneuver.KEEP, 0.6, -0.5, 0.1, 1.0, 0.4, 0.3),
             (Maneuver.RIGHT, 0.4, 0.5, -0.9, 0.8, 0.3, -0.2))
    est, tables, start, first, _ = _both(PAPER_SPLIT, modes, 26.3, -0.4)
    assert est.compiled is not None
    other = est.psrs_tables(
        prediction_tensor(make_prediction(), 5, 0.4, est.grid.device), BETAS, BELIEF)
    est.compiled.propagate(initial_distribution(est.grid, est.grid.initial_state(38.0, 2.0)),
                           other)
    again = est.compiled.propagate(start, tables)
    assert torch.equal(first.positions, again.positions)
    assert torch.equal(first.left_grid, again.left_grid)
    assert not est.compiled.acc.any()


def test_torch_path_on_request() -> None:
    est = SfrsEstimator(SfrsConfig(grid=COARSE), compiled=False)
    assert est.compiled is None
    assert isinstance(CompiledPropagator(est.propagator), CompiledPropagator)


def test_all_mass_leaving_before_the_last_step() -> None:
    """A grid only 8 m long: everything leaves in the first step; torch path and kernel agree
    (the torch path used to fail on the empty state) and report the mass as left."""
    from reach_risk_ros.core.sfrs.config import Axis

    for steps in (2, 3):
        settings = SfrsConfig(grid=GridConfig(x_m=Axis(-4.0, 4.0, 2.0), steps=steps))
        torch_est = SfrsEstimator(settings, compiled=False)
        compiled_est = SfrsEstimator(settings)
        a = torch_est.propagate(30.0, 0.0, torch_est.hsrs_tables(0.0, 0.0))
        b = compiled_est.propagate(30.0, 0.0, compiled_est.hsrs_tables(0.0, 0.0))
        assert a.positions.dtype == torch.float64
        assert float(a.positions.abs().sum()) == 0.0
        torch.testing.assert_close(a.positions, b.positions, rtol=0, atol=1e-15)
        torch.testing.assert_close(a.left_grid, b.left_grid, rtol=0, atol=1e-15)
        assert float(a.left_grid.sum()) == pytest.approx(1.0, abs=1e-12)


def test_fallback_rows_equal_the_torch_reference_row_by_row() -> None:
    """Every eq. (u) row the kernel evaluates (``_eq_u_row``) equals
    ``normalised_input_table``: the fallback rows exactly (same admissible input, same
    distance in input steps, first index on ties), the others to 1e-15. Narrow predictions
    whose means change per step, sit halfway between two inputs (ties) or outside the input
    range, on the paper grid with split rounding (seeded)."""
    import random

    import numpy as np

    from reach_risk_ros.core.sfrs.inputs import ADMISSIBLE_MASS_FLOOR, normalised_input_table
    from reach_risk_ros.core.sfrs.kernel import _eq_u_row
    from reach_risk_ros.core.types import AccelPrediction, ManeuverAccel

    est = SfrsEstimator(PAPER_SPLIT)
    grid, kernel = est.grid, est.compiled
    assert kernel is not None
    rng = random.Random(5)
    c = grid.config

    def mean(values: object, step: float) -> float:
        vals = list(values)  # type: ignore[call-overload]
        pick = rng.random()
        if pick < 0.3:
            return float(rng.choice(vals))
        if pick < 0.6:
            i = rng.randrange(len(vals) - 1)
            return float((vals[i] + vals[i + 1]) / 2)  # a tie between two inputs
        return rng.uniform(vals[0] - 2 * step, vals[-1] + 2 * step)

    fallback_rows = 0
    row = np.empty(grid.nu)
    for _ in range(6):
        steps = grid.steps
        modes = tuple(ManeuverAccel(
            Maneuver.KEEP,
            tuple(rng.random() + 0.01 for _ in range(steps)),
            tuple(mean(grid.ax_values, c.ax_mps2.step) for _ in range(steps)),
            tuple(mean(grid.ay_values, c.ay_mps2.step) for _ in range(steps)),
            tuple(rng.choice((0.0, 1e-4, 0.005)) for _ in range(steps)),
            tuple(rng.choice((0.0, 1e-4, 0.005)) for _ in range(steps)),
            tuple(rng.choice((0.0, 0.5, -0.9)) for _ in range(steps)),
        ) for _ in range(rng.choice((1, 2))))
        params = prediction_tensor(AccelPrediction(1, grid.dt_s, modes), steps, grid.dt_s,
                                   grid.device)
        tables = est.psrs_tables(params, BETAS, BELIEF)
        assert not tables.explicit
        ref = normalised_input_table(grid, tables.ptilde, tables.mean_ax,
                                     tables.mean_ay).numpy()
        usable = (tables.ptilde @ grid.admissible_f64.T > ADMISSIBLE_MASS_FLOOR).numpy()
        ptilde, explicit, is_explicit, fallback = kernel._tables(tables)
        for k in range(steps):
            for w in range(grid.nw):
                _eq_u_row(w, k, ptilde, kernel.admissible, explicit, is_explicit, fallback,
                          row)
                if usable[k, w]:
                    assert np.abs(row - ref[k, w]).max() <= 1e-15
                else:
                    fallback_rows += 1
                    assert np.array_equal(row, ref[k, w]), (k, w)
    assert fallback_rows > 1000  # the cases exist
