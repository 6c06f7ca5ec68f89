"""End-to-end latency: /tracks publish -> /collision_risk receive, through the three real nodes.

Synthetic highway traffic (seeded) at 25 Hz with N surrounding vehicles around the ego, some
close enough that the BRS cannot verify them (so SFRS runs). Reported per N: p50 / p99 latency
of the answered frames; skipped frames (not computed by sfrs_node's frame_policy latest and
reported in ``frames_skipped`` of a later /collision_risk), lost frames reported in
``frames_lost``, and dropped frames (no /collision_risk by the end and not reported: frames that
vanished silently). Baseline in the same run: a transport-only echo process that answers
/tracks with an empty /collision_risk, i.e. what DDS and (de)serialisation alone cost on this
machine; ``ratio`` = pipeline p50 / echo p50.
"""

from __future__ import annotations

import argparse
import gc
import random
import subprocess
import sys
import time
from typing import Any

import numpy as np

from reach_risk_ros.core.types import EgoPlan, Frame, PlanPose, RiskStatus, RoadGeometry, Track

LANES_Y = (-3.75, 0.0, 3.75)
MARKINGS = (-5.625, -1.875, 1.875, 5.625)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``reach-risk bench pipeline``."""
    parser.add_argument("--vehicles", default="10,30", help="comma-separated vehicle counts")
    parser.add_argument("--seconds", type=float, default=12.0, help="measured seconds per count")
    parser.add_argument("--warmup", type=float, default=3.0,
                        help="seconds before measuring (predictor history fills)")
    parser.add_argument("--rate-hz", type=float, default=25.0)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--prediction-wait", choices=("config", "own", "recent"),
                        default="config",
                        help="sfrs_node prediction_wait (config: auto = recent, live clock)")
    parser.add_argument("--position-rounding",
                        choices=("config", "nearest", "split", "mean_offset"),
                        default="config",
                        help="SFRS position rounding (config: as in config/sfrs.yaml)")


def synthetic_frame(index: int, count: int, rate_hz: float, seed: int) -> tuple[Frame, EgoPlan]:
    """Frame ``index`` of seeded traffic with ``count`` vehicles, and the ego's CV plan.

    Stamps start at ``count`` * 1000 s so that runs with different counts never share one.
    """
    t = index / rate_hz
    stamp_ns = count * 1_000_000_000_000 + round(t * 1e9)
    rng = random.Random(seed * 1000 + count)
    ego = Track(id=1, x=100.0 + 30.0 * t, y=0.0, vx=30.0, vy=0.0, length=4.0, width=2.0,
                lane_id=3)
    objects = []
    for k in range(count):
        lane = LANES_Y[k % 3]
        x0 = rng.uniform(-30.0, 70.0)
        speed = rng.uniform(24.0, 34.0)
        drift = rng.choice((0.0, 0.0, 0.3, -0.3))
        y = float(np.clip(lane + drift * t, -5.5, 5.5))
        objects.append(Track(id=10 + k, x=100.0 + x0 + speed * t, y=y, vx=speed, vy=drift,
                             length=4.5, width=2.0, lane_id=2 + k % 3))
    plan = EgoPlan(stamp_ns=stamp_ns, frame_id="road", poses=tuple(
        PlanPose(stamp_ns + round(0.4e9 * s), ego.x + 30.0 * 0.4 * s, 0.0) for s in range(6)))
    return Frame(stamp_ns, "road", ego, tuple(objects)), plan


def _measure(executable: list[str] | None, counts: list[int], args: argparse.Namespace,
             domain: int) -> dict[int, dict[str, float]]:
    """Start the pipeline (or the echo), stream frames, return latency figures per count."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from reach_risk_msgs.msg import CollisionRiskArray, ObjectTrackArray

    from reach_risk_ros.core.sfrs.monitor import OUT_OF_REACH_NOTE
    from reach_risk_ros.ros import conversions as conv
    from reach_risk_ros.ros.launcher import NodeProcesses, isolated_env, stop_process
    from reach_risk_ros.ros.qos import qos_for

    env = isolated_env(domain)
    import os

    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")})
    echo = None
    nodes = None
    if executable is None:
        extra: dict[str, list[str]] = {}
        if args.position_rounding != "config":
            extra["sfrs_node"] = ["-p", f"config_file:={_sfrs_config(args.position_rounding)}"]
        if args.prediction_wait != "config":
            extra.setdefault("sfrs_node", []).extend(
                ["-p", f"prediction_wait:={args.prediction_wait}"])
        nodes = NodeProcesses(env=env, extra_args=extra)
        nodes.start()
        want_subscribers = 3
    else:
        echo = subprocess.Popen(executable, env=env)
        want_subscribers = 1
    context = Context()
    rclpy.init(context=context)
    node = Node("bench_pipeline", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    received: dict[int, float] = {}
    reported: dict[int, tuple[int, int]] = {}  # stamp -> (frames_skipped, frames_lost)

    # what the vehicles got: SAFE_BY_BRS, SFRS not built (out of reach), SFRS built, other
    outcomes = {"safe_by_brs": 0, "not_built": 0, "built": 0, "other": 0}

    def on_risk(msg: CollisionRiskArray) -> None:
        stamp = conv.stamp_to_ns(msg.header.stamp)
        received.setdefault(stamp, time.perf_counter())
        reported[stamp] = (int(msg.frames_skipped), int(msg.frames_lost))
        for risk in msg.risks:
            if risk.status == RiskStatus.SAFE_BY_BRS:
                outcomes["safe_by_brs"] += 1
            elif risk.status not in (RiskStatus.ESTIMATED, RiskStatus.DEGRADED):
                outcomes["other"] += 1
            elif OUT_OF_REACH_NOTE in risk.detail:
                outcomes["not_built"] += 1
            else:
                outcomes["built"] += 1

    node.create_subscription(CollisionRiskArray, "/collision_risk", on_risk,
                             qos_for("/collision_risk"))
    # stage arrival times (where the latency goes): /predictions and /brs_gate per stamp
    stages: dict[str, dict[int, float]] = {"predictions": {}, "brs_gate": {}}

    def on_stage(name: str) -> Any:
        def callback(msg: Any) -> None:
            stages[name].setdefault(conv.stamp_to_ns(msg.header.stamp), time.perf_counter())
        return callback

    if nodes is not None:
        from reach_risk_msgs.msg import AccelPredictionArray, BrsGateArray

        node.create_subscription(AccelPredictionArray, "/predictions", on_stage("predictions"),
                                 qos_for("/predictions"))
        node.create_subscription(BrsGateArray, "/brs_gate", on_stage("brs_gate"),
                                 qos_for("/brs_gate"))
    tracks = node.create_publisher(ObjectTrackArray, "/tracks", qos_for("/tracks"))
    from nav_msgs.msg import Path as PathMsg
    from reach_risk_msgs.msg import RoadGeometry as RoadMsg

    plan_pub = node.create_publisher(PathMsg, "/ego_plan", qos_for("/ego_plan"))
    road_pub = node.create_publisher(RoadMsg, "/road", qos_for("/road"))
    road_pub.publish(conv.road_to_msg(RoadGeometry(0, "road", MARKINGS, -1.0)))
    figures: dict[int, dict[str, float]] = {}
    try:
        deadline = time.monotonic() + 120.0
        while tracks.get_subscription_count() < want_subscribers or node.count_publishers(
                "/collision_risk") < 1:
            if time.monotonic() > deadline:
                raise RuntimeError("pipeline nodes did not appear within 120 s")
            if nodes is not None:
                nodes.check_alive()
            executor.spin_once(timeout_sec=0.1)
        time.sleep(1.0)
        # the harness's own full collections (its timing dicts) would add pauses to the
        # measured latencies: what exists now is frozen out of the collector's sight
        gc.collect()
        gc.freeze()
        for count in counts:
            received.clear()
            reported.clear()
            outcomes.update(dict.fromkeys(outcomes, 0))
            for table in stages.values():
                table.clear()
            sent: dict[int, float] = {}
            period = 1.0 / args.rate_hz
            total = round((args.warmup + args.seconds) * args.rate_hz)
            warm = round(args.warmup * args.rate_hz)
            start = time.perf_counter()
            for index in range(total):
                due = start + index * period
                # a message wakes spin_once at once (its receive time stays exact); no polling,
                # whose wake-ups would take CPU from the nodes under test
                while (left := due - time.perf_counter()) > 0:
                    executor.spin_once(timeout_sec=left)
                frame, plan = synthetic_frame(index, count, args.rate_hz, args.seed)
                plan_pub.publish(conv.ego_plan_to_msg(plan))
                msg = conv.frame_to_msg(frame)
                if index >= warm:
                    sent[frame.stamp_ns] = time.perf_counter()
                tracks.publish(msg)
                executor.spin_once(timeout_sec=0)
            # until every frame is answered or reported (the newest frame's answer carries the
            # last skip counts), at most 30 s: what is still missing then is dropped
            end = time.perf_counter() + 30.0
            last = max(sent)
            while time.perf_counter() < end and not set(sent) <= set(received):
                if last in received and len(received) + sum(
                        a + b for a, b in reported.values()) >= total:
                    break
                executor.spin_once(timeout_sec=0.01)
            latencies = np.array([received[s] - t for s, t in sent.items() if s in received])
            skipped, lost = _reported_in(sorted(sent), received, reported)
            stage_figures = {}
            for name, table in stages.items():
                lat = [table[s] - t for s, t in sent.items() if s in table]
                if lat:
                    stage_figures[f"{name}_p50_ms"] = float(np.percentile(lat, 50) * 1e3)
            if stages["predictions"] and stages["brs_gate"]:
                # SFRS node: from the later of its two inputs to its answer
                own = [received[s] - max(stages["predictions"][s], stages["brs_gate"][s])
                       for s in sent if s in received and s in stages["predictions"]
                       and s in stages["brs_gate"]]
                if own:
                    stage_figures["sfrs_after_inputs_p50_ms"] = float(
                        np.percentile(own, 50) * 1e3)
                    stage_figures["sfrs_after_inputs_p99_ms"] = float(
                        np.percentile(own, 99) * 1e3)
            figures[count] = {
                **stage_figures,
                "p50_ms": float(np.percentile(latencies, 50) * 1e3) if latencies.size else
                float("nan"),
                "p99_ms": float(np.percentile(latencies, 99) * 1e3) if latencies.size else
                float("nan"),
                "skipped": float(skipped),
                "lost_reported": float(lost),
                "dropped": float(len(sent) - latencies.size - skipped - lost),
                "frames": float(len(sent)),
                **{f"share_{k}": v / max(sum(outcomes.values()), 1) for k, v in outcomes.items()},
            }
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        if nodes is not None:
            nodes.stop()
        if echo is not None:
            # SIGINT as for the nodes (a SIGTERM was seen to leave rclpy waiting), SIGKILL after
            # 10 s: a stuck echo must not stall the benchmark
            stop_process(echo)
    return figures


def _reported_in(stamps: list[int], received: dict[int, float],
                 reported: dict[int, tuple[int, int]]) -> tuple[int, int]:
    """Frames of ``stamps`` not answered but reported as skipped / lost by a later answer.

    An answer's counts cover the frames between the previous answer and itself; frames before
    the first measured answer (warm-up) are not counted.
    """
    skipped = lost = 0
    gap = 0
    for stamp in stamps:
        if stamp not in received:
            gap += 1
            continue
        s, lo = reported.get(stamp, (0, 0))
        skipped += min(s, gap)
        lost += min(lo, max(0, gap - s))
        gap = 0
    return skipped, lost


def _sfrs_config(rounding: str) -> str:
    """A copy of config/sfrs.yaml with ``grid.position_rounding`` set to ``rounding``."""
    import re
    import tempfile

    from reach_risk_ros.ros.launcher import config_file

    text = config_file("sfrs.yaml").read_text(encoding="utf-8")
    text, n = re.subn(r"position_rounding: \w+", f"position_rounding: {rounding}", text)
    if n != 1:
        raise RuntimeError("config/sfrs.yaml has no single position_rounding entry")
    handle = tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False)  # noqa: SIM115
    handle.write(text)
    handle.close()
    return handle.name


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Figures: ``echo_*`` (baseline), ``pipeline_<N>_*`` and ``ratio_<N>``."""
    counts = [int(c) for c in str(args.vehicles).split(",") if c]
    domain = random.Random().randint(120, 200)
    echo_cmd = [sys.executable, "-m", "reach_risk_ros.bench.echo_node"]
    echo = _measure(echo_cmd, counts[:1], args, domain)[counts[0]]
    pipeline = _measure(None, counts, args, domain + 1)
    out: dict[str, Any] = {"echo_p50_ms": echo["p50_ms"], "echo_p99_ms": echo["p99_ms"]}
    for count, figs in pipeline.items():
        out[f"pipeline_{count}_p50_ms"] = figs["p50_ms"]
        out[f"pipeline_{count}_p99_ms"] = figs["p99_ms"]
        out[f"pipeline_{count}_skipped_frames"] = figs["skipped"]
        out[f"pipeline_{count}_lost_reported_frames"] = figs["lost_reported"]
        out[f"pipeline_{count}_dropped_frames"] = figs["dropped"]
        out[f"pipeline_{count}_frames"] = figs["frames"]
        for key in sorted(k for k in figs if k.startswith("share_")):
            out[f"pipeline_{count}_{key}"] = figs[key]
        out[f"ratio_{count}_p50_vs_echo"] = figs["p50_ms"] / echo["p50_ms"]
        for key in sorted(k for k in figs if k.startswith(("predictions_", "brs_gate_", "sfrs_"))):
            out[f"pipeline_{count}_{key}"] = figs[key]
    return out
