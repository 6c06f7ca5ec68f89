"""colcon builds both packages into the layout `ros2 run reach_risk_ros <exe>` uses, and the
system runs from that install tree alone.

In a full ROS install `ros2 run` looks the package up in the ament index
(share/ament_index/resource_index/packages/reach_risk_ros) and executes
<prefix>/lib/reach_risk_ros/<exe>. These tests build a copy of the sources with colcon (once per
module), delete the copy, and then (1) check exactly that layout and the installed resources,
(2) start the three nodes with the installed `reach-risk run` under the environment of
`source install/setup.bash`, replay the installed bag through them with the installed
`reach-risk replay` (real processes, real DDS) and compare every /collision_risk message with
the source tree's answers to the same bag, and (3) run the installed `reach-risk demo`.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from rclpy.serialization import deserialize_message
from reach_risk_msgs.msg import CollisionRiskArray
from rosbags.rosbag2 import Reader

from reach_risk_ros.ros.launcher import NODES, NodeProcesses, _die_with_parent
from reach_risk_ros.ros.replay import ReplayConfig, replay_bag

REPO = Path(__file__).resolve().parents[1]
SOURCES = ["package.xml", "setup.py", "setup.cfg", "resource", "reach_risk_ros", "config",
           "launch", "msg_defs", "bags", "README.md"]
VENV = Path(sys.executable).parents[1]
BAG = "cutin_30_25"
CUT_IN_ID = 2  # offline/sim/cutin.py


class Installed:
    """A colcon install tree built from a copy of the sources (the copy deleted afterwards)."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.install = root / "install"
        self.lib = self.install / "reach_risk_ros/lib/reach_risk_ros"
        self.share = self.install / "reach_risk_ros/share/reach_risk_ros"
        self.env = self._sourced_env()

    def _sourced_env(self) -> dict[str, str]:
        """The environment after `source install/setup.bash` (what a user does)."""
        base = dict(os.environ, AMENT_PREFIX_PATH=str(VENV))
        base.pop("PYTHONPATH", None)
        dump = subprocess.run(
            ["bash", "-c", f"source {self.install / 'setup.bash'} && env -0"], env=base,
            capture_output=True, timeout=60, check=True)
        env = dict(item.split("=", 1) for item in dump.stdout.decode().split("\0") if "=" in item)
        env["PYTHONUNBUFFERED"] = "1"
        return env

    def reach_risk(self) -> str:
        return str(self.lib / "reach-risk")


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Installed:
    root = tmp_path_factory.mktemp("colcon")
    colcon = Path(sys.executable).with_name("colcon")
    assert colcon.exists(), "colcon is a test dependency (requirements.txt)"
    src = root / "src" / "reach_risk_ros"
    src.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info")
    for name in SOURCES:
        path = REPO / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=ignore)
        elif path.exists():
            shutil.copy2(path, src / name)
    env = dict(os.environ, AMENT_PREFIX_PATH=str(VENV),
               PATH=f"{VENV / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}")
    result = subprocess.run(
        # colcon stops crawling at the first package.xml (the repo root), so the nested
        # interface package is named explicitly, as the README tells users to do.
        [str(colcon), "build", "--base-paths", "src/reach_risk_ros", "src/reach_risk_ros/msg_defs",
         "--event-handlers", "console_direct-",
         "--cmake-args", f"-DPython3_EXECUTABLE={sys.executable}", "-DBUILD_TESTING=OFF"],
        cwd=root, env=env, capture_output=True, text=True, timeout=600, check=False,
    )
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]
    shutil.rmtree(root / "src")  # the install tree must stand on its own
    shutil.rmtree(root / "build")
    return Installed(root)


