"""relative_state and the per-frame gate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reach_risk_ros.core.brs.errors import BrsConfigError
from reach_risk_ros.core.brs.grid import Grid
from reach_risk_ros.core.brs.relative import gate_frame, relative_state
from reach_risk_ros.core.brs.table import ValueTable
from reach_risk_ros.core.types import Frame, GateStatus, Track


def test_relative_state_along_the_road() -> None:
    ego = Track(id=0, x=100.0, y=2.0, vx=30.0, vy=0.0)
    other = Track(id=7, x=115.0, y=5.5, vx=28.0, vy=-1.0)
    rel = relative_state(ego, other)
    np.testing.assert_allclose(
        rel, [15.0, 3.5, math.atan2(-1.0, 28.0), 30.0, math.hypot(28.0, -1.0)], atol=1e-12
    )


def test_relative_state_rotates_into_the_ego_frame() -> None:
    heading = 0.05
    ego = Track(id=0, x=0.0, y=0.0, vx=30 * math.cos(heading), vy=30 * math.sin(heading))
    # 20 m straight ahead of the ego along its heading, same heading
    other = Track(
        id=1, x=20 * math.cos(heading), y=20 * math.sin(heading),
        vx=25 * math.cos(heading), vy=25 * math.sin(heading),
    )
    np.testing.assert_allclose(relative_state(ego, other), [20.0, 0.0, 0.0, 30.0, 25.0],
                               atol=1e-12)
    road = relative_state(ego, other, frame="road")
    assert road[1] == pytest.approx(20 * math.sin(heading))
    with pytest.raises(BrsConfigError, match="frame must be one of"):
        relative_state(ego, other, frame="global")


def test_heading_wraps_to_pi() -> None:
    ego = Track(id=0, x=0.0, y=0.0, vx=-30.0, vy=0.1)
    other = Track(id=1, x=-10.0, y=0.0, vx=-30.0, vy=-0.1)
    assert abs(relative_state(ego, other)[2]) < 0.01


def test_gate_frame_statuses_and_stamp() -> None:
    grid = Grid.from_steps((-10.0, -4.0, -0.4, 20.0, 20.0), (40.0, 4.0, 0.4, 40.0, 40.0),
                           (5.0, 2.0, 0.2, 5.0, 5.0))
    x = grid.axis(0)[:, None, None, None, None]
    values = np.broadcast_to(np.abs(x) - 5.0, grid.shape).astype(np.float32)  # unsafe |x| <= 5
    table = ValueTable(values, grid, {}, "<memory>")
    ego = Track(id=0, x=0.0, y=0.0, vx=30.0, vy=0.0)
    objects = (
        Track(id=1, x=20.0, y=0.0, vx=28.0, vy=0.0),  # safe
        Track(id=2, x=3.0, y=0.0, vx=28.0, vy=0.0),  # unsafe
        Track(id=3, x=80.0, y=0.0, vx=28.0, vy=0.0),  # out of domain
        Track(id=4, x=math.nan, y=0.0, vx=28.0, vy=0.0),  # invalid
        Track(id=5, x=10.0, y=0.0, vx=28.0, vy=0.0, length=0.0),  # not physical
    )
    out = gate_frame(table, Frame(stamp_ns=123, frame_id="road", ego=ego, objects=objects))
    assert out.stamp_ns == 123
    assert [r.object_id for r in out.results] == [1, 2, 3, 4, 5]
    assert [r.status for r in out.results] == [
        GateStatus.IN_DOMAIN, GateStatus.IN_DOMAIN, GateStatus.OUT_OF_DOMAIN,
        GateStatus.INVALID_INPUT, GateStatus.INVALID_INPUT,
    ]
    assert [r.verified_safe for r in out.results] == [True, False, False, False, False]
    assert out.results[0].value == pytest.approx(15.0, abs=1e-5)
    assert out.results[0].relative_state[0] == pytest.approx(20.0)
    assert out.results[3].relative_state == ()
    empty = gate_frame(table, Frame(stamp_ns=1, frame_id="road", ego=ego))
    assert empty.results == ()
