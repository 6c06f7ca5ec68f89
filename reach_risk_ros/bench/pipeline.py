"""End-to-end latency: /tracks publish -> /collision_risk receive, through the three real nodes.

Synthetic highway traffic (seeded) at 25 Hz with N surrounding vehicles around the ego, some
close enough that the BRS cannot verify them (so SFRS runs). Reported per N: p50 / p99 latency
of the answered frames; skipped frames (not computed by sfrs_node's frame_policy latest and
reported in ``frames_skipped`` of a later /collision_risk), lost frames reported in
``frames_lost``, and dropped frames (no /collision_risk by the end and not reported: frames that
vanished silently). Baseline in the same run: a transport-only echo process that answers
/tracks with an empty /collision_risk, i.e. what DDS and (de)serialisation alone cost on this
machine; ``ratio`` = pipeline p50 / echo p50.

``--burner N`` starts N CPU-burning processes (``while True: pass``) before the echo and keeps
them running through the pipeline's measurement (the echo baseline then sees the same load);
the bench starts, stops and reaps them itself, also when the run fails (and the kernel kills
them should the bench die: PR_SET_PDEATHSIG). The output says ``burner_processes`` and the
share of a core each one got (``burner_cpu_share``): a burner that did not run is visible.

Where the time goes (issue 14, item 3), per frame, measured from outside the nodes with the DDS
timestamps every message carries (``source_timestamp``: when the publisher wrote it;
``received_timestamp``: when this process's reader got it; both on the system clock, on which
the bench also stamps its /tracks publish) and from /diagnostics:

* ``gate_published`` / ``predictions_published``: /tracks publish -> /brs_gate / /predictions
  written by their node (the hop in, the executor wake-up, the callback: conversions,
  computation, message build, and the publish call);
* ``transport``: source -> received of the messages this process receives (one DDS hop);
* ``sfrs_waited_for_prediction``: how long after its own /brs_gate the prediction the frame
  used arrived (0 when it was already there): the time the SFRS waited behind the predictor;
* ``sfrs_after_inputs``: from the moment the last input *that the frame used* had arrived
  (its /brs_gate and the /predictions message whose stamp the SFRS used, as reception
  timestamps of this process's readers, a proxy for sfrs_node's own) to sfrs_node writing
  /collision_risk: sfrs_node's own time (executor, inbox, worker, conversions, SFRS compute, risk
  message build, publish). The prediction used is the frame's own unless the risk's ``detail``
  names an older stamp (``prediction_wait: recent``); until issue 14 this figure was measured
  against the frame's *own* prediction, which under ``recent`` often arrives after the risk,
  and so went negative. A frame that used no prediction counts from its /brs_gate, or from
  the first prediction that would have let it run if one came before its risk: a frame that
  waited for a prediction that never came in time (predictor behind: it then ran on
  ``input_wait_s`` or a newer frame) has that wait in this figure.
  ``sfrs_after_inputs_negative_frames`` counts the frames whose used prediction reached this
  process after sfrs_node wrote the risk (the node got it first: the proxy's error);
* ``sfrs_compute``: sfrs_node's ``last_compute_ms`` in /diagnostics (1 Hz samples: the
  monitor's computation of one frame, without conversions, messages and executor);
* ``risk_transport``: /collision_risk source -> received;
* ``prediction_own_share``: frames whose SFRS used the frame's own prediction (the rest used
  the previous frame's, aligned by its age);
* ``cpu_<node>_per_frame_ms``: CPU time each node process (and ``cpu_bench``: this process)
  used over the measured seconds per frame (from /proc: callbacks, executor, timers, DDS
  threads, all of it); ``cores_machine``: average busy cores of the whole machine meanwhile,
  ``cores_others`` the part used by neither the nodes nor the bench (other jobs, burners). A
  stage that takes much longer than its node's CPU per frame waited for a core.
  ``echo_cpu_per_frame_ms``: the same for the echo process, i.e. what rclpy, its executor and
  the DDS threads cost a node per frame for one message in and one out.

The nodes' internal stages (features, forward pass, message build, serialisation) are timed in
one process on the same traffic by ``reach-risk bench stages``.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import itertools
import os
import random
import re
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from reach_risk_ros.core.types import EgoPlan, Frame, PlanPose, RiskStatus, RoadGeometry, Track
from reach_risk_ros.offline.accounting import account_frames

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
    parser.add_argument("--sigma-calibration", choices=("config", "fitted", "paper"),
                        default="config",
                        help="predictor_node sigma_calibration (config: as in "
                             "config/predictor.yaml; fitted publishes 2 modes per maneuver)")
    parser.add_argument("--burner", type=int, nargs="?", const=1, default=0, metavar="N",
                        help="run N CPU-burning processes beside the echo and the pipeline "
                             "(--burner alone: 1)")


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


#: what one burner process runs: a pure-Python busy loop, one core's worth of load
BURNER_CODE = "while True: pass"


def _cpu_seconds(pid: int) -> float:
    """utime + stime of a live process (Linux /proc; nan elsewhere)."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as handle:
            fields = handle.read().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _machine_busy_seconds() -> float:
    """CPU seconds all cores spent busy since boot (Linux /proc/stat; nan elsewhere)."""
    try:
        with open("/proc/stat", encoding="ascii") as handle:
            values = [int(v) for v in handle.readline().split()[1:9]]
    except (OSError, ValueError):
        return float("nan")
    idle = values[3] + values[4]  # idle + iowait
    return (sum(values) - idle) / os.sysconf("SC_CLK_TCK")


