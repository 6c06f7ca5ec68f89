"""The ROS-free risk monitor behind sfrs_node: statuses, ego source, waiting, beliefs."""

from __future__ import annotations

import math

import pytest
import torch

from reach_risk_ros.core.sfrs.config import SfrsConfig
from reach_risk_ros.core.sfrs.errors import SfrsConfigError
from reach_risk_ros.core.sfrs.inputs import prediction_tensor
from reach_risk_ros.core.sfrs.monitor import (
    OUT_OF_REACH_NOTE,
    MonitorConfig,
    RiskMonitor,
    aligned_prediction,
    monitor_config_from,
)
from reach_risk_ros.core.types import (
    AccelPrediction,
    EgoPlan,
    Frame,
    GateFrame,
    GateResult,
    GateStatus,
    Maneuver,
    ManeuverAccel,
    PlanPose,
    PredictionFrame,
    RiskStatus,
    Track,
)

from .conftest import make_prediction

NS = 1_000_000_000
EGO = Track(0, x=0.0, y=0.0, vx=30.0, vy=0.0)
# surrounding 12 m ahead in the right lane, drifting left towards the ego's lane
CUT_IN = Track(5, x=12.0, y=-3.5, vx=26.0, vy=0.9)
FAR = Track(6, x=60.0, y=3.5, vx=33.0, vy=0.0)
CUT_IN_PRED = make_prediction(5, modes=((Maneuver.LEFT, 0.8, 0.0, 0.6, 0.8, 0.4, 0.1),
                                        (Maneuver.KEEP, 0.2, 0.0, 0.0, 0.8, 0.3, 0.0)))
FAR_PRED = make_prediction(6, modes=((Maneuver.KEEP, 1.0, 0.0, 0.0, 0.8, 0.3, 0.0),))


@pytest.fixture(scope="module")
def settings() -> SfrsConfig:
    return SfrsConfig()


def _monitor(settings: SfrsConfig, **kw: object) -> RiskMonitor:
    return RiskMonitor(settings, MonitorConfig(**kw))  # type: ignore[arg-type]


def _frame(t_ns: int, *objects: Track, ego: Track = EGO) -> Frame:
    return Frame(t_ns, "road", ego, objects)


def _gate(t_ns: int, *results: GateResult) -> GateFrame:
    return GateFrame(t_ns, "road", results)


def _unsafe(oid: int) -> GateResult:
    return GateResult(oid, -1.0, False, GateStatus.IN_DOMAIN)


def _run(monitor: RiskMonitor, t_ns: int, objects: tuple[Track, ...],
         preds: tuple[object, ...], gates: tuple[GateResult, ...]) -> list[object]:
    out = monitor.add_tracks(_frame(t_ns, *objects))
    out += monitor.add_predictions(PredictionFrame(t_ns, "road", preds))  # type: ignore[arg-type]
    out += monitor.add_gate(_gate(t_ns, *gates))
    return out


def test_statuses_per_object_in_input_order(settings: SfrsConfig) -> None:
    monitor = _monitor(settings)
    safe = GateResult(6, 3.2, True, GateStatus.IN_DOMAIN)
    bad = Track(7, x=math.nan, y=0.0, vx=30.0, vy=0.0)
    slow = Track(8, x=20.0, y=3.5, vx=12.0, vy=0.0)
    outs = _run(monitor, 10 * NS, (CUT_IN, FAR, bad, slow), (CUT_IN_PRED, FAR_PRED),
                (_unsafe(5), safe))
    assert len(outs) == 1
    risks = outs[0].risks  # type: ignore[attr-defined]
    assert risks.stamp_ns == 10 * NS
    assert [r.object_id for r in risks.risks] == [5, 6, 7, 8]
    cut, far, invalid, out_of_grid = risks.risks
    assert cut.status == RiskStatus.ESTIMATED
    assert cut.method == "psrs-5beta"
    assert cut.belief == pytest.approx((0.2,) * 5)
    assert len(cut.step_probabilities) == 5
    assert cut.collision_probability == pytest.approx(
        1 - math.prod(1 - p for p in cut.step_probabilities), abs=1e-12)
    assert cut.brs_value == -1.0
    assert far.status == RiskStatus.SAFE_BY_BRS
    assert (far.collision_probability, far.alert, far.brs_value) == (0.0, False, 3.2)
    assert invalid.status == RiskStatus.INVALID_INPUT
    assert out_of_grid.status == RiskStatus.OUT_OF_GRID
    assert "vx = 12.000" in out_of_grid.detail
    assert "no /ego_plan" in cut.detail


