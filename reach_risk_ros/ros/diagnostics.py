"""``/diagnostics`` for the nodes: the node's own status at 1 Hz, plus one status per input.

Node status (named ``<node>: <what>``): OK when the node works as designed; WARN when it runs
degraded (bad inputs seen in the last period, fallbacks, a late or missing secondary input);
ERROR while its required input (``/tracks``) is stale or has never come: the node then has
nothing to say, and "nothing said" must not read as "no risk". Startup faults stop the node.
``values`` carry the counters a consumer needs to see why (frames, bad messages, ...).

Input statuses (named ``<node>: input <topic>``, one per input, same array): last age, rate,
message count and thresholds; OK, WARN while late, STALE (the ROS convention for "the data
this status is about is out of date") once nothing has come for ``input_stale_after_s`` or
nothing ever came. Optional inputs (``/ego_plan``) stay OK and say their age in the message.
The thresholds are evaluated every ``CHECK_PERIOD_S`` (0.1 s); a change of any input's state is
published at once, so a stop of ``/tracks`` is on ``/diagnostics`` within
``input_stale_after_s`` + 0.1 s, not only at the next 1 s tick. Ages are wall-clock ages at
arrival (``reach_risk_ros.ros.input_watch``), and the timers run on the steady clock, also
under ``use_sim_time`` (a node timer would stop with /clock, i.e. exactly when a replay stops).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node

from reach_risk_ros.core.errors import ReachRiskError
from reach_risk_ros.ros.input_watch import (
    CHECK_PERIOD_S,
    STALE_AFTER_S,
    WARN_AFTER_S,
    InputLimits,
    InputState,
    InputWatch,
    Role,
    describe,
)
from reach_risk_ros.ros.qos import create_output_publisher

LEVELS = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN,
          "error": DiagnosticStatus.ERROR, "stale": DiagnosticStatus.STALE}
_ORDER = ("ok", "warn", "error")

Report = tuple[str, str, Mapping[str, object]]


def steady_clock() -> Clock:
    """A clock for timers that must run while /clock stands still (use_sim_time)."""
    return Clock(clock_type=ClockType.STEADY_TIME)


def diagnostic_array(node: Node, name: str, level: str, message: str,
                     values: Mapping[str, object], *,
                     extra: Sequence[DiagnosticStatus] = ()) -> DiagnosticArray:
    """DiagnosticArray with the node's status first (then ``extra``), node-clock stamp."""
    status = DiagnosticStatus(
        level=LEVELS[level], name=name, hardware_id="reach_risk_ros", message=message,
        values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    msg = DiagnosticArray(status=[status, *extra])
    msg.header.stamp = node.get_clock().now().to_msg()
    return msg


def input_level(watch: InputWatch, state: InputState) -> str:
    """Level of an input's own status."""
    if watch.role is Role.OPTIONAL or state is InputState.OK:
        return "ok"
    if state is InputState.LATE:
        return "warn"
    return "stale"


def input_status(node_name: str, watch: InputWatch, state: InputState) -> DiagnosticStatus:
    """``<node>: input <topic>``: level, a one-line message, last age, rate, thresholds."""
    age = watch.age_s()
    values: dict[str, object] = {
        "topic": watch.topic, "role": watch.role.value, "state": state.value,
        "last_age_s": "never" if math.isinf(age) else f"{age:.3f}",
        "rate_hz": f"{watch.rate_hz():.2f}", "messages": watch.messages,
        "warn_after_s": watch.limits.warn_after_s, "stale_after_s": watch.limits.stale_after_s}
    if watch.details is not None:
        values.update(watch.details())
    return DiagnosticStatus(
        level=LEVELS[input_level(watch, state)], name=f"{node_name}: input {watch.topic}",
        hardware_id="reach_risk_ros", message=describe(watch, state),
        values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])


def with_inputs(level: str, message: str, watches: Sequence[InputWatch],
                states: Sequence[InputState]) -> tuple[str, str]:
    """The node's level and message raised by its inputs: ERROR while a required input is
    stale or never came (the reason first), WARN while it is late or a secondary/once input
    is missing."""
    reasons: list[str] = []
    worst = level if level in _ORDER else "ok"
    for watch, state in zip(watches, states, strict=True):
        if state is InputState.OK or watch.role is Role.OPTIONAL:
            continue
        if watch.role is Role.REQUIRED and state is not InputState.LATE:
            raised = "error"
            what = ("no message yet" if state is InputState.NO_INPUT_YET
                    else f"no message for {watch.age_s():.2f} s")
            reasons.insert(0, f"input {watch.topic} stale: {what}; risk unknown, not zero")
        else:
            raised = "warn"
            reasons.append(describe(watch, state))
        if _ORDER.index(raised) > _ORDER.index(worst):
            worst = raised
    if not reasons:
        return level, message
    rest = [] if message == "ok" else [message]
    return worst, "; ".join(reasons + rest)


