"""Frame policy of the risk monitor when it is behind: ``latest`` skips and counts, ``all`` not."""

from __future__ import annotations

import pytest

from reach_risk_ros.core.sfrs.config import SfrsConfig
from reach_risk_ros.core.sfrs.errors import SfrsConfigError
from reach_risk_ros.core.sfrs.monitor import (
    MonitorConfig,
    MonitorOutput,
    RiskMonitor,
    SequenceGaps,
)
from reach_risk_ros.core.types import (
    EgoPlan,
    Frame,
    GateFrame,
    GateResult,
    GateStatus,
    PlanPose,
    PredictionFrame,
    Track,
)

from .test_monitor import CUT_IN_PRED, EGO

NS = 1_000_000_000
STEP_NS = NS // 25


@pytest.fixture(scope="module")
def settings() -> SfrsConfig:
    return SfrsConfig()


def _monitor(settings: SfrsConfig, policy: str) -> RiskMonitor:
    return RiskMonitor(settings, MonitorConfig(frame_policy=policy))


def _inputs(i: int) -> tuple[Frame, PredictionFrame, GateFrame, EgoPlan]:
    """Frame ``i`` of a 25 Hz cut-in stream with its prediction, gate and plan."""
    t = NS + i * STEP_NS
    s = i * STEP_NS / NS
    track = Track(5, x=12.0 + 26.0 * s, y=-3.5 + 0.9 * s, vx=26.0, vy=0.9 + 0.01 * i)
    plan = EgoPlan(t, "road", tuple(PlanPose(t + k * 200_000_000, 6.0 * k, 0.0)
                                    for k in range(11)))
    return (Frame(t, "road", EGO, (track,)), PredictionFrame(t, "road", (CUT_IN_PRED,)),
            GateFrame(t, "road", (GateResult(5, -1.0, False, GateStatus.IN_DOMAIN),)), plan)


def _feed(monitor: RiskMonitor, i: int, with_inputs: bool = True) -> list[MonitorOutput]:
    """/tracks first, then (optionally) the frame's plan, prediction and gate, as live."""
    frame, prediction, gate, plan = _inputs(i)
    out = monitor.add_tracks(frame)
    if with_inputs:
        out += monitor.add_plan(plan)
        out += monitor.add_predictions(prediction)
        out += monitor.add_gate(gate)
    return out


def _stamps(outputs: list[MonitorOutput]) -> list[int]:
    return [o.risks.stamp_ns for o in outputs]


@pytest.mark.parametrize("policy", ["latest", "all"])
def test_one_frame_at_a_time_both_policies_agree(settings: SfrsConfig, policy: str) -> None:
    """Lockstep (never two frames pending): every frame computed, nothing skipped."""
    reference = _monitor(settings, "all")
    monitor = _monitor(settings, policy)
    ref = [o for i in range(20) for o in _feed(reference, i)]
    out = [o for i in range(20) for o in _feed(monitor, i)]
    assert _stamps(out) == _stamps(ref) == [NS + i * STEP_NS for i in range(20)]
    assert [o.risks for o in out] == [o.risks for o in ref]
    assert {o.frames_skipped for o in out} == {0}
    assert monitor.frames_skipped == 0


def test_latest_computes_the_newest_complete_frame_and_counts_the_rest(
        settings: SfrsConfig) -> None:
    """Ten frames queued while busy: ``latest`` computes the newest, skips 9 and says so."""
    latest = _monitor(settings, "latest")
    every = _monitor(settings, "all")
    for m in (latest, every):
        m.hold()
        for i in range(10):
            assert _feed(m, i) == []  # held: only queued
        assert m.pending_frames == 10
    out_latest = latest.release()
    out_all = every.release()
    assert _stamps(out_all) == [NS + i * STEP_NS for i in range(10)]
    assert _stamps(out_latest) == [NS + 9 * STEP_NS]
    assert out_latest[0].frames_skipped == 9
    assert latest.frames_skipped == 9
    assert latest.frames_processed == 1
    # skipping does not change the computed frame (beliefs saw every frame)
    assert out_latest[0].risks == out_all[-1].risks
    assert {o.frames_skipped for o in out_all} == {0}
    assert every.frames_skipped == 0
    # back in step: the next frame is computed and reports no skip
    nxt = _feed(latest, 10)
    assert _stamps(nxt) == [NS + 10 * STEP_NS]
    assert nxt[0].frames_skipped == 0


def test_latest_prefers_a_complete_frame_and_the_newest_waits(settings: SfrsConfig) -> None:
    """The newest frame's inputs are still on their way: compute the newest complete one."""
    monitor = _monitor(settings, "latest")
    monitor.hold()
    for i in range(5):
        _feed(monitor, i)
    _feed(monitor, 5, with_inputs=False)
    out = monitor.release()
    assert _stamps(out) == [NS + 4 * STEP_NS]
    assert out[0].frames_skipped == 4
    assert monitor.pending_frames == 1
    _frame, prediction, gate, plan = _inputs(5)
    out = monitor.add_plan(plan) + monitor.add_predictions(prediction) + monitor.add_gate(gate)
    assert _stamps(out) == [NS + 5 * STEP_NS]
    assert out[0].frames_skipped == 0


