"""P_col, the ego occupancy H(k) and the Table-4 position accuracy."""

from __future__ import annotations

import math

import pytest
import torch

from reach_risk_ros.core.sfrs.collision import (
    collision_probability,
    occupancy_mask,
    position_accuracy,
    step_collision_probabilities,
)
from reach_risk_ros.core.sfrs.config import SfrsConfig
from reach_risk_ros.core.sfrs.estimator import SfrsEstimator
from reach_risk_ros.core.sfrs.grid import SfrsGrid
from reach_risk_ros.core.sfrs.inputs import prediction_tensor
from reach_risk_ros.core.types import Maneuver

from .conftest import make_prediction


@pytest.fixture(scope="module")
def estimator() -> SfrsEstimator:
    return SfrsEstimator(SfrsConfig())


def test_collision_probability_formula() -> None:
    steps = torch.tensor([0.1, 0.0, 0.25, 0.5, 0.0], dtype=torch.float64)
    assert collision_probability(steps) == pytest.approx(1 - 0.9 * 0.75 * 0.5, abs=1e-15)
    assert collision_probability(torch.zeros(5, dtype=torch.float64)) == 0.0


def test_occupancy_is_the_cell_and_its_four_neighbours(paper_grid: SfrsGrid) -> None:
    mask = occupancy_mask(paper_grid, 10.9, -0.4)  # nearest cell x = 10, y = 0
    assert int(mask.sum()) == 5
    cells = {(float(paper_grid.x_values[i]), float(paper_grid.y_values[j]))
             for i, j in mask.nonzero().tolist()}
    assert cells == {(10.0, 0.0), (12.0, 0.0), (8.0, 0.0), (10.0, 1.0), (10.0, -1.0)}
    corner = occupancy_mask(paper_grid, -4.0, 4.0)
    assert int(corner.sum()) == 3
    assert int(occupancy_mask(paper_grid, 200.0, 0.0).sum()) == 0


def test_steady_vehicle_far_from_the_ego_has_zero_risk(estimator: SfrsEstimator) -> None:
    # surrounding at 30 m/s with zero-mean accelerations; ego 30 m behind, also at 30 m/s:
    # even full braking keeps the surrounding >= 20 m ahead of every H(k)
    pred = make_prediction(modes=((Maneuver.KEEP, 1.0, 0.0, 0.0, 1.5, 0.5, 0.0),))
    params = prediction_tensor(pred, 5, 0.4, estimator.grid.device)
    betas = (1 / 3, 0.5, 1.0, 2.0, 3.0)
    tables = estimator.psrs_tables(params, betas, torch.full((5,), 0.2, dtype=torch.float64))
    ego = [(-30.0 + 12.0 * k, 0.0) for k in range(1, 6)]
    est = estimator.estimate(30.0, 0.1, tables, ego)
    assert est.collision_probability == 0.0
    assert est.step_probabilities == (0.0,) * 5
    # the same vehicle with the ego right behind it is at risk
    close = estimator.estimate(30.0, 0.1, tables, [(-4.0 + 12.0 * k, 0.0) for k in range(1, 6)])
    assert close.collision_probability > 0.05


def test_ego_on_the_deterministic_path_collides_surely(estimator: SfrsEstimator) -> None:
    pred = make_prediction(modes=((Maneuver.KEEP, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0),))
    params = prediction_tensor(pred, 5, 0.4, estimator.grid.device)
    tables = estimator.psrs_tables(params, (1.0,), torch.ones(1, dtype=torch.float64))
    path = [(12.0 * k, 0.0) for k in range(1, 6)]
    est = estimator.estimate(30.0, 0.1, tables, path)
    assert est.step_probabilities == (1.0,) * 5
    assert est.collision_probability == 1.0
    accuracy = position_accuracy(estimator.grid, est.positions, path)
    assert accuracy.tolist() == [1.0] * 5
    shifted = position_accuracy(estimator.grid, est.positions, [(x + 6.0, y) for x, y in path])
    assert shifted.tolist() == [0.0] * 5


def test_step_probabilities_sum_the_marginal_over_h(paper_grid: SfrsGrid) -> None:
    gen = torch.Generator().manual_seed(1)
    positions = torch.rand(5, paper_grid.nx, paper_grid.ny, generator=gen, dtype=torch.float64)
    positions /= positions.sum(dim=(1, 2), keepdim=True)
    masks = torch.stack([occupancy_mask(paper_grid, 2.0 * k, 1.0) for k in range(5)])
    got = step_collision_probabilities(positions, masks)
    for k in range(5):
        ix, iy = paper_grid.position_cell(2.0 * k, 1.0)
        want = sum(float(positions[k, ix + dx, iy + dy])
                   for dx, dy in ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1))
                   if paper_grid.contains_position(ix + dx, iy + dy))
        assert float(got[k]) == pytest.approx(want, abs=1e-15)
    assert not math.isnan(collision_probability(got))
