"""The SFRS node over real DDS (node as a subprocess): one CollisionRisk per object in input
order with the input stamp, values equal to the core RiskMonitor's, the alert, the markers, and
the HSRS fallback after the input wait when no prediction and no gate arrive."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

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
from std_msgs.msg import Bool  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

from reach_risk_ros.core.sfrs.config import load_sfrs_config  # noqa: E402
from reach_risk_ros.core.sfrs.monitor import MonitorConfig, RiskMonitor  # noqa: E402
from reach_risk_ros.core.types import (  # noqa: E402
    Frame,
    GateFrame,
    GateResult,
    GateStatus,
    Maneuver,
    PredictionFrame,
    RiskStatus,
    Track,
)
from reach_risk_ros.ros.conversions import (  # noqa: E402
    frame_to_msg,
    gate_frame_to_msg,
    is_heartbeat,
    prediction_frame_to_msg,
)
from reach_risk_ros.ros.qos import qos_for  # noqa: E402

from ..core.sfrs.conftest import make_prediction  # noqa: E402

WAIT_S = 30.0  # guards against a hang only
REPO = Path(__file__).resolve().parents[2]
NS = 1_000_000_000
EGO = Track(0, x=0.0, y=0.0, vx=30.0, vy=0.0)
CUT_IN = Track(5, x=12.0, y=-3.5, vx=26.0, vy=0.9)
FAR = Track(6, x=60.0, y=3.5, vx=33.0, vy=0.0)
BAD = Track(7, x=math.nan, y=0.0, vx=30.0, vy=0.0)
PRED = make_prediction(5, modes=((Maneuver.LEFT, 0.8, 0.0, 0.6, 0.8, 0.4, 0.1),
                                 (Maneuver.KEEP, 0.2, 0.0, 0.0, 0.8, 0.3, 0.0)))
GATES = (GateResult(5, -1.0, False, GateStatus.IN_DOMAIN),
         GateResult(6, 3.2, True, GateStatus.IN_DOMAIN))


def _spin_until(executor: object, condition: object, process: subprocess.Popen[str],
                what: str) -> None:
    deadline = time.monotonic() + WAIT_S
    while not condition():  # type: ignore[operator]
        assert process.poll() is None, process.communicate()[1]
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        executor.spin_once(timeout_sec=0.05)  # type: ignore[attr-defined]


def test_node_publishes_the_monitor_risks(
    ros_env: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    process = subprocess.Popen(
        [sys.executable, "-m", "reach_risk_ros.nodes.sfrs_node", "--ros-args",
         "--params-file", str(REPO / "config" / "sfrs.yaml"), "-p", "alert_threshold:=0.05",
         "-p", "input_wait_s:=0.2"],
        env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, ros_env[key])
    context = rclpy.context.Context()
    rclpy.init(context=context)
    risks: list[CollisionRiskArray] = []
    alerts: list[Bool] = []
    markers: list[MarkerArray] = []
    diagnostics: list[DiagnosticArray] = []
    try:
        node = rclpy.create_node("sfrs_test_driver", context=context)
        pubs = {
            "tracks": node.create_publisher(ObjectTrackArray, "/tracks", qos_for("/tracks")),
            "predictions": node.create_publisher(AccelPredictionArray, "/predictions",
                                                 qos_for("/predictions")),
            "gate": node.create_publisher(BrsGateArray, "/brs_gate", qos_for("/brs_gate")),
        }
        subs = [
            # computed frames only: heartbeats (no /tracks yet) are test_input_staleness's
            node.create_subscription(CollisionRiskArray, "/collision_risk",
                                     lambda m: None if is_heartbeat(m) else risks.append(m),
                                     qos_for("/collision_risk")),
            node.create_subscription(Bool, "/collision_alert", alerts.append,
                                     qos_for("/collision_alert")),
            node.create_subscription(MarkerArray, "/risk_markers", markers.append,
                                     qos_for("/risk_markers")),
            node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append,
                                     qos_for("/diagnostics")),
        ]
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        _spin_until(executor, lambda: all(p.get_subscription_count() > 0 for p in pubs.values())
                    and all(s.get_publisher_count() > 0 for s in subs), process, "discovery")

        frame = Frame(10 * NS, "road", EGO, (CUT_IN, FAR, BAD))
        # tracks first: the frame waits for its own gate and prediction
        pubs["tracks"].publish(frame_to_msg(frame))
        pubs["gate"].publish(gate_frame_to_msg(GateFrame(10 * NS, "road", GATES)))
        pubs["predictions"].publish(
            prediction_frame_to_msg(PredictionFrame(10 * NS, "road", (PRED,))))
        _spin_until(executor, lambda: risks and alerts and markers, process, "/collision_risk")

        expected = RiskMonitor(load_sfrs_config(), MonitorConfig(alert_threshold=0.05))
        expected.add_tracks(frame)
        expected.add_gate(GateFrame(10 * NS, "road", GATES))
        want = expected.add_predictions(PredictionFrame(10 * NS, "road", (PRED,)))[0]

        out = risks[0]
        assert out.header.stamp.sec == 10
        assert out.header.stamp.nanosec == 0
        assert out.header.frame_id == "road"
        assert [r.object_id for r in out.risks] == [5, 6, 7]
        assert [r.status for r in out.risks] == [RiskStatus.ESTIMATED, RiskStatus.SAFE_BY_BRS,
                                                 RiskStatus.INVALID_INPUT]
        cut = out.risks[0]
        assert cut.method == "psrs-5beta"
        assert cut.collision_probability == pytest.approx(
            want.risks.risks[0].collision_probability, abs=1e-12)
        assert list(cut.step_probabilities) == pytest.approx(
            list(want.risks.risks[0].step_probabilities), abs=1e-12)
        assert cut.collision_probability > 0.0
        assert out.alert == want.risks.alert
        assert out.max_collision_probability == pytest.approx(cut.collision_probability)
        assert alerts[0].data == want.risks.alert
        lists = [m for m in markers[0].markers if m.action == Marker.ADD]
        assert markers[0].markers[0].action == Marker.DELETEALL
        assert {m.type for m in lists} == {Marker.CUBE_LIST}
        assert {m.ns for m in lists} == {"sfrs/5"}
        # one CUBE_LIST per step, one cube (point + colour) per cell above the threshold
        assert sorted(m.id for m in lists) == sorted({c.step for c in want.cells})
        cubes = [(m.id, p.x, p.y) for m in lists for p in m.points]
        assert sorted(cubes) == sorted((c.step, c.x_m, c.y_m) for c in want.cells)
        assert sum(len(m.colors) for m in lists) == len(want.cells) > 0

        # a frame 1.5 s later with no prediction and no gate: released after input_wait_s,
        # the prediction is too old -> HSRS fallback for both vehicles, nothing SAFE_BY_BRS
        later = Frame(11 * NS + NS // 2, "road", EGO, (CUT_IN, FAR))
        pubs["tracks"].publish(frame_to_msg(later))
        _spin_until(executor, lambda: len(risks) >= 2, process, "the released frame")
        second = risks[1]
        assert (second.header.stamp.sec, second.header.stamp.nanosec) == (11, 500_000_000)
        assert [r.status for r in second.risks] == [RiskStatus.DEGRADED, RiskStatus.DEGRADED]
        assert [r.method for r in second.risks] == ["hsrs", "hsrs"]
        assert "too old" in second.risks[0].detail
        assert "no prediction" in second.risks[1].detail

        def diagnosed() -> bool:
            for d in diagnostics:
                for s in d.status:
                    values = {v.key: v.value for v in s.values}
                    if s.name == "sfrs_node: collision risk" and values.get("frames") == "2":
                        return True
            return False

        _spin_until(executor, diagnosed, process, "/diagnostics")
        last = next(s for d in reversed(diagnostics) for s in d.status)
        assert last.name == "sfrs_node: collision risk"  # the node's status comes first
        # the last frame was DEGRADED: WARN, or ERROR once /tracks (stopped here) is stale
        assert "degraded: last frame {'DEGRADED': 2}" in last.message
        assert last.level == DiagnosticStatus.WARN or (
            last.level == DiagnosticStatus.ERROR and "/tracks stale" in last.message), last
        assert {v.key: v.value for v in last.values}["status_DEGRADED"] == "2"
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        process.terminate()
        process.wait(timeout=10)


def test_bad_config_file_stops_the_node(ros_env: dict[str, str], tmp_path: Path) -> None:
    broken = tmp_path / "broken.yaml"
    broken.write_text("sfrs_node:\n  ros__parameters:\n    grid: {}\n")
    process = subprocess.run(
        [sys.executable, "-m", "reach_risk_ros.nodes.sfrs_node", "--ros-args",
         "-p", f"config_file:={broken}"],
        env=ros_env, capture_output=True, text=True, timeout=WAIT_S, check=False,
    )
    assert process.returncode == 1
    assert "sfrs_node: fatal" in process.stderr
    assert str(broken) in process.stderr
    assert "grid.x_m: need min, max, step" in process.stderr


def test_diagnostic_reasons_cover_the_last_period_only() -> None:
    """One bad message, skipped or lost frame makes one WARN period, not a WARN forever; a
    degraded status counts while the last frame has it."""
    from reach_risk_ros.ros.diagnostics import PeriodCounts
    from reach_risk_ros.ros.sfrs_report import diagnostic_reasons

    assert diagnostic_reasons({"ESTIMATED": 3, "SAFE_BY_BRS": 1}, 0, 0, 0) == []
    # what _publish_diagnostics does each period: running totals (skipped, lost, bad messages)
    period = PeriodCounts(3)
    first = period.advance((0, 0, 1))  # one bad message so far
    assert diagnostic_reasons({"ESTIMATED": 3}, *first) == [
        "1 bad input message(s) skipped in the last period"]
    # the period after: the same totals, nothing new -> OK again
    assert diagnostic_reasons({"ESTIMATED": 3}, *period.advance((0, 0, 1))) == []
    assert period.advance((5, 1, 1)) == (5, 1, 0)
    reasons = diagnostic_reasons({"DEGRADED": 2, "ESTIMATED": 1}, 4, 1, 0)
    assert reasons == ["degraded: last frame {'DEGRADED': 2}",
                       "behind: skipped 4 /tracks frames in the last period",
                       "lost 1 /tracks frames before the node in the last period"]


def test_inputs_in_another_frame_are_refused_counted_and_logged(
    ros_env: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """expected_frame_id (default road), end to end: /tracks in "map" -> every vehicle
    INVALID_INPUT naming both frames; an /ego_plan in "map" is not used (constant-velocity
    ego, said in detail); both counted on /diagnostics (WARN) and logged."""
    from nav_msgs.msg import Path as PathMsg

    from reach_risk_ros.core.types import EgoPlan, PlanPose
    from reach_risk_ros.ros.conversions import ego_plan_to_msg

    process = subprocess.Popen(
        [sys.executable, "-m", "reach_risk_ros.nodes.sfrs_node", "--ros-args",
         "--params-file", str(REPO / "config" / "sfrs.yaml"), "-p", "input_wait_s:=0.2"],
        env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, ros_env[key])
    context = rclpy.context.Context()
    rclpy.init(context=context)
    risks: list[CollisionRiskArray] = []
    statuses: list[DiagnosticStatus] = []
    try:
        node = rclpy.create_node("sfrs_frame_driver", context=context)
        tracks = node.create_publisher(ObjectTrackArray, "/tracks", qos_for("/tracks"))
        plans = node.create_publisher(PathMsg, "/ego_plan", qos_for("/ego_plan"))
        gates = node.create_publisher(BrsGateArray, "/brs_gate", qos_for("/brs_gate"))
        preds = node.create_publisher(AccelPredictionArray, "/predictions",
                                      qos_for("/predictions"))
        node.create_subscription(CollisionRiskArray, "/collision_risk",
                                 lambda m: None if is_heartbeat(m) else risks.append(m),
                                 qos_for("/collision_risk"))
        node.create_subscription(
            DiagnosticArray, "/diagnostics",
            lambda m: statuses.extend(s for s in m.status
                                      if s.name == "sfrs_node: collision risk"),
            qos_for("/diagnostics"))
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        _spin_until(executor, lambda: all(p.get_subscription_count() > 0
                                          for p in (tracks, plans, gates, preds)),
                    process, "discovery")

        # /tracks in "map": nothing of it is mixed with the road frame
        tracks.publish(frame_to_msg(Frame(10 * NS, "map", EGO, (CUT_IN, FAR))))
        _spin_until(executor, lambda: risks, process, "the map frame's /collision_risk")
        wrong = risks[0]
        assert wrong.header.frame_id == "map"
        assert [r.status for r in wrong.risks] == [RiskStatus.INVALID_INPUT] * 2
        assert all(r.collision_probability == 0.0 and not r.alert for r in wrong.risks)
        assert all("/tracks frame_id 'map', expected 'road'" in r.detail for r in wrong.risks)

        # /ego_plan in "map" with a road /tracks frame: the plan is not used
        stamp = 11 * NS
        plan = EgoPlan(stamp, "map", tuple(PlanPose(stamp + k * 200_000_000, 6.0 * k, 5.0)
                                           for k in range(13)))
        plans.publish(ego_plan_to_msg(plan))
        executor.spin_once(timeout_sec=0.2)
        tracks.publish(frame_to_msg(Frame(stamp, "road", EGO, (CUT_IN,))))
        gates.publish(gate_frame_to_msg(GateFrame(stamp, "road", GATES[:1])))
        preds.publish(prediction_frame_to_msg(PredictionFrame(stamp, "road", (PRED,))))
        _spin_until(executor, lambda: len(risks) >= 2, process, "the road frame's answer")
        used = risks[1].risks[0]
        assert used.status == RiskStatus.ESTIMATED
        assert "/ego_plan in frame 'map' ignored (expected_frame_id 'road')" in used.detail

        def counted() -> bool:
            return any({v.key: v.value for v in s.values}.get("ego_plan_wrong_frame_id") == "1"
                       and {v.key: v.value for v in s.values}["tracks_wrong_frame_id"] == "1"
                       for s in statuses)

        _spin_until(executor, counted, process, "frames counted on /diagnostics")
        warned = [s for s in statuses if "in another frame than 'road'" in s.message]
        assert warned
        assert all(s.level in (DiagnosticStatus.WARN, DiagnosticStatus.ERROR) for s in warned)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        process.terminate()
        _, err = process.communicate(timeout=10)
    assert ("/tracks frame_id 'map', expected 'road' (expected_frame_id): its vehicles are "
            "INVALID_INPUT") in err
    assert ("/ego_plan frame_id 'map', expected 'road' (expected_frame_id): the plan is not "
            "used (constant-velocity ego)") in err


def test_an_unexpected_error_in_the_worker_stops_the_node_with_its_traceback(
        ros_env: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> None:
    """The worker thread (issue 17, item 3) never dies silently: an error the monitor was not
    written to raise (injected here into a real node in this process, fed over real DDS) is
    kept in ``fatal_error`` and shuts the node's context down, so ``run_node`` exits 1 and the
    launcher restarts the node."""
    from rclpy.context import Context

    from reach_risk_ros.nodes.sfrs_node import SfrsNode

    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, ros_env[key])
    context = Context()
    rclpy.init(context=context)
    topic = f"/worker_fault_{time.monotonic_ns()}/tracks"
    try:
        from rclpy.parameter import Parameter

        node = SfrsNode(context=context, parameter_overrides=[
            Parameter("tracks_topic", Parameter.Type.STRING, topic)])
        driver = rclpy.create_node("worker_fault_driver", context=context)
        publisher = driver.create_publisher(ObjectTrackArray, topic, qos_for("/tracks"))

        def broken(frame: object) -> list[object]:
            raise RuntimeError("injected fault in add_tracks")

        monkeypatch.setattr(node.monitor, "add_tracks", broken)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(driver)
        deadline = time.monotonic() + WAIT_S
        while node.fatal_error is None and time.monotonic() < deadline:
            if publisher.get_subscription_count():
                publisher.publish(frame_to_msg(Frame(stamp_ns=NS, frame_id="road", ego=EGO,
                                                     objects=(CUT_IN,))))
            try:
                executor.spin_once(timeout_sec=0.05)
            except rclpy.executors.ExternalShutdownException:
                break  # what ends rclpy.spin in run_node
            except RuntimeError:  # RCLError: shut down between the check and the wait
                if context.ok():
                    raise
                break
        assert isinstance(node.fatal_error, RuntimeError)
        assert "injected fault in add_tracks" in str(node.fatal_error)
        deadline = time.monotonic() + WAIT_S
        while context.ok() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not context.ok()  # spin ends: run_node then returns 1
        node.destroy_node()
        driver.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
