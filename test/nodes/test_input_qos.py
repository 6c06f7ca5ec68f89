"""Input QoS overrides (issue 15, item 7), through real node processes over DDS.

A best-effort tracker cannot reach the default (reliable) /tracks reader: nothing arrives,
and the node says so (``incompatible_publishers`` on the input's /diagnostics status and a log
line naming the parameter). Started with
``qos_overrides.<topic>.subscription.reliability:=best_effort`` the node answers a
best-effort and a reliable publisher alike, and the effective policy is visible through the
parameter service. brs_gate_node (tracks -> /brs_gate) and sfrs_node (tracks ->
/collision_risk) cover both kinds of input subscription (plain callback, and sfrs_node's own
queue draining).

Topics and node names carry this process's id: other test runs may share a domain id.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

rclpy = pytest.importorskip("rclpy")
reach_risk_msgs = pytest.importorskip("reach_risk_msgs")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from reach_risk_msgs.msg import BrsGateArray, CollisionRiskArray, ObjectTrackArray  # noqa: E402

from reach_risk_ros.core.types import Frame, Track  # noqa: E402
from reach_risk_ros.ros.conversions import frame_to_msg, is_heartbeat, stamp_to_ns  # noqa: E402
from reach_risk_ros.ros.qos import override_parameter, qos_for  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
WAIT_S = 60.0  # guards against a hang only
PID = os.getpid()
TRACKS = f"/qos_test_{PID}/tracks"
OUT = {"brs_gate_node": (f"/qos_test_{PID}/brs_gate", BrsGateArray, "gate_topic"),
       "sfrs_node": (f"/qos_test_{PID}/collision_risk", CollisionRiskArray,
                     "collision_risk_topic")}
FRAMES = 20


def _frame(i: int) -> Frame:
    ego = Track(0, x=1.2 * i, y=0.0, vx=30.0, vy=0.0)
    return Frame(50 * 1_000_000_000 + i * 40_000_000, "road", ego,
                 (Track(6, x=60.0 + 1.2 * i, y=3.5, vx=30.0, vy=0.0),))


def _start(node: str, ros_env: dict[str, str], best_effort: bool) -> subprocess.Popen[str]:
    topic, _, param = OUT[node]
    args = [sys.executable, "-m", f"reach_risk_ros.nodes.{node}", "--ros-args",
            "-r", f"__node:={node}_qos_{PID}", "-p", f"tracks_topic:={TRACKS}",
            "-p", f"{param}:={topic}", "-p", "warn_throttle_s:=0.0"]
    if node == "sfrs_node":
        args += ["--params-file", str(REPO / "config" / "sfrs.yaml"),
                 "-p", "wait_for_inputs:=false"]
    if best_effort:
        args += ["-p", f"{override_parameter(TRACKS)}:=best_effort"]
    return subprocess.Popen(args, env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


class _Tracker:
    """Publishes /tracks with a given reliability; records the node's answers by stamp."""

    def __init__(self, node: str, process: subprocess.Popen[str]) -> None:
        self.process = process
        self.node_name = f"{node}_qos_{PID}"
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(f"qos_tracker_{PID}", context=self.context)
        topic, msg_type, _ = OUT[node]
        self.answers: set[int] = set()
        self.inputs: list[dict[str, str]] = []
        self.out = self.node.create_subscription(msg_type, topic, self._on_answer,
                                                 qos_for("/brs_gate"))
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag,
                                      qos_for("/diagnostics"))
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on_answer(self, msg: Any) -> None:
        if isinstance(msg, CollisionRiskArray) and is_heartbeat(msg):
            return
        self.answers.add(stamp_to_ns(msg.header.stamp))

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for s in msg.status:
            if s.name == f"{self.node_name}: input {TRACKS}":
                self.inputs.append({kv.key: kv.value for kv in s.values})

    def spin_until(self, condition: Callable[[], Any], what: str,
                   timeout_s: float = WAIT_S) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition():
            assert self.process.poll() is None, self.process.communicate()
            assert time.monotonic() < deadline, f"timed out waiting for {what}"
            self.executor.spin_once(timeout_sec=0.01)

    def publish(self, reliability: ReliabilityPolicy, first: int) -> list[int]:
        """FRAMES frames at 25 Hz from a publisher of this reliability; their stamps."""
        pub = self.node.create_publisher(
            ObjectTrackArray, TRACKS, QoSProfile(depth=50, reliability=reliability))
        # a matched writer shows up as a subscription of the node; an incompatible one never
        self.spin_until(lambda: self.node.count_subscribers(TRACKS) > 0
                        and self.out.get_publisher_count() > 0, "discovery")
        time.sleep(0.3)  # matching completes on both sides
        stamps = []
        for i in range(first, first + FRAMES):
            pub.publish(frame_to_msg(_frame(i)))
            stamps.append(_frame(i).stamp_ns)
            end = time.monotonic() + 0.04
            while time.monotonic() < end:
                self.executor.spin_once(timeout_sec=0.005)
        self.node.destroy_publisher(pub)
        return stamps

    def parameter(self, name: str) -> Any:
        client = AsyncParameterClient(self.node, self.node_name)
        assert client.wait_for_services(timeout_sec=10.0)
        future = client.get_parameters([name])
        self.executor.spin_until_future_complete(future, timeout_sec=10.0)
        return future.result().values[0].string_value

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.mark.parametrize("node", ["brs_gate_node", "sfrs_node"])
def test_best_effort_override_accepts_both_publishers(
        ros_env: dict[str, str], monkeypatch: pytest.MonkeyPatch, node: str) -> None:
    process = _start(node, ros_env, best_effort=True)
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, ros_env[key])
    tracker = _Tracker(node, process)
    try:
        assert tracker.parameter(override_parameter(TRACKS)) == "best_effort"
        for index, policy in enumerate((ReliabilityPolicy.BEST_EFFORT,
                                        ReliabilityPolicy.RELIABLE)):
            stamps = tracker.publish(policy, index * FRAMES)
            tracker.spin_until(lambda s=stamps: s[-1] in tracker.answers,
                               f"the answer to the last {policy.name} frame", timeout_s=30.0)
            answered = [s for s in stamps if s in tracker.answers]
            # best effort may drop on a loaded machine, localhost rarely does
            assert len(answered) >= FRAMES // 2, (policy.name, len(answered))
        tracker.spin_until(lambda: tracker.inputs, "/diagnostics of the input")
        assert tracker.inputs[-1]["incompatible_publishers"] == "0"
    finally:
        tracker.close()
        process.terminate()
        process.communicate(timeout=10)


