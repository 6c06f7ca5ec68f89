"""The real sfrs_node over DDS when /tracks comes faster than it computes (100 Hz, 12 vehicles).

``frame_policy`` latest (the default): the node computes the newest due frame and skips the older
ones; every frame sent is either published or counted in ``frames_skipped`` / ``frames_lost`` of
the next output, exactly the frames between two outputs, and /diagnostics says so. ``all``:
every frame is computed in order; what the DDS queue (depth 50) drops is counted as lost.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

rclpy = pytest.importorskip("rclpy")
reach_risk_msgs = pytest.importorskip("reach_risk_msgs")

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from reach_risk_msgs.msg import (  # noqa: E402
    AccelPredictionArray,
    BrsGateArray,
    CollisionRiskArray,
    ObjectTrackArray,
)

from reach_risk_ros.core.types import (  # noqa: E402
    Frame,
    GateFrame,
    GateResult,
    GateStatus,
    Maneuver,
    PredictionFrame,
    Track,
)
from reach_risk_ros.ros.conversions import (  # noqa: E402
    frame_to_msg,
    gate_frame_to_msg,
    is_heartbeat,
    prediction_frame_to_msg,
    stamp_to_ns,
)
from reach_risk_ros.ros.qos import qos_for  # noqa: E402

from ..core.sfrs.conftest import make_prediction  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
NS = 1_000_000_000
BURST = 100
PERIOD_S = 0.01  # 100 Hz
VEHICLES = 12
EGO = Track(0, x=0.0, y=0.0, vx=30.0, vy=0.0)


def _inputs(i: int) -> tuple[Frame, GateFrame, PredictionFrame]:
    """Frame ``i``: 12 vehicles near the ego, none verified safe, each with a prediction."""
    stamp = 20 * NS + i * NS // 100
    s = i / 100
    objects = tuple(Track(10 + k, x=8.0 + 4.0 * k + 27.0 * s, y=(-3.5, 3.5)[k % 2],
                          vx=27.0, vy=0.0) for k in range(VEHICLES))
    ego = Track(0, x=30.0 * s, y=0.0, vx=30.0, vy=0.0)
    gates = tuple(GateResult(t.id, -1.0, False, GateStatus.IN_DOMAIN) for t in objects)
    preds = tuple(make_prediction(t.id, modes=((Maneuver.KEEP, 1.0, 0.0, 0.0, 0.8, 0.3, 0.0),))
                  for t in objects)
    return (Frame(stamp, "road", ego, objects), GateFrame(stamp, "road", gates),
            PredictionFrame(stamp, "road", preds))


class _Driver:
    """Publishes what the predictor and gate nodes would, records the node's outputs."""

    def __init__(self, process: subprocess.Popen[str]) -> None:
        self.process = process
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("sfrs_overload_driver", context=self.context)
        n = self.node
        self.tracks = n.create_publisher(ObjectTrackArray, "/tracks", qos_for("/tracks"))
        self.preds = n.create_publisher(AccelPredictionArray, "/predictions",
                                        qos_for("/predictions"))
        self.gates = n.create_publisher(BrsGateArray, "/brs_gate", qos_for("/brs_gate"))
        self.outputs: list[tuple[int, int, int]] = []  # (stamp, frames_skipped, frames_lost)
        self.arrival: dict[int, float] = {}
        self.diagnostics: list[Any] = []
        self._subs = [
            n.create_subscription(CollisionRiskArray, "/collision_risk", self._on_risk,
                                  qos_for("/collision_risk")),
            n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag,
                                  qos_for("/diagnostics")),
        ]
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(n)

    def _on_risk(self, msg: CollisionRiskArray) -> None:
        if is_heartbeat(msg):  # /tracks stale (before the first frame): no frame computed
            return
        stamp = stamp_to_ns(msg.header.stamp)
        self.outputs.append((stamp, msg.frames_skipped, msg.frames_lost))
        self.arrival[stamp] = time.monotonic()

    def _on_diag(self, msg: DiagnosticArray) -> None:
        self.diagnostics += [s for s in msg.status if s.name == "sfrs_node: collision risk"]

    def spin_until(self, condition: Any, timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition():
            assert self.process.poll() is None, self.process.communicate()[1]
            assert time.monotonic() < deadline, f"timed out waiting for {what}"
            self.executor.spin_once(timeout_sec=0.01)

    def send(self, i: int) -> None:
        frame, gate, pred = _inputs(i)
        self.tracks.publish(frame_to_msg(frame))
        self.gates.publish(gate_frame_to_msg(gate))
        self.preds.publish(prediction_frame_to_msg(pred))

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _run(ros_env: dict[str, str], monkeypatch: pytest.MonkeyPatch,
         policy: str, burst: int = BURST) -> tuple[_Driver, list[int], float]:
    """Start the node, one frame in step, then ``burst`` frames at 100 Hz; the driver and
    stamps."""
    process = subprocess.Popen(
        [sys.executable, "-m", "reach_risk_ros.nodes.sfrs_node", "--ros-args",
         "--params-file", str(REPO / "config" / "sfrs.yaml"), "-p", f"frame_policy:={policy}",
         "-p", "warn_throttle_s:=0.0",
         # every vehicle's SFRS is built (most of them could not reach the ego and would cost
         # nothing): a known, heavy load per frame
         "-p", "build_out_of_reach:=true"],
        env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, ros_env[key])
    driver = _Driver(process)
    driver.spin_until(lambda: all(p.get_subscription_count() > 0
                                  for p in (driver.tracks, driver.preds, driver.gates))
                      and all(s.get_publisher_count() > 0 for s in driver._subs), 60.0,
                      "discovery")
    driver.send(0)  # in step: the first frame is computed, nothing skipped
    driver.spin_until(lambda: driver.outputs, 60.0, "the first /collision_risk")
    stamps = [_inputs(i)[0].stamp_ns for i in range(burst + 1)]
    start = time.monotonic()
    for i in range(1, burst + 1):
        driver.send(i)
        while time.monotonic() < start + i * PERIOD_S:
            driver.executor.spin_once(timeout_sec=0.002)
    return driver, stamps, time.monotonic()


def _check_accounting(driver: _Driver, stamps: list[int]) -> None:
    """Between two outputs exactly the skipped + lost frames; all frames accounted for."""
    index = {s: i for i, s in enumerate(stamps)}
    published = [s for s, _, _ in driver.outputs]
    assert published == sorted(set(published)), "outputs out of order or repeated"
    assert published[0] == stamps[0]
    assert published[-1] == stamps[-1], "the newest frame was not computed"
    for (prev, _, _), (stamp, skipped, lost) in zip(driver.outputs, driver.outputs[1:],
                                                      strict=False):
        assert index[stamp] - index[prev] - 1 == skipped + lost, (prev, stamp, skipped, lost)
    total = len(published) + sum(s for _, s, _ in driver.outputs) + sum(
        lo for _, _, lo in driver.outputs)
    assert total == len(stamps)


def _diagnosed(driver: _Driver, key: str, value: int) -> bool:
    return any({v.key: v.value for v in s.values}.get(key) == str(value)
               for s in driver.diagnostics)


@pytest.mark.slow
def test_latest_skips_older_frames_and_reports_them(
        ros_env: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> None:
    driver, stamps, sent_at = _run(ros_env, monkeypatch, "latest")
    try:
        driver.spin_until(lambda: driver.outputs[-1][0] == stamps[-1], 60.0, "the last frame")
        latency_s = driver.arrival[stamps[-1]] - sent_at
        _check_accounting(driver, stamps)
        skipped = sum(s for _, s, _ in driver.outputs)
        assert skipped > BURST // 2, driver.outputs  # the node cannot compute 100 frames/s
        assert len(driver.outputs) - 1 + skipped + sum(lo for _, _, lo in driver.outputs) \
            == BURST
        # diagnostics: the totals, WARN with the reason while skipping
        driver.spin_until(lambda: _diagnosed(driver, "frames_skipped", skipped), 10.0,
                          "/diagnostics with the skipped total")
        warn = [s for s in driver.diagnostics
                if {v.key: v.value for v in s.values}.get("frames_skipped_last_period", "0")
                != "0"]
        assert warn, "no /diagnostics reported skipping in a period"
        # WARN, or ERROR once /tracks is stale after the burst (the reason still said)
        assert all(s.level in (DiagnosticStatus.WARN, DiagnosticStatus.ERROR)
                   and "behind" in s.message for s in warn)
        assert all("/tracks stale" in s.message for s in warn
                   if s.level == DiagnosticStatus.ERROR)
        values = {v.key: v.value for v in driver.diagnostics[-1].values}
        assert values["frame_policy"] == "latest"
        assert values["lost_frame_detection"] == "on"
        # computing only the newest keeps the last frame's latency near one compute time
        compute_s = max(float({v.key: v.value for v in s.values}["last_compute_ms"] or 0)
                        for s in driver.diagnostics) / 1e3
        assert latency_s < 4.0 * compute_s + 1.0, (latency_s, compute_s)
    finally:
        driver.close()
        driver.process.terminate()
        driver.process.wait(timeout=10)


@pytest.mark.slow
def test_all_computes_in_order_and_counts_what_dds_dropped(
        ros_env: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> None:
    # 2 s at 100 Hz: the queue of 50 overflows unless the node computes 75 frames/s (1 s was
    # too short once on a fast moment: a clean-clone CI run lost nothing)
    driver, stamps, _ = _run(ros_env, monkeypatch, "all", burst=2 * BURST)
    try:
        driver.spin_until(lambda: driver.outputs[-1][0] == stamps[-1], 300.0, "the last frame")
        _check_accounting(driver, stamps)
        assert {s for _, s, _ in driver.outputs} == {0}  # nothing skipped by this policy
        lost = sum(lo for _, _, lo in driver.outputs)
        print(f"\noverload, frame_policy all: {lost} of {2 * BURST} frames lost before the node")
        assert lost > 0, "the burst did not overflow the queue of 50: test too weak"
        driver.spin_until(lambda: _diagnosed(driver, "frames_lost", lost), 10.0,
                          "/diagnostics with the lost total")
    finally:
        driver.close()
        driver.process.terminate()
        driver.process.wait(timeout=10)