def _cpu_snapshot(pids: dict[str, int]) -> dict[str, float]:
    """CPU seconds so far of each named process, this process and the whole machine."""
    snap = {name: _cpu_seconds(pid) for name, pid in pids.items()}
    snap["bench"] = _cpu_seconds(os.getpid())
    snap["machine"] = _machine_busy_seconds()
    snap["wall"] = time.perf_counter()
    return snap


def cpu_figures(before: dict[str, float], after: dict[str, float], frames: int
                ) -> dict[str, float]:
    """Per process: CPU ms per frame between two snapshots; ``cores_*``: average busy cores
    over the window (``cores_machine`` all processes of the machine, ``cores_others`` what
    neither the pipeline's processes nor this bench used: other jobs and the burners)."""
    wall = after["wall"] - before["wall"]
    out: dict[str, float] = {}
    ours = 0.0
    for name, start in before.items():
        if name in ("machine", "wall"):
            continue
        used = after.get(name, float("nan")) - start
        ours += used
        out[f"cpu_{name}_per_frame_ms"] = used / max(frames, 1) * 1e3
    if wall > 0:
        machine = (after["machine"] - before["machine"]) / wall
        out["cores_machine"] = machine
        out["cores_pipeline_and_bench"] = ours / wall
        out["cores_others"] = machine - ours / wall
    return out


@dataclass
class Burners:
    """The CPU burners of one run; ``cpu_share`` once stopped (mean over the processes)."""

    count: int
    procs: list[subprocess.Popen[bytes]] = field(default_factory=list)
    started: float = 0.0
    cpu_share: float = float("nan")