def test_default_reliable_reader_reports_a_best_effort_tracker(
        ros_env: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> None:
    process = _start("brs_gate_node", ros_env, best_effort=False)
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, ros_env[key])
    tracker = _Tracker("brs_gate_node", process)
    try:
        assert tracker.parameter(override_parameter(TRACKS)) == "reliable"
        pub = tracker.node.create_publisher(
            ObjectTrackArray, TRACKS,
            QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT))
        tracker.spin_until(lambda: any(d["incompatible_publishers"] != "0"
                                       for d in tracker.inputs),
                           "incompatible_publishers on /diagnostics", timeout_s=30.0)
        for i in range(FRAMES):
            pub.publish(frame_to_msg(_frame(i)))
            tracker.executor.spin_once(timeout_sec=0.04)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            tracker.executor.spin_once(timeout_sec=0.02)
        assert not tracker.answers  # DDS does not match them: nothing came through
        assert tracker.inputs[-1]["messages"] == "0"
        assert tracker.inputs[-1]["state"] == "no_input_yet"
        tracker.node.destroy_publisher(pub)
        # a reliable tracker is answered by the same node
        stamps = tracker.publish(ReliabilityPolicy.RELIABLE, FRAMES)
        tracker.spin_until(lambda: stamps[-1] in tracker.answers, "the reliable frames")
        assert all(s in tracker.answers for s in stamps)
    finally:
        tracker.close()
        process.terminate()
        out, err = process.communicate(timeout=10)
    assert "offer an incompatible QoS (RELIABILITY)" in err + out
    assert f"-p {override_parameter(TRACKS)}:=best_effort" in err + out