def test_latest_without_a_complete_frame(settings: SfrsConfig) -> None:
    """No frame complete: the newest superseded one is computed; flush computes the newest."""
    monitor = _monitor(settings, "latest")
    monitor.hold()
    for i in range(3):
        _feed(monitor, i, with_inputs=False)
    out = monitor.release()
    assert _stamps(out) == [NS + 1 * STEP_NS]
    assert out[0].frames_skipped == 1
    for i in range(3, 6):  # one at a time, inputs lost: each frame released by the next one
        out = _feed(monitor, i, with_inputs=False)
        assert _stamps(out) == [NS + (i - 1) * STEP_NS]
        assert out[0].frames_skipped == 0
    monitor.hold()
    for i in range(6, 9):
        _feed(monitor, i, with_inputs=False)
    out = monitor.flush()  # the wait timed out: only the newest, the rest skipped
    assert _stamps(out) == [NS + 8 * STEP_NS]
    assert out[0].frames_skipped == 3
    assert monitor.frames_skipped == 1 + 3
    assert monitor.pending_frames == 0
    # frames received = computed + skipped
    assert monitor.frames_processed + monitor.frames_skipped == 9


@pytest.mark.parametrize("policy", ["latest", "all"])
def test_lost_frames_are_reported_with_the_frame_after_the_gap(settings: SfrsConfig,
                                                               policy: str) -> None:
    monitor = _monitor(settings, policy)
    monitor.note_lost(3)
    monitor.note_lost(0)
    first = _feed(monitor, 0)
    second = _feed(monitor, 1)
    assert (first[0].frames_lost, second[0].frames_lost) == (3, 0)
    assert monitor.frames_lost == 3
    # frame 2 waits for its inputs; 4 frames lost before frame 3, whose arrival releases 2:
    # the 4 belong to frame 3's output, not to frame 2's
    assert _feed(monitor, 2, with_inputs=False) == []
    monitor.note_lost(4)
    released = _feed(monitor, 3, with_inputs=False)
    assert _stamps(released) == [NS + 2 * STEP_NS]
    assert released[0].frames_lost == 0
    last = monitor.flush()
    assert _stamps(last) == [NS + 3 * STEP_NS]
    assert last[0].frames_lost == 4
    assert monitor.frames_lost == 7


def test_sequence_gaps() -> None:
    gaps = SequenceGaps()
    assert [gaps.observe(s) for s in (7, 8, 9, 12, 13, 20)] == [0, 0, 0, 2, 0, 6]
    assert gaps.lost == 8
    assert gaps.detection == "on"
    assert gaps.observe(1) == 0
    assert gaps.restarts == 1
    assert gaps.observe(3) == 1
    assert gaps.observe(10, publishers=2) == 0
    assert gaps.paused
    assert gaps.detection == "paused: several /tracks publishers"
    assert gaps.observe(11) == 0
    assert not gaps.paused
    assert gaps.observe(None) == 0
    assert gaps.unsupported
    assert gaps.detection == "unsupported by the RMW (no sequence numbers)"
    assert gaps.lost == 9
    # what rclpy really passes from an RMW without sequence numbers: UINT64_MAX each time
    # (before, every message after the first counted as a restarted publisher)
    fresh = SequenceGaps()
    assert [fresh.observe(2**64 - 1) for _ in range(3)] == [0, 0, 0]
    assert fresh.unsupported
    assert (fresh.restarts, fresh.lost) == (0, 0)
    assert fresh.detection == "unsupported by the RMW (no sequence numbers)"


def test_unknown_policy_is_refused(settings: SfrsConfig) -> None:
    with pytest.raises(SfrsConfigError, match="frame_policy"):
        _monitor(settings, "newest")


def test_a_restart_keeps_its_first_plan_after_a_long_run(settings: SfrsConfig) -> None:
    """More than 64 plans of a previous run, then time goes back with the plan first (as the
    drained batch feeds it): the new run's first frame still finds its own plan."""
    monitor = _monitor(settings, "latest")
    for i in range(80):
        frame, prediction, gate, plan = _inputs(i)
        monitor.add_plan(plan)
        monitor.add_tracks(frame)
        monitor.add_predictions(prediction)
        monitor.add_gate(gate)
    frame, prediction, gate, plan = _inputs(0)  # a replay restarting at its first frame
    assert monitor.add_plan(plan) == []
    assert monitor.add_tracks(frame) == []
    out = monitor.add_predictions(prediction) + monitor.add_gate(gate)
    assert _stamps(out) == [NS]  # complete: it did not wait for a plan that was dropped
    assert out[0].risks.risks[0].detail.startswith("ego: /ego_plan")
    assert monitor.time_resets == 1
