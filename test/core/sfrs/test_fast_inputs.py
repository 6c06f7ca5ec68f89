"""The compiled input probabilities (fast_inputs.py) against the torch reference (bvn.py)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from reach_risk_ros.core.sfrs.bvn import rectangle_probabilities
from reach_risk_ros.core.sfrs.fast_inputs import mixture_tables, warm_up
from reach_risk_ros.core.sfrs.grid import SfrsGrid
from reach_risk_ros.core.sfrs.inputs import InputTables, prediction_tensor, psrs_input_tables
from reach_risk_ros.core.types import Maneuver

from .conftest import make_prediction

TOL = 1e-14
_SPECIAL_RHO = (0.0, 0.3, 0.75, 0.9249999999, 0.925, 0.93, 0.999999, 1.0)
_rho = st.one_of(
    st.floats(-1.0, 1.0),
    st.sampled_from(_SPECIAL_RHO).flatmap(lambda r: st.sampled_from((r, -r))),
)
_sigma = st.one_of(
    st.just(0.0), st.floats(1e-12, 6.0), st.sampled_from((1e-300, 1e-9, 0.01, 20.0))
)
_mean = st.one_of(st.floats(-6.0, 4.0), st.floats(-80.0, 80.0), st.sampled_from((0.5, 0.25)))


@st.composite
def _mode(draw: st.DrawFn, steps: int) -> list[list[float]]:
    """[5 fields, steps] of one maneuver: mu_ax, mu_ay, sigma_ax, sigma_ay, rho."""
    return [[draw(f) for _ in range(steps)] for f in (_mean, _mean, _sigma, _sigma, _rho)]


@st.composite
def _case(
    draw: st.DrawFn, steps: int
) -> tuple[torch.Tensor, tuple[float, ...], torch.Tensor]:
    modes = draw(st.integers(1, 3))
    weights = [[draw(st.floats(0.01, 1.0)) for _ in range(steps)] for _ in range(modes)]
    rows = [[w, *draw(_mode(steps))] for w in weights]
    params = torch.tensor(rows, dtype=torch.float64).permute(1, 0, 2).contiguous()
    params[0] = params[0] / params[0].sum(dim=0)
    betas = tuple(draw(st.lists(st.floats(0.05, 5.0), min_size=1, max_size=5)))
    belief = torch.tensor([draw(st.floats(0.01, 1.0)) for _ in betas], dtype=torch.float64)
    return params, betas, belief / belief.sum()


def _assert_same(
    grid: SfrsGrid, fast: InputTables, ref: InputTables, explicit: bool = False
) -> None:
    """ptilde to 1e-14, means to 1e-15; the eq. (u) tables where they are well conditioned.

    eq. (u) divides by a velocity pair's admissible mass; where that mass is rounding noise
    (~1e-16, a prediction far from every admissible input) the rows of both paths are ratios
    of noise, so tables are compared on rows with admissible mass above 1e-3 only, and the
    explicit (nearest-input) steps only where the test asks for it.
    """
    torch.testing.assert_close(fast.ptilde, ref.ptilde, rtol=0, atol=TOL)
    torch.testing.assert_close(fast.mean_ax, ref.mean_ax, rtol=0, atol=1e-15)
    torch.testing.assert_close(fast.mean_ay, ref.mean_ay, rtol=0, atol=1e-15)
    total = ref.ptilde @ grid.admissible_f64.T  # [steps, nw]
    good = total > 1e-3
    torch.testing.assert_close(fast.dense(grid)[good], ref.dense(grid)[good], rtol=0,
                               atol=1e-10)
    if explicit:
        assert fast.explicit.keys() == ref.explicit.keys()
        for k, table in ref.explicit.items():
            torch.testing.assert_close(fast.explicit[k], table, rtol=0, atol=TOL)


def _both(
    grid: SfrsGrid, params: torch.Tensor, betas: tuple[float, ...], belief: torch.Tensor
) -> tuple[InputTables, InputTables]:
    return (psrs_input_tables(grid, params, betas, belief),
            psrs_input_tables(grid, params, betas, belief, compiled=False))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fast_mixture_equals_the_torch_reference(
    paper_grid: SfrsGrid, data: st.DataObject
) -> None:
    params, betas, belief = data.draw(_case(paper_grid.steps))
    _assert_same(paper_grid, *_both(paper_grid, params, betas, belief))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mu_x=_mean, mu_y=_mean, sx=_sigma, sy=_sigma, rho=_rho, beta=st.floats(0.05, 5.0))
def test_fast_cells_equal_rectangle_probabilities(  # noqa: PLR0917 (hypothesis arguments)
    paper_grid: SfrsGrid, mu_x: float, mu_y: float, sx: float, sy: float, rho: float,
    beta: float,
) -> None:
    """One maneuver, one beta, belief 1: ptilde is the cell integrals of that one normal."""
    steps = paper_grid.steps
    params = np.array([[v] * steps for v in (1.0, mu_x, mu_y, sx, sy, rho)])[:, None, :]
    ptilde, mean_ax, mean_ay = np.empty((steps, paper_grid.nu)), np.empty(steps), np.empty(steps)
    mixture_tables(params, np.array([beta]), np.ones(1), paper_grid.edges_ax.numpy()[1:-1],
                   paper_grid.edges_ay.numpy()[1:-1], ptilde, mean_ax, mean_ay)
    fast = torch.from_numpy(ptilde)
    f = lambda v: torch.tensor(v, dtype=torch.float64)  # noqa: E731
    cells = rectangle_probabilities(
        paper_grid.edges_ax, paper_grid.edges_ay, mu_x=f(mu_x), mu_y=f(mu_y),
        sigma_x=f(sx * beta), sigma_y=f(sy * beta), rho=f(rho),
    ).flatten()
    for k in range(steps):
        torch.testing.assert_close(fast[k], cells, rtol=0, atol=TOL)
    assert float(fast.sum(dim=1).sub(1.0).abs().max()) < 1e-13
    assert (mean_ax == mu_x).all()
    assert (mean_ay == mu_y).all()


@pytest.mark.parametrize("rho", [-1.0, -0.97, -0.925, -0.9249999999, 0.0, 0.5, 0.925, 0.999, 1.0])
def test_every_correlation_branch_in_one_batch(paper_grid: SfrsGrid, rho: float) -> None:
    """A batch mixing the |rho| < 0.925 and >= 0.925 branches and a degenerate mode."""
    pred = make_prediction(modes=(
        (Maneuver.KEEP, 0.5, -0.3, 0.1, 0.8, 0.4, rho),
        (Maneuver.LEFT, 0.3, 0.4, 0.7, 0.0, 0.5, 0.6),
        (Maneuver.RIGHT, 0.2, 9.0, -7.0, 0.9, 0.3, -0.2),
    ))
    params = prediction_tensor(pred, 5, 0.4, paper_grid.device)
    _assert_same(paper_grid, *_both(paper_grid, params, (1 / 3, 0.5, 1.0, 2.0, 3.0),
                                    torch.full((5,), 0.2, dtype=torch.float64)), explicit=True)


def test_degenerate_inadmissible_mean_gives_the_same_explicit_tables(
    paper_grid: SfrsGrid,
) -> None:
    pred = make_prediction(modes=((Maneuver.KEEP, 1.0, 3.0, 0.0, 0.0, 0.0, 0.0),))
    params = prediction_tensor(pred, 5, 0.4, paper_grid.device)
    fast, ref = _both(paper_grid, params, (1.0,), torch.ones(1, dtype=torch.float64))
    assert len(ref.explicit) == 5
    _assert_same(paper_grid, fast, ref, explicit=True)


def test_warm_up_runs_both_branches() -> None:
    ptilde = warm_up()
    assert abs(float(ptilde.sum()) - 1.0) < 1e-14
    # symmetric cells around the zero mean: P(x < -0.5, y < 0) = P(x >= 0.5, y >= 0)
    assert ptilde[0, 0] == pytest.approx(ptilde[0, 5], abs=1e-15)
    assert ptilde[0, 0] > ptilde[0, 1]  # positive correlation favours the same-sign corners
