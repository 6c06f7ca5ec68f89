"""Input staleness bookkeeping (reach_risk_ros.ros.input_watch) and how it raises a node's
/diagnostics level (reach_risk_ros.ros.diagnostics.with_inputs), on a fake clock."""

from __future__ import annotations

import math

import pytest

from reach_risk_ros.ros.input_watch import (
    STALE_AFTER_S,
    WARN_AFTER_S,
    InputLimits,
    InputState,
    InputWatch,
    Role,
    describe,
)


class FakeClock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def test_states_follow_the_wall_clock_age() -> None:
    clock = FakeClock()
    watch = InputWatch("/tracks", InputLimits(), Role.REQUIRED, clock=clock)
    assert watch.state() is InputState.NO_INPUT_YET
    assert math.isinf(watch.age_s())
    assert describe(watch, watch.state()) == "/tracks: no message yet"
    for _ in range(25):  # 1 s at 25 Hz
        clock.now += 0.04
        watch.note()
    assert watch.state() is InputState.OK
    assert watch.rate_hz() == pytest.approx(25.0, abs=1.0)
    clock.now += WARN_AFTER_S + 0.01
    assert watch.state() is InputState.LATE
    clock.now += STALE_AFTER_S - WARN_AFTER_S
    assert watch.state() is InputState.STALE
    assert watch.age_s() == pytest.approx(STALE_AFTER_S + 0.01)
    assert "no message for 0.51 s" in describe(watch, watch.state())
    clock.now += 1.0
    assert watch.rate_hz() == 0.0  # nothing in the last second
    watch.note()
    assert watch.state() is InputState.OK
    assert watch.messages == 26


def test_latched_input_is_ok_for_ever_once_received() -> None:
    clock = FakeClock()
    road = InputWatch("/road", InputLimits(), Role.ONCE, clock=clock)
    assert road.state() is InputState.NO_INPUT_YET
    road.note()
    clock.now += 3600.0
    assert road.state() is InputState.OK


def test_limits_are_checked() -> None:
    with pytest.raises(ValueError, match="warn_after_s <= stale_after_s"):
        InputLimits(0.6, 0.5)
    with pytest.raises(ValueError, match="need 0 < warn_after_s"):
        InputLimits(0.0, 0.5)


def test_required_input_stale_is_an_error_secondary_a_warning() -> None:
    pytest.importorskip("rclpy")
    from reach_risk_ros.ros.diagnostics import input_level, with_inputs

    clock = FakeClock()
    tracks = InputWatch("/tracks", InputLimits(), Role.REQUIRED, clock=clock)
    preds = InputWatch("/predictions", InputLimits(), Role.SECONDARY, clock=clock)
    plan = InputWatch("/ego_plan", InputLimits(), Role.OPTIONAL, clock=clock)
    watches = [tracks, preds, plan]

    def now() -> tuple[str, str]:
        return with_inputs("ok", "ok", watches, [w.state() for w in watches])

    level, message = now()  # nothing ever came
    assert level == "error"
    assert message.startswith("input /tracks stale: no message yet; risk unknown, not zero")
    assert "/predictions: no message yet" in message
    assert "/ego_plan" not in message  # optional: never raises the level
    assert input_level(tracks, tracks.state()) == "stale"
    assert input_level(plan, plan.state()) == "ok"
    for w in watches:
        w.note()
    assert now() == ("ok", "ok")
    assert with_inputs("warn", "degraded: x", watches,
                       [w.state() for w in watches]) == ("warn", "degraded: x")
    clock.now += 0.3
    tracks.note()  # /tracks flows, /predictions late: WARN
    level, message = now()
    assert level == "warn"
    assert message.startswith("/predictions: late")
    assert input_level(preds, preds.state()) == "warn"
    clock.now += 0.6  # both stale: ERROR, the node's own reason kept after the input's
    level, message = with_inputs("warn", "degraded: x", watches, [w.state() for w in watches])
    assert level == "error"
    assert message.startswith("input /tracks stale: no message for 0.60 s")
    assert message.endswith("degraded: x")
