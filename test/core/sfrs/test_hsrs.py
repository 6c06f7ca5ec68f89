"""HSRS: the input transition matrix Gamma and its heuristics; the fallback propagation."""

from __future__ import annotations

import pytest
import torch

from reach_risk_ros.core.sfrs.config import HsrsConfig, SfrsConfig
from reach_risk_ros.core.sfrs.estimator import SfrsEstimator
from reach_risk_ros.core.sfrs.grid import SfrsGrid
from reach_risk_ros.core.sfrs.hsrs import gamma_matrix, hsrs_input_probabilities, input_cell


def _u(grid: SfrsGrid, ax: float, ay: float) -> int:
    return input_cell(grid, ax, ay)


def test_gamma_is_column_stochastic_with_the_keep_probability(paper_grid: SfrsGrid) -> None:
    gamma = gamma_matrix(paper_grid, HsrsConfig(keep_probability=0.6))
    torch.testing.assert_close(gamma.sum(dim=0), torch.ones(63, dtype=torch.float64))
    torch.testing.assert_close(torch.diagonal(gamma), torch.full((63,), 0.6, dtype=torch.float64))
    assert float(gamma.min()) >= 0.0


def test_gamma_prefers_small_accelerations_and_small_changes(paper_grid: SfrsGrid) -> None:
    g = paper_grid
    gamma = gamma_matrix(g, HsrsConfig())
    zero = _u(g, 0.0, 0.0)
    assert gamma[_u(g, 1.0, 0.0), zero] > gamma[_u(g, 2.0, 0.0), zero] > gamma[
        _u(g, 3.0, 0.0), zero]
    assert float(gamma[_u(g, 1.0, 0.0), zero]) == pytest.approx(float(gamma[_u(g, -1.0, 0.0),
                                                                            zero]))
    hard = _u(g, -5.0, 0.0)
    # from hard braking, easing off (-4) is likelier than jumping to +1
    assert gamma[_u(g, -4.0, 0.0), hard] > gamma[_u(g, 1.0, 0.0), hard]
    # two changes of equal scaled size: the one towards smaller |a| is likelier
    assert gamma[_u(g, -4.0, 0.0), hard] > gamma[_u(g, -5.0, 0.5), hard]


def test_input_cell_uses_midpoint_boundaries(paper_grid: SfrsGrid) -> None:
    g = paper_grid
    assert (g.input_ax[_u(g, 0.49, 0.24)], g.input_ay[_u(g, 0.49, 0.24)]) == (0.0, 0.0)
    assert (g.input_ax[_u(g, 0.5, 0.25)], g.input_ay[_u(g, 0.5, 0.25)]) == (1.0, 0.5)
    assert (g.input_ax[_u(g, -40.0, 9.0)], g.input_ay[_u(g, -40.0, 9.0)]) == (-5.0, 1.5)


def test_hsrs_inputs_and_propagation_conserve_mass() -> None:
    est = SfrsEstimator(SfrsConfig())
    pi = hsrs_input_probabilities(est.grid, est.gamma, 0.2, 0.1, 5)
    torch.testing.assert_close(pi.sum(dim=1), torch.ones(5, dtype=torch.float64))
    assert float(pi[0].max()) == pytest.approx(0.6, abs=1e-15)  # kept input after one step
    tables = est.hsrs_tables(0.2, 0.1)
    result = est.propagate(30.0, 0.1, tables)
    kept = result.positions.sum(dim=(1, 2)) + torch.cumsum(result.left_grid, 0)
    torch.testing.assert_close(kept, torch.ones(5, dtype=torch.float64), rtol=0, atol=1e-12)
