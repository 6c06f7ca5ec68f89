"""The launcher's per-node supervision state (NodeProcesses.node_states) and its /diagnostics
statuses, with real processes killed by SIGKILL (the DDS path: test_supervision.py)."""

from __future__ import annotations

import signal
import sys
import time

import pytest
from diagnostic_msgs.msg import DiagnosticStatus

from reach_risk_ros.ros.launcher import NodeProcesses, RestartPolicy, RestartsExhaustedError
from reach_risk_ros.ros.launcher_diagnostics import node_status


class Sleepers(NodeProcesses):
    """NodeProcesses whose "nodes" are plain sleeping Python processes."""

    def command(self, node: str) -> list[str]:
        return [sys.executable, "-c", "import time; time.sleep(60)"]


def _values(status: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def _kill(nodes: NodeProcesses, name: str) -> None:
    proc = nodes.processes[name]
    proc.send_signal(signal.SIGKILL)
    proc.wait()


def test_restart_and_give_up_are_reported_per_node() -> None:
    policy = RestartPolicy(max_restarts=1, window_s=60.0, backoff_s=0.2)
    with Sleepers(nodes=("a", "b"), restart=policy) as nodes:
        first = nodes.pids()["a"]
        states = {s.name: s for s in nodes.node_states()}
        assert states["a"].state == "running"
        assert states["a"].pid == first
        assert (states["a"].restarts, states["a"].last_exit) == (0, None)
        assert node_status(states["a"]).level == DiagnosticStatus.OK
        assert node_status(states["a"]).name == "reach-risk run: a"

        _kill(nodes, "a")
        nodes.supervise()
        down = {s.name: s for s in nodes.node_states()}["a"]
        assert down.state == "restarting"
        assert down.pid is None
        assert down.last_exit == "code -9 (SIGKILL)"
        assert down.restart_in_s is not None
        assert 0 < down.restart_in_s <= 0.2
        status = node_status(down)
        assert status.level == DiagnosticStatus.ERROR
        assert "down: exited with code -9 (SIGKILL); restart 1/1" in status.message
        assert _values(status)["last_exit"] == "code -9 (SIGKILL)"

        time.sleep(0.25)
        nodes.supervise()
        back = {s.name: s for s in nodes.node_states()}
        assert back["a"].state == "running"
        assert back["a"].pid not in (None, first)
        assert (back["a"].restarts, back["a"].restarts_in_window) == (1, 1)
        status = node_status(back["a"])
        assert status.level == DiagnosticStatus.WARN  # one more exit gives up
        assert _values(status)["restarts"] == "1"
        assert _values(status)["last_exit"] == "code -9 (SIGKILL)"
        assert node_status(back["b"]).level == DiagnosticStatus.OK  # the other one untouched
        assert back["b"].restarts == 0

        _kill(nodes, "a")
        with pytest.raises(RestartsExhaustedError, match=r"a .* giving up"):
            nodes.supervise()
        failed = {s.name: s for s in nodes.node_states()}["a"]
        assert failed.state == "failed"
        assert node_status(failed).level == DiagnosticStatus.ERROR
        nodes.supervise()  # reported once, not raised again
        nodes.stop()
        stopped = nodes.node_states()
        assert {s.state for s in stopped} == {"stopped"}
        assert {node_status(s).level for s in stopped} == {DiagnosticStatus.STALE}