def test_alert_follows_the_threshold(settings: SfrsConfig) -> None:
    p = _run(_monitor(settings), NS, (CUT_IN,), (CUT_IN_PRED,), (_unsafe(5),))[0]
    prob = p.risks.risks[0].collision_probability  # type: ignore[attr-defined]
    assert 0.0 < prob < 1.0
    low = _run(_monitor(settings, alert_threshold=prob * 0.99), NS, (CUT_IN,), (CUT_IN_PRED,),
               (_unsafe(5),))[0]
    high = _run(_monitor(settings, alert_threshold=min(prob * 1.01, 1.0)), NS, (CUT_IN,),
                (CUT_IN_PRED,), (_unsafe(5),))[0]
    assert low.risks.alert  # type: ignore[attr-defined]
    assert low.risks.risks[0].alert  # type: ignore[attr-defined]
    assert not high.risks.alert  # type: ignore[attr-defined]


def test_vehicle_out_of_reach_gets_zero_without_an_sfrs(settings: SfrsConfig) -> None:
    """FAR (48 m ahead, 3 m/s faster) cannot come back to the ego within 2 s: ESTIMATED,
    P_col exactly 0 per step, no markers; with a stale prediction the status stays DEGRADED."""
    monitor = _monitor(settings)
    out = _run(monitor, NS, (CUT_IN, FAR), (CUT_IN_PRED, FAR_PRED), (_unsafe(5), _unsafe(6)))[0]
    cut, far = out.risks.risks  # type: ignore[attr-defined]
    assert far.status == RiskStatus.ESTIMATED
    assert far.step_probabilities == (0.0,) * 5
    assert far.collision_probability == 0.0
    assert OUT_OF_REACH_NOTE in far.detail
    assert far.belief == pytest.approx((0.2,) * 5)
    assert OUT_OF_REACH_NOTE not in cut.detail
    assert {c.object_id for c in out.cells} == {5}  # type: ignore[attr-defined]
    degraded = _run(_monitor(settings), NS, (FAR,), (), (_unsafe(6),))[0]
    risk = degraded.risks.risks[0]  # type: ignore[attr-defined]
    assert risk.status == RiskStatus.DEGRADED
    assert "no prediction" in risk.detail
    assert OUT_OF_REACH_NOTE in risk.detail
    # on request the SFRS is built anyway: the same zeros, now with markers
    built = _run(_monitor(settings, build_out_of_reach=True), NS, (CUT_IN, FAR),
                 (CUT_IN_PRED, FAR_PRED), (_unsafe(5), _unsafe(6)))[0]
    far_built = built.risks.risks[1]  # type: ignore[attr-defined]
    assert far_built.step_probabilities == (0.0,) * 5
    assert OUT_OF_REACH_NOTE not in far_built.detail
    assert {c.object_id for c in built.cells} == {5, 6}  # type: ignore[attr-defined]


def test_out_of_domain_gate_is_not_called_safe(settings: SfrsConfig) -> None:
    gate = GateResult(5, 5.0, True, GateStatus.OUT_OF_DOMAIN)
    out = _run(_monitor(settings), NS, (CUT_IN,), (CUT_IN_PRED,), (gate,))[0]
    assert out.risks.risks[0].status == RiskStatus.ESTIMATED  # type: ignore[attr-defined]


