"""The nodes' writable parameter: ``warn_throttle_s`` (issue 15, item 6).

Every other parameter of the nodes is read-only (rclpy refuses a set with "Trying to set a
read-only parameter: NAME."): topics, models, tables, thresholds and the SFRS settings are
read once at start, and changing them on a running node would change what the numbers mean
mid-stream. ``warn_throttle_s`` only spaces out repeated log lines, so it may change at any
time and takes effect at once (a post-set callback; the next throttled line uses it).

The throttling is done here, not by rclpy's ``throttle_duration_sec``: rclpy fixes a call
site's filter parameters at its first call and raises ValueError ("Logging filter parameters
cannot be changed between calls") when they change, so a changed ``warn_throttle_s`` passed to
rclpy would crash the node at its next warning.
"""

from __future__ import annotations

import time

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

WARN_THROTTLE_S = 5.0


class WarnThrottle:
    """Declares ``warn_throttle_s`` (writable, 0..3600 s), keeps ``seconds`` current and logs
    throttled warnings: ``warn(key, message)`` logs unless the same ``key`` was logged less
    than ``seconds`` ago (then it is counted and the next line says how many were held back)."""

    def __init__(self, node: Node, default: float = WARN_THROTTLE_S) -> None:
        self._node = node
        self._last: dict[str, float] = {}
        self._held: dict[str, int] = {}
        self.seconds = float(node.declare_parameter(
            "warn_throttle_s", default, ParameterDescriptor(
                description="minimum seconds between two repeated warnings (writable: takes "
                "effect at once)",
                floating_point_range=[FloatingPointRange(from_value=0.0, to_value=3600.0)],
            )).value)
        node.add_post_set_parameters_callback(self._on_set)

    def warn(self, key: str, message: str) -> bool:
        """Log ``message`` as a warning unless ``key`` was logged within ``seconds``; True if
        it was logged."""
        now = time.monotonic()
        last = self._last.get(key)
        if last is not None and now - last < self.seconds:
            self._held[key] = self._held.get(key, 0) + 1
            return False
        held = self._held.pop(key, 0)
        self._last[key] = now
        suffix = f" ({held} similar held back in {now - last:.1f} s)" if held and last else ""
        self._node.get_logger().warning(message + suffix)
        return True

    def _on_set(self, parameters: list[Parameter]) -> None:
        for parameter in parameters:
            if parameter.name == "warn_throttle_s":
                old, self.seconds = self.seconds, float(parameter.value)
                self._node.get_logger().info(
                    f"warn_throttle_s: {old:g} -> {self.seconds:g} s")
