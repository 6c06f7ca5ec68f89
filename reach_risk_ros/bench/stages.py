"""Per-stage costs inside the nodes: each step a /tracks frame goes through, timed in one process.

The same seeded traffic as ``reach-risk bench pipeline`` (``synthetic_frame``) goes through the
same functions the three nodes call in their callbacks, in the order the pipeline runs them, one
step timed at a time (no DDS, no executor, one process, so no two nodes share the cores here):

* transport side: ``tracks_to_msg`` (conversions.frame_to_msg, the publisher's side),
  ``*_serialize`` / ``*_deserialize`` (rclpy CDR (de)serialisation of each message: every
  subscriber deserialises its own copy);
* brs_gate_node: ``tracks_from_msg``, ``gate_compute`` (gate_frame), ``gate_to_msg``;
* predictor_node: ``tracks_from_msg``, ``predictor_features`` (histories and features,
  ``OnlinePredictor.features`` on a twin predictor fed the same frames), ``predictor_update``
  (the whole ``update``: features, forward pass, AccelPrediction build), ``predictor_forward``
  (update minus features, the same frame: forward pass and result build), ``predictions_encode``
  (ros/prediction_cdr.py: the CDR bytes it publishes since issue 14; ``predictions_to_msg`` +
  ``predictions_serialize`` are rclpy's path before, timed on the same frame for comparison);
* sfrs_node: ``predictions_decode`` (the CDR bytes read straight into the core types; before:
  ``predictions_deserialize`` + ``predictions_from_msg``, timed too) + ``sfrs_add_predictions``
  (validation, tensors, beliefs),
  ``gate_from_msg`` + ``sfrs_add_gate``, ``sfrs_add_tracks`` (the call that computes the frame:
  beliefs, SFRS of every vehicle that needs one, P_col), of which ``sfrs_compute`` is the
  monitor's own ``compute_ms``, ``risk_to_msg``.

``node_*_total``: the sum of a node's steps (its callback's CPU work for one frame, medians
summed). What ``bench pipeline`` measures end to end beyond the critical path's sum is
transport, executor wake-ups and the nodes waiting for the two cores. Figures: median and p99
per step [ms].
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``reach-risk bench stages``."""
    parser.add_argument("--vehicles", type=int, default=10, help="surrounding vehicles")
    parser.add_argument("--frames", type=int, default=150, help="timed frames")
    parser.add_argument("--warmup", type=int, default=60,
                        help="frames before timing (2 s of predictor history)")
    parser.add_argument("--rate-hz", type=float, default=25.0)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--prediction-wait", choices=("own", "recent"), default="recent",
                        help="the monitor's prediction_wait (recent: as live)")


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Median and p99 per stage, and each node's sum."""
    import torch
    from rclpy.serialization import deserialize_message, serialize_message
    from reach_risk_msgs.msg import AccelPredictionArray, BrsGateArray
    from reach_risk_msgs.msg import ObjectTrackArray as TracksMsg

    from reach_risk_ros.bench.pipeline import MARKINGS, synthetic_frame
    from reach_risk_ros.core.brs.relative import gate_frame
    from reach_risk_ros.core.brs.table import default_table_path, load_table
    from reach_risk_ros.core.predict.checkpoint import load_checkpoint
    from reach_risk_ros.core.predict.online import OnlinePredictor, OnlinePredictorConfig
    from reach_risk_ros.core.sfrs.config import load_sfrs_config
    from reach_risk_ros.core.sfrs.monitor import RiskMonitor, monitor_config_from
    from reach_risk_ros.core.types import RoadGeometry
    from reach_risk_ros.ros import conversions as conv
    from reach_risk_ros.ros.prediction_cdr import decode_predictions, encode_predictions

    torch.set_num_threads(1)  # as the nodes (torch_threads 1; sfrs_node sets 1)
    table = load_table(default_table_path())
    model = load_checkpoint(_default_model()).model
    settings = OnlinePredictorConfig(forget_after_s=1.0, max_gap_s=0.5, published_steps=5)
    predictor = OnlinePredictor(model, settings)  # type: ignore[arg-type]
    twin = OnlinePredictor(model, settings)  # type: ignore[arg-type]
    road = RoadGeometry(0, "road", MARKINGS, -1.0)
    predictor.set_road(road)
    twin.set_road(road)
    sfrs_settings = load_sfrs_config()
    monitor = RiskMonitor(sfrs_settings, monitor_config_from(
        sfrs_settings, prediction_wait=args.prediction_wait))
    monitor.emit_cells = False  # as the node while nobody subscribes to /risk_markers
    times: dict[str, list[float]] = {}

    def timed(name: str, record: bool, call: Callable[..., Any], *args: Any) -> Any:
        start = time.perf_counter()
        value = call(*args)
        if record:
            times.setdefault(name, []).append((time.perf_counter() - start) * 1e3)
        return value

    built = predicted = 0
    for index in range(args.warmup + args.frames):
        rec = index >= args.warmup
        frame, plan = synthetic_frame(index, args.vehicles, args.rate_hz, args.seed)
        msg = timed("tracks_to_msg", rec, conv.frame_to_msg, frame)
        raw = timed("tracks_serialize", rec, serialize_message, msg)
        copy = timed("tracks_deserialize", rec, deserialize_message, raw, TracksMsg)
        node_frame = timed("tracks_from_msg", rec, conv.frame_from_msg, copy)
        # brs_gate_node
        gate = timed("gate_compute", rec, gate_frame, table, node_frame, 2.5, "ego_body")
        gate_msg = timed("gate_to_msg", rec, conv.gate_frame_to_msg, gate)
        gate_raw = timed("gate_serialize", rec, serialize_message, gate_msg)
        # predictor_node
        timed("predictor_features", rec, twin.features, node_frame)
        result = timed("predictor_update", rec, predictor.update, node_frame)
        predicted += len(result.predictions.predictions) if rec else 0
        if rec:
            times.setdefault("predictor_forward", []).append(
                times["predictor_update"][-1] - times["predictor_features"][-1])
        pred_msg = timed("predictions_to_msg",
                         rec, conv.prediction_frame_to_msg, result.predictions)
        timed("predictions_serialize", rec, serialize_message, pred_msg)  # before issue 14
        pred_raw = timed("predictions_encode", rec, encode_predictions, result.predictions)
        # sfrs_node: inputs in the order they come live (plan, gate, predictions, then the
        # frame itself was fed first: /tracks is the first to arrive)
        outputs = []
        monitor.add_plan(conv.ego_plan_from_msg(conv.ego_plan_to_msg(plan)))
        outputs += timed("sfrs_add_tracks", rec, monitor.add_tracks, node_frame)
        gate_in = timed("gate_deserialize", rec, deserialize_message, gate_raw, BrsGateArray)
        gate_core = timed("gate_from_msg", rec, conv.gate_frame_from_msg, gate_in)
        outputs += timed("sfrs_add_gate", rec, monitor.add_gate, gate_core)
        pred_in = timed("predictions_deserialize", rec, deserialize_message, pred_raw,
                        AccelPredictionArray)  # rclpy's path before issue 14, for comparison
        timed("predictions_from_msg", rec, conv.prediction_frame_from_msg, pred_in)
        pred_core = timed("predictions_decode", rec, decode_predictions, pred_raw)
        outputs += timed("sfrs_add_predictions",
                         rec, monitor.add_predictions, pred_core)
        outputs += monitor.flush()
        for output in outputs:
            if rec:
                times.setdefault("sfrs_compute", []).append(output.compute_ms)
                built += sum("SFRS not built" not in r.detail and r.status.name == "ESTIMATED"
                             for r in output.risks.risks)
            risk_msg = timed("risk_to_msg", rec, conv.risk_frame_to_msg, output.risks,
                             output.frames_skipped, output.frames_lost)
            timed("risk_serialize", rec, serialize_message, risk_msg)
        if rec:
            # the call that computed the frame (under recent: usually add_gate)
            times.setdefault("sfrs_frame_call", []).append(
                max(times["sfrs_add_tracks"][-1], times["sfrs_add_gate"][-1],
                    times["sfrs_add_predictions"][-1]))
    out: dict[str, Any] = {}
    medians = {name: float(np.median(v)) for name, v in times.items()}
    for name in sorted(times):
        out[f"{name}_median_ms"] = medians[name]
        out[f"{name}_p99_ms"] = float(np.percentile(times[name], 99))
    node_steps = {
        "brs_gate": ("tracks_deserialize", "tracks_from_msg", "gate_compute", "gate_to_msg",
                     "gate_serialize"),
        "predictor": ("tracks_deserialize", "tracks_from_msg", "predictor_update",
                      "predictions_encode"),
        "sfrs": ("tracks_deserialize", "tracks_from_msg", "gate_deserialize", "gate_from_msg",
                 "predictions_decode", "sfrs_add_tracks",
                 "sfrs_add_gate", "sfrs_add_predictions", "risk_to_msg", "risk_serialize"),
    }
    for node, steps in node_steps.items():
        out[f"node_{node}_total_median_ms"] = sum(medians[s] for s in steps if s in medians)
    out["sfrs_built_per_frame"] = built / max(args.frames, 1)
    out["sfrs_frames_computed"] = float(len(times.get("sfrs_compute", ())))
    out["predicted_vehicles_per_frame"] = predicted / max(args.frames, 1)
    out["vehicles"] = float(args.vehicles)
    out["prediction_wait"] = args.prediction_wait
    return out


def _default_model() -> Any:
    from reach_risk_ros.bench.predictor import DEFAULT_MODEL

    return DEFAULT_MODEL
