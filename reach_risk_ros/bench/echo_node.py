"""Transport-only baseline for ``bench pipeline``: answers /tracks with an empty risk array.

It does what the real pipeline's last hop does minus the numerics (subscribe, deserialise,
build and publish a CollisionRiskArray with the input's stamp), so its latency is the floor
that DDS and rclpy impose on this machine.
"""

from __future__ import annotations

import gc
import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from reach_risk_msgs.msg import CollisionRiskArray, ObjectTrackArray

from reach_risk_ros.ros.qos import qos_for


def main(args: list[str] | None = None) -> int:
    """Spin the echo until interrupted."""
    rclpy.init(args=args)
    node = Node("bench_echo")
    publisher = node.create_publisher(CollisionRiskArray, "/collision_risk",
                                      qos_for("/collision_risk"))
    node.create_subscription(
        ObjectTrackArray, "/tracks",
        lambda msg: publisher.publish(CollisionRiskArray(header=msg.header)), qos_for("/tracks"))
    gc.collect()
    gc.freeze()  # as run_node does for the real nodes
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
