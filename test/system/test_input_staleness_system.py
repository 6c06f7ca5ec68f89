"""The three real nodes (wall clock, as in a vehicle) when /tracks stops and comes back
(issue 15, item 2): within 1 s a /collision_risk heartbeat says MONITOR_INPUT_STALE and every
node's /diagnostics says ERROR with its /tracks input STALE; when /tracks resumes, computed
frames and OK inputs follow. (Each node alone, and under use_sim_time:
test/nodes/test_input_staleness.py.)"""

from __future__ import annotations

import time

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from reach_risk_msgs.msg import CollisionRiskArray

from reach_risk_ros.core.types import Frame, Track
from reach_risk_ros.ros.launcher import NodeProcesses

from .client import PipelineClient, cv_plan

STEP_NS = 40_000_000
NODES = ("brs_gate_node", "predictor_node", "sfrs_node")
MAIN = {"brs_gate_node": "brs_gate_node: BRS gate",
        "predictor_node": "predictor_node: acceleration predictor",
        "sfrs_node": "sfrs_node: collision risk"}


def _ego(t: float) -> Track:
    return Track(1, x=100.0 + 30.0 * t, y=0.0, vx=30.0, vy=0.0, lane_id=3)


def _stream(client: PipelineClient, start_ns: int, count: int) -> tuple[list[int], float]:
    """``count`` frames, each after the previous one's /collision_risk and at most 25 Hz;
    the stamps and the wall time of the last send."""
    stamps, last = [], time.monotonic()
    for i in range(count):
        t = i * STEP_NS / 1e9
        stamp = start_ns + i * STEP_NS
        far = Track(2, x=130.0 + 30.0 * t, y=3.75, vx=30.0, vy=0.0, lane_id=2)
        last = time.monotonic()
        client.send(Frame(stamp, "road", _ego(t), (far,)), cv_plan(stamp, _ego(t)))
        client.wait_risk(stamp)
        client.spin_for(max(0.0, last + 0.04 - time.monotonic()))
        stamps.append(stamp)
    return stamps, last


def _first(client: PipelineClient, condition: object, timeout_s: float) -> float:
    """Spin until ``condition()``; the wall time it first held."""
    deadline = time.monotonic() + timeout_s
    while not condition():  # type: ignore[operator]
        assert time.monotonic() < deadline, "timed out"
        client.executor.spin_once(timeout_sec=0.005)
    return time.monotonic()


@pytest.mark.slow
def test_tracks_stop_and_resume_through_the_pipeline(client: PipelineClient,
                                                     live_pipeline: NodeProcesses) -> None:
    stamps, stopped_at = _stream(client, 700 * 1_000_000_000, 50)
    assert all(s in client.risks for s in stamps)
    beats_before = len(client.heartbeats)
    marks = {name: len(client.diagnostics[f"{name}: input /tracks"]) for name in NODES}
    mains = {name: len(client.diagnostics[MAIN[name]]) for name in NODES}

    def stale_everywhere() -> bool:
        return all(any(s.level == DiagnosticStatus.STALE
                       for s in client.diagnostics[f"{n}: input /tracks"][marks[n]:])
                   and any(s.level == DiagnosticStatus.ERROR
                           for s in client.diagnostics[MAIN[n]][mains[n]:])
                   for n in NODES)

    def heartbeat() -> bool:
        return any(m.monitor_status == CollisionRiskArray.MONITOR_INPUT_STALE
                   for _, m in client.heartbeats[beats_before:])

    beat_at = _first(client, heartbeat, 10.0)
    stale_at = _first(client, stale_everywhere, 10.0)
    print(f"\nafter the last /tracks: heartbeat {beat_at - stopped_at:.3f} s, all three "
          f"nodes ERROR + STALE {stale_at - stopped_at:.3f} s")
    assert beat_at - stopped_at < 1.0
    assert stale_at - stopped_at < 1.0
    for name in NODES:
        last = client.diagnostics[MAIN[name]][-1]
        assert "input /tracks stale: no message for" in last.message, (name, last.message)
    live_pipeline.check_alive()

    # resume: computed frames again, every input OK again, heartbeats stop
    resumed = time.monotonic()
    marks = {name: len(client.diagnostics[f"{name}: input /tracks"]) for name in NODES}
    again, last_sent = _stream(client, 800 * 1_000_000_000, 25)
    assert all(s in client.risks for s in again)
    _first(client, lambda: all(any(s.level == DiagnosticStatus.OK for s in
                                   client.diagnostics[f"{n}: input /tracks"][marks[n]:])
                               for n in NODES), 5.0)
    # no heartbeat while frames flowed (one may have been on its way when they resumed)
    assert not [t for t, _ in client.heartbeats if resumed + 0.2 < t <= last_sent]
