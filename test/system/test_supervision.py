"""`reach-risk run` supervises the nodes: stop signals are forwarded, nothing is orphaned, a node
that dies is restarted while the others keep running (real processes over DDS, no mocks)."""

from __future__ import annotations

import os
import re
import signal
import sys
import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticStatus

from reach_risk_ros.core.types import Frame, RiskStatus, Track

from .client import PipelineClient, cv_plan
from .conftest import wait_until
from .supervised import Launcher, alive

REACH_RISK = Path(sys.executable).parent / "reach-risk"
SUPERVISION = "reach-risk run: "  # the launcher's /diagnostics status names
STEP_NS = 40_000_000  # 25 Hz


def _kv(status: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def _frame(stamp_ns: int) -> tuple[Frame, object]:
    t = stamp_ns / 1e9
    ego = Track(1, x=100.0 + 30.0 * t, y=0.0, vx=30.0, vy=0.0, lane_id=3)
    cut_in = Track(2, x=108.0 + 27.0 * t, y=-2.6 + 0.3 * t, vx=27.0, vy=0.3, lane_id=4)
    return Frame(stamp_ns, "road", ego, (cut_in,)), cv_plan(stamp_ns, ego)


def _all_gone(pids: list[int], timeout_s: float) -> float | None:
    start = time.monotonic()
    if wait_until(lambda: not any(alive(p) for p in pids), timeout_s, step_s=0.02):
        return time.monotonic() - start
    return None


@pytest.mark.slow
def test_killed_predictor_is_restarted_and_risk_keeps_coming_then_sigterm_stops_all(
        domain_env: dict[str, str], launchers: list[Launcher], tmp_path: Path) -> None:
    launcher = Launcher(domain_env, tmp_path / "logs")
    launchers.append(launcher)
    before = launcher.wait_started()
    client = PipelineClient()
    try:
        client.wait_for_pipeline(timeout_s=90.0)
        stamps: list[int] = []
        start_ns = 1_000_000_000
        killed_at: float | None = None
        restarted_at: float | None = None
        deadline = time.monotonic() + 40.0
        while time.monotonic() < deadline:
            stamp = start_ns + len(stamps) * STEP_NS
            frame, plan = _frame(stamp)
            client.send(frame, plan)  # type: ignore[arg-type]
            stamps.append(stamp)
            client.spin_for(STEP_NS / 1e9)
            if len(stamps) == 25:
                os.kill(before["predictor_node"], signal.SIGKILL)
                killed_at = time.monotonic()
            if (killed_at is not None and restarted_at is None
                    and launcher.pids()["predictor_node"] != before["predictor_node"]):
                restarted_at = time.monotonic()
            # done once the new predictor answers (/predictions again) and 1 s more is sent
            recent = stamps[-25:]
            if restarted_at is not None and len(stamps) > 50 and \
                    any(s in client.prediction_stamps for s in recent[:5]):
                break
        assert wait_until(lambda: (client.spin_for(0.05), stamps[-1] in client.risks)[1], 10.0)
        after = launcher.pids()
        assert launcher.proc.poll() is None, launcher.output()
        assert after["predictor_node"] != before["predictor_node"]
        assert after["sfrs_node"] == before["sfrs_node"]
        assert after["brs_gate_node"] == before["brs_gate_node"]
        assert all(alive(p) for p in after.values())
        assert re.search(r"predictor_node \(pid \d+\) exited with code -9 \(SIGKILL\); "
                         r"restart 1/3", launcher.output()), launcher.output()
        # /diagnostics of the launcher: the predictor down (ERROR, its exit), then back (WARN,
        # 1 restart, the new pid); the others OK and never restarted
        assert wait_until(lambda: (client.spin_for(0.1), any(
            _kv(s).get("pid") == str(after["predictor_node"])
            for s in client.diagnostics[SUPERVISION + "predictor_node"]))[1], 5.0)
        seen = client.diagnostics[SUPERVISION + "predictor_node"]
        down = [s for s in seen if _kv(s)["state"] == "restarting"]
        assert down, [(s.level, s.message) for s in seen]
        assert all(s.level == DiagnosticStatus.ERROR for s in down)
        assert _kv(down[0])["last_exit"] == "code -9 (SIGKILL)"
        assert _kv(down[0])["pid"] == "none"
        back = [s for s in seen if _kv(s)["pid"] == str(after["predictor_node"])]
        assert back[-1].level == DiagnosticStatus.WARN
        assert (_kv(back[-1])["state"], _kv(back[-1])["restarts"]) == ("running", "1")
        assert _kv(back[-1])["last_exit"] == "code -9 (SIGKILL)"
        before_kill = [s for s in seen if _kv(s)["pid"] == str(before["predictor_node"])]
        assert before_kill
        assert before_kill[0].level == DiagnosticStatus.OK
        for other in ("brs_gate_node", "sfrs_node"):
            statuses = client.diagnostics[SUPERVISION + other]
            assert statuses
            assert {(s.level, _kv(s)["restarts"]) for s in statuses} == {
                (DiagnosticStatus.OK, "0")}

        answered = [s for s in stamps if s in client.risks]
        accounted = len(answered) + sum(sum(client.skip_counts[s]) for s in answered)
        during = [s for s in answered if s >= start_ns + 25 * STEP_NS
                  and client.risks[s].risks[0].status == RiskStatus.DEGRADED]
        print(f"\nframes {len(stamps)}, with /collision_risk {len(answered)}, "
              f"skipped/lost (counted in the next answer) {accounted - len(answered)}, "
              f"DEGRADED after the kill {len(during)}; predictor restarted (new pid) "
              f"{restarted_at - killed_at if restarted_at and killed_at else None:.2f} s "
              "after the kill")
        assert accounted == len(stamps)  # no frame vanished without a trace
        assert during, "no DEGRADED (HSRS fallback) answer while the predictor was gone"
        assert "HSRS fallback" in client.risks[during[0]].risks[0].detail
        # before supervision every frame after the kill went unanswered (sfrs_node was stopped
        # too); a few may now be skipped (frame_policy latest) while the restart loads the CPU
        after_kill = stamps[25:]
        assert sum(s in client.risks for s in after_kill) >= 0.5 * len(after_kill)
    finally:
        client.close()

    launcher.proc.send_signal(signal.SIGTERM)
    took = _all_gone(list(after.values()), timeout_s=5.0)
    assert took is not None, launcher.output()
    assert launcher.proc.wait(timeout=5.0) == 0, launcher.output()
    print(f"SIGTERM: all nodes gone after {took:.2f} s")


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGHUP], ids=["SIGINT", "SIGHUP"])
def test_sigint_and_sighup_are_forwarded_and_waited_for(
        sig: signal.Signals, domain_env: dict[str, str], launchers: list[Launcher],
        tmp_path: Path) -> None:
    """SIGINT: every node stops cleanly. SIGHUP (forwarded as SIGTERM) with a hung node
    (SIGSTOPped): it gets SIGKILL after --stop-timeout, the others stop cleanly."""
    # --stop-timeout 4: a node's clean exit normally takes 0.3 s, but once (clean-clone CI, a
    # peer SIGSTOPped) predictor_node was still running 2 s after SIGTERM
    launcher = Launcher(domain_env, tmp_path / "logs", "--stop-timeout", "4")
    launchers.append(launcher)
    pids = launcher.wait_started()
    launcher.wait_constructed()
    time.sleep(1.0)  # spinning (a signal before rclpy.spin: node_main exits 1 with RCLError)
    hung = sig == signal.SIGHUP
    if hung:
        os.kill(pids["sfrs_node"], signal.SIGSTOP)
    launcher.proc.send_signal(sig)
    took = _all_gone(list(pids.values()), timeout_s=8.0)
    assert took is not None, launcher.output()
    assert launcher.proc.wait(timeout=5.0) == 0, launcher.output()
    out = launcher.output()
    forwarded = "SIGTERM" if hung else "SIGINT"
    assert f"{sig.name}: sending {forwarded} to the nodes" in out, out
    assert ("sfrs_node (pid" in out and "still running 4 s after SIGTERM: SIGKILL" in out) == hung
    codes = "'brs_gate_node': 0, 'predictor_node': 0, " + ("'sfrs_node': -9" if hung
                                                            else "'sfrs_node': 0")
    assert codes in out, out
    print(f"\n{sig.name}: all nodes gone after {took:.2f} s; " + launcher.lines[-1])


