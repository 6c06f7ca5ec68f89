"""Fault injection with real processes (issue 15, item 8): `reach-risk run` supervising the three
nodes over DDS, `reach-risk replay` publishing a bag, and a test-side observer that sees what a
planner sees (every /collision_risk with its arrival time, plus /brs_gate, /predictions and
/diagnostics to tell when a restarted node is back). No mocks.

Faults here: kill -9 of each node in turn during a replay of bags/highway_60s, time going
backwards (bags/cutin_30_25 replayed twice after it), a publisher that sends an empty
ObjectTrackArray, a truncated MCAP bag, and a corrupt value table and a missing model at start
under the launcher. Faults that other tests already cover (README "Faults" table) are not
repeated. Each test prints its measured times ("fault: ..."); the README table quotes them.
"""

from __future__ import annotations

import bisect
import copy
import itertools
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from reach_risk_msgs.msg import (
    AccelPredictionArray,
    BrsGateArray,
    CollisionRiskArray,
    ObjectTrackArray,
)
from rosbags.rosbag2 import Reader

from reach_risk_ros.core.types import RiskStatus
from reach_risk_ros.ros import conversions as conv
from reach_risk_ros.ros.launcher import NODES, isolated_env
from reach_risk_ros.ros.qos import qos_for

from .conftest import BAGS
from .supervised import Launcher, alive

REACH_RISK = Path(sys.executable).parent / "reach-risk"
PLANNER_TIMEOUT_S = 0.5  # README "Subscribing from a planner": silence this long = risk unknown


def _deep(qos: QoSProfile) -> QoSProfile:
    """The topic's QoS with a deep reader queue: the observer must not lose what it judges."""
    deep = copy.copy(qos)
    deep.depth = 2000
    return deep


class Observer:
    """A planner's view: /collision_risk (computed frames and heartbeats) with arrival times;
    /brs_gate and /predictions stamps and arrival times; /diagnostics statuses."""

    def __init__(self, name: str = "fault_observer") -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.risks: list[tuple[float, CollisionRiskArray]] = []
        #: the /collision_risk writer's sequence number of each message in ``risks`` (a
        #: jump means the observer itself lost messages; a restarted writer starts at 1)
        self.risk_seqs: list[int] = []
        self.outputs: dict[str, list[tuple[float, int]]] = {
            "/brs_gate": [], "/predictions": [], "/tracks": []}
        self.diagnostics: list[tuple[float, Any]] = []
        n = self.node
        n.create_subscription(CollisionRiskArray, "/collision_risk", self._on_risk,
                              _deep(qos_for("/collision_risk")))
        for topic, msg_type in (("/brs_gate", BrsGateArray),
                                ("/predictions", AccelPredictionArray),
                                ("/tracks", ObjectTrackArray)):
            n.create_subscription(msg_type, topic, self._output(topic), _deep(qos_for(topic)))
        n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag,
                              qos_for("/diagnostics"))

    def _on_risk(self, msg: CollisionRiskArray, info: dict[str, Any]) -> None:
        self.risks.append((time.monotonic(), msg))
        self.risk_seqs.append(int(info.get("publication_sequence_number") or 0))

    def lost_here(self, after: float, until: float) -> int:
        """/collision_risk messages that arrived in (after, until] seemed to miss: the
        writer's sequence numbers skipped them (this observer lost them, not the pipeline)."""
        seqs = [q for (t, _), q in zip(self.risks, self.risk_seqs, strict=True)
                if after <= t <= until]
        return sum(b - a - 1 for a, b in itertools.pairwise(seqs) if b > a + 1)

    def _output(self, topic: str) -> Callable[[Any], None]:
        def note(msg: Any) -> None:
            self.outputs[topic].append((time.monotonic(), conv.stamp_to_ns(msg.header.stamp)))
        return note

    def _on_diag(self, msg: DiagnosticArray) -> None:
        now = time.monotonic()
        self.diagnostics.extend((now, s) for s in msg.status)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def wait(self, predicate: Callable[[], bool], timeout_s: float) -> float | None:
        """Spin until ``predicate``; the time it became true, None on timeout."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return time.monotonic()
            self.executor.spin_once(timeout_sec=0.01)
        return time.monotonic() if predicate() else None

    def computed(self, since: float = 0.0) -> list[tuple[float, CollisionRiskArray]]:
        return [(t, m) for t, m in self.risks if t >= since and not conv.is_heartbeat(m)]

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def statuses(msg: CollisionRiskArray) -> list[RiskStatus]:
    return [r.status for r in conv.risk_frame_from_msg(msg).risks]


def bag_track_stamps(bag: Path) -> list[int]:
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == "/tracks"]
        return sorted(t for _, t, _ in reader.messages(connections=conns))


@pytest.fixture
def observer(domain_env: dict[str, str]) -> Iterator[Observer]:
    obs = Observer()
    yield obs
    obs.close()


def _replay(env: dict[str, str], bag: Path, *args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [str(REACH_RISK), "replay", str(bag), "--json", "--connect-timeout", "150", *args],
        env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True)


def _finish(replay: subprocess.Popen[str], timeout_s: float) -> dict[str, int]:
    out, err = replay.communicate(timeout=timeout_s)
    assert replay.returncode == 0, err
    return json.loads(out)  # type: ignore[no-any-return]


# what shows that a node's contribution is in a frame (and, after a restart, back)
def _gated(msg: CollisionRiskArray) -> bool:
    """The frame's own /brs_gate was used (brs_value is NaN without it)."""
    return any(math.isfinite(r.brs_value) for r in msg.risks)


