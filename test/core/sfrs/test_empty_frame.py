"""A /tracks frame with no objects and an invalid ego or frame is refused, not answered with no
risks (which would read as "nothing around, no risk"); a valid empty frame is answered."""

from __future__ import annotations

import pytest

from reach_risk_ros.core.sfrs.config import SfrsConfig
from reach_risk_ros.core.sfrs.errors import EmptyFrameError
from reach_risk_ros.core.sfrs.monitor import MonitorConfig, RiskMonitor
from reach_risk_ros.core.types import Frame, Track

NS = 1_000_000_000
EGO = Track(0, x=0.0, y=0.0, vx=30.0, vy=0.0)
ZERO_EGO = Track(0, x=0.0, y=0.0, vx=0.0, vy=0.0, length=0.0, width=0.0)


@pytest.fixture(scope="module")
def settings() -> SfrsConfig:
    return SfrsConfig()


def test_broken_empty_frames_are_refused_and_change_nothing(settings: SfrsConfig) -> None:
    monitor = RiskMonitor(settings, MonitorConfig(wait_for_inputs=False))
    (first,) = monitor.add_tracks(Frame(5 * NS, "road", EGO, ()))  # valid: nothing around
    assert first.risks.risks == ()
    with pytest.raises(EmptyFrameError, match="ego is not a physical track"):
        monitor.add_tracks(Frame(0, "road", ZERO_EGO, ()))
    with pytest.raises(EmptyFrameError, match="frame_id '' is not 'road'"):
        monitor.add_tracks(Frame(0, "", EGO, ()))
    with pytest.raises(EmptyFrameError, match="not a physical track and frame_id"):
        monitor.add_tracks(Frame(0, "", ZERO_EGO, ()))
    # the refused stamp 0 did not count as time going backwards: the next frame follows on
    (after,) = monitor.add_tracks(Frame(5 * NS + 40_000_000, "road", EGO, ()))
    assert after.risks.stamp_ns == 5 * NS + 40_000_000
    # with objects, the invalid ego is said per object (INVALID_INPUT), as before
    other = Track(3, x=20.0, y=0.0, vx=30.0, vy=0.0)
    (bad,) = monitor.add_tracks(Frame(6 * NS, "road", ZERO_EGO, (other,)))
    assert [r.status.name for r in bad.risks.risks] == ["INVALID_INPUT"]
    # expected_frame_id "" accepts any frame
    anyframe = RiskMonitor(settings, MonitorConfig(wait_for_inputs=False, expected_frame_id=""))
    assert anyframe.add_tracks(Frame(NS, "map", EGO, ()))[0].risks.risks == ()