@pytest.mark.slow
def test_nodes_die_with_a_sigkilled_launcher(domain_env: dict[str, str],
                                             launchers: list[Launcher], tmp_path: Path) -> None:
    launcher = Launcher(domain_env, tmp_path / "logs")
    launchers.append(launcher)
    pids = launcher.wait_started()
    time.sleep(1.0)
    launcher.proc.kill()
    took = _all_gone(list(pids.values()), timeout_s=3.0)
    assert took is not None, [p for p in pids.values() if alive(p)]
    print(f"\nlauncher SIGKILLed: all nodes gone after {took:.2f} s")


@pytest.mark.slow
def test_exhausted_restarts_stop_everything_with_exit_1(domain_env: dict[str, str],
                                                       launchers: list[Launcher],
                                                       tmp_path: Path) -> None:
    params = tmp_path / "params.yaml"
    params.write_text("brs_gate_node:\n  ros__parameters:\n"
                      f"    table_path: {tmp_path / 'missing.npz'}\n")
    launcher = Launcher(domain_env, tmp_path / "logs", "--params-file", str(params),
                        "--max-restarts", "1", "--restart-backoff", "0.2")
    launchers.append(launcher)
    first = launcher.wait_started()
    assert launcher.proc.wait(timeout=60.0) == 1, launcher.output()
    out = launcher.output()
    assert re.search(r"brs_gate_node \(pid \d+\) exited with code 1; restart 1/1", out), out
    assert re.search(r"error: brs_gate_node .* giving up .* stopping the other nodes", out), out
    pids = set(first.values()) | set(launcher.pids().values())
    assert len(pids) == 4  # brs_gate_node started twice
    assert not any(alive(p) for p in pids)