@contextlib.contextmanager
def burners(count: int) -> Iterator[Burners]:
    """Start ``count`` busy-loop processes; on exit (also on errors) kill and reap each one.

    They die with this process too (PR_SET_PDEATHSIG, as the nodes): no burner outlives the
    bench. ``cpu_share``: CPU seconds each got per wall second, averaged (1.0 = a full core).
    """
    from reach_risk_ros.ros.launcher import _die_with_parent

    state = Burners(count)
    try:
        # the clock starts before the first spawn: a burner that runs while the next one is
        # spawned must not count CPU seconds outside the wall time (a share of 1.07 was seen)
        state.started = time.perf_counter()
        for _ in range(count):
            state.procs.append(subprocess.Popen(
                [sys.executable, "-c", BURNER_CODE], stdin=subprocess.DEVNULL,
                preexec_fn=_die_with_parent()))  # noqa: PLW1509 (prctl only, see launcher)
        yield state
    finally:
        wall = time.perf_counter() - state.started
        cpu = [_cpu_seconds(p.pid) for p in state.procs if p.poll() is None]
        if state.procs:
            state.cpu_share = (sum(cpu) / len(state.procs) / wall if wall > 0 and
                               len(cpu) == len(state.procs) else float("nan"))
        for proc in state.procs:
            proc.kill()
        for proc in state.procs:
            proc.wait()


#: the risk detail of a vehicle whose SFRS used an older prediction (monitor.py)
_OLDER_PREDICTION = re.compile(r"\(stamp (\d+) ns\), aligned by")


@dataclass
class _Arrivals:
    """Per stamp: this process's receive time (perf clock) and the DDS source / received
    timestamps (system clock, ns) of one topic."""

    perf: dict[int, float] = field(default_factory=dict)
    source_ns: dict[int, int] = field(default_factory=dict)
    received_ns: dict[int, int] = field(default_factory=dict)

    def note(self, stamp: int, info: Any) -> None:
        if stamp in self.perf:
            return
        self.perf[stamp] = time.perf_counter()
        source, received = _info_ns(info)
        if source is not None:
            self.source_ns[stamp] = source
        if received is not None:
            self.received_ns[stamp] = received

    def clear(self) -> None:
        self.perf.clear()
        self.source_ns.clear()
        self.received_ns.clear()


def _info_ns(info: Any) -> tuple[int | None, int | None]:
    """(source_timestamp, received_timestamp) of an rclpy MessageInfo; None when unset (0)."""
    if not isinstance(info, dict):
        return None, None
    source = int(info.get("source_timestamp") or 0)
    received = int(info.get("received_timestamp") or 0)
    return (source or None), (received or None)


@dataclass
class Outcomes:
    """What the vehicles of the measured frames got: SAFE_BY_BRS, SFRS not built (out of
    reach), SFRS built, other. Only frames whose stamp is in ``measured`` count (the frames
    after the warm-up, as for the latencies and `brs safe-share`; until 2026-12-22 the warm-up
    frames were counted too: 41.8 % verified safe instead of 43.1 %)."""

    measured: set[int] = field(default_factory=set)
    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(
        ("safe_by_brs", "not_built", "built", "other"), 0))

    def note(self, stamp: int, risks: Any) -> None:
        """Count the risks (CollisionRisk messages or RiskResults) of the frame ``stamp``."""
        from reach_risk_ros.core.sfrs.monitor import OUT_OF_REACH_NOTE  # (heavy: torch)

        if stamp not in self.measured:
            return
        for r in risks:
            if r.status == RiskStatus.SAFE_BY_BRS:
                self.counts["safe_by_brs"] += 1
            elif r.status not in (RiskStatus.ESTIMATED, RiskStatus.DEGRADED):
                self.counts["other"] += 1
            elif OUT_OF_REACH_NOTE in r.detail:
                self.counts["not_built"] += 1
            else:
                self.counts["built"] += 1

    def shares(self) -> dict[str, float]:
        """``share_<outcome>``: each count over all counted risks (0 when none)."""
        total = max(sum(self.counts.values()), 1)
        return {f"share_{k}": v / total for k, v in self.counts.items()}

    def clear(self) -> None:
        """Forget the counts and the measured stamps (a new vehicle count)."""
        self.measured.clear()
        self.counts = dict.fromkeys(self.counts, 0)


