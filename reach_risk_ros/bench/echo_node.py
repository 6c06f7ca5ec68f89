"""Transport-only baseline for ``bench pipeline``: answers /tracks with an empty risk array.

It does what the real pipeline's last hop does minus the numerics (subscribe, deserialise,
build and publish a CollisionRiskArray with the input's stamp), so its latency is the floor
that DDS and rclpy impose on this machine.
"""

from __future__ import annotations

import sys

from rclpy.node import Node
from reach_risk_msgs.msg import CollisionRiskArray, ObjectTrackArray

from reach_risk_ros.ros.node_main import run_node
from reach_risk_ros.ros.qos import qos_for


def _echo() -> Node:
    """The node: /tracks in, an empty /collision_risk with the same header out."""
    node = Node("bench_echo")
    publisher = node.create_publisher(CollisionRiskArray, "/collision_risk",
                                      qos_for("/collision_risk"))

    def echo(msg: ObjectTrackArray) -> None:
        publisher.publish(CollisionRiskArray(header=msg.header))

    node.create_subscription(ObjectTrackArray, "/tracks", echo, qos_for("/tracks"))
    return node


def main(args: list[str] | None = None) -> int:
    """Spin the echo until interrupted (``run_node``, as the real nodes: gc frozen after start,
    clean shutdown on SIGINT)."""
    return run_node("bench_echo", _echo, args)


if __name__ == "__main__":
    sys.exit(main(sys.argv))