def _safe_by_brs(msg: CollisionRiskArray) -> bool:
    return RiskStatus.SAFE_BY_BRS in statuses(msg)


def _predicted(msg: CollisionRiskArray) -> bool:
    return RiskStatus.ESTIMATED in statuses(msg)


def _any(msg: CollisionRiskArray) -> bool:
    return True


KILLS: tuple[tuple[str, str | None, Callable[[CollisionRiskArray], bool]], ...] = (
    ("brs_gate_node", "/brs_gate", _gated),
    ("predictor_node", "/predictions", _predicted),
    ("sfrs_node", None, _any),
)


def _kill_and_watch(obs: Observer, launcher: Launcher, node: str, topic: str | None,
                    shows: Callable[[CollisionRiskArray], bool]
                    ) -> tuple[dict[str, Any], tuple[float, float]]:
    """kill -9 ``node`` once a frame shows its contribution; wait until the planner sees it
    back. Returns the measured times (s after the kill) and the (kill, back) window."""
    assert obs.wait(lambda: shows(obs.computed()[-1][1]), 20.0), \
        f"no frame shows {node}'s contribution before the kill"
    before = launcher.pids()
    os.kill(before[node], signal.SIGKILL)
    killed = time.monotonic()
    restarted = obs.wait(lambda: launcher.pids()[node] != before[node], 30.0)
    assert restarted is not None, launcher.output()

    def back_at() -> float | None:
        if topic is None:  # sfrs_node: its own computed /collision_risk
            fresh = obs.computed(restarted)
            return fresh[0][0] if fresh else None
        fresh_out = [t for t, _ in obs.outputs[topic] if t >= restarted]
        return fresh_out[0] if fresh_out else None

    tracks = obs.outputs["/tracks"]
    assert obs.wait(lambda: back_at() is not None, 60.0), (
        f"{node} not back {time.monotonic() - killed:.1f} s after the kill; last /tracks "
        f"{time.monotonic() - tracks[-1][0] if tracks else math.inf:.1f} s ago\n"
        f"{launcher.output()}")
    back = back_at()
    assert back is not None
    recovered = obs.wait(lambda: any(shows(m) for _, m in obs.computed(back)), 30.0)
    assert recovered is not None, f"{node}: the planner never saw it back"
    arrivals = [t for t, _ in obs.risks if killed - 1.0 <= t <= recovered]
    silence = max(b - a for a, b in itertools.pairwise(arrivals))
    # The planner's silence is the input's gaps plus the pipeline's answer delay. The replay (a
    # process of this test, on the same 2 shared cores) stalls too at times (0.3 s seen), and
    # no node can answer a frame that has not been sent: the pipeline's part is the longest
    # wait from a /tracks arrival to the next /collision_risk (computed or heartbeat).
    inputs = [t for t, _ in tracks if killed - 1.0 <= t <= recovered]
    answer_delay = max(arrivals[bisect.bisect_right(arrivals, t)] - t
                       for t in inputs if t < arrivals[-1])
    input_gap = max(b - a for a, b in itertools.pairwise(inputs))
    # where the planner waited longest (s after the kill, gap): the failure message names it
    long_gaps = [(round(a - killed, 2), round(b - a, 2))
                 for a, b in itertools.pairwise(arrivals) if b - a > 0.2]
    during = [m for t, m in obs.computed(killed + 1.0) if t < back]
    after = launcher.pids()
    assert launcher.proc.poll() is None, launcher.output()
    assert all(after[o] == before[o] for o in NODES if o != node), (before, after)
    assert all(alive(p) for p in after.values())
    assert re.search(rf"{node} \(pid {before[node]}\) exited with code -9 \(SIGKILL\)",
                     launcher.output())
    # Frames newer than the killed process's last output, answered before a new process could
    # publish (spawned 0.5 s earlier at most): computed without the killed node. (What the old
    # process sent has arrived by the restart, more than 1 s after the kill.)
    if topic is None:
        without = [m for t, m in obs.computed(killed + 0.3) if t < restarted + 0.5]
    else:
        last_output = max(s for t, s in obs.outputs[topic] if t < restarted)
        without = [m for t, m in obs.computed(killed) if t < restarted + 0.5
                   and conv.stamp_to_ns(m.header.stamp) > last_output]
    if topic is not None:  # sfrs_node's /diagnostics says the input stopped
        assert any(st.name == f"sfrs_node: input {topic}" and st.level == DiagnosticStatus.STALE
                   for t, st in obs.diagnostics if killed <= t <= back), f"{topic} never STALE"
    if node == "brs_gate_node":  # never verified safe without a gate
        assert without, "no frame was computed without /brs_gate"
        assert not any(_gated(m) or _safe_by_brs(m) for m in without)
    elif node == "predictor_node":  # HSRS once the last prediction is 0.6 s old
        old_prediction = [m for m in without
                          if conv.stamp_to_ns(m.header.stamp) > last_output + 700_000_000]
        assert old_prediction, "no frame was computed without a usable prediction"
        assert not any(_predicted(m) for m in old_prediction)
        assert all("HSRS fallback" in r.detail for m in old_prediction for r in m.risks
                   if r.status == RiskStatus.DEGRADED)
        assert any(RiskStatus.DEGRADED in statuses(m) for m in old_prediction)
    else:
        assert not without
    obs.spin_for(2.0)
    return {
        "restart_s": restarted - killed, "back_s": back - killed,
        "recovered_s": recovered - killed, "longest_silence_s": silence,
        "longest_answer_delay_s": answer_delay, "longest_tracks_gap_s": input_gap,
        "frames_during": len(during),
        "degraded_frames_during": sum(RiskStatus.DEGRADED in statuses(m) for m in during),
        "safe_by_brs_frames_during": sum(_safe_by_brs(m) for m in during),
        "gaps_over_0.2_s": long_gaps,
    }, (killed, back)