def test_missing_stale_or_invalid_prediction_degrades_to_hsrs(settings: SfrsConfig) -> None:
    monitor = _monitor(settings, prediction_max_age_s=0.6)
    out = _run(monitor, NS, (CUT_IN,), (), (_unsafe(5),))[0]
    risk = out.risks.risks[0]  # type: ignore[attr-defined]
    assert (risk.status, risk.method, risk.belief) == (RiskStatus.DEGRADED, "hsrs", ())
    assert "no prediction" in risk.detail
    monitor.add_predictions(PredictionFrame(2 * NS, "road", (CUT_IN_PRED,)))
    outs = _run(monitor, 3 * NS, (CUT_IN,), (), (_unsafe(5),))
    assert "too old" in outs[-1].risks.risks[0].detail  # type: ignore[attr-defined]
    broken = make_prediction(5, modes=((Maneuver.KEEP, 1.0, 0.0, 0.0, -1.0, 0.3, 0.0),))
    outs = _run(monitor, 4 * NS, (CUT_IN,), (broken,), (_unsafe(5),))
    risk = outs[-1].risks.risks[0]  # type: ignore[attr-defined]
    assert risk.status == RiskStatus.DEGRADED
    assert "negative" in risk.detail
    hsrs = _run(_monitor(settings, method="hsrs"), NS, (CUT_IN,), (CUT_IN_PRED,),
                (_unsafe(5),))[0].risks.risks[0]  # type: ignore[attr-defined]
    assert (hsrs.status, hsrs.method) == (RiskStatus.ESTIMATED, "hsrs")
    assert hsrs.collision_probability == pytest.approx(risk.collision_probability, abs=1e-12)


def test_plan_or_constant_velocity_ego(settings: SfrsConfig) -> None:
    monitor = _monitor(settings)
    # a plan that brakes: positions differ from the constant-velocity extrapolation
    poses = tuple(PlanPose(NS + round(i * 0.1 * NS), 25.0 * i * 0.1, -0.5 * i * 0.1)
                  for i in range(0, 31))
    monitor.add_plan(EgoPlan(NS, "road", poses))
    out = _run(monitor, NS, (CUT_IN,), (CUT_IN_PRED,), (_unsafe(5),))[0]
    risk = out.risks.risks[0]  # type: ignore[attr-defined]
    # the braking ego stays behind every cell the vehicle can reach: P_col = 0, no SFRS built
    assert risk.detail == f"ego: /ego_plan; {OUT_OF_REACH_NOTE}"
    positions, note = monitor.ego_positions(_frame(NS, CUT_IN))
    assert note == "ego: /ego_plan"
    assert positions[0] == pytest.approx((10.0, -0.2))
    assert positions[4] == pytest.approx((50.0, -1.0))
    # the same risk computed directly with those ego positions
    est = monitor.estimator
    params = prediction_tensor(CUT_IN_PRED, 5, 0.4, est.grid.device)
    tables = est.psrs_tables(params, settings.betas["psrs-5beta"],
                             torch.full((5,), 0.2, dtype=torch.float64))
    direct = est.estimate(CUT_IN.vx, CUT_IN.vy, tables,
                          [(x - CUT_IN.x, y - CUT_IN.y) for x, y in positions])
    assert risk.collision_probability == pytest.approx(direct.collision_probability, abs=1e-15)
    # too short a plan -> constant velocity, said in the detail
    monitor.add_plan(EgoPlan(NS, "road", poses[:5]))
    positions, note = monitor.ego_positions(_frame(NS, CUT_IN))
    assert "does not cover the horizon" in note
    assert positions[4] == pytest.approx((60.0, 0.0))


