""""No data" is never "no risk" (issue 15, item 2), through real node processes over DDS.

sfrs_node: before the first /tracks it publishes /collision_risk heartbeats with
MONITOR_NO_INPUT_YET and /diagnostics ERROR (the /tracks input STALE); while /tracks flows the
outputs are MONITOR_OK (``tracks_age_s`` 0) and the input status OK with its rate;
within 1 s of /tracks stopping a heartbeat with MONITOR_INPUT_STALE arrives and /diagnostics is
ERROR / STALE; when /tracks resumes, outputs and /diagnostics are OK again. Also under
``use_sim_time`` with the /clock frozen (a paused replay): ages are wall-clock ages at arrival,
heartbeats carry the node clock (the last /clock). brs_gate_node and predictor_node report
the same staleness on /diagnostics.

Topics and node names carry this process's id: other test runs on the machine may share a
domain id.
"""

from __future__ import annotations

import itertools
import math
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

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from reach_risk_msgs.msg import CollisionRiskArray, ObjectTrackArray  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from reach_risk_ros.core.types import Frame, Track  # noqa: E402
from reach_risk_ros.ros.conversions import frame_to_msg, ns_to_stamp, stamp_to_ns  # noqa: E402
from reach_risk_ros.ros.qos import qos_for  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
WAIT_S = 60.0  # guards against a hang only
PID = os.getpid()
TRACKS = f"/stale_test_{PID}/tracks"
RISK = f"/stale_test_{PID}/collision_risk"
STEP_NS = 40_000_000  # 25 Hz
STOP_REPORT_S = 1.0   # the issue: reported within 1 s of /tracks stopping
FRAMES = 60           # 2.4 s at 25 Hz: at least one 1 Hz /diagnostics tick while flowing
OK, ERROR, STALE = DiagnosticStatus.OK, DiagnosticStatus.ERROR, DiagnosticStatus.STALE


def _frame(i: int) -> Frame:
    ego = Track(0, x=30.0 * i * 0.04, y=0.0, vx=30.0, vy=0.0)
    far = Track(6, x=60.0 + 30.0 * i * 0.04, y=3.5, vx=30.0, vy=0.0)
    return Frame(100 * 1_000_000_000 + i * STEP_NS, "road", ego, (far,))