def prediction_used(risks: Any, stamp: int) -> int | None:
    """The /predictions stamp the frame's SFRS used: an older one named in a risk's detail
    (the newest such), else ``stamp`` when some risk is a PSRS with the frame's own
    prediction, else None (no prediction used: safe by the BRS, HSRS, invalid)."""
    older = [int(m.group(1)) for r in risks if (m := _OLDER_PREDICTION.search(r.detail))]
    if older:
        return max(older)
    own = any(r.status == RiskStatus.ESTIMATED and r.method.startswith("psrs") for r in risks)
    return stamp if own else None


def _percentiles(name: str, values: list[float], which: tuple[int, ...] = (50, 99)
                 ) -> dict[str, float]:
    if not values:
        return {}
    return {f"{name}_p{q}_ms": float(np.percentile(values, q)) for q in which}


def stage_breakdown(sent_ns: dict[int, int], *, gate: _Arrivals, predictions: _Arrivals,
                    risk: _Arrivals, used: dict[int, int | None],
                    previous: dict[int, int] | None) -> dict[str, float]:
    """Per-frame stage figures (module docstring), ms, from the DDS timestamps.

    ``sent_ns``: the measured frames' publish times; ``used``: per answered stamp, the
    prediction stamp its SFRS used (``prediction_used``); ``previous``: each /tracks stamp's
    predecessor when the node ran with ``prediction_wait: recent`` (a frame that used no
    prediction then needed its own or the previous frame's, whichever came first), else None.
    """
    ms = 1e-6
    out: dict[str, float] = {}
    out |= _percentiles("gate_published", [(gate.source_ns[s] - t) * ms for s, t in
                                           sent_ns.items() if s in gate.source_ns])
    out |= _percentiles("predictions_published", [
        (predictions.source_ns[s] - t) * ms for s, t in sent_ns.items()
        if s in predictions.source_ns])
    hops = [(table.received_ns[s] - table.source_ns[s]) * ms
            for table in (gate, predictions) for s in sent_ns
            if s in table.received_ns and s in table.source_ns]
    out |= _percentiles("transport", hops)
    out |= _percentiles("risk_transport", [
        (risk.received_ns[s] - risk.source_ns[s]) * ms for s in sent_ns
        if s in risk.received_ns and s in risk.source_ns])
    after, waited = [], []
    own = older = 0
    for s in sent_ns:
        if s not in risk.source_ns or s not in gate.received_ns:
            continue
        gate_at = gate.received_ns[s]
        written = risk.source_ns[s]
        pred = used.get(s)
        if pred is None:
            # no prediction used: the frame needed its own (or, under recent, the previous
            # frame's) if one came before the risk was written; none did: it ran without
            # (input_wait_s ran out, or a newer frame superseded it), so only the gate counts
            candidates = [predictions.received_ns.get(s)]
            if previous is not None and s in previous:
                candidates.append(predictions.received_ns.get(previous[s]))
            known = [c for c in candidates if c is not None and c <= written]
            pred_at = min(known) if known else gate_at
        else:
            own += pred == s
            older += pred != s
            received = predictions.received_ns.get(pred)
            if received is None:
                continue
            pred_at = received
        ready = max(gate_at, pred_at)
        after.append((written - ready) * ms)
        waited.append(max(0.0, (pred_at - gate_at) * ms))
    out |= _percentiles("sfrs_after_inputs", after)
    out |= _percentiles("sfrs_waited_for_prediction", waited)
    if after:
        out["sfrs_after_inputs_negative_frames"] = float(sum(a < 0 for a in after))
    if own + older:
        out["prediction_own_share"] = own / (own + older)
    return out

