"""Feed a rosbag2 (MCAP) bag through the running nodes, with ``/clock``, optionally in lockstep.

Order of publication within one bag time stamp: ``/clock`` first, then ``/road`` (latched),
``/ego_plan``, other inputs, and ``/tracks`` last, so that a node has the plan of a frame when
that frame's tracks arrive. Timing:

- ``rate`` R > 0: bag time runs R times faster than the wall clock (1.0 = as recorded);
- ``lockstep``: each ``/tracks`` frame waits until ``/collision_risk`` with that frame's stamp
  arrives (or ``frame_timeout_s`` passes, or no ``/collision_risk`` publisher is left: then the
  next frame goes), so results do not depend on the machine's speed and the replay runs as fast
  as the pipeline allows. A pipeline that died mid-replay thus costs each remaining frame a
  graph query, not ``frame_timeout_s`` (its frames end up ``dropped``).

Where every frame went (``ReplayResult``, ``reach_risk_ros.offline.accounting``): ``answered``
(its own /collision_risk came), ``skipped`` (not computed by policy, counted in
``frames_skipped`` of the next answer: sfrs_node was behind and computed a newer frame),
``lost`` (never reached sfrs_node, counted in ``frames_lost`` of the next answer) and
``dropped`` (no answer and no later answer accounts for it: sent while no sfrs_node ran, or
not answered by ``drain_s`` after the last frame). ``answered + skipped + lost + dropped ==
frames``. A replay at ``rate`` 1 of a heavy bag has skipped frames on a slow machine; only
``dropped`` ones are silence a planner would have seen.

Recording (``record``): ``/collision_risk``, ``/brs_gate`` and ``/predictions`` are re-encoded by
rosbags and written (as rosbag2 Jazzy writes MCAP bags: ``JazzyWriter``), sorted by (stamp,
topic), with the message's header stamp as the bag time, so that two replays of one bag give
identical recordings when the pipeline is deterministic.
Heartbeats of sfrs_node (``monitor_status`` != MONITOR_OK: no risks, published while /tracks is
stale, e.g. before the first frame or between two replays) answer no frame: they are counted
in ``heartbeats`` and neither matched to a frame nor recorded (their number depends on the
wall clock, which would make two recordings of one bag differ).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import rclpy
import rclpy.utilities
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from reach_risk_msgs.msg import AccelPredictionArray, BrsGateArray, CollisionRiskArray
from rosbags.rosbag2 import Reader, StoragePlugin
from rosgraph_msgs.msg import Clock

from reach_risk_ros.core.errors import ReachRiskError
from reach_risk_ros.core.types import Frame, RiskFrame
from reach_risk_ros.offline.accounting import account_frames
from reach_risk_ros.offline.bagio.msgdefs import build_typestore
from reach_risk_ros.offline.bagio.writer import JazzyWriter
from reach_risk_ros.ros import conversions as conv
from reach_risk_ros.ros.bag_bridge import encode_for_bag, message_class
from reach_risk_ros.ros.qos import qos_for

INPUT_TOPICS = ("/road", "/ego_plan", "/tracks")
RECORD_TOPICS: dict[str, Any] = {
    "/collision_risk": CollisionRiskArray,
    "/brs_gate": BrsGateArray,
    "/predictions": AccelPredictionArray,
}
_TOPIC_ORDER = {"/clock": 0, "/road": 1, "/ego_plan": 2, "/tracks": 9}


class ReplayError(ReachRiskError):
    """The bag cannot be read, or the nodes did not appear in time."""


@dataclass
class ReplayResult:
    """What a replay did and saw: counts plus every input frame and every risk frame."""

    frames: int = 0
    alerts: int = 0
    #: frames whose own /collision_risk arrived
    answered: int = 0
    #: frames not computed by policy (frame_policy latest), reported in frames_skipped
    skipped: int = 0
    #: frames that never reached sfrs_node, reported in frames_lost
    lost: int = 0
    #: frames neither answered nor reported by any later answer (silence)
    dropped: int = 0
    input_frames: list[Frame] = field(default_factory=list)
    risk_frames: list[RiskFrame] = field(default_factory=list)
    recorded_messages: int = 0
    heartbeats: int = 0
    #: lockstep: the longest wait for one frame's answer [s] and the frames that waited over
    #: SLOW_WAIT_S; a DDS sample lost on the way is resent only at its writer's next heartbeat
    #: (Fast DDS: every 3 s), and in lockstep no later sample reveals the gap sooner
    longest_wait_s: float = 0.0
    slow_waits: int = 0


PUBLISHER_CHECK_S = 0.25  # lockstep: how often a waiting frame asks whether sfrs_node is there
SLOW_WAIT_S = 1.0  # lockstep: a frame whose answer took longer is counted in slow_waits


@dataclass(frozen=True)
class ReplayConfig:
    """How to replay (see the module docstring)."""

    rate: float = 1.0
    lockstep: bool = False
    record: Path | None = None
    topics: tuple[str, ...] = INPUT_TOPICS
    wait_for_subscribers: int = 1
    connect_timeout_s: float = 30.0
    frame_timeout_s: float = 5.0
    drain_s: float = 1.0
    settle_s: float = 1.5
    node_name: str = "reach_risk_replay"


def _bag_messages(bag: Path, topics: tuple[str, ...]) -> tuple[list[tuple[int, str, str, bytes]],
                                                              dict[str, str]]:
    """All (timestamp ns, topic, msgtype, raw) of ``topics``, sorted for publication."""
    if not (bag / "metadata.yaml").is_file():
        raise ReplayError(f"{bag}: not a rosbag2 directory (no metadata.yaml); convert highD "
                          "files with `reach-risk convert-highd` or pass a bag directory")
    try:
        with Reader(bag) as reader:
            connections = [c for c in reader.connections if c.topic in topics]
            types = {c.topic: c.msgtype for c in connections}
            rows = [(ts, con.topic, con.msgtype, bytes(raw))
                    for con, ts, raw in reader.messages(connections=connections)]
    except ReplayError:
        raise
    except Exception as err:  # rosbags raises several reader errors
        hint, reason = "", str(err).rstrip(".")
        if "magic" in reason.lower() or "truncated" in reason.lower():
            hint = ("; the MCAP file is truncated or was never closed (a recorder that was "
                    "killed?): `mcap recover` rebuilds the readable part")
        raise ReplayError(f"{bag}: cannot read bag: {reason}{hint}; nothing was published") \
            from err
    if "/tracks" not in types:
        raise ReplayError(f"{bag}: has no /tracks topic (topics: {sorted(types)})")
    rows.sort(key=lambda r: (r[0], _TOPIC_ORDER.get(r[1], 5), r[1]))
    return rows, types


def _group_by_stamp(rows: list[tuple[int, str, str, bytes]]) -> Iterator[
        tuple[int, list[tuple[str, str, bytes]]]]:
    current: list[tuple[str, str, bytes]] = []
    stamp: int | None = None
    for ts, topic, msgtype, raw in rows:
        if stamp is not None and ts != stamp:
            yield stamp, current
            current = []
        stamp = ts
        current.append((topic, msgtype, raw))
    if stamp is not None:
        yield stamp, current


def replay_bag(bag: Path, options: ReplayConfig = ReplayConfig(),
               on_frame: Callable[[int, int], None] | None = None) -> ReplayResult:
    """Publish ``bag`` to the running nodes; returns what was published and received.

    ``on_frame(index, total)`` is called after each /tracks frame (progress bars).
    """
    if options.rate <= 0 and not options.lockstep:
        raise ReplayError(f"--rate must be > 0 (got {options.rate})")
    rows, types = _bag_messages(Path(bag), options.topics)
    total_frames = sum(1 for r in rows if r[1] == "/tracks")
    typestore = build_typestore() if options.record else None

    context = Context()
    rclpy.init(context=context)
    node = Node(options.node_name, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    result = ReplayResult()
    recorded: list[tuple[int, str, str, bytes]] = []
    risk_stamps: set[int] = set()
    reported: dict[int, tuple[int, int]] = {}  # answer stamp -> (frames_skipped, frames_lost)

    def on_risk(msg: CollisionRiskArray) -> None:
        if conv.is_heartbeat(msg):
            result.heartbeats += 1
            return
        frame = conv.risk_frame_from_msg(msg)
        risk_stamps.add(frame.stamp_ns)
        reported[frame.stamp_ns] = (int(msg.frames_skipped), int(msg.frames_lost))
        result.risk_frames.append(frame)
        result.alerts += int(frame.alert)
        if typestore is not None:
            msgtype, data = encode_for_bag(msg, typestore)
            recorded.append((frame.stamp_ns, "/collision_risk", msgtype, data))

    def recorder(topic: str) -> Callable[[Any], None]:
        def record(msg: Any) -> None:
            if typestore is None:
                return
            msgtype, data = encode_for_bag(msg, typestore)
            recorded.append((conv.stamp_to_ns(msg.header.stamp), topic, msgtype, data))
        return record

    try:
        node.create_subscription(CollisionRiskArray, "/collision_risk", on_risk,
                                 qos_for("/collision_risk"))
        if options.record:
            for topic, msg_type in RECORD_TOPICS.items():
                if topic != "/collision_risk":
                    node.create_subscription(msg_type, topic, recorder(topic), qos_for(topic))
        publishers = {topic: node.create_publisher(message_class(t), topic, qos_for(topic))
                      for topic, t in types.items()}
        clock_pub = node.create_publisher(Clock, "/clock", qos_for("/clock"))
        _wait_for_nodes(node, executor, publishers["/tracks"], options)

        wall_start = time.monotonic()
        first_stamp: int | None = None
        for stamp, messages in _group_by_stamp(rows):
            first_stamp = stamp if first_stamp is None else first_stamp
            if not options.lockstep:
                due = wall_start + (stamp - first_stamp) / 1e9 / options.rate
                while (left := due - time.monotonic()) > 0:
                    executor.spin_once(timeout_sec=min(left, 0.05))
            clock_pub.publish(Clock(clock=conv.ns_to_stamp(stamp)))
            for topic, msgtype, raw in messages:
                publishers[topic].publish(raw)
                if topic == "/tracks":
                    frame = conv.frame_from_msg(deserialize_message(raw, message_class(msgtype)))
                    result.input_frames.append(frame)
                    result.frames += 1
                    if options.lockstep:
                        sent = time.monotonic()
                        _wait_for_stamp(node, executor, risk_stamps, frame.stamp_ns, options)
                        waited = time.monotonic() - sent
                        result.longest_wait_s = max(result.longest_wait_s, waited)
                        result.slow_waits += waited > SLOW_WAIT_S
                    if on_frame is not None:
                        on_frame(result.frames, total_frames)
            executor.spin_once(timeout_sec=0)
        stamps = [f.stamp_ns for f in result.input_frames]
        if not options.lockstep:
            _drain(executor, stamps, risk_stamps, reported, options)
        account = account_frames(stamps, risk_stamps, reported)
        result.answered, result.skipped = account.answered, account.skipped
        result.lost, result.dropped = account.lost, account.dropped
        if options.record:
            _write_recording(options.record, recorded, typestore)
            result.recorded_messages = len(recorded)
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.utilities.try_shutdown(context=context)
    return result


def _wait_for_nodes(node: Node, executor: SingleThreadedExecutor, tracks_pub: Any,
                    options: ReplayConfig) -> None:
    deadline = time.monotonic() + options.connect_timeout_s
    # With the whole pipeline (3 subscribers on /tracks), its internal topics must be up too,
    # or the first frames would be processed before the nodes see each other.
    internal = ("/brs_gate", "/predictions") if options.wait_for_subscribers >= 3 else ()
    while time.monotonic() < deadline:
        enough_subscribers = tracks_pub.get_subscription_count() >= options.wait_for_subscribers
        risk_ready = (not options.lockstep) or node.count_publishers("/collision_risk") >= 1
        internal_ready = all(node.count_publishers(t) >= 1 and node.count_subscribers(t) >= 1
                             for t in internal)
        if enough_subscribers and risk_ready and internal_ready:
            # Discovery is symmetric but not simultaneous: give the readers time to match.
            end = time.monotonic() + options.settle_s
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)
            return
        executor.spin_once(timeout_sec=0.1)
    raise ReplayError(
        f"nodes not found within {options.connect_timeout_s:.0f} s: /tracks has "
        f"{tracks_pub.get_subscription_count()} subscribers (want "
        f"{options.wait_for_subscribers}), /collision_risk has "
        f"{node.count_publishers('/collision_risk')} publishers; start them with "
        "`reach-risk run` (same ROS_DOMAIN_ID)"
    )


def _wait_for_stamp(node: Node, executor: SingleThreadedExecutor, risk_stamps: set[int],
                    stamp_ns: int, options: ReplayConfig) -> None:
    """Spin until ``stamp_ns`` is answered, ``frame_timeout_s`` passed or no node publishes
    /collision_risk any more (checked every PUBLISHER_CHECK_S); the final account says what
    became of an unanswered frame."""
    now = time.monotonic()
    deadline, next_check = now + options.frame_timeout_s, now + PUBLISHER_CHECK_S
    while stamp_ns not in risk_stamps:
        now = time.monotonic()
        if now > deadline:
            return
        if now > next_check:
            if node.count_publishers("/collision_risk") == 0:
                return  # sfrs_node is gone: nobody will answer this frame
            next_check = now + PUBLISHER_CHECK_S
        executor.spin_once(timeout_sec=0.01)


def _drain(executor: SingleThreadedExecutor, stamps: list[int], risk_stamps: set[int],
           reported: dict[int, tuple[int, int]], options: ReplayConfig) -> None:
    """Spin until every frame is answered or accounted for, at most ``drain_s``."""
    deadline = time.monotonic() + options.drain_s
    while time.monotonic() < deadline:
        if account_frames(stamps, risk_stamps, reported).dropped == 0:
            return
        executor.spin_once(timeout_sec=0.02)


def _write_recording(path: Path, recorded: list[tuple[int, str, str, bytes]],
                     typestore: Any) -> None:
    if path.exists():
        raise ReplayError(f"{path}: exists; rosbag2 bags are written to a new directory")
    order = {topic: i for i, topic in enumerate(RECORD_TOPICS)}
    recorded.sort(key=lambda r: (r[0], order[r[1]], r[3]))
    writer = JazzyWriter(path, version=9, storage_plugin=StoragePlugin.MCAP)
    with writer:
        connections = {}
        for topic in RECORD_TOPICS:
            msgtype = next((r[2] for r in recorded if r[1] == topic), None)
            if msgtype is not None:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=typestore)
        for stamp, topic, _, data in recorded:
            writer.write(connections[topic], stamp, data)
