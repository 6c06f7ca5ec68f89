"""Predictor node: /tracks + /road -> /predictions (AccelPredictionArray).

Per /tracks message it appends every vehicle to its history, predicts all surrounding vehicles
with enough history in one batched forward pass of the acceleration model (T-LSTMa by default)
under ``torch.inference_mode()``, and publishes one AccelPrediction per predicted vehicle (in
input order, ``dt`` = 0.4 s, ManeuverAccel modes with ``published_steps`` entries each) with
the input's header stamp. With ``sigma_calibration`` fitted (the default) every maneuver is
published as two modes, a core and a tail of the checkpoint's scale-mixture calibration
(modes 0..2 keep / left / right core, 3..5 the same maneuvers' tails; a maneuver's probability
is the sum over its modes); with ``paper`` three modes keep / left / right with the model's own
sigmas (the paper's rule). The history rules (too little
history, vanishing vehicles, time going backwards) are those of
:class:`reach_risk_ros.core.predict.online.OnlinePredictor`; vehicles without a prediction are
left out of the message and logged (throttled) with the reason. /road is transient local; until
it arrives the node publishes empty prediction arrays (still one per /tracks message).

Newest frame first: the /tracks subscription keeps one message (KEEP_LAST depth 1,
``TRACKS_QUEUE_DEPTH``), so a node that is still busy with a frame when the next ones arrive
predicts only the newest of them when it is free again, instead of working through a backlog
of ever older frames (at 30 vehicles under load it fell 1-2 s behind with depth 50). The
replaced frames are missing from the histories (resampled at 0.2 s, gaps up to ``max_gap_s``
interpolated) and get no /predictions; sfrs_node then uses the newest prediction aligned by its
age (``prediction_wait: recent``, the default under wall-clock time). They never vanish
silently: the publisher's DDS sequence numbers count them (``frames_not_received`` on
/diagnostics, while one publisher is matched; WARN "behind" in a period in which more than
``BEHIND_SHARE`` of the frames were not received). Lockstep replays send
one frame at a time and lose none. ``qos_overrides./tracks.subscription.depth`` restores a
deeper queue (every frame predicted, in order, however late).

A missing or incompatible checkpoint stops the node at start (exit code 1, the message names
the file and the fix).

Parameters: :data:`PARAMETERS` (config/predictor.yaml, section predictor_node; each with its
description and range), all read-only but ``warn_throttle_s``; the staleness limits
``input_warn_after_s``, ``input_stale_after_s``; the input QoS overrides
``qos_overrides./tracks.subscription.*`` and ``qos_overrides./road.subscription.*``
(``reach_risk_ros.ros.qos``; best_effort for a best-effort tracker). ``sigma_calibration``
fitted with a checkpoint that has no calibration stops the node with the command that adds
one. ``expected_frame_id`` (default road; empty: any): /road in another frame is not used
(logged; /diagnostics WARN "no usable /road"); /tracks in another frame is not predicted and
does not enter the histories: an empty /predictions answers it, a throttled warning names both
frames and ``frames_wrong_frame_id`` on /diagnostics counts it (WARN for that period).
sfrs_node refuses such a frame as INVALID_INPUT with the same reason. Tracks no road vehicle
can have (core/predict/online.py, ``implausible``: speed > 150 m/s, acceleration > 50 m/s^2,
a coordinate beyond 1e7 m) are not predicted (reason ``implausible``, in the throttled "no
prediction for" line and ``skipped_implausible`` on /diagnostics); such an ego is left out of
the neighbours (throttled "ego track ... not used as a neighbour", ``frames_ego_refused``).
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import torch
from rclpy.node import Node
from reach_risk_msgs.msg import AccelPredictionArray, ObjectTrackArray, RoadGeometry

from reach_risk_ros.core import resources
from reach_risk_ros.core.predict.calibration import SCHEMES, resolve
from reach_risk_ros.core.predict.checkpoint import load_checkpoint
from reach_risk_ros.core.predict.errors import CheckpointError, PredictError
from reach_risk_ros.core.predict.models import Predictor
from reach_risk_ros.core.predict.online import OnlinePredictor, OnlinePredictorConfig
from reach_risk_ros.core.predict.smoothing import (
    FROM_CHECKPOINT_DEGREE,
    FROM_CHECKPOINT_WINDOW,
    resolve_smoothing,
)
from reach_risk_ros.core.sfrs.monitor import SequenceGaps
from reach_risk_ros.core.types import PredictionFrame
from reach_risk_ros.ros.conversions import frame_from_msg, road_from_msg
from reach_risk_ros.ros.diagnostics import DiagnosticsPublisher, declare_input_limits
from reach_risk_ros.ros.input_watch import InputWatch, Role
from reach_risk_ros.ros.node_main import run_node
from reach_risk_ros.ros.parameters import DEVICE, EXPECTED_FRAME_ID, Param, declare_table
from reach_risk_ros.ros.prediction_cdr import encode_predictions
from reach_risk_ros.ros.qos import create_output_publisher, watched_input
from reach_risk_ros.ros.writable import WarnThrottle

DEFAULT_MODEL = resources.model_path("tlstma")
#: KEEP_LAST depth of the /tracks subscription: the newest frame first (module docstring)
TRACKS_QUEUE_DEPTH = 1
#: /diagnostics WARN "behind" when more than this share of a period's /tracks frames was not
#: received (a single frame replaced now and then, e.g. two sent at once, is only counted)
BEHIND_SHARE = 0.25
_SECONDS = (0.01, 60.0)
#: The node's parameters (config/predictor.yaml, section predictor_node).
PARAMETERS = (
    Param("model_path", "", "checkpoint (.pt); empty = the shipped T-LSTMa"),
    Param("tracks_topic", "/tracks", "input topic"),
    Param("road_topic", "/road", "road geometry topic (latched)"),
    Param("predictions_topic", "/predictions", "output topic"),
    Param("published_steps", 5, "steps of 0.4 s per mode (5 = 2 s, the SFRS horizon)",
          range=(1, 8)),
    Param("forget_after_s", 1.0, "keep a vanished vehicle's history [s]", range=_SECONDS),
    Param("max_gap_s", 0.5, "longest input gap bridged by interpolation [s]", range=_SECONDS),
    Param("history_smoothing_window", FROM_CHECKPOINT_WINDOW,
          "causal least-squares smoothing of every vehicle's 5 Hz position history over this "
          "many samples before the features (-1: what the checkpoint was trained with, off "
          "for checkpoints that record none; 0: off; a value that contradicts the checkpoint's "
          "record stops the node; core/predict/smoothing.py)", range=(-1, 11)),
    Param("history_smoothing_degree", FROM_CHECKPOINT_DEGREE,
          "polynomial degree of the history smoothing (1 line, 2 quadratic, 0: the "
          "checkpoint's)", range=(0, 2)),
    Param("sigma_calibration", "fitted", "fitted: the checkpoint's sigma calibration; paper: "
          "the model's raw sigmas", choices=SCHEMES),
    DEVICE,
    Param("torch_threads", 1, "torch CPU threads (1 keeps the node on one core)",
          range=(1, 64)),
    replace(EXPECTED_FRAME_ID, description=(
        "frame_id /tracks and /road must carry (empty: any); others are not used")),
)


class PredictorNode(Node):
    """Thin node: parameters -> checkpoint -> OnlinePredictor -> subscriptions and publisher."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("predictor_node", **kwargs)
        p = declare_table(self, PARAMETERS)
        model_path, scheme = p["model_path"], str(p["sigma_calibration"])
        device, threads = str(p["device"]), int(p["torch_threads"])
        tracks_topic, road_topic = p["tracks_topic"], p["road_topic"]
        out_topic, steps = p["predictions_topic"], int(p["published_steps"])
        forget_s, gap_s = float(p["forget_after_s"]), float(p["max_gap_s"])
        self._expected_frame = str(p["expected_frame_id"])
        window, degree = int(p["history_smoothing_window"]), int(p["history_smoothing_degree"])
        self._warn = WarnThrottle(self)  # the one writable parameter
        torch.set_num_threads(threads)
        path = Path(str(model_path) or str(DEFAULT_MODEL))
        loaded = load_checkpoint(path, device=device)
        try:
            smoothing = resolve_smoothing(window, degree, loaded.trained_smoothing, str(path))
        except PredictError as err:
            raise PredictError(
                f"parameters history_smoothing_window {window} / history_smoothing_degree "
                f"{degree}: {err} (config/predictor.yaml)") from err
        if not isinstance(loaded.model, Predictor):
            raise CheckpointError(
                f"{path} holds a {loaded.kind!r} kinematic model; the node needs tlstma or slstma"
            )
        try:
            settings = OnlinePredictorConfig(
                forget_after_s=forget_s, max_gap_s=gap_s, published_steps=steps,
                smoothing=smoothing,
            )
            calibration = resolve(scheme, loaded.calibration, str(path))
            self.predictor = OnlinePredictor(loaded.model, settings, device=device,
                                             calibration=calibration)
        except PredictError as err:
            raise CheckpointError(f"{path}: {err}" if str(path) not in str(err)
                                  else str(err)) from err
        self.get_logger().info(
            f"model {path}: {loaded.model.spec.display_name}, {steps} steps of "
            f"{loaded.config.step_dt_s} s, trained on {loaded.info.get('data', 'unknown data')}"
            f"; sigmas: {scheme}; history smoothing: "
            f"{'off' if smoothing is None else smoothing.describe()}"
            + (f" (calibrated on {calibration.fitted_on})" if calibration is not None else "")
            + f"; forward pass: {self._backend_text()}"
        )
        self._publisher = create_output_publisher(
            self, AccelPredictionArray, str(out_topic), "/predictions"
        )
        limits = declare_input_limits(self)
        self._watch = {"tracks": InputWatch(str(tracks_topic), limits, Role.REQUIRED),
                       "road": InputWatch(str(road_topic), limits, Role.ONCE)}
        self._road_sub = watched_input(self, RoadGeometry, str(road_topic), self._on_road,
                                       "/road", watch=self._watch["road"], warn=self._warn.warn)
        self._tracks_sub = watched_input(
            self, ObjectTrackArray, str(tracks_topic), self._on_tracks, "/tracks",
            watch=self._watch["tracks"], warn=self._warn.warn, depth=TRACKS_QUEUE_DEPTH,
        ).subscription
        self._gaps = SequenceGaps()  # /tracks frames the node never saw
        self._not_received_in_period = 0
        self._frames_in_period = 0
        self._model_path = str(path)
        self._frames = 0
        self._predicted = 0
        self._resets = 0
        self._has_road = False
        self._road_refused: str | None = None  # why the last /road was not used
        self._wrong_frame = 0
        self._wrong_frame_in_period = 0
        self._skipped_in_period: dict[str, int] = {}
        self._ego_refused = 0
        self._ego_refused_in_period = 0
        self._diagnostics = DiagnosticsPublisher(
            self, f"{self.get_name()}: acceleration predictor", self._report,
            inputs=list(self._watch.values()))

    def _report(self) -> tuple[str, str, dict[str, object]]:
        """/diagnostics: WARN without /road or when vehicles were skipped for bad input."""
        skipped = self._skipped_in_period
        self._skipped_in_period = {}
        wrong, self._wrong_frame_in_period = self._wrong_frame_in_period, 0
        bad = {k: v for k, v in skipped.items() if k != "history"}
        not_received, self._not_received_in_period = self._not_received_in_period, 0
        seen, self._frames_in_period = self._frames_in_period, 0
        reasons = []
        if not self._has_road:
            reasons.append(f"no usable /road: {self._road_refused}" if self._road_refused
                           else "no /road yet: lane features unavailable")
        if wrong:
            reasons.append(f"{wrong} /tracks frame(s) in another frame than "
                           f"{self._expected_frame!r} not predicted in the last period")
        if bad:
            reasons.append(f"vehicles without prediction in the last period: {bad}")
        ego_refused, self._ego_refused_in_period = self._ego_refused_in_period, 0
        if ego_refused:
            reasons.append(f"{ego_refused} frame(s) with an unusable ego track in the last period"
                           " (not used as a neighbour)")
        if not_received > BEHIND_SHARE * (seen + not_received):
            reasons.append(f"behind: {not_received} /tracks frame(s) not received in the last "
                           "period (replaced in the queue while busy, newest first; or lost "
                           "before the node)")
        level, message = ("warn", "; ".join(reasons)) if reasons else ("ok", "ok")
        values: dict[str, object] = {"model": self._model_path, "frames": self._frames,
                                     "predicted_vehicles": self._predicted,
                                     "time_resets": self._resets,
                                     "expected_frame_id": self._expected_frame,
                                     "frames_wrong_frame_id": self._wrong_frame,
                                     "frames_ego_refused": self._ego_refused,
                                     "frames_not_received": self._gaps.lost,
                                     "lost_frame_detection": self._gaps.detection,
                                     "forward_backend": self.predictor.backend.backend}
        values.update({f"skipped_{k}": v for k, v in sorted(skipped.items())})
        return level, message, values

    def _backend_text(self) -> str:
        """The forward pass in use and its startup check (core/predict/backend.py)."""
        choice = self.predictor.backend
        if choice.max_scaled_diff is None:
            return choice.backend + (f" ({choice.reason})" if choice.reason else "")
        return (f"{choice.backend} (checked against the model's own forward: max difference "
                f"{choice.max_abs_diff:.2g}, {choice.max_scaled_diff:.2g} scaled"
                + (f"; {choice.reason}" if choice.reason else "") + ")")

    def _on_road(self, msg: RoadGeometry) -> None:
        frame = str(msg.header.frame_id)
        if self._expected_frame and frame != self._expected_frame:
            self._watch["road"].note()  # it came; it is unusable, which diagnostics say
            self._road_refused = (f"/road frame_id {frame!r}, expected {self._expected_frame!r}"
                                  " (expected_frame_id): not used")
            self.get_logger().error(self._road_refused)
            return
        try:
            self.predictor.set_road(road_from_msg(msg))
        except PredictError as err:
            self.get_logger().error(f"unusable /road message ignored: {err}")
            return
        self._has_road = True
        self._watch["road"].note()
        self.get_logger().info(f"road: {len(msg.lane_markings)} lane markings")

    def _on_tracks(self, msg: ObjectTrackArray, info: dict[str, Any]) -> None:
        """One /tracks frame -> /predictions (rclpy passes the MessageInfo as ``info``)."""
        lost = self._gaps.observe(info.get("publication_sequence_number"),
                                  self._tracks_sub.get_publisher_count())
        self._not_received_in_period += lost
        self._frames_in_period += 1
        frame = frame_from_msg(msg)
        self._watch["tracks"].note()
        self._frames += 1
        if self._expected_frame and frame.frame_id != self._expected_frame:
            # not mixed with histories and the road of the expected frame; answered (empty)
            self._wrong_frame += 1
            self._wrong_frame_in_period += 1
            self._warn.warn("frame_id", f"/tracks frame_id {frame.frame_id!r}, expected "
                            f"{self._expected_frame!r} (expected_frame_id): not predicted")
            self._publish(PredictionFrame(frame.stamp_ns, frame.frame_id))
            return
        result = self.predictor.update(frame)
        self._predicted += len(result.predictions.predictions)
        self._resets += int(result.reset)
        for why in result.skipped.values():
            self._skipped_in_period[why] = self._skipped_in_period.get(why, 0) + 1
        if result.reset:
            # throttled like bad input (a tracker stuck at stamp 0 resets every other frame);
            # /diagnostics counts every reset (time_resets)
            self._warn.warn("time reset",
                            "time went backwards (replay restarted?): histories reset")
        reasons = sorted(set(result.skipped.values()) - {"history"})
        if reasons:
            detail = {r: [i for i, why in result.skipped.items() if why == r] for r in reasons}
            self._warn.warn("no prediction", f"no prediction for {detail}")
        if result.ego_refused is not None:
            # no history of the ego this frame: nobody's neighbour; the objects are predicted
            self._ego_refused += 1
            self._ego_refused_in_period += 1
            self._warn.warn("ego", f"ego track {result.ego_refused}: not used as a neighbour")
        if result.duplicate_ids:
            self._warn.warn(
                "duplicates",
                f"duplicate object ids {list(result.duplicate_ids)}: first occurrence used")
        self._publish(result.predictions)

    def _publish(self, predictions: PredictionFrame) -> None:
        """/predictions as CDR bytes (ros/prediction_cdr.py: rclpy's message objects and
        serialisation cost 1.3 ms per 30-vehicle frame, this 0.25; issue 14). What the message
        cannot carry raises CdrError, as the message path raised before."""
        self._publisher.publish(encode_predictions(predictions))


def main(args: list[str] | None = None) -> int:
    """Console script ``predictor_node``; returns 1 when the checkpoint cannot be used."""
    return run_node("predictor_node", PredictorNode, args)


if __name__ == "__main__":
    sys.exit(main())
