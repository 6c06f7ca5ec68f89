"""``/diagnostics`` of ``reach-risk run``: one status per supervised node (restarts, last exit).

The nodes report their own health; only the launcher sees a node die and come back. Each
status is named ``reach-risk run: <node>`` (hardware_id ``reach_risk_ros``):

- OK: running, no exit within the restart window;
- WARN: running, but restarted within the window (``restarts_in_window`` of ``max_restarts``
  used: the next exits may exhaust the policy);
- ERROR: down: exited and waiting for its restart (``restart_in_s``), or ``failed`` (exited
  once more than the policy allows: the launcher then stops every node and exits 1);
- a node the launcher stopped (shutdown) is reported once more as STALE ("stopped").

Values: ``state``, ``pid``, ``restarts`` (over the run), ``restarts_in_window``,
``max_restarts``, ``last_exit`` (``code -9 (SIGKILL)``, ``code 1``, ``never``),
``last_exit_age_s``, ``restart_in_s``. Published every ``period_s`` (1 s) and at once when a
node's state, pid or restart count changes. The stamp is the wall clock (the launcher has no
/clock subscription; a supervisor compares it with its own wall clock).

The publisher runs in its own rclpy context without rclpy's signal handlers, so that the
launcher's own SIGINT/SIGTERM/SIGHUP handling (forward, wait, SIGKILL) stays in charge.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.context import Context
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from reach_risk_ros.ros.launcher import NodeState
from reach_risk_ros.ros.qos import create_output_publisher

NAME_PREFIX = "reach-risk run: "


def _fmt(value: float | None) -> str:
    return "none" if value is None else f"{value:.2f}"


def node_status(state: NodeState) -> DiagnosticStatus:
    """The DiagnosticStatus of one supervised node (levels: module docstring)."""
    exited = f"exited with {state.last_exit}" if state.last_exit else ""
    if state.state == "running":
        if state.restarts_in_window:
            level = DiagnosticStatus.WARN
            message = (f"running (pid {state.pid}); restarted {state.restarts_in_window} of "
                       f"{state.max_restarts} time(s) in the restart window, last {exited} "
                       f"{_fmt(state.last_exit_age_s)} s ago")
        else:
            level = DiagnosticStatus.OK
            message = f"running (pid {state.pid})"
            if state.restarts:
                message += f"; {state.restarts} restart(s) earlier, last {exited}"
    elif state.state == "restarting":
        level = DiagnosticStatus.ERROR
        message = (f"down: {exited}; restart {state.restarts_in_window}/{state.max_restarts} in "
                   f"{_fmt(state.restart_in_s)} s")
    elif state.state == "failed":
        level = DiagnosticStatus.ERROR
        message = f"failed: {exited}; no restart left, the launcher stops all nodes"
    else:
        level = DiagnosticStatus.STALE
        message = "stopped by the launcher"
    values = {"state": state.state, "pid": state.pid if state.pid is not None else "none",
              "restarts": state.restarts, "restarts_in_window": state.restarts_in_window,
              "max_restarts": state.max_restarts, "last_exit": state.last_exit or "never",
              "last_exit_age_s": _fmt(state.last_exit_age_s),
              "restart_in_s": _fmt(state.restart_in_s)}
    return DiagnosticStatus(level=level, name=NAME_PREFIX + state.name,
                            hardware_id="reach_risk_ros", message=message,
                            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])


class LauncherDiagnostics:
    """Publishes ``NodeState``s on /diagnostics from the launcher's loop (``update``)."""

    def __init__(self, period_s: float = 1.0) -> None:
        self.period_s = period_s
        self._context = Context()
        rclpy.init(context=self._context, signal_handler_options=SignalHandlerOptions.NO)
        self._node = Node("reach_risk_launcher", context=self._context,
                          start_parameter_services=False)
        self._pub = create_output_publisher(self._node, DiagnosticArray, "/diagnostics",
                                            "/diagnostics", watch_subscribers=False)
        self._last_key: tuple[object, ...] | None = None
        self._last_time = 0.0

    def update(self, states: Sequence[NodeState], force: bool = False) -> bool:
        """Publish when a node's state, pid or restart count changed, when ``period_s``
        passed, or ``force``; True when it published."""
        key = tuple((s.name, s.state, s.pid, s.restarts) for s in states)
        now = time.monotonic()
        if not force and key == self._last_key and now - self._last_time < self.period_s:
            return False
        msg = DiagnosticArray(status=[node_status(s) for s in states])
        msg.header.stamp = self._node.get_clock().now().to_msg()
        self._pub.publish(msg)
        self._last_key = key
        self._last_time = now
        return True

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        self._node.destroy_node()
        if self._context.ok():
            rclpy.shutdown(context=self._context)
