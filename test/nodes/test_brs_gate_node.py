"""The BRS gate node over real DDS: one BrsGate per object, the input's stamp, bad tracks
reported as INVALID_INPUT, a missing or corrupt table stops the node at start."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
reach_risk_msgs = pytest.importorskip("reach_risk_msgs")

from reach_risk_msgs.msg import BrsGateArray, ObjectTrack, ObjectTrackArray  # noqa: E402

from reach_risk_ros.core.brs.grid import Grid  # noqa: E402
from reach_risk_ros.core.brs.table import save_table  # noqa: E402
from reach_risk_ros.ros.qos import qos_for  # noqa: E402

from .conftest import refused_at_start  # noqa: E402

WAIT_S = 30.0  # guards against a hang only; discovery takes well under a second here
GRID = Grid.from_steps((-10.0, -4.0, -0.4, 20.0, 20.0), (40.0, 4.0, 0.4, 40.0, 40.0),
                       (5.0, 2.0, 0.2, 5.0, 5.0))


def _table(path: Path) -> Path:
    """A small table with V = |x_rel| - 5 (unsafe within 5 m longitudinally)."""
    x = GRID.axis(0)[:, None, None, None, None]
    values = np.broadcast_to(np.abs(x) - 5.0, GRID.shape).astype(np.float32)
    save_table(path, values, {"grid": GRID.as_dict(), "horizon_s": 2.0})
    return path


# Topic names of this process only: other test runs on the machine may share a domain id.
TRACKS = f"/brs_gate_test_{os.getpid()}/tracks"
GATE = f"/brs_gate_test_{os.getpid()}/brs_gate"


def _start(table: str, env: dict[str, str]) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "reach_risk_ros.nodes.brs_gate_node", "--ros-args",
         "-p", f"table_path:={table}", "-p", f"tracks_topic:={TRACKS}",
         "-p", f"gate_topic:={GATE}"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


def _track(oid: int, x: float, vx: float) -> ObjectTrack:
    return ObjectTrack(id=oid, x=x, y=0.0, vx=vx, vy=0.0, length=4.0, width=2.0, lane_id=1)


def test_node_gates_each_object_with_the_input_stamp(
    tmp_path: Path, ros_env: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    node_process = _start(str(_table(tmp_path / "t.npz")), ros_env)
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, ros_env[key])
    context = rclpy.context.Context()
    rclpy.init(context=context)
    received: list[BrsGateArray] = []
    try:
        node = rclpy.create_node("brs_gate_test_driver", context=context)
        pub = node.create_publisher(ObjectTrackArray, TRACKS, qos_for("/tracks"))
        node.create_subscription(BrsGateArray, GATE, received.append, qos_for("/brs_gate"))
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        msg = ObjectTrackArray()
        msg.header.frame_id = "road"
        msg.header.stamp.sec, msg.header.stamp.nanosec = 17, 250_000_000
        msg.ego = _track(0, 100.0, 30.0)
        bad = _track(4, 110.0, 28.0)
        bad.vx = math.nan
        msg.objects = [_track(1, 120.0, 28.0), _track(2, 103.0, 28.0), _track(3, 200.0, 28.0),
                       bad]
        deadline = time.monotonic() + WAIT_S
        while not received and time.monotonic() < deadline:
            assert node_process.poll() is None, node_process.communicate()[1]
            pub.publish(msg)
            executor.spin_once(timeout_sec=0.2)
        assert received, "no /brs_gate message"
        out = received[0]
        assert (out.header.stamp.sec, out.header.stamp.nanosec) == (17, 250_000_000)
        assert out.header.frame_id == "road"
        assert [r.object_id for r in out.results] == [1, 2, 3, 4]
        assert [r.status for r in out.results] == [0, 0, 1, 2]
        assert [r.verified_safe for r in out.results] == [True, False, False, False]
        assert out.results[0].value == pytest.approx(15.0, abs=1e-4)
        assert list(out.results[0].relative_state)[:2] == pytest.approx([20.0, 0.0])
        assert math.isnan(out.results[3].value)
        # the node goes on after the bad track: a second frame is answered too
        msg.header.stamp.sec = 18
        count = len(received)
        deadline = time.monotonic() + WAIT_S
        while not any(r.header.stamp.sec == 18 for r in received[count - 1 :]):
            assert time.monotonic() < deadline, "no answer to the second frame"
            pub.publish(msg)
            executor.spin_once(timeout_sec=0.2)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        node_process.terminate()
        node_process.wait(timeout=10)
    # the start-up line names the gate's lookup and margin (the margin was measured with it)
    assert "lookup min_psi_vsur, margin 0.5 m" in node_process.communicate()[1]


@pytest.mark.parametrize("kind", ["missing", "corrupt"])
def test_bad_table_stops_the_node_at_start(
    kind: str, tmp_path: Path, ros_env: dict[str, str]
) -> None:
    path = tmp_path / f"{kind}.npz"
    if kind == "corrupt":
        data = _table(path).read_bytes()
        path.write_bytes(data[: len(data) // 3])
    process = _start(str(path), ros_env)
    err = refused_at_start(process, "a bad table")
    assert str(path) in err
    expected = "not found; compute one" if kind == "missing" else "corrupt or truncated"
    assert expected in err