def test_frames_wait_for_their_prediction_and_gate(settings: SfrsConfig) -> None:
    monitor = _monitor(settings)
    assert monitor.add_tracks(_frame(NS, CUT_IN)) == []
    assert monitor.add_gate(_gate(NS, _unsafe(5))) == []
    outs = monitor.add_predictions(PredictionFrame(NS, "road", (CUT_IN_PRED,)))
    assert [o.risks.stamp_ns for o in outs] == [NS]
    assert outs[0].risks.risks[0].status == RiskStatus.ESTIMATED
    # a newer /tracks frame releases an incomplete older one
    assert monitor.add_tracks(_frame(2 * NS, CUT_IN)) == []
    outs = monitor.add_tracks(_frame(3 * NS, CUT_IN))
    assert [o.risks.stamp_ns for o in outs] == [2 * NS]
    assert [o.risks.stamp_ns for o in monitor.flush()] == [3 * NS]
    immediate = _monitor(settings, wait_for_inputs=False)
    assert len(immediate.add_tracks(_frame(NS, CUT_IN))) == 1


def test_markers_are_the_cells_above_the_threshold(settings: SfrsConfig) -> None:
    out = _run(_monitor(settings), NS, (CUT_IN,), (CUT_IN_PRED,), (_unsafe(5),))[0]
    cells = out.cells  # type: ignore[attr-defined]
    assert cells
    assert all(c.probability > 0.01 and c.object_id == 5 for c in cells)
    assert {c.step for c in cells} == {1, 2, 3, 4, 5}
    for k in range(1, 6):
        assert sum(c.probability for c in cells if c.step == k) <= 1.0 + 1e-12
    first = max((c for c in cells if c.step == 1), key=lambda c: c.probability)
    assert first.x_m == pytest.approx(CUT_IN.x + 10.0)  # 26 m/s * 0.4 s = 10.4 m -> 10 m
    assert out.status_counts == {"ESTIMATED": 1}  # type: ignore[attr-defined]


def test_belief_is_updated_per_vehicle_from_the_stream(settings: SfrsConfig) -> None:
    monitor = _monitor(settings)
    pred = make_prediction(5, modes=((Maneuver.KEEP, 1.0, 0.0, 0.0, 0.6, 0.3, 0.0),))
    for i in range(30):  # 10 Hz, constant velocity: the prediction (mean 0) is right
        t = NS + i * NS // 10
        track = Track(5, x=12.0 + 26.0 * i * 0.1, y=-3.5, vx=26.0, vy=0.0)
        _run(monitor, t, (track,), (pred,), (_unsafe(5),))
    belief = monitor.belief_of(5)
    assert len(belief) == 5
    assert belief[0] == max(belief)  # the smallest beta gained
    assert belief[0] > 0.5
    assert monitor.belief_of(99) == ()


def test_config_validation(settings: SfrsConfig) -> None:
    with pytest.raises(SfrsConfigError, match="method"):
        RiskMonitor(settings, MonitorConfig(method="psrs-9beta"))
    with pytest.raises(SfrsConfigError, match="alert_threshold"):
        RiskMonitor(settings, MonitorConfig(alert_threshold=0.0))
    cfg = monitor_config_from(settings, method="hsrs")
    assert cfg.method == "hsrs"
    assert cfg.alert_threshold == 0.05


