"""SFRS node: /tracks, /predictions, /brs_gate, /ego_plan -> /collision_risk and friends.

Per /tracks frame it publishes one CollisionRisk per object, in input order, with the input's
header stamp (``reach_risk_ros.core.sfrs.monitor.RiskMonitor`` decides SAFE_BY_BRS / ESTIMATED /
DEGRADED / INVALID_INPUT / OUT_OF_GRID and computes the SFRS; this node only converts and
publishes). A frame waits for the /predictions and /brs_gate of its own stamp, at most
``input_wait_s`` of wall-clock time (or until the next /tracks frame), then runs with what came.
The wait is checked by a timer on the node's clock: with ``use_sim_time`` it ticks only as
/clock advances, so in a lockstep replay (whose /clock stands still while a frame waits) a
frame waits for its own inputs, however slow they are, and results do not depend on the
machine's speed; at a replay rate, as live, the wait ends after ``input_wait_s``.

Threads: the executor's callbacks hand each input to an
:class:`~reach_risk_ros.core.sfrs.inbox.Inbox` (/tracks converted and checked first, so that
only a usable frame dates it); one worker thread takes everything that came since its last
take, converts the rest and feeds it to the monitor, in arrival order. When behind
(``frame_policy`` latest, the default) the monitor then computes only the newest due frame; the
older ones are skipped and counted in ``frames_skipped`` of the next /collision_risk. ``all``
computes every frame in order (the inbox holds 50 inputs per topic; beyond, the oldest are
dropped, and dropped /tracks frames count as lost). Frames lost before the node are counted
from gaps in the /tracks publisher's DDS sequence numbers
(``MessageInfo.publication_sequence_number``) while a single publisher is matched, and
reported in ``frames_lost``. An unexpected error in
the worker is logged with its traceback and stops the node with exit code 1 (the launcher
restarts it), never a silent stop.

What both threads touch: the ``Inbox``, the ``PendingSince`` of the input wait and the
``InputWatch`` of each input are locked (each read-and-write one step; unlocked, two of them
crashed or miscounted); every ``SfrsCounters`` field has one writer thread; the rest are
single attribute stores (atomic under the GIL) or thread-safe rclpy calls (publish, logging).
The worker builds its own propagators (per thread) before its first frame.

Publishes:
  /collision_risk (CollisionRiskArray), /collision_alert (std_msgs/Bool, any alert),
  /risk_markers (visualization_msgs/MarkerArray: the SFRS position cells above
  ``marker_min_probability``: a DELETEALL, then one CUBE_LIST per vehicle and step, namespace
  ``sfrs/<object id>``, id and height = step, per-cube alpha ~ probability; built only while
  someone subscribes), /diagnostics (1 Hz, counts per status, the
  compute time, skipped and lost frames and bad input messages: totals and in the last period;
  WARN while the last frame had a degraded status or something was skipped or lost in the last
  period, see ``reach_risk_ros.ros.sfrs_report``; ERROR while /tracks is stale; one status per
  input with its last age and rate, ``reach_risk_ros.ros.diagnostics``).

"No data" is never "no risk" (issue 15): every ``input_check`` (0.1 s) the node compares the
wall-clock age of the newest usable /tracks with ``input_stale_after_s``; beyond it (or before
the first /tracks) /diagnostics goes ERROR at once and, while no /collision_risk was published
for ``heartbeat_period_s``, a heartbeat /collision_risk is published (no risks,
``monitor_status`` MONITOR_INPUT_STALE or MONITOR_NO_INPUT_YET, ``tracks_age_s``, node-clock
stamp). Frames are computed on the worker thread, so the executor receives (and dates) /tracks
while a frame is computed: a long computation delays neither the input nor the check. Every
computed frame carries MONITOR_OK (and
``tracks_age_s`` 0, so replays stay bit-identical).

Parameters: :data:`PARAMETERS` (config/sfrs.yaml, section sfrs_node; each with its
description, range and choices), all read-only but ``warn_throttle_s``; the effective SFRS
settings read from ``config_file``, declared read-only under their YAML names
(``grid.x_m.step``, ``betas.psrs-5beta``, ..., ``reach_risk_ros.ros.sfrs_parameters``); the
staleness limits (``input_warn_after_s``, ``input_stale_after_s``); the input QoS overrides
``qos_overrides.<topic>.subscription.reliability|history|depth`` (``reach_risk_ros.ros.qos``).
expected_frame_id (default road): /tracks in another frame -> its vehicles INVALID_INPUT, an
/ego_plan in another frame -> not used; each counted on /diagnostics (``tracks_wrong_frame_id``
/ ``ego_plan_wrong_frame_id``), WARN for that period, and logged, throttled.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from typing import Any

import torch
from nav_msgs.msg import Path
from rclpy.node import Node
from reach_risk_msgs.msg import (
    AccelPredictionArray,
    BrsGateArray,
    CollisionRiskArray,
    ObjectTrackArray,
)
from std_msgs.msg import Bool
from visualization_msgs.msg import MarkerArray

from reach_risk_ros.core.errors import ReachRiskError
from reach_risk_ros.core.sfrs.config import METHODS, load_sfrs_config
from reach_risk_ros.core.sfrs.inbox import Batch, Inbox, Item, PendingSince, own_item
from reach_risk_ros.core.sfrs.monitor import (
    FRAME_POLICIES,
    PREDICTION_WAITS,
    MonitorConfig,
    MonitorOutput,
    RiskMonitor,
    SequenceGaps,
)
from reach_risk_ros.core.sfrs.synchronizer import check_answerable
from reach_risk_ros.ros.conversions import (
    ego_plan_from_msg,
    frame_from_msg,
    gate_frame_from_msg,
    heartbeat_msg,
    prediction_frame_from_cdr,
    risk_cells_to_markers,
    risk_frame_to_msg,
)
from reach_risk_ros.ros.diagnostics import (
    DiagnosticsPublisher,
    declare_input_limits,
    steady_clock,
)
from reach_risk_ros.ros.input_watch import CHECK_PERIOD_S, InputState, InputWatch, Role
from reach_risk_ros.ros.node_main import run_node
from reach_risk_ros.ros.parameters import (
    DEVICE,
    EXPECTED_FRAME_ID,
    Param,
    config_from,
    declare_table,
    topic_params,
)
from reach_risk_ros.ros.qos import STREAM_DEPTH, create_output_publisher, watched_input
from reach_risk_ros.ros.sfrs_parameters import declare_settings
from reach_risk_ros.ros.sfrs_report import DEGRADED, SfrsCounters, SfrsReport
from reach_risk_ros.ros.worker import InboxWorker
from reach_risk_ros.ros.writable import WarnThrottle

_INPUTS = ("tracks", "predictions", "brs_gate", "ego_plan")
#: how much each input matters to the node's /diagnostics level (input_watch.Role)
_ROLES = {"tracks": Role.REQUIRED, "predictions": Role.SECONDARY, "brs_gate": Role.SECONDARY,
          "ego_plan": Role.OPTIONAL}
_TYPES = {"tracks": ObjectTrackArray, "predictions": AccelPredictionArray,
          "brs_gate": BrsGateArray, "ego_plan": Path}
#: /predictions arrives as CDR bytes (raw subscription) read by ros/prediction_cdr.py: rclpy's
#: message objects and the conversion cost 2.3 ms per 30-vehicle frame, this 0.6 (issue 14)
_RAW = {"predictions"}
_FROM_MSG = {"tracks": frame_from_msg, "predictions": prediction_frame_from_cdr,
             "brs_gate": gate_frame_from_msg, "ego_plan": ego_plan_from_msg}
HEARTBEAT_PERIOD_S = 0.2
#: GIL switch interval of the node's process [s] (CPython's default is 0.005)
SWITCH_INTERVAL_S = 0.0005
_UNIT = (0.0, 1.0)
_SECONDS = (0.0, 60.0)

#: The node's parameters (config/sfrs.yaml, section sfrs_node). Names of MonitorConfig fields
#: build it (``config_from``).
PARAMETERS = (
    Param("method", "psrs-5beta", "SFRS method", choices=METHODS),
    Param("alert_threshold", 0.05, "alert = P_col >= threshold", range=_UNIT),
    Param("prediction_max_age_s", 0.6, "older prediction -> HSRS fallback (DEGRADED) [s]",
          range=_SECONDS),
    Param("plan_max_age_s", 1.0, "older /ego_plan -> constant-velocity ego [s]",
          range=_SECONDS),
    Param("marker_min_probability", 0.01, "marker cells above this probability", range=_UNIT),
    Param("wait_for_inputs", True, "wait for the frame's own /predictions and /brs_gate"),
    Param("input_wait_s", 0.2, "longest wait for them (wall clock) [s]", range=_SECONDS),
    Param("frame_policy", "latest", "when behind, compute the newest complete frame and skip "
          "(and count) the older pending ones, or compute every frame",
          choices=FRAME_POLICIES),
    Param("prediction_wait", "auto", "own: a frame waits for its own /predictions; recent: "
          "not when every vehicle has a prediction from the previous frame or newer (used "
          "aligned by its age); auto: own with use_sim_time (replays), recent on the wall "
          "clock (live)", choices=("auto", *PREDICTION_WAITS)),
    replace(EXPECTED_FRAME_ID, description=(
        "frame_id /tracks and /ego_plan must carry (empty: any); /tracks in another frame: "
        "INVALID_INPUT, a plan in another frame is not used")),
    Param("build_out_of_reach", False, "build the SFRS (and markers) also for vehicles whose "
          "reachable cells miss the ego (P_col is exactly 0 either way)"),
    Param("threads", 1, "worker threads for the vehicles of a frame (results do not depend "
          "on it)", range=(1, 64)),
    DEVICE,
    Param("config_file", "", "grid/constraints YAML (empty: config/sfrs.yaml of the package)"),
    *topic_params(*_INPUTS, "collision_risk", "collision_alert", "risk_markers"),
    Param("heartbeat_period_s", HEARTBEAT_PERIOD_S, "while /tracks is stale: a "
          "/collision_risk heartbeat (no risks, monitor_status INPUT_STALE / NO_INPUT_YET) "
          "when none was published for this long [s]", range=(0.05, 10.0)),
)


class SfrsNode(Node):
    """Thin node: parameters -> RiskMonitor on a worker thread -> publishers."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("sfrs_node", **kwargs)
        p = declare_table(self, PARAMETERS)
        if p["prediction_wait"] == "auto":
            sim_time = bool(self.get_parameter("use_sim_time").value)
            p["prediction_wait"] = "own" if sim_time else "recent"
        # the CPU numerics are compiled single-threaded kernels; torch's few small tensor ops
        # need no intra-op threads (whose spinning workers would take the core the predictor
        # needs)
        torch.set_num_threads(1)
        # the worker must get the GIL as soon as the executor thread has handed it an input;
        # CPython lets a thread ask for it only every switch interval (5 ms by default)
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        self._warn = WarnThrottle(self)  # the one writable parameter
        limits = declare_input_limits(self)
        self._input_wait_s = float(p["input_wait_s"])
        self._heartbeat_s = float(p["heartbeat_period_s"])
        self._expected_frame = str(p["expected_frame_id"])
        source = str(p["config_file"]) or _installed_config()
        settings = load_sfrs_config(source)
        # the effective grid, constraints, betas, belief and HSRS settings, read-only, under
        # their config/sfrs.yaml names (visible to `ros2 param dump`, refused when a parameter
        # file says otherwise)
        declare_settings(self, settings, source or "config/sfrs.yaml of the installed package",
                         explicit_file=bool(p["config_file"]))
        self.monitor = RiskMonitor(settings, config_from(MonitorConfig, p), str(p["device"]))
        grid = self.monitor.grid
        self.get_logger().info(
            f"SFRS {p['method']} ({settings.grid.position_rounding} cells, prediction_wait "
            f"{p['prediction_wait']}): grid {grid.n_states} states x {grid.nu} inputs, "
            f"{grid.steps} steps of {grid.dt_s} s")
        topics = {name: str(p[f"{name}_topic"]) for name in
                  (*_INPUTS, "collision_risk", "collision_alert", "risk_markers")}
        self._risk_pub = create_output_publisher(self, CollisionRiskArray,
                                                 topics["collision_risk"], "/collision_risk")
        self._alert_pub = create_output_publisher(self, Bool, topics["collision_alert"],
                                                  "/collision_alert")
        self._marker_pub = create_output_publisher(self, MarkerArray, topics["risk_markers"],
                                                   "/risk_markers", watch_subscribers=False)
        self._pending = PendingSince()  # the worker's held frames, the timer's flush
        self._counts = SfrsCounters()
        self._gaps = SequenceGaps()
        self._watch = {name: InputWatch(topics[name], limits, _ROLES[name]) for name in _INPUTS}
        self._inbox = Inbox(STREAM_DEPTH)  # per input, as each DDS queue was
        self._subs = {name: watched_input(self, _TYPES[name], topics[name],
                                          self._callback(name), f"/{name}",
                                          watch=self._watch[name], warn=self._warn.warn,
                                          raw=name in _RAW).subscription
                      for name in _INPUTS}
        self._last_output_at = time.monotonic()
        # the worker computes with propagators of its own (per thread): built before the
        # first frame, not in it (that frame took 110 ms instead of 2-3 ms)
        self._worker = InboxWorker(self, self._inbox, self._process, "sfrs_worker",
                                   prepare=self.monitor.estimator.prepare_thread)
        # on the node's clock, not the steady one: see the module docstring (lockstep replays)
        self._wait_timer = self.create_timer(max(self._input_wait_s / 4.0, 0.01), self._on_wait)
        self._diagnostics = DiagnosticsPublisher(
            self, f"{self.get_name()}: collision risk",
            SfrsReport(self.monitor, self._counts, self._gaps, self._watch["tracks"],
                       self._expected_frame),
            inputs=[self._watch[n] for n in _INPUTS], check_period_s=None)
        self._input_timer = self.create_timer(CHECK_PERIOD_S, self._on_input_check,
                                              clock=steady_clock())

    @property
    def fatal_error(self) -> BaseException | None:
        """What stopped the worker thread (run_node then exits 1); None while it runs."""
        return self._worker.fatal_error

    def destroy_node(self) -> None:
        """Stop the worker (it finishes the frame it computes), then the node."""
        self._worker.stop()
        super().destroy_node()

    # ------------------------------------------------------------------ executor thread
    def _callback(self, name: str) -> Any:
        def on_message(msg: Any, info: dict[str, Any]) -> None:
            self._on_message(name, msg, info)
        return on_message

    def _on_message(self, name: str, msg: Any, info: dict[str, Any]) -> None:
        """Hand one message to the worker. /tracks is converted and checked here, so that only
        a usable frame dates the input (staleness); the others go as they came and the worker
        converts them after the frame it is computing (converting them here would stretch that
        computation: both threads need the GIL)."""
        received = int(info.get("received_timestamp", 0))
        if name in self._counts.wrong_frame:
            self._check_frame(name, str(msg.header.frame_id))
        if name != "tracks":
            self._inbox.put(Item(name, msg, received))
            return
        lost = self._gaps.observe(info.get("publication_sequence_number"),
                                  self._subs["tracks"].get_publisher_count())
        if lost:
            self._inbox.put(Item("lost", lost, received))
        try:
            frame = frame_from_msg(msg)
            check_answerable(frame, self._expected_frame)  # empty and unanswerable: not usable
        except (ReachRiskError, ValueError, TypeError) as err:
            self._counts.unreadable += 1
            self._warn.warn("bad tracks", f"bad /tracks message skipped: {err}")
            return
        self._watch["tracks"].note()  # a usable frame: the input is alive
        self._inbox.put(Item("tracks", frame, received))

    def _on_wait(self) -> None:
        if self._pending.due(time.monotonic(), self._input_wait_s):
            self._inbox.put(own_item("flush"))

    def _on_input_check(self) -> None:
        """Every CHECK_PERIOD_S: is /tracks stale? (heartbeat, /diagnostics at once)."""
        tracks = self._watch["tracks"]
        state = tracks.state()
        if (state in (InputState.STALE, InputState.NO_INPUT_YET)
                and time.monotonic() - self._last_output_at >= self._heartbeat_s):
            self._publish_heartbeat(state is InputState.NO_INPUT_YET, tracks.age_s())
        self._diagnostics.check()

    # ------------------------------------------------------------------ worker thread
    def _process(self, batch: Batch) -> None:
        """Feed a batch; under ``latest`` the monitor decides once, after all of it."""
        monitor = self.monitor
        monitor.emit_cells = self._markers_wanted()
        monitor.note_lost(batch.dropped["tracks"])
        held = monitor.config.frame_policy == "latest"
        if held:
            monitor.hold()
        outputs: list[MonitorOutput] = []
        try:
            for item in batch.items:
                outputs += self._feed(item)
        finally:
            if held:
                outputs += monitor.release()
        for output in outputs:
            self._publish(output)
        self._pending.update(monitor.oldest_pending_stamp, time.monotonic())

    def _feed(self, item: Item) -> list[MonitorOutput]:
        """One item to the monitor (the non-/tracks messages converted first); a message that
        cannot be converted or that the monitor refuses is counted and logged."""
        monitor = self.monitor
        if item.kind == "lost":
            monitor.note_lost(int(item.payload))
            return []
        if item.kind == "flush":  # the wait for inputs is over
            return monitor.flush()
        try:
            if item.kind == "tracks":
                return monitor.add_tracks(item.payload)
            payload: Any = _FROM_MSG[item.kind](item.payload)
            if item.kind == "predictions":
                outputs = monitor.add_predictions(payload)
            elif item.kind == "brs_gate":
                outputs = monitor.add_gate(payload)
            else:
                outputs = monitor.add_plan(payload)
        except (ReachRiskError, ValueError, TypeError) as err:
            self._counts.refused += 1
            self._warn.warn(f"bad {item.kind}", f"bad /{item.kind} message skipped: {err}")
            return []
        self._watch[item.kind].note()  # a usable message: the input is alive
        return outputs

    # ------------------------------------------------------------------ output
    def _publish_heartbeat(self, no_input_yet: bool, age_s: float) -> None:
        """/collision_risk says "risk unknown: /tracks is stale" (never an empty "no risk")."""
        last = self._counts.last
        frame_id = self._expected_frame or (last.risks.frame_id if last else "")
        self._risk_pub.publish(heartbeat_msg(self.get_clock().now().nanoseconds, frame_id,
                                             no_input_yet, age_s))
        self._counts.heartbeats += 1
        self._last_output_at = time.monotonic()

    def _publish(self, output: MonitorOutput) -> None:
        self._counts.frames += 1
        self._counts.last = output
        risks = output.risks
        self._risk_pub.publish(risk_frame_to_msg(risks, output.frames_skipped,
                                                 output.frames_lost))
        self._last_output_at = time.monotonic()
        self._alert_pub.publish(Bool(data=risks.alert))
        if self._markers_wanted():  # nobody looking: not built at all
            self._marker_pub.publish(self._markers(output))
        bad = {k: v for k, v in output.status_counts.items() if k in DEGRADED}
        if bad:
            self._warn.warn("degraded", f"frame {risks.stamp_ns}: {bad}")
        if output.frames_skipped:
            self._warn.warn(
                "skipped",
                f"behind /tracks: skipped {output.frames_skipped} frame(s) before frame "
                f"{risks.stamp_ns} ({self.monitor.frames_skipped} in all; frame_policy "
                f"{self.monitor.config.frame_policy} computes the newest)")
        if output.frames_lost:
            self._warn.warn(
                "lost",
                f"{output.frames_lost} /tracks frame(s) lost before this node before frame "
                f"{risks.stamp_ns} (DDS sequence gap; {self.monitor.frames_lost} in all)")

    def _check_frame(self, name: str, frame_id: str) -> None:
        """Count and log (throttled) a /tracks or /ego_plan in another frame than
        ``expected_frame_id``; the monitor itself refuses to mix it (INVALID_INPUT / plan not
        used, with the reason in ``detail``)."""
        expected = self._expected_frame
        if not expected or frame_id == expected:
            return
        self._counts.wrong_frame[name] += 1
        what = ("its vehicles are INVALID_INPUT" if name == "tracks"
                else "the plan is not used (constant-velocity ego)")
        self._warn.warn(f"frame_id {name}", f"/{name} frame_id {frame_id!r}, expected "
                        f"{expected!r} (expected_frame_id): {what}; not mixed with {expected!r}")

    def _markers_wanted(self) -> bool:
        """True while someone subscribes to /risk_markers (else cells are neither collected
        nor published)."""
        return bool(self._marker_pub.get_subscription_count() > 0)

    def _markers(self, output: MonitorOutput) -> MarkerArray:
        g = self.monitor.grid.config
        return risk_cells_to_markers(output.cells, output.risks.stamp_ns, output.risks.frame_id,
                                     (g.x_m.step, g.y_m.step))


def _installed_config() -> str | None:
    """The package's config/sfrs.yaml (``core.resources``); None: not found (the core's
    loader then raises, naming every place looked at)."""
    from reach_risk_ros.core import resources

    try:
        return str(resources.config_file("sfrs.yaml"))
    except resources.ResourceNotFoundError:
        return None


def main(args: list[str] | None = None) -> int:
    """Console script ``sfrs_node``; returns 1 when the configuration cannot be loaded."""
    return run_node("sfrs_node", SfrsNode, args)


if __name__ == "__main__":
    sys.exit(main())
