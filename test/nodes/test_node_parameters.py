"""Parameters through the parameter services of real node processes (issue 15, item 6).

The effective SFRS settings (read by the core from ``config_file``) are declared read-only and
visible (list / get / describe); a set of a read-only parameter is refused with the reason;
the one writable parameter, ``warn_throttle_s``, takes effect at once (counted in the log); a
parameter file that contradicts ``config_file`` stops sfrs_node at start with both values.

Topics and node names carry this process's id: other test runs may share a domain id.
"""

from __future__ import annotations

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

from rcl_interfaces.msg import ParameterType  # noqa: E402
from rclpy.parameter import Parameter, parameter_value_to_python  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from reach_risk_msgs.msg import BrsGateArray, ObjectTrackArray  # noqa: E402

from reach_risk_ros.core.sfrs.config import load_sfrs_config  # noqa: E402
from reach_risk_ros.core.types import Frame, Track  # noqa: E402
from reach_risk_ros.ros.conversions import frame_to_msg, stamp_to_ns  # noqa: E402
from reach_risk_ros.ros.qos import qos_for  # noqa: E402
from reach_risk_ros.ros.sfrs_parameters import settings_parameters  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
WAIT_S = 60.0
PID = os.getpid()
TRACKS = f"/param_test_{PID}/tracks"
GATE = f"/param_test_{PID}/brs_gate"


class _Client:
    """Parameter client of one node process, plus a /tracks publisher and /brs_gate reader."""

    def __init__(self, process: subprocess.Popen[str], node_name: str) -> None:
        self.process = process
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(f"param_client_{PID}", context=self.context)
        self.params = AsyncParameterClient(self.node, node_name)
        self.tracks = self.node.create_publisher(ObjectTrackArray, TRACKS, qos_for("/tracks"))
        self.gates: set[int] = set()
        self.node.create_subscription(
            BrsGateArray, GATE, lambda m: self.gates.add(stamp_to_ns(m.header.stamp)),
            qos_for("/brs_gate"))
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, condition: Callable[[], Any], what: str) -> None:
        deadline = time.monotonic() + WAIT_S
        while not condition():
            assert self.process.poll() is None, self.process.communicate()
            assert time.monotonic() < deadline, f"timed out waiting for {what}"
            self.executor.spin_once(timeout_sec=0.02)

    def call(self, future: Any) -> Any:
        self.spin_until(future.done, "a parameter service reply")
        return future.result()

    def ready(self) -> None:
        self.spin_until(self.params.services_are_ready, "the parameter services")

    def set(self, name: str, value: Any) -> Any:
        return self.call(self.params.set_parameters([Parameter(name, value=value)])).results[0]

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _env(ros_env: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> None:
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, ros_env[key])


