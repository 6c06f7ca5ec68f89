"""core value -> message -> CDR bytes -> message -> core value gives the same value, per type."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import pytest
from rclpy.serialization import deserialize_message, serialize_message

from reach_risk_ros.core.types import (
    AccelPrediction,
    EgoPlan,
    Frame,
    GateFrame,
    GateResult,
    GateStatus,
    Maneuver,
    ManeuverAccel,
    PlanPose,
    PredictionFrame,
    RiskFrame,
    RiskResult,
    RiskStatus,
    RoadGeometry,
    Track,
)
from reach_risk_ros.ros import conversions as conv

STAMP_NS = 1_234_567_891_011  # 1234.567891011 s


def _track(track_id: int) -> Track:
    return Track(id=track_id, x=12.5 + track_id, y=-3.25, vx=27.5, vy=-0.4, ax=-1.25, ay=0.3,
                 length=4.5, width=1.75, lane_id=3)


def _mode(maneuver: Maneuver) -> ManeuverAccel:
    k = float(maneuver)
    return ManeuverAccel(
        maneuver=maneuver, probability=(0.7, 0.6, 0.5, 0.4, 0.3), mu_ax=(k, -0.5, 0.0, 0.25, 1.0),
        mu_ay=(0.0, 0.1, 0.2, 0.3, 0.4), sigma_ax=(0.5,) * 5, sigma_ay=(0.25,) * 5,
        rho=(-0.9, -0.1, 0.0, 0.1, 0.9),
    )


FRAME = Frame(stamp_ns=STAMP_NS, frame_id="road", ego=_track(0),
              objects=(_track(7), _track(4_000_000_000)))
PREDICTIONS = PredictionFrame(
    stamp_ns=STAMP_NS, frame_id="road",
    predictions=(AccelPrediction(object_id=7, dt_s=0.4, modes=tuple(_mode(m) for m in Maneuver)),),
)
GATES = GateFrame(
    stamp_ns=STAMP_NS, frame_id="road",
    results=(
        GateResult(7, 0.75, True, GateStatus.IN_DOMAIN, (10.0, 3.5, 0.1, 30.0, 28.0)),
        GateResult(9, -math.inf, False, GateStatus.INVALID_INPUT, ()),
    ),
)
RISKS = RiskFrame(
    stamp_ns=STAMP_NS, frame_id="road",
    risks=(
        RiskResult(7, 0.0, (), False, RiskStatus.SAFE_BY_BRS, "psrs-5beta", (), 0.75),
        RiskResult(9, 0.31, (0.0, 0.01, 0.1, 0.2, 0.05), True, RiskStatus.ESTIMATED, "psrs-5beta",
                   (0.1, 0.2, 0.4, 0.2, 0.1), -0.5, 0.02, "ok"),
        RiskResult(11, 0.02, (0.02,), False, RiskStatus.DEGRADED, "hsrs", (), -0.1, 0.0,
                   "no prediction younger than 0.5 s"),
    ),
)
ROAD = RoadGeometry(stamp_ns=STAMP_NS, frame_id="road", lane_markings=(-7.5, -3.75, 0.0, 3.75),
                    speed_limit_mps=-1.0)
PLAN = EgoPlan(stamp_ns=STAMP_NS, frame_id="road",
               poses=tuple(PlanPose(STAMP_NS + i * 400_000_000, 30.0 * 0.4 * i, 0.0)
                           for i in range(6)))

CASES: list[tuple[Any, Callable[[Any], Any], Callable[[Any], Any]]] = [
    (FRAME, conv.frame_to_msg, conv.frame_from_msg),
    (PREDICTIONS, conv.prediction_frame_to_msg, conv.prediction_frame_from_msg),
    (GATES, conv.gate_frame_to_msg, conv.gate_frame_from_msg),
    (RISKS, conv.risk_frame_to_msg, conv.risk_frame_from_msg),
    (ROAD, conv.road_to_msg, conv.road_from_msg),
    (PLAN, conv.ego_plan_to_msg, conv.ego_plan_from_msg),
    (_track(3), conv.track_to_msg, conv.track_from_msg),
    (_mode(Maneuver.LEFT), conv.maneuver_accel_to_msg, conv.maneuver_accel_from_msg),
    (PREDICTIONS.predictions[0], conv.prediction_to_msg, conv.prediction_from_msg),
    (GATES.results[0], conv.gate_result_to_msg, conv.gate_result_from_msg),
    (RISKS.risks[1], conv.risk_result_to_msg, conv.risk_result_from_msg),
]


def _same(a: Any, b: Any) -> bool:
    """Equality that treats NaN == NaN (brs_value may be NaN) and compares -inf exactly."""
    if hasattr(a, "__dataclass_fields__"):
        return type(a) is type(b) and all(
            _same(getattr(a, f), getattr(b, f)) for f in a.__dataclass_fields__
        )
    if isinstance(a, tuple):
        return isinstance(b, tuple) and len(a) == len(b) and all(map(_same, a, b))
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return bool(a == b) and type(a) is type(b)


@pytest.mark.parametrize(("value", "to_msg", "from_msg"), CASES,
                         ids=[type(c[0]).__name__ for c in CASES])
def test_round_trip_through_cdr(value: Any, to_msg: Callable[[Any], Any],
                                from_msg: Callable[[Any], Any]) -> None:
    msg = to_msg(value)
    wire = deserialize_message(serialize_message(msg), type(msg))
    assert _same(from_msg(wire), value)


def test_frame_level_fields() -> None:
    """Derived fields of CollisionRiskArray and the header stamp are filled exactly."""
    msg = conv.risk_frame_to_msg(RISKS)
    assert msg.alert is True
    assert msg.max_collision_probability == pytest.approx(0.31)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1234, 567_891_011)
    assert [r.object_id for r in msg.risks] == [7, 9, 11]
    empty = conv.risk_frame_to_msg(RiskFrame(stamp_ns=0, frame_id="road"))
    assert (empty.alert, empty.max_collision_probability, list(empty.risks)) == (False, 0.0, [])


def test_sizes_are_float32_on_the_wire() -> None:
    """length/width are float32 in the contract: a float64 value comes back rounded."""
    msg = conv.track_to_msg(Track(1, 0, 0, 0, 0, length=4.1, width=1.9))
    back = conv.track_from_msg(deserialize_message(serialize_message(msg), type(msg)))
    assert back.length == pytest.approx(4.1, abs=1e-6)
    assert back.length != 4.1