def _measure(executable: list[str] | None, counts: list[int], args: argparse.Namespace,
             domain: int) -> dict[int, dict[str, float]]:
    """Start the pipeline (or the echo), stream frames, return latency figures per count."""
    import rclpy
    import rclpy.utilities
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from reach_risk_msgs.msg import CollisionRiskArray, ObjectTrackArray

    from reach_risk_ros.ros import conversions as conv
    from reach_risk_ros.ros.launcher import NodeProcesses, isolated_env, stop_process
    from reach_risk_ros.ros.qos import qos_for

    env = isolated_env(domain)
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
        if args.sigma_calibration != "config":
            extra["predictor_node"] = ["-p", f"sigma_calibration:={args.sigma_calibration}"]
        import tempfile
        from pathlib import Path

        # node logs kept for a failed run (a node that died is named with its log file)
        log_dir = Path(tempfile.mkdtemp(prefix="bench_pipeline_logs_"))
        nodes = NodeProcesses(env=env, extra_args=extra, log_dir=log_dir)
        nodes.start()
        want_subscribers = 3
    else:
        echo = subprocess.Popen(executable, env=env)
        want_subscribers = 1
    # the live clock: prediction_wait "config" is auto, i.e. recent (sfrs_node)
    recent = args.prediction_wait in ("recent", "config")
    context = Context()
    rclpy.init(context=context)
    node = Node("bench_pipeline", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    risk = _Arrivals()
    reported: dict[int, tuple[int, int]] = {}  # stamp -> (frames_skipped, frames_lost)
    used: dict[int, int | None] = {}  # stamp -> the prediction stamp its SFRS used

    outcomes = Outcomes()

    def on_risk(msg: CollisionRiskArray, info: Any) -> None:
        if int(getattr(msg, "monitor_status", 0)) != 0:
            return  # a heartbeat of sfrs_node (no /tracks frame computed), not an answer
        stamp = conv.stamp_to_ns(msg.header.stamp)
        risk.note(stamp, info)
        reported[stamp] = (int(msg.frames_skipped), int(msg.frames_lost))
        used[stamp] = prediction_used(msg.risks, stamp)
        outcomes.note(stamp, msg.risks)

    # on_risk takes (msg, MessageInfo), which rclpy supports; its type hints say one argument
    node.create_subscription(CollisionRiskArray, "/collision_risk", on_risk,  # type: ignore[arg-type]
                             qos_for("/collision_risk"))
    # stage arrival times (where the latency goes): /predictions and /brs_gate per stamp
    stages = {"predictions": _Arrivals(), "brs_gate": _Arrivals()}
    compute_ms: list[float] = []  # sfrs_node's last_compute_ms, from /diagnostics (1 Hz)

    def on_stage(name: str) -> Any:
        def callback(msg: Any, info: Any) -> None:
            stages[name].note(conv.stamp_to_ns(msg.header.stamp), info)
        return callback

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.startswith("sfrs_node"):
                value = {kv.key: kv.value for kv in status.values}.get("last_compute_ms")
                if value:
                    compute_ms.append(float(value))

    if nodes is not None:
        from reach_risk_msgs.msg import AccelPredictionArray, BrsGateArray

        node.create_subscription(AccelPredictionArray, "/predictions", on_stage("predictions"),
                                 qos_for("/predictions"))
        node.create_subscription(BrsGateArray, "/brs_gate", on_stage("brs_gate"),
                                 qos_for("/brs_gate"))
        node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics,
                                 qos_for("/diagnostics"))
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
        # node processes whose CPU time is read around each measurement (the echo's too)
        procs = nodes.pids() if nodes is not None else {"echo": echo.pid}  # type: ignore[union-attr]
        for count in counts:
            received = risk.perf
            risk.clear()
            reported.clear()
            used.clear()
            outcomes.clear()
            for table in stages.values():
                table.clear()
            sent: dict[int, float] = {}
            sent_ns: dict[int, int] = {}  # system clock, as the DDS timestamps
            published: list[int] = []  # every stamp, warm-up included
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
                if index == warm:
                    compute_ms.clear()
                    cpu_before = _cpu_snapshot(procs)
                frame, plan = synthetic_frame(index, count, args.rate_hz, args.seed)
                plan_pub.publish(conv.ego_plan_to_msg(plan))
                msg = conv.frame_to_msg(frame)
                published.append(frame.stamp_ns)
                if index >= warm:
                    outcomes.measured.add(frame.stamp_ns)
                    sent[frame.stamp_ns] = time.perf_counter()
                    sent_ns[frame.stamp_ns] = time.time_ns()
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
            cpu_after = _cpu_snapshot(procs)
            if nodes is not None:
                # a node that died during the measurement makes its figures meaningless (every
                # frame "dropped"): fail loudly, naming it and its log
                nodes.check_alive()
            latencies = np.array([received[s] - t for s, t in sent.items() if s in received])
            account = account_frames(sorted(sent), received, reported)
            skipped, lost = account.skipped, account.lost
            stage_figures = {}
            for name, table in stages.items():
                lat = [table.perf[s] - t for s, t in sent.items() if s in table.perf]
                if lat:
                    stage_figures[f"{name}_p50_ms"] = float(np.percentile(lat, 50) * 1e3)
            stage_figures |= cpu_figures(cpu_before, cpu_after, len(sent))
            if nodes is not None:
                stage_figures |= stage_breakdown(
                    sent_ns, gate=stages["brs_gate"], predictions=stages["predictions"],
                    risk=risk, used=used,
                    previous={b: a for a, b in itertools.pairwise(published)} if recent else None)
                stage_figures |= _percentiles("sfrs_compute", compute_ms)
                stage_figures["sfrs_compute_samples"] = float(len(compute_ms))
            figures[count] = {
                **stage_figures,
                "p50_ms": float(np.percentile(latencies, 50) * 1e3) if latencies.size else
                float("nan"),
                "p99_ms": float(np.percentile(latencies, 99) * 1e3) if latencies.size else
                float("nan"),
                "skipped": float(skipped),
                "lost_reported": float(lost),
                "dropped": float(account.dropped),
                "frames": float(len(sent)),
                **outcomes.shares(),
            }
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.utilities.try_shutdown(context=context)
        if nodes is not None:
            nodes.stop()
        if echo is not None:
            # SIGINT as for the nodes (a SIGTERM was seen to leave rclpy waiting), SIGKILL after
            # 10 s: a stuck echo must not stall the benchmark
            stop_process(echo)
    return figures