@pytest.mark.slow
def test_kill_each_node_during_a_replay_then_replay_twice(
        domain_env: dict[str, str], launchers: list[Launcher], observer: Observer,
        tmp_path: Path) -> None:
    launcher = Launcher(domain_env, tmp_path / "logs")
    launchers.append(launcher)
    launcher.wait_started()
    obs = observer
    # at 0.8x (75 s for the 60 s bag): each restart takes up to 12 s under load (imports, 2 s of
    # history), and the last node killed must be back while /tracks still flow
    replay = _replay(domain_env, BAGS / "highway_60s", "--rate", "0.8")
    try:
        assert obs.wait(lambda: bool(obs.computed()), 150.0), launcher.output()
        obs.spin_for(3.0)  # the predictor's 2 s of history
        measured: dict[str, dict[str, Any]] = {}
        windows: dict[str, tuple[float, float]] = {}
        for node, topic, shows in KILLS:
            measured[node], windows[node] = _kill_and_watch(obs, launcher, node, topic, shows)
            obs.spin_for(1.0)
        while replay.poll() is None:  # keep taking what arrives (a reader keeps 50)
            obs.spin_for(0.1)
        result = _finish(replay, 10.0)
        obs.spin_for(1.0)
    finally:
        if replay.poll() is None:
            replay.kill()
    for node, m in measured.items():
        print(f"\nfault: kill -9 {node}: " + ", ".join(
            f"{k} {v:.2f}" if isinstance(v, float) else f"{k} {v}" for k, v in m.items()))
    print(f"fault: replay of highway_60s during the kills: {result}")

    # What the planner saw while each node was gone (see also _kill_and_watch): frames kept
    # coming while brs_gate_node or predictor_node was down (every /tracks frame sent was
    # answered, or followed by an answer, within the planner's timeout); silence, longer than
    # its timeout (so it says "risk unknown"), while sfrs_node was down
    assert measured["brs_gate_node"]["longest_answer_delay_s"] < PLANNER_TIMEOUT_S, measured
    assert measured["predictor_node"]["longest_answer_delay_s"] < PLANNER_TIMEOUT_S, measured
    assert measured["sfrs_node"]["longest_silence_s"] > PLANNER_TIMEOUT_S
    assert measured["sfrs_node"]["frames_during"] == 0

    # Nothing vanished without a trace: every /tracks frame between the first and the last
    # answer is answered or counted (skipped / lost) in the next answer, except those sent while
    # no sfrs_node ran: those fall in the silence the planner saw.
    stamps = bag_track_stamps(BAGS / "highway_60s")
    index = {s: i for i, s in enumerate(stamps)}
    answered = sorted({conv.stamp_to_ns(m.header.stamp): m for _, m in obs.computed()
                       if conv.stamp_to_ns(m.header.stamp) in index}.items())
    killed, back = windows["sfrs_node"]
    sent_while_down = sum(killed - 0.5 <= t <= back + 0.5 for t, _ in obs.outputs["/tracks"])
    arrival = {conv.stamp_to_ns(m.header.stamp): t for t, m in obs.computed()}
    mismatches: list[tuple[float, float, int, int, int, float]] = []
    lost_by_observer: list[tuple[float, float, int, int, int, float]] = []
    for (s0, _), (s1, m1) in itertools.pairwise(answered):
        gap = index[s1] - index[s0] - 1
        counted = int(m1.frames_skipped) + int(m1.frames_lost)
        if gap != counted:
            row = ((s0 - stamps[0]) / 1e9, (s1 - stamps[0]) / 1e9, gap,
                   int(m1.frames_skipped), int(m1.frames_lost),
                   round(arrival[s1] - killed, 2))
            # answers published but lost on the way to this observer (its reader fell behind
            # the writer's history): a planner's loss, told apart by the writer's sequence
            # numbers, not a frame the pipeline failed to account for
            if obs.lost_here(arrival[s0], arrival[s1]):
                lost_by_observer.append(row)
            else:
                mismatches.append(row)
    print(f"fault: unaccounted gaps (from s, to s, gap, skipped, lost, arrival after the "
          f"sfrs_node kill): {mismatches}; /tracks sent while sfrs_node was down "
          f"{sent_while_down}; gaps from answers this observer lost: {lost_by_observer}")
    # only across the sfrs_node restart (the new node counts afresh), and at most what was
    # sent while it was down (the replay publishes in bursts when it fell behind)
    assert len(mismatches) <= 1, mismatches
    for _, _, gap, skipped, lost, _ in mismatches:
        assert 0 < gap - skipped - lost <= sent_while_down
    assert result["frames"] == len(stamps)
    # the replay's own account (offline/accounting): the four classes add up, and only frames no
    # answer accounts for are "dropped": those sent while no sfrs_node ran (the restarted node
    # counts afresh), plus at most 1 s of frames still unanswered when the replay stopped waiting
    assert sum(result[k] for k in ("answered", "skipped", "lost", "dropped")) == len(stamps)
    assert 0 < result["dropped"] <= sent_while_down + 25, (result, sent_while_down)

    # Time going backwards: cutin_30_25 (bag time 0..4.84 s) after highway_60s (0..60 s), then
    # again. Each replay restarts the bag's clock; every frame is answered (lockstep).
    cut_stamps = bag_track_stamps(BAGS / "cutin_30_25")
    resets: list[float] = []
    first_estimated: list[float] = []
    for _ in range(2):
        start = time.monotonic()
        replay = _replay(domain_env, BAGS / "cutin_30_25", "--lockstep")
        try:
            while replay.poll() is None:
                obs.spin_for(0.1)
            result = _finish(replay, 10.0)
        finally:
            if replay.poll() is None:
                replay.kill()
        obs.spin_for(1.5)
        assert result == {"frames": len(cut_stamps), "alerts": result["alerts"],
                          "answered": len(cut_stamps), "skipped": 0, "lost": 0, "dropped": 0}
        assert result["alerts"] > 0  # the crash bag still alerts after the jump
        got = {conv.stamp_to_ns(m.header.stamp): m for _, m in obs.computed(start)}
        assert set(cut_stamps) <= set(got)
        estimated = [s for s in cut_stamps if _predicted(got[s])]
        first_estimated.append((estimated[0] - cut_stamps[0]) / 1e9 if estimated else -1.0)
        resets.append(max((_value(s, "time_resets") for t, s in obs.diagnostics
                           if s.name.startswith("predictor_node") and t >= start), default=-1))
    print(f"fault: time going backwards (cutin_30_25 after highway_60s, twice): first ESTIMATED "
          f"{first_estimated[0]:.2f} s / {first_estimated[1]:.2f} s of bag time after the "
          f"jump; predictor time_resets {resets}")
    assert all(0.0 < t <= 3.0 for t in first_estimated)  # DEGRADED (HSRS) until 2 s of history
    assert resets[1] == resets[0] + 1 >= 2
    assert launcher.proc.poll() is None, launcher.output()


