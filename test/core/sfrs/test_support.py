"""The reachable-cell boxes contain the SFRS support; outside them P_col is exactly 0."""

from __future__ import annotations

import numpy as np
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from reach_risk_ros.core.sfrs.config import GridConfig, SfrsConfig
from reach_risk_ros.core.sfrs.estimator import SfrsEstimator
from reach_risk_ros.core.sfrs.inputs import prediction_tensor
from reach_risk_ros.core.types import AccelPrediction

from .conftest import make_prediction
from .test_propagate import predictions

_EST: list[SfrsEstimator] = []


def _estimator() -> SfrsEstimator:
    if not _EST:
        _EST.append(SfrsEstimator(SfrsConfig(grid=GridConfig(position_rounding="split"))))
    return _EST[0]


def assert_support_in_boxes(
    positions: np.ndarray, boxes: list[tuple[int, int, int, int]]
) -> None:
    """Every cell with mass in ``positions`` [steps, nx, ny] lies inside that step's box."""
    for k, (x_lo, x_hi, y_lo, y_hi) in enumerate(boxes):
        ix, iy = np.nonzero(positions[k] > 0)
        if len(ix):
            assert x_lo <= ix.min()
            assert ix.max() <= x_hi
            assert y_lo <= iy.min()
            assert iy.max() <= y_hi


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(pred=predictions(steps=5), vx=st.floats(20.0, 40.0), vy=st.floats(-2.5, 2.5),
       hsrs=st.booleans())
def test_support_lies_inside_the_boxes(
    pred: AccelPrediction, vx: float, vy: float, hsrs: bool
) -> None:
    est = _estimator()
    g = est.grid
    if hsrs:
        tables = est.hsrs_tables(float(pred.modes[0].mu_ax[0]), float(pred.modes[0].mu_ay[0]))
    else:
        params = prediction_tensor(pred, g.steps, g.dt_s, g.device)
        belief = torch.full((5,), 0.2, dtype=torch.float64)
        tables = est.psrs_tables(params, (1 / 3, 0.5, 1.0, 2.0, 3.0), belief)
    positions = est.propagate(vx, vy, tables).positions.numpy()
    assert_support_in_boxes(positions, est.support.boxes(g.initial_state(vx, vy)))


def test_far_ego_is_out_of_reach_and_p_col_is_zero() -> None:
    est = _estimator()
    params = prediction_tensor(make_prediction(), 5, 0.4, est.grid.device)
    tables = est.psrs_tables(params, (1.0,), torch.ones(1, dtype=torch.float64))
    behind = [(-30.0 + 12.0 * k, 0.0) for k in range(1, 6)]  # ego 30 m behind at 30 m/s
    assert est.out_of_reach(25.0, 0.0, behind)
    estimate = est.estimate(25.0, 0.0, tables, behind)
    assert estimate.step_probabilities == (0.0,) * 5
    assert float(estimate.positions.sum()) > 0.9  # the SFRS itself is there, just elsewhere
    # an ego in the vehicle's path is not out of reach
    ahead = [(-6.0 + 12.5 * k, 0.0) for k in range(1, 6)]
    assert not est.out_of_reach(25.0, 0.0, ahead)
    # lateral: a vehicle two lanes away cannot reach the ego lane in 2 s within the grid
    assert est.out_of_reach(30.0, 0.0, [(12.0 * k, 7.5) for k in range(1, 6)])


def test_axis_ranges_of_a_chain_that_leaves_the_velocity_axis() -> None:
    """Where every input leaves the velocity axis no state is left: the empty range (1, 0)
    from that step on (it raised a bare numpy ValueError before)."""
    from reach_risk_ros.core.sfrs.support import _axis_ranges

    disp = np.array([[2], [3], [4]])  # [nv=3, nu=1]: cells moved per step
    reach = np.zeros_like(disp)
    out = _axis_ranges(disp, reach, np.array([1]), steps=4)  # every input: one velocity up
    # from velocity 0: 2 cells (now velocity 1), then 2 + 3 (velocity 2), then gone
    assert out[0].tolist() == [[2, 2], [5, 5], [1, 0], [1, 0]]
    assert out[2].tolist() == [[1, 0]] * 4  # the top velocity leaves at once
    assert all(lo > hi for lo, hi in out[1, 2:])
