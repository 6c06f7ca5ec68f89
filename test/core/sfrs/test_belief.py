"""Confidence belief: eq. beta_update, concentration on the true beta, the tracker's timing."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from reach_risk_ros.core.sfrs.belief import BeliefTracker, bayes_update, observation_likelihood
from reach_risk_ros.core.sfrs.config import BeliefConfig
from reach_risk_ros.core.sfrs.grid import SfrsGrid
from reach_risk_ros.core.sfrs.hsrs import input_cell
from reach_risk_ros.core.sfrs.inputs import mode_cell_probabilities, prediction_tensor
from reach_risk_ros.core.types import Maneuver

from .conftest import make_prediction

BETAS = (1 / 3, 0.5, 1.0, 2.0, 3.0)
MU = (-1.0, 0.2)
SIGMA = (2.0, 0.8)
RHO = 0.3


def _params(grid: SfrsGrid) -> torch.Tensor:
    pred = make_prediction(modes=((Maneuver.KEEP, 1.0, MU[0], MU[1], SIGMA[0], SIGMA[1], RHO),))
    return prediction_tensor(pred, 5, 0.4, grid.device)


def test_likelihood_is_the_product_of_cell_probabilities(paper_grid: SfrsGrid) -> None:
    params = _params(paper_grid)
    observed = [(-0.7, 0.4), (1.6, -0.1)]
    got = observation_likelihood(paper_grid, params, observed, BETAS)
    cells = mode_cell_probabilities(params, paper_grid, BETAS)
    want = cells[0, 0, :, input_cell(paper_grid, *observed[0])] * cells[
        1, 0, :, input_cell(paper_grid, *observed[1])]
    torch.testing.assert_close(got, want, rtol=1e-14, atol=0)


def test_bayes_update_and_floor() -> None:
    prior = torch.full((3,), 1 / 3, dtype=torch.float64)
    post = bayes_update(prior, torch.tensor([0.2, 0.6, 0.2], dtype=torch.float64), 0.0)
    torch.testing.assert_close(post, torch.tensor([0.2, 0.6, 0.2], dtype=torch.float64))
    floored = bayes_update(prior, torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64), 1e-3)
    assert float(floored.min()) >= 1e-3 * 0.99
    assert float(floored.sum()) == pytest.approx(1.0, abs=1e-15)
    unchanged = bayes_update(prior, torch.zeros(3, dtype=torch.float64), 1e-3)
    torch.testing.assert_close(unchanged, prior)


@pytest.mark.parametrize("true_index", [1, 2, 3])
def test_belief_concentrates_on_the_true_beta(paper_grid: SfrsGrid, true_index: int) -> None:
    beta = BETAS[true_index]
    rng = np.random.default_rng(true_index)
    cov = np.array([[SIGMA[0] ** 2, RHO * SIGMA[0] * SIGMA[1]],
                    [RHO * SIGMA[0] * SIGMA[1], SIGMA[1] ** 2]]) * beta**2
    tracker = BeliefTracker(paper_grid, BETAS, BeliefConfig(floor=1e-6))
    params = _params(paper_grid)
    for _ in range(80):
        draws = rng.multivariate_normal(MU, cov, size=2)
        tracker.update(params, [tuple(d) for d in draws])
    belief = tracker.belief
    assert int(belief.argmax()) == true_index
    assert float(belief[true_index]) > 0.9


def test_tracker_updates_once_per_step_from_velocity_differences(paper_grid: SfrsGrid) -> None:
    # the vehicle brakes at exactly -2 m/s^2: a sharp prediction of -2 must win over a
    # sharp prediction of 0 (wrong) only through the small betas of the correct one
    right = prediction_tensor(make_prediction(modes=((Maneuver.KEEP, 1.0, -2.0, 0.0, 0.6, 0.3,
                                                      0.0),)), 5, 0.4, paper_grid.device)
    tracker = BeliefTracker(paper_grid, BETAS, BeliefConfig())
    updated_at = []
    for i in range(40):  # 10 Hz for 4 s
        t_ns = i * 100_000_000
        tracker.add_prediction(t_ns, right)
        if tracker.observe(t_ns, 30.0 - 2.0 * i * 0.1, 0.0):
            updated_at.append(t_ns)
    assert updated_at[0] == 800_000_000  # needs a prediction issued k' = 2 steps before
    assert np.all(np.diff(updated_at) == 400_000_000)
    assert tracker.updates == len(updated_at)
    assert int(tracker.belief.argmax()) == 0  # the smallest beta: the prediction is right
    wrong = prediction_tensor(make_prediction(modes=((Maneuver.KEEP, 1.0, 1.0, 0.0, 0.6, 0.3,
                                                      0.0),)), 5, 0.4, paper_grid.device)
    tracker2 = BeliefTracker(paper_grid, BETAS, BeliefConfig())
    for i in range(40):
        t_ns = i * 100_000_000
        tracker2.add_prediction(t_ns, wrong)
        tracker2.observe(t_ns, 30.0 - 2.0 * i * 0.1, 0.0)
    assert int(tracker2.belief.argmax()) == len(BETAS) - 1  # wrong prediction: largest beta


def test_tracker_waits_without_predictions(paper_grid: SfrsGrid) -> None:
    tracker = BeliefTracker(paper_grid, BETAS, BeliefConfig())
    for i in range(20):
        assert not tracker.observe(i * 100_000_000, 30.0, 0.0)
    torch.testing.assert_close(tracker.belief, torch.full((5,), 0.2, dtype=torch.float64))