@pytest.mark.slow
def test_colcon_build_gives_ament_layout(installed: Installed) -> None:
    install = installed.install
    tmp_path = installed.root
    marker = install / "reach_risk_ros/share/ament_index/resource_index/packages/reach_risk_ros"
    assert marker.is_file()
    assert (install / "reach_risk_ros/share/reach_risk_ros/package.xml").is_file()
    assert (install / "reach_risk_msgs/share/ament_index/resource_index/packages/"
            "reach_risk_msgs").is_file()
    lib = install / "reach_risk_ros/lib/reach_risk_ros"
    executables = sorted(p.name for p in lib.iterdir() if os.access(p, os.X_OK))
    assert "reach-risk" in executables
    config = install / "reach_risk_ros/share/reach_risk_ros/config"
    assert sorted(p.name for p in config.glob("*.yaml")) == sorted(
        p.name for p in (REPO / "config").glob("*.yaml"))

    share = installed.share
    bags = sorted(p.name for p in (REPO / "bags").iterdir() if (p / "metadata.yaml").is_file())
    assert BAG in bags
    for bag in bags:  # every regression bag, byte for byte
        for file in (REPO / "bags" / bag).iterdir():
            assert (share / "bags" / bag / file.name).read_bytes() == file.read_bytes()
    assert (share / "launch/reach_risk.launch.py").is_file()
    site = install / "reach_risk_ros/lib/python3.11/site-packages/reach_risk_ros"
    for data in ("data/brs/brs_paper_grid.npz", "data/models/tlstma.pt"):
        assert (site / data).stat().st_size == (REPO / "reach_risk_ros" / data).stat().st_size

    # Run the installed CLI the way `ros2 run` would, with only the install tree on the path.
    env = dict(os.environ, AMENT_PREFIX_PATH=str(VENV))
    site_dirs = [str(p) for p in install.glob("*/lib/python3.11/site-packages")]
    run_env = dict(env, PYTHONPATH=os.pathsep.join(site_dirs))
    version = subprocess.run([str(lib / "reach-risk"), "--version"], env=run_env, cwd=tmp_path,
                             capture_output=True, text=True, timeout=60, check=False)
    assert version.returncode == 0, version.stderr
    assert version.stdout.strip() == "reach-risk 0.1.0"
    probe = ("import reach_risk_ros, reach_risk_msgs.msg as m; print(reach_risk_ros.__file__); "
             "print(m.CollisionRisk.__module__)")
    where = subprocess.run([sys.executable, "-c", probe], env=run_env, cwd=tmp_path,
                           capture_output=True, text=True, timeout=60, check=False)
    assert where.returncode == 0, where.stderr
    assert str(install) in where.stdout.splitlines()[0]


def _resources(env: dict[str, str], cwd: Path) -> dict[str, str]:
    probe = ("import json; from reach_risk_ros.core import resources as r; from reach_risk_ros."
             "offline.bagio.msgdefs import msg_dir; print(json.dumps({**r.describe(), "
             "'msg': str(msg_dir()), 'sfrs': str(r.config_file('sfrs.yaml'))}))")
    out = subprocess.run([sys.executable, "-c", probe], env=env, cwd=cwd, capture_output=True,
                         text=True, timeout=60, check=True)
    return dict(json.loads(out.stdout))


@pytest.mark.slow
def test_resources_resolve_inside_the_install_tree(installed: Installed) -> None:
    """Sourced install tree: every resource is the installed one. With AMENT_PREFIX_PATH unset
    (only PYTHONPATH), the package still finds its own share directory; the messages' share
    then comes from the ament index only, so it needs the sourced environment."""
    found = _resources(installed.env, installed.root)
    for key, path in found.items():
        assert path.startswith(str(installed.install)), (key, path)
    assert found["config"] == str(installed.share / "config")
    assert found["bags"] == str(installed.share / "bags")
    assert found["msg"] == str(installed.install / "reach_risk_msgs/share/reach_risk_msgs/msg")
    bare = {k: v for k, v in installed.env.items() if k != "AMENT_PREFIX_PATH"}
    bare_found = _resources(dict(bare, AMENT_PREFIX_PATH=str(VENV)), installed.root)
    assert bare_found["config"] == str(installed.share / "config")


class Launcher:
    """The installed `reach-risk run` in a subprocess; its output is collected."""

    def __init__(self, installed: Installed, env: dict[str, str], *args: str) -> None:
        self.proc = subprocess.Popen(
            [installed.reach_risk(), "run", *args], env=env, cwd=installed.root,
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, preexec_fn=_die_with_parent())  # noqa: PLW1509
        self.lines: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def pids(self) -> dict[str, int]:
        found: dict[str, int] = {}
        for line in list(self.lines):
            match = re.search(r"started (\w+) \(pid (\d+)\)", line)
            if match:
                found[match.group(1)] = int(match.group(2))
        return found


def _logs(launcher: Launcher, tmp_path: Path) -> str:
    tails = [f"{p.name}: ...{p.read_text(errors='replace')[-1500:]}"
             for p in sorted((tmp_path / "logs").glob("*.log"))]
    return "\n".join(launcher.lines + tails)


