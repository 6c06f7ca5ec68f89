"""``bench pipeline`` helpers: the burners are reaped, the stage figures use the right inputs."""

from __future__ import annotations

import os
import time

import pytest

from reach_risk_ros.bench.pipeline import (
    Outcomes,
    _Arrivals,
    burners,
    prediction_used,
    stage_breakdown,
)
from reach_risk_ros.core.types import RiskResult, RiskStatus

MS = 1_000_000


def _gone(pid: int) -> bool:
    """True when ``pid`` is no process any more (reaped: not even a zombie)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_burners_burn_and_are_reaped() -> None:
    with burners(2) as state:
        pids = [p.pid for p in state.procs]
        assert len(pids) == 2
        time.sleep(0.5)
        assert all(p.poll() is None for p in state.procs)
    assert all(_gone(pid) for pid in pids)
    # each got a real share of a core (two burners on a shared 2-core machine: well above 0)
    assert 0.05 < state.cpu_share <= 1.05


def _fail_while_burning(pids: list[int]) -> None:
    with burners(1) as state:
        pids.append(state.procs[0].pid)
        raise RuntimeError("bench failed")


def test_burners_are_reaped_when_the_bench_fails() -> None:
    pids: list[int] = []
    with pytest.raises(RuntimeError, match="bench failed"):
        _fail_while_burning(pids)
    assert len(pids) == 1
    assert _gone(pids[0])


def test_no_burner_starts_nothing() -> None:
    with burners(0) as state:
        assert state.procs == []


def _risk(detail: str, status: RiskStatus = RiskStatus.ESTIMATED,
          method: str = "psrs-5beta") -> RiskResult:
    return RiskResult(object_id=1, collision_probability=0.0, step_probabilities=(),
                      alert=False, status=status, method=method, belief=(), brs_value=0.0,
                      detail=detail)


def test_prediction_used_reads_the_stamp_from_the_detail() -> None:
    stamp = 1_000_000_040_000_000
    older = ("prediction of 0.040 s ago (stamp 1000000000000000 ns), aligned by 0 step(s); "
             "ego: plan")
    assert prediction_used([_risk(older)], stamp) == 1_000_000_000_000_000
    assert prediction_used([_risk("ego: plan")], stamp) == stamp  # its own prediction
    safe = _risk("verified safe", RiskStatus.SAFE_BY_BRS)
    hsrs = _risk("HSRS fallback: no prediction", RiskStatus.DEGRADED, "hsrs")
    assert prediction_used([safe, hsrs], stamp) is None


def _arrivals(source_ms: dict[int, float], received_ms: dict[int, float]) -> _Arrivals:
    a = _Arrivals()
    a.source_ns = {s: round(v * MS) for s, v in source_ms.items()}
    a.received_ns = {s: round(v * MS) for s, v in received_ms.items()}
    return a


def test_sfrs_after_inputs_counts_from_the_prediction_actually_used() -> None:
    # frame 2 published at 0 ms; its gate came at 3 ms, its own prediction at 20 ms, but the
    # SFRS used frame 1's prediction (arrived at -20 ms) and wrote its risk at 10 ms: 7 ms of
    # its own. Measured against the frame's own prediction it was -10 ms (the old figure).
    sent = {2: 0}
    gate = _arrivals({2: 2.5}, {2: 3.0})
    predictions = _arrivals({1: -21.0, 2: 19.5}, {1: -20.0, 2: 20.0})
    risk = _arrivals({2: 10.0}, {2: 10.5})
    figures = stage_breakdown(sent, gate=gate, predictions=predictions, risk=risk,
                              used={2: 1}, previous={2: 1})
    assert figures["sfrs_after_inputs_p50_ms"] == pytest.approx(7.0)
    assert figures["sfrs_waited_for_prediction_p50_ms"] == 0.0
    assert figures["sfrs_after_inputs_negative_frames"] == 0.0
    assert figures["prediction_own_share"] == 0.0
    assert figures["gate_published_p50_ms"] == pytest.approx(2.5)
    assert figures["predictions_published_p50_ms"] == pytest.approx(19.5)
    assert figures["risk_transport_p50_ms"] == pytest.approx(0.5)
    # the same frame with its own prediction used: the SFRS waited 17 ms behind the gate
    own = stage_breakdown(sent, gate=gate, predictions=predictions,
                          risk=_arrivals({2: 26.0}, {2: 26.5}), used={2: 2}, previous=None)
    assert own["sfrs_after_inputs_p50_ms"] == pytest.approx(6.0)
    assert own["sfrs_waited_for_prediction_p50_ms"] == pytest.approx(17.0)
    assert own["prediction_own_share"] == 1.0


def test_a_frame_that_used_no_prediction_counts_from_the_first_that_sufficed() -> None:
    sent = {2: 0}
    gate = _arrivals({2: 2.0}, {2: 3.0})
    predictions = _arrivals({1: -21.0, 2: 19.0}, {1: -20.0, 2: 20.0})
    risk = _arrivals({2: 5.0}, {2: 5.5})
    recent = stage_breakdown(sent, gate=gate, predictions=predictions, risk=risk,
                             used={2: None}, previous={2: 1})
    assert recent["sfrs_after_inputs_p50_ms"] == pytest.approx(2.0)  # from the gate
    own = stage_breakdown(sent, gate=gate, predictions=predictions,
                          risk=_arrivals({2: 25.0}, {2: 25.5}), used={2: None},
                          previous=None)
    assert own["sfrs_after_inputs_p50_ms"] == pytest.approx(5.0)  # from its own prediction
    assert "prediction_own_share" not in own  # no frame said which prediction it used


def test_cpu_figures_see_the_work_done_between_two_snapshots() -> None:
    from reach_risk_ros.bench.pipeline import _cpu_snapshot, cpu_figures

    with burners(1) as state:
        before = _cpu_snapshot({"burner": state.procs[0].pid})
        cpu_start = time.process_time()
        end = time.perf_counter() + 0.4
        while time.perf_counter() < end:  # this process busy too
            pass
        used_ms = (time.process_time() - cpu_start) * 1e3
        after = _cpu_snapshot({"burner": state.procs[0].pid})
    figures = cpu_figures(before, after, frames=4)
    # 0.4 s busy over 4 frames: at most about 100 ms per frame for this process, as much as
    # the shared machine gave it, which this process measures itself (the /proc figures
    # count in clock ticks of 10 ms: 2.5 ms per frame); the burner got its share as well
    assert used_ms > 0.0
    assert figures["cpu_bench_per_frame_ms"] <= 105.0
    assert figures["cpu_bench_per_frame_ms"] == pytest.approx(used_ms / 4, rel=0.1, abs=3.0)
    assert figures["cpu_burner_per_frame_ms"] > 10.0
    assert figures["cores_pipeline_and_bench"] > 0.3
    assert figures["cores_machine"] >= figures["cores_pipeline_and_bench"] - 0.1


def test_a_frame_that_ran_without_a_prediction_counts_from_its_gate() -> None:
    # the predictor is behind: frame 2's own prediction comes 900 ms after its risk, and the
    # previous frame's too; the SFRS ran without (HSRS) 200 ms after its gate (input_wait_s)
    sent = {2: 0}
    gate = _arrivals({2: 2.0}, {2: 3.0})
    predictions = _arrivals({1: 1000.0, 2: 1100.0}, {1: 1001.0, 2: 1101.0})
    risk = _arrivals({2: 203.0}, {2: 203.5})
    figures = stage_breakdown(sent, gate=gate, predictions=predictions, risk=risk,
                              used={2: None}, previous={2: 1})
    assert figures["sfrs_after_inputs_p50_ms"] == pytest.approx(200.0)
    assert figures["sfrs_after_inputs_negative_frames"] == 0.0
    assert figures["sfrs_waited_for_prediction_p50_ms"] == 0.0


def test_outcomes_count_only_the_measured_frames() -> None:
    """The warm-up frames' answers do not enter the shares (they did: the DDS bench's
    verified-safe share was 41.8 % where the measured frames' is 43.1 %)."""
    from reach_risk_ros.core.sfrs.monitor import OUT_OF_REACH_NOTE

    outcomes = Outcomes()
    outcomes.measured.update({3, 4})
    safe = _risk("verified safe", RiskStatus.SAFE_BY_BRS)
    far = _risk(f"x; {OUT_OF_REACH_NOTE}")
    built = _risk("ego: plan")
    outcomes.note(1, [safe, safe, safe])  # warm-up: not counted
    outcomes.note(3, [safe, far])
    outcomes.note(4, [built, _risk("", RiskStatus.INVALID_INPUT)])
    assert outcomes.shares() == {"share_safe_by_brs": 0.25, "share_not_built": 0.25,
                                 "share_built": 0.25, "share_other": 0.25}
    outcomes.clear()
    outcomes.note(3, [safe])
    assert outcomes.shares()["share_safe_by_brs"] == 0.0  # 3 is no longer measured