class _Driver:
    """Test side: publishes /tracks (and /clock), records /collision_risk and /diagnostics."""

    def __init__(self, process: subprocess.Popen[str], node_name: str) -> None:
        self.process = process
        self.node_name = node_name
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(f"stale_driver_{PID}", context=self.context)
        self.tracks = self.node.create_publisher(ObjectTrackArray, TRACKS, qos_for("/tracks"))
        self.clock = self.node.create_publisher(Clock, "/clock", qos_for("/clock"))
        self.risks: list[tuple[float, CollisionRiskArray]] = []
        self.diagnostics: list[tuple[float, dict[str, DiagnosticStatus]]] = []
        self.subs = [
            self.node.create_subscription(
                CollisionRiskArray, RISK, lambda m: self.risks.append((time.monotonic(), m)),
                qos_for("/collision_risk")),
            self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag,
                                          qos_for("/diagnostics")),
        ]
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        mine = {s.name: s for s in msg.status if s.name.startswith(f"{self.node_name}:")}
        if mine:
            self.diagnostics.append((time.monotonic(), mine))

    def spin_until(self, condition: Callable[[], Any], what: str,
                   timeout_s: float = WAIT_S) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition():
            assert self.process.poll() is None, self.process.communicate()
            assert time.monotonic() < deadline, f"timed out waiting for {what}"
            self.executor.spin_once(timeout_sec=0.01)

    def stream(self, first: int, count: int, sim_time: bool) -> float:
        """``count`` frames at 25 Hz from index ``first``; the wall time of the last send."""
        last = time.monotonic()
        for i in range(first, first + count):
            frame = _frame(i)
            if sim_time:
                self.clock.publish(Clock(clock=ns_to_stamp(frame.stamp_ns)))
            self.tracks.publish(frame_to_msg(frame))
            last = time.monotonic()
            while time.monotonic() < last + 0.04:
                self.executor.spin_once(timeout_sec=0.005)
        return last

    def status(self, after: float, name: str) -> list[tuple[float, DiagnosticStatus]]:
        """Statuses ``<node>: <name>`` received after the wall time ``after``."""
        full = f"{self.node_name}: {name}"
        return [(t, d[full]) for t, d in self.diagnostics if t > after and full in d]

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _values(status: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


@pytest.mark.parametrize("sim_time", [False, True], ids=["wall_clock", "use_sim_time"])
def test_sfrs_node_says_when_tracks_stop(ros_env: dict[str, str],
                                         monkeypatch: pytest.MonkeyPatch,
                                         sim_time: bool) -> None:
    name = f"sfrs_stale_{PID}"
    process = subprocess.Popen(
        [sys.executable, "-m", "reach_risk_ros.nodes.sfrs_node", "--ros-args",
         "-r", f"__node:={name}", "--params-file", str(REPO / "config" / "sfrs.yaml"),
         "-p", f"tracks_topic:={TRACKS}", "-p", f"collision_risk_topic:={RISK}",
         "-p", f"use_sim_time:={str(sim_time).lower()}",
         # no predictor, no gate here: frames are released at once (DEGRADED, HSRS)
         "-p", "wait_for_inputs:=false"],
        env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, ros_env[key])
    driver = _Driver(process, name)
    try:
        # before the first /tracks: heartbeats "no input yet", /diagnostics ERROR
        driver.spin_until(lambda: driver.risks and driver.status(0.0, "input " + TRACKS),
                          "the first heartbeat and /diagnostics")
        _, first = driver.risks[0]
        assert first.monitor_status == CollisionRiskArray.MONITOR_NO_INPUT_YET
        assert list(first.risks) == []
        assert not first.alert
        assert math.isnan(first.max_collision_probability)
        assert math.isinf(first.tracks_age_s)
        _, main = driver.status(0.0, "collision risk")[-1]
        assert main.level == ERROR, main
        assert f"input {TRACKS} stale: no message yet" in main.message
        _, tracks = driver.status(0.0, "input " + TRACKS)[-1]
        assert tracks.level == STALE
        assert _values(tracks)["last_age_s"] == "never"

        # /tracks flows for 2.4 s: computed frames, input OK at ~25 Hz
        driver.spin_until(lambda: driver.tracks.get_subscription_count() > 0, "discovery")
        started = time.monotonic()
        stopped_at = driver.stream(0, FRAMES, sim_time)
        last = _frame(FRAMES - 1).stamp_ns
        driver.spin_until(lambda: any(stamp_to_ns(m.header.stamp) == last
                                      for _, m in driver.risks), "the last frame's output")
        computed = [m for t, m in driver.risks if t > started
                    and m.monitor_status == CollisionRiskArray.MONITOR_OK]
        # every frame computed or reported as skipped (a loaded machine may fall behind)
        assert len(computed) + sum(m.frames_skipped + m.frames_lost for m in computed) \
            == FRAMES
        assert all(m.tracks_age_s == 0.0 for m in computed)  # deterministic: see the .msg
        flowing = [s for t, s in driver.status(started + 0.6, "input " + TRACKS)
                   if t < stopped_at]
        assert flowing, "no /diagnostics while /tracks flowed"
        assert all(s.level == OK for s in flowing), [s.message for s in flowing]
        assert 15.0 <= float(_values(flowing[-1])["rate_hz"]) <= 30.0, _values(flowing[-1])
        assert all(s.level != ERROR for _, s in driver.status(started + 0.6, "collision risk")
                   if _ < stopped_at)

        # stop: within 1 s a stale heartbeat and /diagnostics ERROR + STALE
        def stale_heartbeat() -> Any:
            return next((t for t, m in driver.risks if t > stopped_at and
                         m.monitor_status == CollisionRiskArray.MONITOR_INPUT_STALE), None)

        def error_and_stale() -> Any:
            main = [t for t, s in driver.status(stopped_at, "collision risk")
                    if s.level == ERROR]
            tracks = [t for t, s in driver.status(stopped_at, "input " + TRACKS)
                      if s.level == STALE]
            return max(main[0], tracks[0]) if main and tracks else None

        driver.spin_until(lambda: stale_heartbeat() and error_and_stale(),
                          "heartbeat and ERROR after the stop", timeout_s=10.0)
        print(f"\nafter the last /tracks: stale heartbeat {stale_heartbeat() - stopped_at:.3f} s,"
              f" ERROR + STALE {error_and_stale() - stopped_at:.3f} s")
        assert stale_heartbeat() - stopped_at < STOP_REPORT_S
        assert error_and_stale() - stopped_at < STOP_REPORT_S
        beat = next(m for t, m in driver.risks if t > stopped_at and m.monitor_status
                    == CollisionRiskArray.MONITOR_INPUT_STALE)
        assert list(beat.risks) == []
        assert not beat.alert
        assert math.isnan(beat.max_collision_probability)
        assert 0.5 <= beat.tracks_age_s < STOP_REPORT_S
        assert beat.header.frame_id == "road"
        if sim_time:  # the node clock stands at the last /clock while the replay is paused
            assert stamp_to_ns(beat.header.stamp) == last
        _, main = driver.status(stopped_at, "collision risk")[-1]
        assert f"input {TRACKS} stale: no message for" in main.message
        assert "risk unknown, not zero" in main.message
        # heartbeats keep coming while stale (every heartbeat_period_s = 0.2 s)
        def beats() -> list[float]:
            return [t for t, m in driver.risks if t > stopped_at
                    and m.monitor_status == CollisionRiskArray.MONITOR_INPUT_STALE]

        driver.spin_until(lambda: len(beats()) >= 4, "further heartbeats", timeout_s=5.0)
        assert max(b - a for a, b in itertools.pairwise(beats())) < 0.5

        # resume: computed frames and OK again
        resumed = time.monotonic()
        driver.stream(FRAMES, 10, sim_time)
        driver.spin_until(lambda: any(t > resumed and stamp_to_ns(m.header.stamp)
                                      == _frame(FRAMES + 9).stamp_ns for t, m in driver.risks),
                          "outputs after resuming")
        after = [m for t, m in driver.risks if t > resumed + 0.1]
        assert after
        assert all(m.monitor_status == CollisionRiskArray.MONITOR_OK for m in after)
        driver.spin_until(lambda: any(s.level == OK for _, s in
                                      driver.status(resumed, "input " + TRACKS)),
                          "/tracks OK again", timeout_s=5.0)
        assert process.poll() is None
    finally:
        driver.close()
        process.terminate()
        out, err = process.communicate(timeout=10)
    assert f"{TRACKS} stopped: no message for" in err + out


@pytest.mark.parametrize("node", ["brs_gate_node", "predictor_node"])
def test_other_nodes_report_tracks_staleness(ros_env: dict[str, str],
                                             monkeypatch: pytest.MonkeyPatch,
                                             node: str) -> None:
    name = f"{node}_stale_{PID}"
    process = subprocess.Popen(
        [sys.executable, "-m", f"reach_risk_ros.nodes.{node}", "--ros-args",
         "-r", f"__node:={name}", "-p", f"tracks_topic:={TRACKS}"],
        env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, ros_env[key])
    driver = _Driver(process, name)
    try:
        driver.spin_until(lambda: driver.status(0.0, "input " + TRACKS)
                          and driver.tracks.get_subscription_count() > 0, "discovery")
        main = next(s for d in driver.diagnostics[::-1] for s in d[1].values()
                    if "input" not in s.name)
        assert main.level == ERROR
        assert "no message yet" in main.message
        started = time.monotonic()
        stopped_at = driver.stream(0, FRAMES, sim_time=False)
        flowing = [s for t, s in driver.status(started + 0.6, "input " + TRACKS)
                   if t < stopped_at]
        assert flowing
        assert all(s.level == OK for s in flowing), [s.message for s in flowing]

        def stale() -> Any:
            return next((t for t, s in driver.status(stopped_at, "input " + TRACKS)
                         if s.level == STALE), None)

        driver.spin_until(stale, "STALE after the stop", timeout_s=10.0)
        assert stale() - stopped_at < STOP_REPORT_S
        mains = [(t, s) for t, d in driver.diagnostics if t > stopped_at
                 for s in d.values() if "input" not in s.name]
        assert any(s.level == ERROR and t - stopped_at < STOP_REPORT_S for t, s in mains)
        assert int(_values(driver.status(stopped_at, "input " + TRACKS)[-1][1])["messages"]) \
            == FRAMES
    finally:
        driver.close()
        process.terminate()
        process.communicate(timeout=10)
