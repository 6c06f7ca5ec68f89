"""Second read of the monitor: finite but huge coordinates must not crash a frame."""

from __future__ import annotations

import pytest

from reach_risk_ros.core.sfrs.config import SfrsConfig
from reach_risk_ros.core.sfrs.monitor import MonitorConfig, RiskMonitor
from reach_risk_ros.core.types import Frame, GateFrame, RiskStatus, Track


@pytest.mark.parametrize("build_out_of_reach", [False, True])
@pytest.mark.parametrize(("ego", "other"), [
    # each field finite (is_physical), the relative position ego - object overflows to inf
    (Track(0, x=1.0e308, y=0.0, vx=30.0, vy=0.0), Track(7, x=-1.0e308, y=0.0, vx=30.0, vy=0.0)),
    # the constant-velocity extrapolation of the ego overflows
    (Track(0, x=1.0e308, y=0.0, vx=1.0e308, vy=0.0), Track(7, x=0.0, y=0.0, vx=30.0, vy=0.0)),
])
def test_overflowing_relative_position_is_invalid_input(
    ego: Track, other: Track, build_out_of_reach: bool
) -> None:
    """Was: OverflowError out of grid.position_cell (support.misses, occupancy_mask); the
    frame was dropped from the queue and the error escaped the node's handler."""
    monitor = RiskMonitor(SfrsConfig(), MonitorConfig(method="hsrs",
                                                        build_out_of_reach=build_out_of_reach))
    normal = Track(8, x=10.0, y=0.0, vx=30.0, vy=0.0)
    monitor.add_tracks(Frame(1, "road", ego, (other, normal)))
    (output,) = monitor.add_gate(GateFrame(1, "road", ()))
    first, second = output.risks.risks
    assert first.status == RiskStatus.INVALID_INPUT
    assert first.collision_probability == 0.0
    assert "not finite" in first.detail
    assert second.object_id == 8