def _value(status: Any, key: str) -> float:
    for kv in status.values:
        if kv.key == key:
            return float(kv.value)
    return -1.0


@pytest.mark.slow
def test_a_publisher_that_sends_an_empty_frame(client: Any, live_pipeline: Any) -> None:
    """A broken tracker sends ObjectTrackArray() (stamp 0, frame_id "", all-zero ego, no
    objects) at 25 Hz for 1.5 s between good frames."""
    from .test_reliability import Stream, _cut_in, _far

    stream = Stream(client, start_s=1000.0)
    stream.warm_up()
    last_good = time.monotonic()
    beats = len(client.heartbeats)
    main = "sfrs_node: collision risk"
    diag_mark = len(client.diagnostics[main])

    def bad_messages() -> int:
        return max((int(_value(st, "bad_messages")) for st in client.diagnostics[main]),
                   default=0)

    bad_before = bad_messages()
    sent = 38
    for _ in range(sent):
        client.tracks.publish(ObjectTrackArray())
        client.spin_for(0.04)
    client.spin_for(0.3)
    assert 0 not in client.risks  # never answered with "no risks"
    stale = [(t, m) for t, m in client.heartbeats[beats:]
             if m.monitor_status == CollisionRiskArray.MONITOR_INPUT_STALE]
    assert stale, "the planner was not told that no usable /tracks came"
    beat_after = stale[0][0] - last_good
    # every one counted (the 1 Hz status may come up to 1 s later)
    deadline = time.monotonic() + 3.0
    while bad_messages() - bad_before < sent and time.monotonic() < deadline:
        client.spin_for(0.1)
    bad = bad_messages() - bad_before
    assert bad == sent
    statuses_ = client.diagnostics[main][diag_mark:]
    assert any("bad input message" in st.message for st in statuses_), \
        [st.message for st in statuses_]
    live_pipeline.check_alive()
    # good frames again: answered at once; ESTIMATED once the predictor has history again
    # (its stamp-0 frames went back in time: histories reset)
    resumed = time.monotonic()
    first = stream.send(_cut_in(stream.t()), _far(stream.t(), 10))
    answered_after = client.risk_arrival[first] - resumed
    estimated_after = None
    for _ in range(100):
        t = stream.t()
        stamp = stream.send(_cut_in(t), _far(t, 10))
        if client.risks[stamp].risks[0].status == RiskStatus.ESTIMATED:
            estimated_after = (stamp - first) / 1e9
            break
    print(f"\nfault: empty frames: not answered; heartbeat INPUT_STALE {beat_after:.2f} s after "
          f"the last good frame; sfrs_node bad_messages {bad}; good frames answered again "
          f"after {answered_after:.3f} s, ESTIMATED after {estimated_after} s of frames")
    assert estimated_after is not None
    assert estimated_after <= 3.0
    live_pipeline.check_alive()


