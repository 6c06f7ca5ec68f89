"""The predictor node over real DDS: /road (latched) + /tracks -> /predictions with the input's
stamp; no prediction before 2 s of history; reset when time goes backwards; a missing or
incompatible checkpoint stops the node at start naming the file."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import torch

rclpy = pytest.importorskip("rclpy")
reach_risk_msgs = pytest.importorskip("reach_risk_msgs")

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from reach_risk_msgs.msg import (  # noqa: E402
    AccelPredictionArray,
    ObjectTrack,
    ObjectTrackArray,
    RoadGeometry,
)

from reach_risk_ros.core.predict.calibration import SigmaCalibration  # noqa: E402
from reach_risk_ros.core.predict.checkpoint import save_checkpoint  # noqa: E402
from reach_risk_ros.core.predict.config import PredictorConfig  # noqa: E402
from reach_risk_ros.core.predict.models import Predictor  # noqa: E402
from reach_risk_ros.ros.qos import qos_for  # noqa: E402

from .conftest import refused_at_start  # noqa: E402

WAIT_S = 30.0  # guards against a hang only


CALIBRATION = SigmaCalibration(weights=((0.8, 0.2),), scales=(((0.5, 0.5), (2.0, 2.0)),))


def _checkpoint(path: Path, kind: str = "tlstma", calibrated: bool = True) -> Path:
    torch.manual_seed(0)
    save_checkpoint(path, kind, Predictor(kind, PredictorConfig()), PredictorConfig(),
                    calibration=CALIBRATION if calibrated else None)
    return path


def _start(model: str, env: dict[str, str], *params: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "reach_risk_ros.nodes.predictor_node", "--ros-args",
         "-p", f"model_path:={model}", *(a for p in params for a in ("-p", p))],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def _tracks(k: float) -> ObjectTrackArray:
    """Frame k at 25 Hz (t = k / 25 s): ego in the middle lane, three vehicles at 28 m/s."""
    t = k / 25.0
    msg = ObjectTrackArray()
    msg.header.frame_id = "road"
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(round(t * 1e9), 1_000_000_000)
    msg.ego = ObjectTrack(id=100, x=30.0 * t, y=0.0, vx=30.0, length=4.0, width=2.0, lane_id=1)
    msg.objects = [
        ObjectTrack(id=i, x=15.0 * i + 28.0 * t, y=(-3.75, 0.0, 3.75)[i % 3], vx=28.0,
                    length=4.0, width=2.0, lane_id=1)
        for i in (1, 2, 3)
    ]  # fmt: skip
    return msg


def test_node_predicts_with_the_input_stamp(
    tmp_path: Path, ros_env: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    process = _start(str(_checkpoint(tmp_path / "m.pt")), ros_env)
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, ros_env[key])
    context = rclpy.context.Context()
    rclpy.init(context=context)
    received: dict[int, AccelPredictionArray] = {}

    def on_predictions(msg: AccelPredictionArray) -> None:
        received[msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec] = msg

    try:
        node = rclpy.create_node("predictor_test_driver", context=context)
        road_pub = node.create_publisher(RoadGeometry, "/road", qos_for("/road"))
        pub = node.create_publisher(ObjectTrackArray, "/tracks", qos_for("/tracks"))
        node.create_subscription(
            AccelPredictionArray, "/predictions", on_predictions, qos_for("/predictions")
        )
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        road = RoadGeometry(lane_markings=[-5.625, -1.875, 1.875, 5.625], speed_limit=-1.0)
        road.header.frame_id = "road"
        road_pub.publish(road)  # latched: the node gets it whenever it joins

        def stamp(k: int) -> int:
            return round(k / 25.0 * 1e9)

        def send_until_answered(msg: ObjectTrackArray, key: int, repeat: bool) -> None:
            deadline = time.monotonic() + WAIT_S
            pub.publish(msg)
            while key not in received:
                assert process.poll() is None, process.communicate()[1]
                assert time.monotonic() < deadline, f"no /predictions for stamp {key}"
                executor.spin_once(timeout_sec=0.1)
                if repeat:  # same stamp again is not appended twice by the node
                    pub.publish(msg)

        send_until_answered(_tracks(0), stamp(0), repeat=True)
        for k in range(1, 52):  # lockstep: no frame can be dropped by a busy machine
            send_until_answered(_tracks(k), stamp(k), repeat=False)
        assert all(len(received[stamp(k)].predictions) == 0 for k in range(0, 50))
        out = received[stamp(51)]
        assert out.header.frame_id == "road"
        assert [p.object_id for p in out.predictions] == [1, 2, 3]
        for p in out.predictions:
            assert p.dt == pytest.approx(0.4)
            # sigma_calibration fitted (default): core then tail mode of each maneuver
            assert [m.maneuver for m in p.modes] == [0, 1, 2, 0, 1, 2]
            for core, tail in zip(p.modes[:3], p.modes[3:], strict=True):
                assert tail.sigma_ax[0] == pytest.approx(4.0 * core.sigma_ax[0], rel=1e-5)
                assert tail.probability[0] == pytest.approx(core.probability[0] / 4.0,
                                                            rel=1e-5, abs=1e-12)
            assert all(len(m.mu_ax) == 5 and len(m.probability) == 5 for m in p.modes)
            assert sum(m.probability[0] for m in p.modes) == pytest.approx(1.0, abs=1e-6)
        # time goes backwards (replay restart): histories reset, no predictions
        back = _tracks(3)
        back.header.stamp.nanosec += 1  # a new key, earlier than the last stamp
        received.pop(stamp(3) + 1, None)
        send_until_answered(back, stamp(3) + 1, repeat=False)
        assert len(received[stamp(3) + 1].predictions) == 0
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        process.terminate()
        process.wait(timeout=10)


def test_a_busy_node_predicts_the_newest_frame_and_counts_the_others(
    tmp_path: Path, ros_env: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A burst of 200 frames while the node is busy: it predicts the burst's last frame, not a
    backlog; every frame it did not see is counted in ``frames_not_received`` (WARN)."""
    process = _start(str(_checkpoint(tmp_path / "m.pt")), ros_env)
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, ros_env[key])
    context = rclpy.context.Context()
    rclpy.init(context=context)
    received: list[int] = []
    vehicles: dict[int, int] = {}  # stamp -> predicted vehicles
    diagnostics: list[DiagnosticStatus] = []

    def on_diagnostics(msg: DiagnosticArray) -> None:
        diagnostics.extend(s for s in msg.status
                           if s.name == "predictor_node: acceleration predictor")

    def on_predictions(msg: AccelPredictionArray) -> None:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        received.append(stamp)
        vehicles[stamp] = len(msg.predictions)

    try:
        node = rclpy.create_node("predictor_burst_driver", context=context)
        road_pub = node.create_publisher(RoadGeometry, "/road", qos_for("/road"))
        pub = node.create_publisher(ObjectTrackArray, "/tracks", qos_for("/tracks"))
        node.create_subscription(AccelPredictionArray, "/predictions", on_predictions,
                                 qos_for("/predictions"))
        node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics,
                                 qos_for("/diagnostics"))
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        road = RoadGeometry(lane_markings=[-5.625, -1.875, 1.875, 5.625], speed_limit=-1.0)
        road.header.frame_id = "road"
        road_pub.publish(road)

        def stamp(k: float) -> int:
            return round(k / 25.0 * 1e9)

        def spin_until(done: Callable[[], bool], what: str) -> None:
            deadline = time.monotonic() + WAIT_S
            while not done():
                assert process.poll() is None, process.communicate()[1]
                assert time.monotonic() < deadline, what
                executor.spin_once(timeout_sec=0.05)

        for _ in range(int(WAIT_S / 0.1)):  # discovery: frame 0 again until the node answers
            pub.publish(_tracks(0))
            executor.spin_once(timeout_sec=0.1)
            if received:
                break
        assert received, "no /predictions at all"
        for k in range(1, 52):  # lockstep: 2 s of history, every frame predicted
            pub.publish(_tracks(k))
            spin_until(lambda k=k: stamp(k) in received, f"no /predictions for frame {k}")
        assert vehicles[stamp(51)] == 3  # /road came: the burst runs the real forward pass

        def values() -> dict[str, str]:
            return {v.key: v.value for v in diagnostics[-1].values} if diagnostics else {}

        spin_until(lambda: int(values().get("frames", -1)) == len(received),
                   "no /diagnostics after the lockstep frames")
        before = int(values()["frames_not_received"])  # repeats of frame 0 during discovery
        assert values()["lost_frame_detection"] == "on"
        # issue 14: the fused numba forward passed its startup check on the shipped checkpoint
        assert values()["forward_backend"] == "numba"
        # 200 frames 2 ms apart (0.4 s of track time, within max_gap_s: the histories bridge
        # the frames the node does not see), published as fast as this process can
        burst = [51 + 0.05 * j for j in range(1, 201)]
        for k in burst:
            pub.publish(_tracks(k))
        spin_until(lambda: stamp(burst[-1]) in received, "the burst's last frame never predicted")
        assert vehicles[stamp(burst[-1])] == 3
        predicted = [t for t in received if t >= stamp(burst[0])]
        assert predicted == sorted(predicted)
        assert len(predicted) < len(burst) // 2, "the node worked through the backlog"

        missed = len(burst) - len(predicted)
        spin_until(lambda: int(values().get("frames_not_received", -1)) == before + missed,
                   f"frames_not_received never {before} + {missed}: {values()}")
        assert any(s.level >= DiagnosticStatus.WARN and "behind" in s.message
                   for s in diagnostics)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        process.terminate()
        process.wait(timeout=10)


