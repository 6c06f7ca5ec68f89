"""Message <-> core conversions: the only module that reads or writes message fields.

Every ``*_from_msg`` returns a frozen ``reach_risk_ros.core.types`` value; every ``*_to_msg``
builds a fresh message. Header stamps travel as integer nanoseconds (``stamp_ns``) so that the
core never sees ROS time types and outputs carry their input's stamp exactly.
"""

from __future__ import annotations

import array
import math
from collections.abc import Iterable
from typing import TYPE_CHECKING

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Path
from rclpy.serialization import deserialize_message
from reach_risk_msgs import msg as rr
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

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
from reach_risk_ros.ros.prediction_cdr import (
    CdrError,
    UnsupportedEncodingError,
    decode_predictions,
)

if TYPE_CHECKING:
    from reach_risk_ros.core.sfrs.monitor import RiskCell

_NS_PER_S = 1_000_000_000


def _floats(values: Iterable[float]) -> tuple[float, ...]:
    """Python floats of a message's float64[] (an ``array.array`` in rclpy) or any iterable.

    An ``array('d')`` already yields Python floats: ``tuple`` of it is 3x faster than mapping
    ``float`` (0.19 against 0.60 us for 5 values; a 30-vehicle /predictions message holds
    about a thousand such arrays)."""
    if isinstance(values, array.array) and values.typecode == "d":
        return tuple(values)
    return tuple(map(float, values))


# --- time and header --------------------------------------------------------------------------


def stamp_to_ns(stamp: Time) -> int:
    """``builtin_interfaces/Time`` -> integer nanoseconds."""
    return int(stamp.sec) * _NS_PER_S + int(stamp.nanosec)