def test_sfrs_settings_are_visible_and_read_only(ros_env: dict[str, str],
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    name = f"sfrs_params_{PID}"
    process = subprocess.Popen(
        [sys.executable, "-m", "reach_risk_ros.nodes.sfrs_node", "--ros-args",
         "-r", f"__node:={name}", "--params-file", str(REPO / "config" / "sfrs.yaml"),
         "-p", f"tracks_topic:={TRACKS}"],
        env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _env(ros_env, monkeypatch)
    client = _Client(process, name)
    try:
        client.ready()
        effective = settings_parameters(load_sfrs_config())
        assert len(effective) > 40
        listed = set(client.call(client.params.list_parameters()).result.names)
        assert set(effective) <= listed, set(effective) - listed
        names = ["grid.x_m.step", "grid.position_rounding", "betas.psrs-5beta",
                 "constraints.max_acceleration.friction_circle_mps2", "hsrs.keep_probability",
                 "belief.window_steps"]
        values = client.call(client.params.get_parameters(names)).values
        got = [parameter_value_to_python(v) for v in values]
        assert got[0] == 2.0
        assert got[1] == "mean_offset"
        assert list(got[2]) == pytest.approx([1 / 3, 0.5, 1.0, 2.0, 3.0])
        assert got[3:] == [effective[n] for n in names[3:]]
        assert values[5].type == ParameterType.PARAMETER_INTEGER
        described = client.call(client.params.describe_parameters([*names, "method"]))
        assert all(d.read_only for d in described.descriptors)
        assert "config_file" in described.descriptors[0].description
        # read-only: refused, with the reason; the value stays
        for param, value in (("grid.x_m.step", 1.0), ("method", "hsrs"),
                             ("input_stale_after_s", 2.0)):
            result = client.set(param, value)
            assert not result.successful
            assert "read-only" in result.reason, result.reason
        assert client.call(client.params.get_parameters(["grid.x_m.step"])).values[0] \
            .double_value == 2.0
        # the writable one is accepted
        result = client.set("warn_throttle_s", 0.5)
        assert result.successful, result.reason
        assert client.call(client.params.get_parameters(["warn_throttle_s"])).values[0] \
            .double_value == 0.5
        assert not client.set("warn_throttle_s", -1.0).successful  # outside 0..3600
    finally:
        client.close()
        process.terminate()
        out, err = process.communicate(timeout=10)
    assert "warn_throttle_s: 5 -> 0.5 s" in err + out


def test_warn_throttle_takes_effect_at_once(ros_env: dict[str, str],
                                            monkeypatch: pytest.MonkeyPatch,
                                            tmp_path: Path) -> None:
    name = f"brs_params_{PID}"
    log = tmp_path / "node.log"
    with log.open("w") as sink:
        process = subprocess.Popen(
            [sys.executable, "-m", "reach_risk_ros.nodes.brs_gate_node", "--ros-args",
             "-r", f"__node:={name}", "-p", f"tracks_topic:={TRACKS}",
             "-p", f"gate_topic:={GATE}", "-p", "warn_throttle_s:=3600.0"],
            env=ros_env, stdout=sink, stderr=subprocess.STDOUT, text=True)
    _env(ros_env, monkeypatch)
    client = _Client(process, name)
    bad = Track(7, x=math.nan, y=0.0, vx=30.0, vy=0.0)
    ego = Track(0, x=0.0, y=0.0, vx=30.0, vy=0.0)

    def send(first: int, count: int) -> None:
        stamps = [(first + i) * 40_000_000 for i in range(count)]
        for stamp in stamps:
            client.tracks.publish(frame_to_msg(Frame(stamp, "road", ego, (bad,))))
            client.spin_until(lambda s=stamp: s in client.gates, "the gate of a bad frame")

    try:
        client.ready()
        client.spin_until(lambda: client.tracks.get_subscription_count() > 0, "discovery")
        send(0, 4)  # one warning, three throttled (3600 s)
        assert client.set("warn_throttle_s", 0.0).successful
        send(4, 4)  # four warnings: no throttling any more
        assert not client.set("margin_m", 0.0).successful  # the gate stays as started
    finally:
        client.close()
        process.terminate()
        process.wait(timeout=10)
    warnings = [line for line in log.read_text().splitlines()
                if "INVALID_INPUT for objects [7]" in line]
    assert len(warnings) == 1 + 4, warnings


def test_parameter_file_contradicting_config_file_stops_the_node(
        ros_env: dict[str, str]) -> None:
    process = subprocess.run(
        [sys.executable, "-m", "reach_risk_ros.nodes.sfrs_node", "--ros-args",
         "-p", "grid.x_m.step:=1.0"],
        env=ros_env, capture_output=True, text=True, timeout=WAIT_S, check=False)
    assert process.returncode == 1
    assert "sfrs_node: fatal: parameter grid.x_m.step is 1.0 but the SFRS settings come " \
        "from" in process.stderr
    assert "where it is 2.0" in process.stderr


@pytest.mark.parametrize(("node", "override", "expected"), [
    ("brs_gate_node", "relative_frame:=sideways",
     "brs_gate_node: fatal: parameter relative_frame = 'sideways' is not one of ego_body, road"),
    ("sfrs_node", "frame_policy:=newest",
     "sfrs_node: fatal: parameter frame_policy = 'newest' is not one of latest, all"),
])
def test_a_value_outside_its_choices_stops_the_node_naming_them(
        ros_env: dict[str, str], node: str, override: str, expected: str) -> None:
    """The declarative parameter tables (ros/parameters.py) check choices at start."""
    process = subprocess.run(
        [sys.executable, "-m", f"reach_risk_ros.nodes.{node}", "--ros-args", "-p", override],
        env=ros_env, capture_output=True, text=True, timeout=WAIT_S, check=False)
    assert process.returncode == 1, process.stderr[-2000:]
    assert expected in process.stderr


def test_a_value_outside_its_range_is_refused_by_rclpy(ros_env: dict[str, str]) -> None:
    """Ranges go into the descriptor, and rclpy refuses an override outside it at start."""
    process = subprocess.run(
        [sys.executable, "-m", "reach_risk_ros.nodes.brs_gate_node", "--ros-args",
         "-p", "margin_m:=-1.0"],
        env=ros_env, capture_output=True, text=True, timeout=WAIT_S, check=False)
    assert process.returncode != 0
    assert "margin_m" in process.stderr


def test_own_config_file_wins_over_the_shipped_parameter_file(
        ros_env: dict[str, str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """What `reach-risk run` does with a deployment's config_file: the shipped config/sfrs.yaml
    is the node's parameter file, the deployment's file holds the settings used. The declared
    value is the used one; the differing parameter file entry is logged, not silently kept."""
    own = tmp_path / "my_sfrs.yaml"
    own.write_text((REPO / "config" / "sfrs.yaml").read_text().replace(
        "x_m:    {min: -4.0, max: 80.0, step: 2.0}", "x_m:    {min: -4.0, max: 80.0, step: 4.0}"))
    assert "step: 4.0}" in own.read_text()
    name = f"sfrs_own_{PID}"
    shipped = tmp_path / "sfrs_params.yaml"  # config/sfrs.yaml for this node's name
    shipped.write_text((REPO / "config" / "sfrs.yaml").read_text().replace(
        "\nsfrs_node:\n", f"\n{name}:\n"))
    assert f"{name}:" in shipped.read_text()
    process = subprocess.Popen(
        [sys.executable, "-m", "reach_risk_ros.nodes.sfrs_node", "--ros-args",
         "-r", f"__node:={name}", "--params-file", str(shipped),
         "-p", f"config_file:={own}", "-p", f"tracks_topic:={TRACKS}"],
        env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _env(ros_env, monkeypatch)
    client = _Client(process, name)
    try:
        client.ready()
        values = client.call(client.params.get_parameters(["grid.x_m.step",
                                                            "grid.y_m.step"])).values
        assert [v.double_value for v in values] == [4.0, 1.0]
    finally:
        client.close()
        process.terminate()
        out, err = process.communicate(timeout=10)
    assert (f"parameter grid.x_m.step is 2.0 but the SFRS settings come from {own} "
            "(config_file), where it is 4.0; not used (config_file wins)") in err + out
    assert "grid.y_m.step is" not in err + out  # equal values: nothing to say
