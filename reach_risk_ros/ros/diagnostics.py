"""``/diagnostics`` for the nodes: one DiagnosticStatus per node, published at 1 Hz.

Levels: OK when the node works as designed; WARN when it runs degraded (bad inputs seen in the
last period, fallbacks); ERROR is not used by a running node (startup faults stop the node).
``values`` carry the counters a consumer needs to see why (frames, bad messages, ...).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from reach_risk_ros.ros.qos import qos_for

LEVELS = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN,
          "error": DiagnosticStatus.ERROR}


def diagnostic_array(node: Node, name: str, level: str, message: str,
                     values: Mapping[str, object]) -> DiagnosticArray:
    """One-status DiagnosticArray stamped with the node's clock."""
    status = DiagnosticStatus(
        level=LEVELS[level], name=name, hardware_id="reach_risk_ros", message=message,
        values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = node.get_clock().now().to_msg()
    return msg


class DiagnosticsPublisher:
    """Calls ``report() -> (level, message, values)`` every ``period_s`` and publishes it."""

    def __init__(self, node: Node, name: str,
                 report: Callable[[], tuple[str, str, Mapping[str, object]]],
                 period_s: float = 1.0) -> None:
        self._node = node
        self._name = name
        self._report = report
        self._pub = node.create_publisher(DiagnosticArray, "/diagnostics",
                                          qos_for("/diagnostics"))
        self._timer = node.create_timer(period_s, self.publish)

    def publish(self) -> None:
        """Publish the current report now."""
        level, message, values = self._report()
        self._pub.publish(diagnostic_array(self._node, self._name, level, message, values))