def ns_to_stamp(stamp_ns: int) -> Time:
    """Integer nanoseconds (>= 0) -> ``builtin_interfaces/Time``."""
    sec, nanosec = divmod(int(stamp_ns), _NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def make_header(stamp_ns: int, frame_id: str) -> Header:
    """``std_msgs/Header`` with the given stamp [ns] and frame id."""
    return Header(stamp=ns_to_stamp(stamp_ns), frame_id=frame_id)


# --- tracks -----------------------------------------------------------------------------------


def track_from_msg(msg: rr.ObjectTrack) -> Track:
    """``ObjectTrack`` -> ``Track`` (float32 sizes widened to float)."""
    return Track(
        id=int(msg.id), x=float(msg.x), y=float(msg.y), vx=float(msg.vx), vy=float(msg.vy),
        ax=float(msg.ax), ay=float(msg.ay), length=float(msg.length), width=float(msg.width),
        lane_id=int(msg.lane_id),
    )


def track_to_msg(track: Track) -> rr.ObjectTrack:
    """``Track`` -> ``ObjectTrack`` (sizes stored as float32)."""
    return rr.ObjectTrack(
        id=track.id, x=track.x, y=track.y, vx=track.vx, vy=track.vy, ax=track.ax, ay=track.ay,
        length=track.length, width=track.width, lane_id=track.lane_id,
    )


def frame_from_msg(msg: rr.ObjectTrackArray) -> Frame:
    """``ObjectTrackArray`` -> ``Frame``."""
    return Frame(
        stamp_ns=stamp_to_ns(msg.header.stamp), frame_id=str(msg.header.frame_id),
        ego=track_from_msg(msg.ego), objects=tuple(track_from_msg(o) for o in msg.objects),
    )


def frame_to_msg(frame: Frame) -> rr.ObjectTrackArray:
    """``Frame`` -> ``ObjectTrackArray``."""
    return rr.ObjectTrackArray(
        header=make_header(frame.stamp_ns, frame.frame_id), ego=track_to_msg(frame.ego),
        objects=[track_to_msg(o) for o in frame.objects],
    )


# --- road and ego plan ------------------------------------------------------------------------


def road_from_msg(msg: rr.RoadGeometry) -> RoadGeometry:
    """``RoadGeometry`` message -> core ``RoadGeometry``."""
    return RoadGeometry(
        stamp_ns=stamp_to_ns(msg.header.stamp), frame_id=str(msg.header.frame_id),
        lane_markings=_floats(msg.lane_markings), speed_limit_mps=float(msg.speed_limit),
    )


def road_to_msg(road: RoadGeometry) -> rr.RoadGeometry:
    """Core ``RoadGeometry`` -> ``RoadGeometry`` message."""
    return rr.RoadGeometry(
        header=make_header(road.stamp_ns, road.frame_id),
        lane_markings=list(road.lane_markings), speed_limit=road.speed_limit_mps,
    )


def ego_plan_from_msg(msg: Path) -> EgoPlan:
    """``nav_msgs/Path`` -> ``EgoPlan``: each pose's own stamp and its (x, y) position."""
    poses = tuple(
        PlanPose(
            stamp_ns=stamp_to_ns(p.header.stamp),
            x=float(p.pose.position.x), y=float(p.pose.position.y),
        )
        for p in msg.poses
    )
    return EgoPlan(stamp_ns=stamp_to_ns(msg.header.stamp), frame_id=str(msg.header.frame_id),
                   poses=poses)


def ego_plan_to_msg(plan: EgoPlan) -> Path:
    """``EgoPlan`` -> ``nav_msgs/Path`` (orientation left as identity)."""
    msg = Path(header=make_header(plan.stamp_ns, plan.frame_id))
    for pose in plan.poses:
        stamped = PoseStamped(header=make_header(pose.stamp_ns, plan.frame_id))
        stamped.pose.position.x = pose.x
        stamped.pose.position.y = pose.y
        stamped.pose.orientation.w = 1.0
        msg.poses.append(stamped)
    return msg


# --- predictions ------------------------------------------------------------------------------


def maneuver_accel_from_msg(msg: rr.ManeuverAccel) -> ManeuverAccel:
    """``ManeuverAccel`` message -> core ``ManeuverAccel``."""
    return ManeuverAccel(
        maneuver=Maneuver(int(msg.maneuver)), probability=_floats(msg.probability),
        mu_ax=_floats(msg.mu_ax), mu_ay=_floats(msg.mu_ay), sigma_ax=_floats(msg.sigma_ax),
        sigma_ay=_floats(msg.sigma_ay), rho=_floats(msg.rho),
    )


def maneuver_accel_to_msg(mode: ManeuverAccel) -> rr.ManeuverAccel:
    """Core ``ManeuverAccel`` -> ``ManeuverAccel`` message."""
    return rr.ManeuverAccel(
        maneuver=int(mode.maneuver), probability=list(mode.probability), mu_ax=list(mode.mu_ax),
        mu_ay=list(mode.mu_ay), sigma_ax=list(mode.sigma_ax), sigma_ay=list(mode.sigma_ay),
        rho=list(mode.rho),
    )


def prediction_from_msg(msg: rr.AccelPrediction) -> AccelPrediction:
    """``AccelPrediction`` message -> core ``AccelPrediction``."""
    return AccelPrediction(
        object_id=int(msg.object_id), dt_s=float(msg.dt),
        modes=tuple(maneuver_accel_from_msg(m) for m in msg.modes),
    )


def prediction_to_msg(prediction: AccelPrediction) -> rr.AccelPrediction:
    """Core ``AccelPrediction`` -> ``AccelPrediction`` message."""
    return rr.AccelPrediction(
        object_id=prediction.object_id, dt=prediction.dt_s,
        modes=[maneuver_accel_to_msg(m) for m in prediction.modes],
    )


def prediction_frame_from_msg(msg: rr.AccelPredictionArray) -> PredictionFrame:
    """``AccelPredictionArray`` -> ``PredictionFrame``."""
    return PredictionFrame(
        stamp_ns=stamp_to_ns(msg.header.stamp), frame_id=str(msg.header.frame_id),
        predictions=tuple(prediction_from_msg(p) for p in msg.predictions),
    )


def prediction_frame_from_cdr(data: bytes) -> PredictionFrame:
    """Serialized ``AccelPredictionArray`` (a raw subscription's bytes) -> ``PredictionFrame``:
    little-endian classic CDR (what the middleware writes here) by ``prediction_cdr``, any
    other encapsulation by rclpy's deserialisation and :func:`prediction_frame_from_msg`.
    Raises ``CdrError`` (a ValueError) for bytes neither can read (rclpy returns part of a
    truncated message of another encapsulation, with a line on stderr; DDS delivers whole
    samples)."""
    try:
        return decode_predictions(data)
    except UnsupportedEncodingError:
        try:
            msg = deserialize_message(data, rr.AccelPredictionArray)
        except Exception as err:  # rclpy raises its own error types for unreadable bytes
            raise CdrError(f"unreadable AccelPredictionArray: {err}") from None
        return prediction_frame_from_msg(msg)


def prediction_frame_to_msg(frame: PredictionFrame) -> rr.AccelPredictionArray:
    """``PredictionFrame`` -> ``AccelPredictionArray``."""
    return rr.AccelPredictionArray(
        header=make_header(frame.stamp_ns, frame.frame_id),
        predictions=[prediction_to_msg(p) for p in frame.predictions],
    )


# --- BRS gate ---------------------------------------------------------------------------------


def gate_result_from_msg(msg: rr.BrsGate) -> GateResult:
    """``BrsGate`` -> ``GateResult``."""
    return GateResult(
        object_id=int(msg.object_id), value=float(msg.value),
        verified_safe=bool(msg.verified_safe), status=GateStatus(int(msg.status)),
        relative_state=_floats(msg.relative_state),
    )


def gate_result_to_msg(result: GateResult) -> rr.BrsGate:
    """``GateResult`` -> ``BrsGate``."""
    return rr.BrsGate(
        object_id=result.object_id, value=result.value, verified_safe=result.verified_safe,
        status=int(result.status), relative_state=list(result.relative_state),
    )


def gate_frame_from_msg(msg: rr.BrsGateArray) -> GateFrame:
    """``BrsGateArray`` -> ``GateFrame``."""
    return GateFrame(
        stamp_ns=stamp_to_ns(msg.header.stamp), frame_id=str(msg.header.frame_id),
        results=tuple(gate_result_from_msg(r) for r in msg.results),
    )


def gate_frame_to_msg(frame: GateFrame) -> rr.BrsGateArray:
    """``GateFrame`` -> ``BrsGateArray``."""
    return rr.BrsGateArray(
        header=make_header(frame.stamp_ns, frame.frame_id),
        results=[gate_result_to_msg(r) for r in frame.results],
    )


# --- collision risk ---------------------------------------------------------------------------


def risk_result_from_msg(msg: rr.CollisionRisk) -> RiskResult:
    """``CollisionRisk`` -> ``RiskResult``."""
    return RiskResult(
        object_id=int(msg.object_id), collision_probability=float(msg.collision_probability),
        step_probabilities=_floats(msg.step_probabilities), alert=bool(msg.alert),
        status=RiskStatus(int(msg.status)), method=str(msg.method), belief=_floats(msg.belief),
        brs_value=float(msg.brs_value),
        probability_outside_grid=float(msg.probability_outside_grid), detail=str(msg.detail),
    )


def risk_result_to_msg(risk: RiskResult) -> rr.CollisionRisk:
    """``RiskResult`` -> ``CollisionRisk``."""
    return rr.CollisionRisk(
        object_id=risk.object_id, collision_probability=risk.collision_probability,
        step_probabilities=list(risk.step_probabilities), alert=risk.alert,
        status=int(risk.status), method=risk.method, belief=list(risk.belief),
        brs_value=risk.brs_value, probability_outside_grid=risk.probability_outside_grid,
        detail=risk.detail,
    )


def risk_frame_from_msg(msg: rr.CollisionRiskArray) -> RiskFrame:
    """``CollisionRiskArray`` -> ``RiskFrame`` (``alert`` and the maximum are derived)."""
    return RiskFrame(
        stamp_ns=stamp_to_ns(msg.header.stamp), frame_id=str(msg.header.frame_id),
        risks=tuple(risk_result_from_msg(r) for r in msg.risks),
    )


def risk_frame_to_msg(frame: RiskFrame, frames_skipped: int = 0,
                      frames_lost: int = 0) -> rr.CollisionRiskArray:
    """``RiskFrame`` -> ``CollisionRiskArray`` with ``alert`` and the maximum filled in
    (``monitor_status`` MONITOR_OK and ``tracks_age_s`` 0: a computed frame).

    ``frames_skipped`` / ``frames_lost``: /tracks frames not computed / lost before the node
    since the previous output (``MonitorOutput`` fields of the same names).
    """
    return rr.CollisionRiskArray(
        header=make_header(frame.stamp_ns, frame.frame_id), alert=frame.alert,
        max_collision_probability=frame.max_collision_probability,
        risks=[risk_result_to_msg(r) for r in frame.risks],
        frames_skipped=frames_skipped, frames_lost=frames_lost,
        monitor_status=rr.CollisionRiskArray.MONITOR_OK, tracks_age_s=0.0,
    )


def heartbeat_msg(stamp_ns: int, frame_id: str, no_input_yet: bool,
                  tracks_age_s: float) -> rr.CollisionRiskArray:
    """The /collision_risk heartbeat while /tracks is stale: no risks, ``alert`` false,
    ``max_collision_probability`` NaN (unknown, not 0), ``monitor_status``
    MONITOR_NO_INPUT_YET or MONITOR_INPUT_STALE."""
    status = (rr.CollisionRiskArray.MONITOR_NO_INPUT_YET if no_input_yet
              else rr.CollisionRiskArray.MONITOR_INPUT_STALE)
    return rr.CollisionRiskArray(
        header=make_header(stamp_ns, frame_id), alert=False,
        max_collision_probability=math.nan, risks=[], frames_skipped=0, frames_lost=0,
        monitor_status=status, tracks_age_s=float(tracks_age_s))


def is_heartbeat(msg: rr.CollisionRiskArray) -> bool:
    """True for a heartbeat (not computed from a /tracks frame): ``monitor_status`` != OK."""
    return bool(int(msg.monitor_status) != rr.CollisionRiskArray.MONITOR_OK)


def risk_cells_to_markers(
    cells: Iterable[RiskCell], stamp_ns: int, frame_id: str, cell_size_m: tuple[float, float]
) -> MarkerArray:
    """/risk_markers: a DELETEALL, then one CUBE_LIST per (vehicle, step) (ns ``sfrs/<id>``,
    marker id = step k, drawn 0.25 k m high) with one cube per SFRS cell above the marker
    threshold, orange, alpha 0.2 + probability. One marker per (vehicle, step) instead of one
    per cell: a frame with hundreds of cells costs about a tenth to build and serialise."""
    header = make_header(stamp_ns, frame_id)
    lists: dict[tuple[int, int], Marker] = {}
    for cell in cells:
        marker = lists.get((cell.object_id, cell.step))
        if marker is None:
            marker = Marker(header=header, ns=f"sfrs/{cell.object_id}", id=cell.step,
                            type=Marker.CUBE_LIST, action=Marker.ADD)
            marker.pose.position.z = 0.25 * cell.step
            marker.pose.orientation.w = 1.0
            marker.scale.x, marker.scale.y, marker.scale.z = cell_size_m[0], cell_size_m[1], 0.2
            marker.color.r, marker.color.g, marker.color.b, marker.color.a = 1.0, 0.3, 0.0, 1.0
            lists[(cell.object_id, cell.step)] = marker
        marker.points.append(Point(x=cell.x_m, y=cell.y_m, z=0.0))
        marker.colors.append(ColorRGBA(r=1.0, g=0.3, b=0.0,
                                       a=float(min(1.0, 0.2 + cell.probability))))
    return MarkerArray(markers=[Marker(header=header, action=Marker.DELETEALL),
                                *lists.values()])
