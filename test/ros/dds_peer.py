"""A separate process on one end of a DDS test: ``dds_peer.py pub|sub KIND [COUNT]``.

``pub`` publishes sample ``KIND`` (tracks, risk or heartbeat) every 50 ms, frame i stamped
i * 40 ms, until killed. ``sub`` prints each received message as one JSON line (the core
value, via the conversions) and exits after COUNT messages.
Not a test module: test_dds_exchange.py and test_planner_example.py run it.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from typing import Any

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from reach_risk_msgs.msg import CollisionRiskArray, ObjectTrackArray

from reach_risk_ros.core.types import Frame, RiskFrame, RiskResult, RiskStatus, Track
from reach_risk_ros.ros import conversions as conv

TOPICS = {
    "tracks": ("/tracks", ObjectTrackArray),
    "risk": ("/collision_risk", CollisionRiskArray),
    # sfrs_node's heartbeat while /tracks is stale (no risks, monitor_status INPUT_STALE)
    "heartbeat": ("/collision_risk", CollisionRiskArray),
}


def sample(kind: str, index: int) -> Any:
    """Deterministic core value number ``index`` of ``kind``."""
    stamp_ns = index * 40_000_000
    if kind == "tracks":
        ego = Track(id=1, x=100.0 + index, y=0.0, vx=30.0, vy=0.0, lane_id=3)
        others = tuple(Track(id=10 + k, x=115.0 + k, y=3.75, vx=25.0, vy=0.5 * k, ax=-0.5,
                             ay=0.1, length=4.0, width=2.0, lane_id=2) for k in range(3))
        return Frame(stamp_ns=stamp_ns, frame_id="road", ego=ego, objects=others)
    if kind == "risk":
        risks = (
            RiskResult(10, 0.0, (), False, RiskStatus.SAFE_BY_BRS, "psrs-5beta", (), 0.4),
            RiskResult(11, 0.125, (0.0, 0.025, 0.05, 0.05, 0.0), True, RiskStatus.ESTIMATED,
                       "psrs-5beta", (0.2,) * 5, -0.3),
        )
        return RiskFrame(stamp_ns=stamp_ns, frame_id="road", risks=risks)
    if kind == "heartbeat":
        return stamp_ns
    raise ValueError(f"unknown kind {kind!r}")


def as_json(value: Any) -> str:
    """Stable JSON of a core value (dataclass)."""
    return json.dumps(dataclasses.asdict(value), sort_keys=True)


def main(argv: list[str]) -> int:
    mode, kind = argv[1], argv[2]
    topic, msg_type = TOPICS[kind]
    to_msg = {"tracks": conv.frame_to_msg, "risk": conv.risk_frame_to_msg,
              "heartbeat": lambda stamp: conv.heartbeat_msg(stamp, "road", False, 0.75)}[kind]
    from_msg = {"tracks": conv.frame_from_msg, "risk": conv.risk_frame_from_msg,
                "heartbeat": conv.risk_frame_from_msg}[kind]
    qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    rclpy.init(args=argv)
    node = Node(f"dds_peer_{mode}_{kind}")
    try:
        if mode == "pub":
            publisher = node.create_publisher(msg_type, topic, qos)
            counter = iter(range(10**9))
            node.create_timer(0.05, lambda: publisher.publish(to_msg(sample(kind, next(counter)))))
            rclpy.spin(node)
        elif mode == "sub":
            wanted = int(argv[3])
            received: list[str] = []

            def on_message(msg: Any) -> None:
                received.append(as_json(from_msg(msg)))
                print(received[-1], flush=True)

            node.create_subscription(msg_type, topic, on_message, qos)
            while len(received) < wanted:
                rclpy.spin_once(node, timeout_sec=0.1)
        else:
            raise ValueError(f"unknown mode {mode!r}")
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
