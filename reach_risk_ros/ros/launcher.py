"""Start and stop the three nodes as real processes (``reach-risk run``, the demo, the tests).

There is no ``launch`` package in this platform's wheels, so this is the launcher: each node is
``python -m reach_risk_ros.nodes.<node>`` with ``--ros-args --params-file config/reach_risk.yaml``
(the same as its console script and as ``ros2 run reach_risk_ros <node>``). A full ROS install
can use ``launch/reach_risk.launch.py`` instead.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import IO

from reach_risk_ros.core.errors import ReachRiskError

NODES: tuple[str, ...] = ("brs_gate_node", "predictor_node", "sfrs_node")

#: Each node's own parameter file (every parameter, documented), loaded before the system file.
NODE_PARAM_FILES = {
    "brs_gate_node": "brs.yaml", "predictor_node": "predictor.yaml", "sfrs_node": "sfrs.yaml",
}


class LaunchError(ReachRiskError):
    """A node could not be started or died."""


def config_file(name: str) -> Path:
    """config/<name> of the source tree, else of the installed share directory."""
    repo = Path(__file__).resolve().parents[2] / "config" / name
    if repo.is_file():
        return repo
    share = Path(sys.prefix) / "share" / "reach_risk_ros" / "config" / name
    if share.is_file():
        return share
    raise LaunchError(f"parameter file not found: {repo} (nor {share}); reinstall the package "
                      "(make setup) or pass --params-file")


def default_params_file() -> Path:
    """The system parameter file, config/reach_risk.yaml."""
    return config_file("reach_risk.yaml")


@dataclass
class NodeProcesses:
    """The running nodes; use as a context manager so that they are always stopped."""

    nodes: Sequence[str] = NODES
    params_file: Path | None = None
    use_sim_time: bool = False
    env: Mapping[str, str] | None = None
    log_dir: Path | None = None
    extra_args: Mapping[str, Sequence[str]] = field(default_factory=dict)
    processes: dict[str, subprocess.Popen[bytes]] = field(default_factory=dict)
    _logs: list[IO[bytes]] = field(default_factory=list)

    def command(self, node: str) -> list[str]:
        """The command line of one node."""
        params = self.params_file or default_params_file()
        args = [sys.executable, "-m", f"reach_risk_ros.nodes.{node}", "--ros-args"]
        if node in NODE_PARAM_FILES:
            args += ["--params-file", str(config_file(NODE_PARAM_FILES[node]))]
        args += ["--params-file", str(params)]
        if self.use_sim_time:
            args += ["-p", "use_sim_time:=true"]
        return args + list(self.extra_args.get(node, ()))

    def start(self, node: str | None = None) -> None:
        """Start every node (or one, e.g. to restart it after a fault test)."""
        for name in [node] if node else list(self.nodes):
            if name in self.processes and self.processes[name].poll() is None:
                continue
            out: IO[bytes] | int = subprocess.DEVNULL
            if self.log_dir is not None:
                self.log_dir.mkdir(parents=True, exist_ok=True)
                handle = open(self.log_dir / f"{name}.log", "ab")  # noqa: SIM115
                self._logs.append(handle)
                out = handle
            self.processes[name] = subprocess.Popen(
                self.command(name), env=dict(self.env) if self.env is not None else None,
                stdout=out, stderr=subprocess.STDOUT,
            )

    def check_alive(self) -> None:
        """Raise naming the node(s) that exited, with their exit codes and log files."""
        dead = {n: p.returncode for n, p in self.processes.items() if p.poll() is not None}
        if dead:
            where = f" (logs in {self.log_dir})" if self.log_dir else ""
            raise LaunchError(f"node(s) exited: {dead}{where}")

    def stop(self, node: str | None = None, timeout_s: float = 10.0) -> dict[str, int]:
        """SIGINT, then SIGKILL after ``timeout_s``; returns the exit codes."""
        names = [node] if node else list(self.processes)
        for name in names:
            proc = self.processes[name]
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        codes: dict[str, int] = {}
        deadline = time.monotonic() + timeout_s
        for name in names:
            proc = self.processes[name]
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            codes[name] = proc.returncode
        return codes

    def kill(self, node: str) -> None:
        """SIGKILL one node (fault injection)."""
        proc = self.processes[node]
        proc.kill()
        proc.wait()

    def __enter__(self) -> NodeProcesses:
        self.start()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self.processes:
            self.stop()
        for handle in self._logs:
            handle.close()


def stop_process(proc: subprocess.Popen[bytes], timeout_s: float = 10.0) -> int:
    """SIGINT (rclpy shuts down cleanly on it), SIGKILL after ``timeout_s``; the exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def isolated_env(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment with its own ROS_DOMAIN_ID and localhost-only discovery."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env
