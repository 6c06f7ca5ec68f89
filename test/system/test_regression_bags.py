"""Bag replays through the real nodes over DDS: the paper's cut-ins as regression tests.

Expected behaviour (paper section 5.3, Figs. frame_safe_cutin and frame_risk_cutin):
30/25 is verified safe by the BRS at first, then estimated, and alerts well before the crash;
30/28 is verified safe all along (no SFRS is ever built); 30/27 never alerts with psrs-5beta.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from rclpy.serialization import deserialize_message
from reach_risk_msgs.msg import CollisionRiskArray
from rosbags.rosbag2 import Reader

from reach_risk_ros.core.types import RiskStatus
from reach_risk_ros.ros.launcher import NodeProcesses
from reach_risk_ros.ros.replay import ReplayConfig, ReplayResult
from reach_risk_ros.ros.replay import replay_bag as _replay_bag

from .conftest import BAGS

CUT_IN_ID = 2  # the cut-in vehicle of the simulated scenario (offline/sim/cutin.py)
# frame_timeout_s: a guard against a hang only (lockstep results do not depend on timing); the
# default 5 s was once exceeded by a frame under heavy load (a clean-clone CI beside 3 jobs)
OPTIONS = ReplayConfig(lockstep=True, wait_for_subscribers=3, connect_timeout_s=120.0,
                        frame_timeout_s=30.0)


def replay_bag(bag: Path, options: ReplayConfig) -> ReplayResult:
    """The replay, saying how long its slowest frame waited (shown when a test fails: a lost
    DDS sample stalls a lockstep replay until its writer's next heartbeat)."""
    result = _replay_bag(bag, options)
    print(f"replay {bag.name}: longest wait for an answer {result.longest_wait_s:.3f} s, "
          f"{result.slow_waits} over 1 s")
    return result


def _statuses(result: ReplayResult) -> list[tuple[float, RiskStatus, float, bool]]:
    t0 = result.input_frames[0].stamp_ns
    rows = []
    for frame in result.risk_frames:
        risk = next(r for r in frame.risks if r.object_id == CUT_IN_ID)
        rows.append(((frame.stamp_ns - t0) / 1e9, risk.status, risk.collision_probability,
                     risk.alert))
    return rows


def _crash_time(result: ReplayResult) -> float:
    t0 = result.input_frames[0].stamp_ns
    for frame in result.input_frames:
        other = next(o for o in frame.objects if o.id == CUT_IN_ID)
        if abs(other.x - frame.ego.x) < 4.0 and abs(other.y - frame.ego.y) < 2.0:
            return (frame.stamp_ns - t0) / 1e9
    raise AssertionError("the 30/25 bag has no crash")


@pytest.mark.slow
def test_risky_cut_in_30_25(pipeline: NodeProcesses) -> None:
    result = replay_bag(BAGS / "cutin_30_25", OPTIONS)
    pipeline.check_alive()
    assert result.answered == result.frames  # lockstep: every frame answered itself
    assert len(result.risk_frames) == result.frames == len(result.input_frames)
    rows = _statuses(result)
    assert rows[0][1] == RiskStatus.SAFE_BY_BRS
    first_unverified = next(t for t, s, _, _ in rows if s != RiskStatus.SAFE_BY_BRS)
    first_estimated = next(t for t, s, _, _ in rows if s == RiskStatus.ESTIMATED)
    first_alert = next(t for t, _, _, a in rows if a)
    crash = _crash_time(result)
    # SAFE_BY_BRS first (paper: until t = 2.0 s), then estimated, alert >= 1.5 s before the crash.
    # With the 3 deg psi_rel table, the psi-conservative lookup and its 0.8 m margin the gate
    # releases the car at 1.80 s (HSRS until the predictor has 2 s of history), the first
    # alert comes at 2.60 s (multilinear lookup, 1.3 m: released and alerting at 2.64 s;
    # 9 deg table, 2.25 m: estimated from 2.20 s, alert at 2.56-2.60 s)
    assert 1.0 < first_unverified <= first_estimated <= first_alert
    assert crash - first_alert >= 1.5, (first_estimated, first_alert, crash)
    # DEGRADED (HSRS) only while the predictor lacks its 2 s of history; never after
    degraded = [t for t, s, _, _ in rows if s == RiskStatus.DEGRADED]
    assert all(t < 2.0 for t in degraded), degraded
    assert all(s == RiskStatus.ESTIMATED for t, s, _, _ in rows if t >= first_estimated)
    # what a planner sees into the crash (issue 13): P_col does not fall back while the boxes
    # close in (non-decreasing within 0.05 over the last 1.5 s) and is >= 0.9 in the last 0.6 s
    # (before: stairs at every 2 m cell, then 0.74 -> 0.24 in the last 0.6 s)
    tail = [(t, p) for t, _, p, _ in rows if crash - 1.5 <= t <= crash]
    running_max = 0.0
    for t, p in tail:
        assert p >= running_max - 0.05, (t, p, running_max)
        running_max = max(running_max, p)
    assert min(p for t, p in tail if t >= crash - 0.6) >= 0.9, tail


@pytest.mark.slow
def test_safe_cut_in_30_28_is_verified_safe_all_along(pipeline: NodeProcesses) -> None:
    result = replay_bag(BAGS / "cutin_30_28", OPTIONS)
    assert result.answered == result.frames
    assert result.alerts == 0
    rows = _statuses(result)
    assert len(rows) == result.frames
    assert {s for _, s, _, _ in rows} == {RiskStatus.SAFE_BY_BRS}


@pytest.mark.slow
def test_critical_cut_in_30_27_never_alerts(pipeline: NodeProcesses) -> None:
    result = replay_bag(BAGS / "cutin_30_27", OPTIONS)
    assert result.answered == result.frames
    assert result.alerts == 0
    assert max(p for _, _, p, _ in _statuses(result)) < 0.05


@pytest.mark.slow
def test_near_miss_cut_in_30_25_2(pipeline: NodeProcesses) -> None:
    """The near miss (bumper gap 0.64 m at 4.92 s, no crash): estimated, P_col rises to
    0.02-0.05 and falls again, no alert. This pins the independent-steps SFRS, which the
    correlated-errors Monte Carlo says under-estimates it (0.04 against 0.06 at r = 0.8;
    test_sfrs_reference.py, docs/sfrs/step_correlation.md): a change here is a change of the
    risk number in the regime where alerts are decided."""
    result = replay_bag(BAGS / "cutin_30_25.2", OPTIONS)
    pipeline.check_alive()
    assert result.answered == result.frames == 251
    rows = _statuses(result)
    assert rows[0][1] == RiskStatus.SAFE_BY_BRS
    estimated = [(t, p) for t, s, p, _ in rows if s == RiskStatus.ESTIMATED]
    assert estimated, "the gate verified the near miss safe all along"
    t_peak, peak = max(estimated, key=lambda row: row[1])
    assert 0.02 <= peak < 0.05, estimated
    assert 2.5 < t_peak < 4.92, (t_peak, peak)  # before the closest approach
    assert result.alerts == 0
    assert estimated[-1][1] < peak / 2  # and falls again


@pytest.mark.slow
def test_two_replays_give_bit_identical_collision_risk(pipeline: NodeProcesses,
                                                       tmp_path: Path) -> None:
    recordings = []
    for run in range(2):
        out = tmp_path / f"run{run}"
        result = replay_bag(BAGS / "cutin_30_25", ReplayConfig(
            lockstep=True, record=out, wait_for_subscribers=3, connect_timeout_s=120.0,
            frame_timeout_s=30.0))
        assert result.answered == result.frames
        with Reader(out) as reader:
            conns = [c for c in reader.connections if c.topic == "/collision_risk"]
            messages = [(t, bytes(d)) for _, t, d in reader.messages(connections=conns)]
        # heartbeats ("risk unknown: /tracks stale") are not answers: on a loaded machine a
        # lockstep frame can take longer than input_stale_after_s (wall clock), and sfrs_node
        # then rightly says so between two answers; they carry no risks
        answers = [(t, d) for t, d in messages
                   if deserialize_message(d, CollisionRiskArray).monitor_status
                   == CollisionRiskArray.MONITOR_OK]
        heartbeats = len(messages) - len(answers)
        assert all(not deserialize_message(d, CollisionRiskArray).risks
                   for t, d in messages if (t, d) not in answers), "a heartbeat with risks"
        print(f"run {run}: {len(answers)} answers, {heartbeats} heartbeats")
        recordings.append(answers)
    assert len(recordings[0]) == result.frames
    assert recordings[0] == recordings[1]
