"""Test peer for the replay tool: answers every /tracks frame with a /collision_risk.

The answer carries the frame's stamp and one risk per object whose probability is a fixed
function of the object's position, so that the replay's lockstep, /clock and recording can be
checked exactly. Not a test module (test_replay.py runs it as a separate process). It also
counts the /clock messages it saw and reports them in the ``detail`` field.

``RISK_ECHO_PLAN`` (environment, optional): one letter per /tracks frame in arrival order, to
act as a busy or restarted sfrs_node: ``a`` answer, ``s`` skip (counted in ``frames_skipped``
of the next answer), ``l`` lose (counted in ``frames_lost`` of the next answer), ``d`` drop
(no answer, counted nowhere). Frames past the plan are answered.

``RISK_ECHO_EXIT_AFTER`` (environment, optional): after answering that many frames the peer
leaves as a crashed sfrs_node does under ``run_node`` (node destroyed, context shut down, exit
1), so that a lockstep replay must notice that nobody answers any more.
"""

from __future__ import annotations

import os
import sys

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from reach_risk_msgs.msg import CollisionRisk, CollisionRiskArray, ObjectTrackArray
from rosgraph_msgs.msg import Clock

from reach_risk_ros.ros.qos import qos_for


def main() -> int:
    rclpy.init(args=sys.argv)
    node = Node("risk_echo")
    publisher = node.create_publisher(CollisionRiskArray, "/collision_risk",
                                      qos_for("/collision_risk"))
    clocks: list[int] = []
    plan = os.environ.get("RISK_ECHO_PLAN", "")
    seen = [0]
    pending = {"s": 0, "l": 0}
    exit_after = int(os.environ.get("RISK_ECHO_EXIT_AFTER", "0")) or None
    answered = [0]

    def on_clock(msg: Clock) -> None:
        clocks.append(msg.clock.sec * 1_000_000_000 + msg.clock.nanosec)

    def on_tracks(msg: ObjectTrackArray) -> None:
        action = plan[seen[0]] if seen[0] < len(plan) else "a"
        seen[0] += 1
        if action in pending:
            pending[action] += 1
        if action != "a":
            return
        out = CollisionRiskArray(header=msg.header, frames_skipped=pending["s"],
                                 frames_lost=pending["l"])
        pending.update(s=0, l=0)
        for obj in msg.objects:
            probability = min(1.0, abs(obj.x - msg.ego.x) / 100.0)
            stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            clock_ok = bool(clocks) and clocks[-1] == stamp_ns
            out.risks.append(CollisionRisk(object_id=obj.id, collision_probability=probability,
                                           alert=probability >= 0.05, status=1, method="echo",
                                           detail=f"clock_ok={clock_ok}"))
        out.alert = any(r.alert for r in out.risks)
        out.max_collision_probability = max((r.collision_probability for r in out.risks),
                                            default=0.0)
        publisher.publish(out)
        answered[0] += 1
        if answered[0] == exit_after:
            # the last answer reaches the replay before the peer leaves (without this wait
            # the replay of one CI run counted 4 answers of 5: the reliable sample died with
            # the process before it was delivered)
            publisher.wait_for_all_acked(Duration(seconds=5))
            raise SystemExit(1)

    node.create_subscription(Clock, "/clock", on_clock, qos_for("/clock"))
    node.create_subscription(ObjectTrackArray, "/tracks", on_tracks, qos_for("/tracks"))
    code = 0
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as stop:  # RISK_ECHO_EXIT_AFTER
        code = int(stop.code or 0)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