def _sfrs_config(rounding: str) -> str:
    """A copy of config/sfrs.yaml with ``grid.position_rounding`` set to ``rounding``."""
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
    """Figures: ``echo_*`` (baseline), ``pipeline_<N>_*``, ``ratio_<N>`` and the burners."""
    counts = [int(c) for c in str(args.vehicles).split(",") if c]
    domain = random.Random().randint(120, 200)
    echo_cmd = [sys.executable, "-m", "reach_risk_ros.bench.echo_node"]
    with burners(max(int(args.burner), 0)) as burning:
        echo = _measure(echo_cmd, counts[:1], args, domain)[counts[0]]
        pipeline = _measure(None, counts, args, domain + 1)
    out: dict[str, Any] = {"burner_processes": float(burning.count)}
    if burning.count:
        out["burner_cpu_share"] = burning.cpu_share
    out |= {"echo_p50_ms": echo["p50_ms"], "echo_p99_ms": echo["p99_ms"],
            # what one subscription, one callback and one publish cost a node process per
            # frame (rclpy, executor, DDS threads): the floor under each node's CPU figure
            "echo_cpu_per_frame_ms": echo.get("cpu_echo_per_frame_ms", float("nan")),
            "echo_cores_others": echo.get("cores_others", float("nan"))}
    stage_prefixes = ("predictions_", "brs_gate_", "gate_", "transport_", "risk_", "sfrs_",
                      "prediction_", "cpu_", "cores_")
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
        for key in sorted(k for k in figs if k.startswith(stage_prefixes)):
            out[f"pipeline_{count}_{key}"] = figs[key]
    out["load_average_1min"] = os.getloadavg()[0]
    return out