def declare_input_limits(node: Node) -> InputLimits:
    """The read-only staleness thresholds every node declares (same defaults everywhere)."""
    seconds = [FloatingPointRange(from_value=0.01, to_value=60.0)]
    warn = node.declare_parameter(
        "input_warn_after_s", WARN_AFTER_S, ParameterDescriptor(
            description="an input older than this is late: its /diagnostics status WARN "
            "(wall clock at arrival, also under use_sim_time) [s]",
            floating_point_range=seconds, read_only=True)).value
    stale = node.declare_parameter(
        "input_stale_after_s", STALE_AFTER_S, ParameterDescriptor(
            description="an input older than this is stale: STALE, and ERROR for /tracks "
            "(sfrs_node: /collision_risk heartbeats) [s]",
            floating_point_range=seconds, read_only=True)).value
    try:
        return InputLimits(float(warn), float(stale))
    except ValueError as err:
        raise ReachRiskError(f"input_warn_after_s / input_stale_after_s: {err}") from err


class DiagnosticsPublisher:
    """Calls ``report() -> (level, message, values)`` every ``period_s`` and publishes it with
    one status per watched input; between ticks, ``check()`` (every ``check_period_s``; None:
    the node calls it) republishes at once when an input's state changed, reusing the last
    report (``report`` may reset per-period counters: it is called once per period only)."""

    def __init__(self, node: Node, name: str, report: Callable[[], Report],
                 period_s: float = 1.0, *, inputs: Sequence[InputWatch] = (),
                 check_period_s: float | None = CHECK_PERIOD_S) -> None:
        self._node = node
        self._name = name
        self._report = report
        self.inputs = tuple(inputs)
        self._last_report: Report | None = None
        self._published_states: tuple[InputState, ...] | None = None
        self._pub = create_output_publisher(node, DiagnosticArray, "/diagnostics",
                                            "/diagnostics", watch_subscribers=False)
        # steady clock: under use_sim_time a node timer runs on /clock and stops with it,
        # exactly when the inputs stop
        self._timer = node.create_timer(period_s, self.publish, clock=steady_clock())
        self._check_timer = (node.create_timer(check_period_s, self.check, clock=steady_clock())
                             if self.inputs and check_period_s else None)

    def states(self) -> tuple[InputState, ...]:
        """Each watched input's state now."""
        return tuple(w.state() for w in self.inputs)

    def publish(self) -> None:
        """Publish a fresh report now (the periodic tick)."""
        self._last_report = self._report()
        self._send(self._last_report)

    def check(self) -> None:
        """Publish now if any input changed state since the last publication."""
        if self.states() != self._published_states:
            if self._last_report is None:
                self.publish()
            else:
                self._send(self._last_report)

    def _send(self, report: Report) -> None:
        states = self.states()
        level, message, values = report
        level, message = with_inputs(level, message, self.inputs, states)
        extra = [input_status(self._node.get_name(), w, s)
                 for w, s in zip(self.inputs, states, strict=True)]
        self._pub.publish(diagnostic_array(self._node, self._name, level, message, values,
                                           extra=extra))
        self._log_changes(states)
        self._published_states = states

    def _log_changes(self, states: tuple[InputState, ...]) -> None:
        """One log line when a required or secondary input stops or comes back."""
        if self._published_states is None:
            return
        for watch, old, new in zip(self.inputs, self._published_states, states, strict=True):
            if watch.role not in (Role.REQUIRED, Role.SECONDARY) or old is new:
                continue
            if new is InputState.STALE:
                self._node.get_logger().warning(
                    f"{watch.topic} stopped: no message for {watch.age_s():.2f} s "
                    f"(> {watch.limits.stale_after_s} s); /diagnostics "
                    f"{'ERROR' if watch.role is Role.REQUIRED else 'WARN'}")
            elif old is InputState.STALE and new is InputState.OK:
                self._node.get_logger().info(f"{watch.topic} is back")


class PeriodCounts:
    """Counts in the last period from running totals: ``advance(totals)`` returns each
    total's growth since the previous call (the first call: since 0)."""

    def __init__(self, size: int) -> None:
        self._previous = (0,) * size

    def advance(self, totals: tuple[int, ...]) -> tuple[int, ...]:
        """Growth of each total since the previous call; remembers ``totals``."""
        growth = tuple(t - p for t, p in zip(totals, self._previous, strict=True))
        self._previous = tuple(totals)
        return growth