def test_a_late_frame_uses_its_own_prediction(settings: SfrsConfig) -> None:
    monitor = _monitor(settings)
    assert monitor.add_tracks(_frame(NS, CUT_IN)) == []  # waits
    monitor.add_gate(_gate(NS, _unsafe(5)))
    newer = make_prediction(5, modes=((Maneuver.RIGHT, 1.0, -3.0, -1.0, 0.5, 0.2, 0.0),))
    monitor.add_predictions(PredictionFrame(NS + NS // 10, "road", (newer,)))  # not its own
    late = monitor.flush()[0].risks.risks[0]
    # nothing at or before the frame: HSRS, said so
    assert late.status == RiskStatus.DEGRADED
    assert "no prediction at or before this frame" in late.detail
    monitor2 = _monitor(settings)
    monitor2.add_tracks(_frame(NS, CUT_IN))
    monitor2.add_gate(_gate(NS, _unsafe(5)))
    monitor2.add_predictions(PredictionFrame(NS - NS // 10, "road", (CUT_IN_PRED,)))
    monitor2.add_predictions(PredictionFrame(NS + NS // 10, "road", (newer,)))
    own = monitor2.flush()[0].risks.risks[0]
    reference = _run(_monitor(settings), NS, (CUT_IN,), (CUT_IN_PRED,), (_unsafe(5),))[0]
    assert own.status == RiskStatus.ESTIMATED
    assert own.collision_probability == pytest.approx(
        reference.risks.risks[0].collision_probability, abs=1e-15)  # type: ignore[attr-defined]


def _stream(monitor: RiskMonitor, predictions_first: bool, start_ns: int = NS,
            gate_value: float = -1.0) -> list[object]:
    """A 2.5 s cut-in stream at 10 Hz; inputs of a frame arrive in either order."""
    outputs: list[object] = []
    for i in range(25):
        t = start_ns + i * NS // 10
        track = Track(5, x=12.0 + 26.0 * i * 0.1, y=-3.5 + 0.9 * i * 0.1, vx=26.0, vy=0.9)
        preds = PredictionFrame(t, "road", (CUT_IN_PRED,))
        gate = GateResult(5, gate_value, False, GateStatus.IN_DOMAIN)
        # the ego's plan for this frame, stamped like it (as a bag replay publishes it)
        plan = EgoPlan(t, "road", tuple(PlanPose(t + k * 200_000_000, 6.0 * k, 0.0)
                                        for k in range(11)))
        if predictions_first:
            outputs += monitor.add_plan(plan)
            outputs += monitor.add_predictions(preds)
            outputs += monitor.add_gate(_gate(t, gate))
            outputs += monitor.add_tracks(_frame(t, track))
        else:  # the plan comes last: the frame must wait for it
            outputs += monitor.add_tracks(_frame(t, track))
            outputs += monitor.add_gate(_gate(t, gate))
            outputs += monitor.add_predictions(preds)
            outputs += monitor.add_plan(plan)
    outputs += monitor.flush()
    return [o.risks for o in outputs]  # type: ignore[attr-defined]


def test_output_does_not_depend_on_message_interleaving(settings: SfrsConfig) -> None:
    """Predictions before or after their /tracks frame: identical risks and beliefs."""
    before = _stream(_monitor(settings), predictions_first=True)
    after = _stream(_monitor(settings), predictions_first=False)
    assert len(before) == len(after) == 25
    # from the second frame on: the first cannot know yet that plans follow the frames
    assert before[1:] == after[1:]
    assert any(r.risks[0].belief != before[0].risks[0].belief for r in before)  # belief moved
    assert all(r.risks[0].detail.startswith("ego: /ego_plan") for r in before[1:])


def test_time_going_backwards_restarts_like_a_fresh_monitor(settings: SfrsConfig) -> None:
    """A replay restarting (stamps jump back) gives exactly what a fresh monitor gives."""
    fresh = _stream(_monitor(settings), predictions_first=True)
    reused = _monitor(settings)
    other = _stream(reused, predictions_first=True, gate_value=-2.0)  # another bag first
    assert other != fresh
    again = _stream(reused, predictions_first=True)
    assert again == fresh  # nothing of the other run leaked (its gates had the same stamps)
    _stream(reused, predictions_first=True, gate_value=-2.0)
    late_inputs = _stream(reused, predictions_first=False)  # the new run's gate comes late
    assert late_inputs[0].risks[0].brs_value == -1.0  # not the other run's gate of that stamp
    assert late_inputs[1:] == fresh[1:]
    assert reused.time_resets == 3


def test_worker_threads_give_identical_outputs(settings: SfrsConfig) -> None:
    """threads=3 (vehicles of a frame in parallel) == threads=1, bit for bit, on 10-vehicle
    traffic (the pipeline benchmark's), risks and marker cells."""
    from reach_risk_ros.bench.pipeline import synthetic_frame

    def run(threads: int) -> list[object]:
        monitor = _monitor(settings, threads=threads)
        out: list[object] = []
        for i in range(0, 60, 6):
            frame, plan = synthetic_frame(i, 10, 25.0, 7)
            monitor.add_plan(plan)
            preds = tuple(make_prediction(o.id) for o in frame.objects)
            gates = tuple(_unsafe(o.id) for o in frame.objects)
            out += monitor.add_tracks(frame)
            out += monitor.add_predictions(PredictionFrame(frame.stamp_ns, "road", preds))
            out += monitor.add_gate(_gate(frame.stamp_ns, *gates))
        return [(o.risks, o.cells) for o in out]  # type: ignore[attr-defined]

    one, three = run(1), run(3)
    assert len(one) == 10
    assert one == three
    built = sum(1 for risks, _ in one for r in risks.risks  # type: ignore[attr-defined]
                if OUT_OF_REACH_NOTE not in r.detail)
    assert built >= 10  # the threads had SFRSs to build


def test_cells_only_when_asked(settings: SfrsConfig) -> None:
    """emit_cells = False (nobody subscribes to the markers): same risks, no cells."""
    on, off = _monitor(settings), _monitor(settings)
    off.emit_cells = False
    a = _run(on, NS, (CUT_IN,), (CUT_IN_PRED,), (_unsafe(5),))[0]
    b = _run(off, NS, (CUT_IN,), (CUT_IN_PRED,), (_unsafe(5),))[0]
    assert a.risks == b.risks  # type: ignore[attr-defined]
    assert a.cells  # type: ignore[attr-defined]
    assert b.cells == ()  # type: ignore[attr-defined]


def test_aligned_prediction_shifts_by_age_and_holds_the_last_step() -> None:
    params = torch.arange(6 * 1 * 7, dtype=torch.float64).reshape(6, 1, 7)
    same, shift = aligned_prediction(params[:, :, :5], 0, 0.4, 5)
    assert shift == 0
    assert torch.equal(same, params[:, :, :5])
    young, shift = aligned_prediction(params, round(0.19 * NS), 0.4, 5)  # < dt / 2: no shift
    assert shift == 0
    assert torch.equal(young, params[:, :, :5])
    old, shift = aligned_prediction(params, round(0.44 * NS), 0.4, 5)
    assert shift == 1
    assert torch.equal(old, params[:, :, 1:6])
    older, shift = aligned_prediction(params[:, :, :5], round(0.8 * NS), 0.4, 5)
    assert shift == 2  # steps 2, 3, 4 of the prediction, then its last step held twice
    assert torch.equal(older[0, 0], params[0, 0, [2, 3, 4, 4, 4]])


def test_an_older_prediction_is_used_aligned_and_said(settings: SfrsConfig) -> None:
    # a prediction issued 0.4 s before the frame: its steps 1.. are this frame's steps 0..
    ramp = AccelPrediction(5, 0.4, tuple(
        ManeuverAccel(Maneuver.KEEP, (1.0,) * 6, (0.0,) * 6, tuple(0.2 * j for j in range(6)),
                      (0.8,) * 6, (0.05,) * 6, (0.0,) * 6) for _ in range(1)))
    monitor = _monitor(settings, prediction_max_age_s=0.6)
    monitor.add_predictions(PredictionFrame(NS, "road", (ramp,)))
    frame_ns = NS + 400_000_000
    out = _run(monitor, frame_ns, (CUT_IN,), (), (_unsafe(5),))[-1]
    risk = out.risks.risks[0]  # type: ignore[attr-defined]
    assert risk.status == RiskStatus.ESTIMATED
    assert f"stamp {NS} ns" in risk.detail
    assert "aligned by 1 step" in risk.detail
    # the same numbers as the prediction's steps 1..5 issued for this frame itself
    shifted = AccelPrediction(5, 0.4, tuple(
        ManeuverAccel(Maneuver.KEEP, (1.0,) * 5, (0.0,) * 5, tuple(0.2 * j for j in range(1, 6)),
                      (0.8,) * 5, (0.05,) * 5, (0.0,) * 5) for _ in range(1)))
    fresh = _run(_monitor(settings), frame_ns, (CUT_IN,), (shifted,), (_unsafe(5),))[-1]
    want = fresh.risks.risks[0]  # type: ignore[attr-defined]
    assert risk.collision_probability == pytest.approx(want.collision_probability, abs=1e-12)
    assert risk.step_probabilities == pytest.approx(want.step_probabilities, abs=1e-12)


def test_recent_predictions_let_a_live_frame_go_without_waiting(settings: SfrsConfig) -> None:
    # prediction_wait "recent": frame 2 is computed as soon as its gate is in, with the
    # prediction of frame 1 (one frame old, aligned by its age: shift 0), and says so
    step = 40_000_000
    for mode, waits in (("own", True), ("recent", False)):
        monitor = _monitor(settings, prediction_wait=mode)
        first = _run(monitor, NS, (CUT_IN,), (CUT_IN_PRED,), (_unsafe(5),))
        assert len(first) == 1
        out = monitor.add_tracks(_frame(NS + step, CUT_IN))
        out += monitor.add_gate(_gate(NS + step, _unsafe(5)))
        if waits:
            assert out == []  # own: still waiting for the frame's own /predictions
            out = monitor.add_predictions(PredictionFrame(NS + step, "road", (CUT_IN_PRED,)))
            assert "aligned" not in out[0].risks.risks[0].detail  # type: ignore[attr-defined]
        else:
            assert len(out) == 1
            risk = out[0].risks.risks[0]  # type: ignore[attr-defined]
            assert risk.status == RiskStatus.ESTIMATED
            assert f"stamp {NS} ns" in risk.detail
            assert "aligned by 0 step" in risk.detail
    # a vehicle without any prediction yet: the frame still waits for its own
    monitor = _monitor(settings, prediction_wait="recent")
    _run(monitor, NS, (CUT_IN,), (CUT_IN_PRED,), (_unsafe(5),))
    out = monitor.add_tracks(_frame(NS + step, CUT_IN, FAR))
    out += monitor.add_gate(_gate(NS + step, _unsafe(5), _unsafe(6)))
    assert out == []
    with pytest.raises(SfrsConfigError, match="prediction_wait"):
        _monitor(settings, prediction_wait="never")


def test_inputs_in_another_frame_are_never_mixed(settings: SfrsConfig) -> None:
    monitor = _monitor(settings)  # expected_frame_id "road"
    out = monitor.add_tracks(Frame(NS, "map", EGO, (CUT_IN,)))
    out += monitor.add_predictions(PredictionFrame(NS, "map", (CUT_IN_PRED,)))
    out += monitor.add_gate(GateFrame(NS, "map", (_unsafe(5),)))
    risk = out[0].risks.risks[0]
    assert risk.status == RiskStatus.INVALID_INPUT
    assert "frame_id 'map', expected 'road'" in risk.detail
    # a plan in another frame is not used: constant-velocity ego, said in detail
    monitor = _monitor(settings)
    poses = tuple(PlanPose(NS + k * 200_000_000, 6.0 * k, 3.0) for k in range(13))
    monitor.add_plan(EgoPlan(NS, "map", poses))
    risk = _run(monitor, NS, (CUT_IN,), (CUT_IN_PRED,), (_unsafe(5),))[0].risks.risks[0]
    assert risk.status == RiskStatus.ESTIMATED
    assert "/ego_plan in frame 'map' ignored" in risk.detail
    # "" accepts any frame
    anything = _monitor(settings, expected_frame_id="")
    out = anything.add_tracks(Frame(NS, "map", EGO, (CUT_IN,)))
    out += anything.add_predictions(PredictionFrame(NS, "map", (CUT_IN_PRED,)))
    out += anything.add_gate(GateFrame(NS, "map", (_unsafe(5),)))
    assert out[0].risks.risks[0].status == RiskStatus.ESTIMATED