def test_inputs_in_another_frame_are_not_used(
    tmp_path: Path, ros_env: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """expected_frame_id (default road): a /road in "map" is not used (WARN "no usable /road"
    naming both frames), a /tracks in "map" is answered with an empty /predictions, counted in
    frames_wrong_frame_id and logged; a /road in "road" afterwards is used."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, ros_env[key])
    context = rclpy.context.Context()
    rclpy.init(context=context)
    received: dict[int, AccelPredictionArray] = {}
    statuses: list[DiagnosticStatus] = []
    process = None
    err = ""
    try:
        node = rclpy.create_node("predictor_frame_driver", context=context)
        road_pub = node.create_publisher(RoadGeometry, "/road", qos_for("/road"))
        pub = node.create_publisher(ObjectTrackArray, "/tracks", qos_for("/tracks"))
        node.create_subscription(
            AccelPredictionArray, "/predictions",
            lambda m: received.__setitem__(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
                                           m), qos_for("/predictions"))
        node.create_subscription(
            DiagnosticArray, "/diagnostics",
            lambda m: statuses.extend(s for s in m.status
                                      if s.name == "predictor_node: acceleration predictor"),
            qos_for("/diagnostics"))
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        road = RoadGeometry(lane_markings=[-5.625, -1.875, 1.875, 5.625], speed_limit=-1.0)
        road.header.frame_id = "map"
        road_pub.publish(road)  # latched: the node gets it when it joins
        process = _start(str(_checkpoint(tmp_path / "m.pt")), ros_env)

        def wait_for(predicate: object, what: str) -> None:
            deadline = time.monotonic() + WAIT_S
            while not predicate():  # type: ignore[operator]
                assert process is not None
                assert process.poll() is None, process.communicate()[1]
                assert time.monotonic() < deadline, (what, [s.message for s in statuses[-3:]])
                executor.spin_once(timeout_sec=0.1)

        def values(status: DiagnosticStatus) -> dict[str, str]:
            return {kv.key: kv.value for kv in status.values}

        expected = "/road frame_id 'map', expected 'road' (expected_frame_id): not used"
        wait_for(lambda: any(expected in s.message for s in statuses), "road refused")
        # WARN for the road; ERROR here because no /tracks came yet (required input stale)
        assert next(s for s in statuses if expected in s.message).level in (
            DiagnosticStatus.WARN, DiagnosticStatus.ERROR)

        wrong = _tracks(0)
        wrong.header.frame_id = "map"
        wait_for(lambda: (pub.publish(wrong), 0 in received)[1], "answer to the map frame")
        assert received[0].header.frame_id == "map"
        assert len(received[0].predictions) == 0
        # (published until answered: the first ones may have come before the node matched)
        wait_for(lambda: any(values(s)["frames_wrong_frame_id"] != "0" for s in statuses),
                 "frames_wrong_frame_id counted")
        counted = next(s for s in statuses if values(s)["frames_wrong_frame_id"] != "0")
        assert "/tracks frame(s) in another frame than 'road' not predicted" in counted.message
        wrong_frames = values(counted)["frames_wrong_frame_id"]

        road.header.frame_id = "road"
        road_pub.publish(road)
        statuses.clear()
        frames = iter(range(1, 10_000))

        def road_frames_until_ok() -> bool:
            pub.publish(_tracks(next(frames)))
            return any(s.level == DiagnosticStatus.OK for s in statuses)

        wait_for(road_frames_until_ok, "road used, frames in 'road' predicted: OK")
        assert values(statuses[-1])["frames_wrong_frame_id"] == wrong_frames
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        if process is not None:
            process.terminate()
            err = process.communicate(timeout=10)[1]
    assert expected in err
    assert "/tracks frame_id 'map', expected 'road' (expected_frame_id): not predicted" in err


@pytest.mark.parametrize("kind", ["missing", "incompatible", "trajectory", "uncalibrated"])
def test_bad_checkpoint_stops_the_node_at_start(
    kind: str, tmp_path: Path, ros_env: dict[str, str]
) -> None:
    path = tmp_path / f"{kind}.pt"
    if kind == "incompatible":
        path.write_bytes(b"\x80\x04 definitely not a torch checkpoint")
    elif kind == "trajectory":
        _checkpoint(path, "tlstm")
    elif kind == "uncalibrated":  # sigma_calibration fitted (default) needs a calibration
        _checkpoint(path, calibrated=False)
    process = _start(str(path), ros_env)
    err = refused_at_start(process, "a bad checkpoint")
    assert str(path) in err
    if kind == "uncalibrated":
        assert "reach-risk predict calibrate" in err
        assert "sigma_calibration" in err


def test_too_short_history_smoothing_window_stops_the_node_at_start(
    tmp_path: Path, ros_env: dict[str, str]
) -> None:
    # a line through 2 samples smooths nothing: refused with the parameter names and the file
    path = _checkpoint(tmp_path / "tlstma.pt")
    process = _start(str(path), ros_env, "history_smoothing_window:=2",
                     "history_smoothing_degree:=1")
    err = refused_at_start(process, "a 2-sample smoothing window")
    assert "history_smoothing_window 2" in err
    assert "config/predictor.yaml" in err
    assert ">= degree + 2 = 3" in err


def test_smoothing_follows_the_checkpoint_and_a_contradiction_stops_the_node(
    tmp_path: Path, ros_env: dict[str, str]
) -> None:
    # issue 18: a checkpoint trained on smoothed histories runs with its own smoothing by
    # default; a parameter that says otherwise is refused at start, naming file and parameter
    path = tmp_path / "smoothed_tlstma.pt"
    torch.manual_seed(0)
    save_checkpoint(path, "tlstma", Predictor("tlstma", PredictorConfig()), PredictorConfig(),
                    calibration=CALIBRATION, trained_smoothing=(7, 1))
    process = _start(str(path), ros_env, "history_smoothing_window:=0")
    err = refused_at_start(process, "a contradicting history_smoothing_window")
    assert f"contradicts {path}" in err
    assert "history_smoothing_window 0" in err
    assert "config/predictor.yaml" in err
    log = tmp_path / "node.log"
    with log.open("w") as sink:
        follow = subprocess.Popen(
            [sys.executable, "-m", "reach_risk_ros.nodes.predictor_node", "--ros-args",
             "-p", f"model_path:={path}"],
            env=ros_env, stdout=sink, stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip
        try:
            deadline = time.monotonic() + WAIT_S
            while "history smoothing:" not in log.read_text() and time.monotonic() < deadline:
                assert follow.poll() is None, log.read_text()
                time.sleep(0.2)
        finally:
            follow.terminate()
            follow.wait(timeout=WAIT_S)
    assert "history smoothing: line over 7 samples" in log.read_text()