@pytest.mark.parametrize("cut", ["header", "half", "footer"])
def test_a_truncated_bag_is_refused_before_publishing(cut: str, tmp_path: Path) -> None:
    """`reach-risk replay` of a cut-off MCAP file: a clear error, exit 1, nothing published
    (no nodes are needed: the bag is read completely before anything is published)."""
    bag = tmp_path / "cutin_30_25"
    shutil.copytree(BAGS / "cutin_30_25", bag)
    mcap = bag / "cutin_30_25.mcap"
    data = mcap.read_bytes()
    size = {"header": 40, "half": len(data) // 2, "footer": len(data) - 10}[cut]
    mcap.write_bytes(data[:size])
    started = time.monotonic()
    done = subprocess.run([str(REACH_RISK), "replay", str(bag), "--connect-timeout", "2"],
                          capture_output=True, text=True, timeout=60, check=False,
                          env=isolated_env(188))
    took = time.monotonic() - started
    print(f"\nfault: truncated bag ({cut}, {size} of {len(data)} bytes): exit "
          f"{done.returncode} after {took:.2f} s: {done.stderr.strip().splitlines()[-1]}")
    assert done.returncode == 1
    assert "cannot read bag" in done.stderr
    assert "truncated" in done.stderr
    assert "nothing was published" in done.stderr
    assert "Traceback" not in done.stderr


@pytest.mark.slow
@pytest.mark.parametrize("fault", ["corrupt_table", "missing_model"])
def test_bad_table_or_model_at_start_under_the_launcher(
        fault: str, domain_env: dict[str, str], launchers: list[Launcher],
        observer: Observer, tmp_path: Path) -> None:
    """A deployment error (missing or corrupt file): the node stops at start naming the file;
    the launcher restarts it (here once, 0.5 s backoff), the other nodes run meanwhile, then it
    gives up: exit 1, every node stopped. The per-node messages for missing and corrupt files
    are tested in test/nodes (test_bad_table_stops_the_node_at_start,
    test_bad_checkpoint_stops_the_node_at_start)."""
    node, key = {"corrupt_table": ("brs_gate_node", "table_path"),
                 "missing_model": ("predictor_node", "model_path")}[fault]
    path = tmp_path / ("table.npz" if fault == "corrupt_table" else "missing.pt")
    if fault == "corrupt_table":
        path.write_bytes(b"PK\x03\x04 a value table cut off here")
    params = tmp_path / "params.yaml"
    params.write_text(f"{node}:\n  ros__parameters:\n    {key}: {path}\n")
    started = time.monotonic()
    launcher = Launcher(domain_env, tmp_path / "logs", "--params-file", str(params),
                        "--max-restarts", "1", "--restart-backoff", "0.5")
    launchers.append(launcher)
    first = launcher.wait_started()
    exited = observer.wait(lambda: f"{node} (pid" in launcher.output()
                           and "exited with code 1" in launcher.output(), 90.0)
    assert exited is not None, launcher.output()
    others = [p for n, p in first.items() if n != node]
    assert all(alive(p) for p in others)  # the others were not taken down by the fault
    observer.wait(lambda: launcher.proc.poll() is not None, 90.0)
    gave_up = time.monotonic()
    assert launcher.proc.wait(timeout=10.0) == 1, launcher.output()
    out = launcher.output()
    assert re.search(rf"error: {node} .* giving up .* stopping the other nodes", out), out
    log = (tmp_path / "logs" / f"{node}.log").read_text(errors="replace")
    assert str(path) in log, log
    pids = set(first.values()) | set(launcher.pids().values())
    assert not any(alive(p) for p in pids)
    heartbeats = [m for _, m in observer.risks if conv.is_heartbeat(m)]
    print(f"\nfault: {fault} at start: {node} exited (code 1) {exited - started:.2f} s after "
          f"the launcher started, launcher exit 1 after {gave_up - started:.2f} s; "
          f"sfrs_node heartbeats meanwhile {len(heartbeats)}; log: "
          + next(line for line in log.splitlines() if str(path) in line)[:200])