def _risk_messages(bag: Path) -> list[tuple[int, bytes]]:
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == "/collision_risk"]
        return [(t, bytes(d)) for _, t, d in reader.messages(connections=conns)]


@pytest.mark.slow
def test_installed_system_answers_a_replayed_bag_as_the_source_tree_does(
        installed: Installed, ros_env: dict[str, str], tmp_path: Path) -> None:
    domain = {k: ros_env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}
    env = dict(installed.env, **domain)
    launcher = Launcher(installed, env, "--use-sim-time", "--log-dir", str(tmp_path / "logs"))
    try:
        deadline = time.monotonic() + 60
        while set(launcher.pids()) != set(NODES) and time.monotonic() < deadline:
            time.sleep(0.1)
        pids = launcher.pids()
        assert set(pids) == set(NODES), launcher.lines
        # the nodes run the installed code with the installed parameter files
        for name, pid in pids.items():
            argv = Path(f"/proc/{pid}/cmdline").read_bytes().decode().split("\0")
            files = [argv[i + 1] for i, a in enumerate(argv) if a == "--params-file"]
            assert files, argv
            assert all(f.startswith(str(installed.share / "config")) for f in files), argv
            assert f"{name}" in " ".join(argv)
        assert any(str(installed.share / "config") in line for line in launcher.lines), \
            launcher.lines
        replay = subprocess.run(
            [installed.reach_risk(), "replay", str(installed.share / "bags" / BAG), "--lockstep",
             "--frame-timeout", "30", "--connect-timeout", "120", "--json",
             "--record", str(tmp_path / "installed")],
            env=env, cwd=installed.root, capture_output=True, text=True, timeout=400,
            check=False)
        assert replay.returncode == 0, replay.stdout[-3000:] + replay.stderr[-3000:]
        assert launcher.proc.poll() is None, launcher.lines
        # nothing restarted
        assert set(launcher.pids().values()) == set(pids.values()), _logs(launcher, tmp_path)
    finally:
        launcher.proc.send_signal(2)
        try:
            launcher.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            launcher.proc.kill()
    assert launcher.proc.returncode == 0, launcher.lines
    counts = json.loads(replay.stdout)
    installed_risk = _risk_messages(tmp_path / "installed")
    assert counts["frames"] == counts["answered"] == len(installed_risk) > 50, counts
    assert counts["dropped"] == counts["skipped"] == counts["lost"] == 0, counts
    assert counts["alerts"] > 0
    statuses = []
    for _, data in installed_risk:
        msg = deserialize_message(data, CollisionRiskArray)
        risk = next(r for r in msg.risks if r.object_id == CUT_IN_ID)
        statuses.append((risk.status, risk.alert))
    assert statuses[0] == (0, False)  # SAFE_BY_BRS first
    assert any(alert for _, alert in statuses)

    # the same bag through the source tree's nodes: the same answers, byte for byte
    saved = {k: os.environ.get(k) for k in domain}
    os.environ.update(domain)
    try:
        with NodeProcesses(use_sim_time=True, env=ros_env, log_dir=tmp_path / "src_logs"):
            result = replay_bag(REPO / "bags" / BAG, ReplayConfig(
                lockstep=True, record=tmp_path / "source", wait_for_subscribers=3,
                connect_timeout_s=120.0, frame_timeout_s=30.0))
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
    assert result.dropped == 0
    assert _risk_messages(tmp_path / "source") == installed_risk


@pytest.mark.slow
def test_installed_demo_runs_on_the_installed_bag(installed: Installed,
                                                 ros_env: dict[str, str],
                                                 tmp_path: Path) -> None:
    env = dict(installed.env, ROS_DOMAIN_ID=ros_env["ROS_DOMAIN_ID"])
    demo = subprocess.run([installed.reach_risk(), "demo", "--out", str(tmp_path / "demo")],
                          env=env, cwd=installed.root, capture_output=True, text=True,
                          timeout=400, check=False)
    out = demo.stdout + demo.stderr
    assert demo.returncode == 0, out[-4000:]
    assert f"bag {installed.share / 'bags' / BAG}" in out, out[-4000:]
    assert re.search(r"frames \d+, dropped 0, alerts [1-9]", out), out[-4000:]
    assert (tmp_path / "demo" / "frame_risk_cutin.png").stat().st_size > 10_000
