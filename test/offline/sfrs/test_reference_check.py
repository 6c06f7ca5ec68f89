"""reference_check: the monitor's inputs rebuilt from core-type recordings, and the summaries."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from reach_risk_ros.core.sfrs.config import SfrsConfig, load_sfrs_config
from reach_risk_ros.core.sfrs.inputs import prediction_tensor
from reach_risk_ros.core.sfrs.monitor import (
    OUT_OF_REACH_NOTE,
    MonitorConfig,
    RiskMonitor,
    aligned_prediction,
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
    RiskFrame,
    RiskResult,
    RiskStatus,
    Track,
)
from reach_risk_ros.offline.sfrs.reference import ReferenceResult
from reach_risk_ros.offline.sfrs.reference_check import (
    PublishedRisk,
    ReferenceRow,
    RowInputs,
    SchemeResult,
    build_inputs,
    check_reference,
    format_summary,
    format_table,
    moment_summary,
    p_summary,
    plot_reference,
    position_moments,
    rows_payload,
    summarize,
    summary_payload,
)

from .conftest import make_prediction

NS = 1_000_000_000
DT_NS = NS // 5  # frames every 0.2 s
EGO_VX = 28.0


def _ego(t_ns: int) -> Track:
    return Track(0, x=20.0 + EGO_VX * t_ns / NS, y=0.0, vx=EGO_VX, vy=0.0, length=4.5, width=1.8)


def _object(t_ns: int) -> Track:
    return Track(2, x=30.0 + 25.0 * t_ns / NS, y=1.5, vx=25.0, vy=-0.4, length=5.0, width=2.0)


OTHER = Track(3, x=60.0, y=-3.5, vx=30.0, vy=0.0)


def _plan(t_ns: int, poses_n: int = 11) -> EgoPlan:
    """The ego's next (poses_n - 1) * 0.2 s, a pose every 0.2 s, at constant speed
    (x = 20 + 28 t)."""
    poses = tuple(PlanPose(t_ns + j * DT_NS, 20.0 + EGO_VX * (t_ns + j * DT_NS) / NS, 0.0)
                  for j in range(poses_n))
    return EgoPlan(t_ns, "road", poses)


def _stepped_prediction(object_id: int, steps: int = 7) -> AccelPrediction:
    """mu_ax = 0.1 j at step j, so an alignment shift is visible in the parameters."""
    def mode(m: Maneuver, p: float, mu_ay: float) -> ManeuverAccel:
        return ManeuverAccel(m, (p,) * steps, tuple(0.1 * j for j in range(steps)),
                             (mu_ay,) * steps, (0.6,) * steps, (0.3,) * steps, (0.1,) * steps)
    return AccelPrediction(object_id, 0.4, (mode(Maneuver.KEEP, 0.6, 0.0),
                                            mode(Maneuver.RIGHT, 0.4, -0.5)))


def _risk(oid: int, status: RiskStatus, method: str, *, p: float = 0.1,
          belief: tuple[float, ...] = (0.2,) * 5, detail: str = "") -> RiskResult:
    return RiskResult(oid, p, (p, 0.0, 0.0, 0.0, 0.0), False, status, method, belief,
                      detail=detail)


def _ref(p: float, mean_last: tuple[float, float] = (10.0, 0.0),
         std_last: tuple[float, float] = (1.0, 0.5), se: float = 0.01) -> ReferenceResult:
    mean = np.zeros((5, 2))
    std = np.zeros((5, 2))
    mean[-1], std[-1] = mean_last, std_last
    return ReferenceResult((p,) + (0.0,) * 4, p, se, (se,) * 5, mean, std, (0.0,) * 5, 0, 100)


def _scheme(p: float, mean_last: tuple[float, float], std_last: tuple[float, float]
            ) -> SchemeResult:
    mean = np.zeros((5, 2))
    std = np.zeros((5, 2))
    mean[-1], std[-1] = mean_last, std_last
    return SchemeResult(p, (p,) + (0.0,) * 4, mean, std)


def _inputs(t_s: float = 0.0, oid: int = 2) -> RowInputs:
    return RowInputs(round(t_s * NS), t_s, oid, 0, "psrs-5beta", torch.zeros(6, 1, 5), 0, 0,
                     (1.0,), (1.0,), 25.0, 0.0, ((10.0, 0.0),) * 5, (4.5, 1.9), "ego: /ego_plan")


# ----------------------------------------------------------------------------- inputs
def test_rows_use_the_monitors_prediction_plan_and_sizes() -> None:
    settings = SfrsConfig()
    stamps = [k * DT_NS for k in range(6)]  # 0.0 .. 1.0 s
    frames = [Frame(t, "road", _ego(t), (_object(t), OTHER)) for t in stamps]
    plans = [_plan(t) for t in stamps]
    # predictions of object 2 at 0.0 and 0.6 s only; object 3 at every frame
    predictions = [PredictionFrame(t, "road", ((_stepped_prediction(2),) if t in (0, 3 * DT_NS)
                                               else ()) + (make_prediction(3),))
                   for t in stamps]
    belief = (0.1, 0.2, 0.3, 0.25, 0.15)
    risks = [RiskFrame(t, "road", (_risk(2, RiskStatus.ESTIMATED, "psrs-5beta", belief=belief),
                                   _risk(3, RiskStatus.SAFE_BY_BRS, "psrs-5beta")))
             for t in stamps]
    # not psrs / not estimated: never rows
    risks[1] = RiskFrame(DT_NS, "road", (_risk(2, RiskStatus.DEGRADED, "hsrs"),
                                         _risk(3, RiskStatus.ESTIMATED, "hsrs")))
    rows, skipped = build_inputs(frames, plans, predictions, risks, settings)
    assert skipped == []
    assert [r.stamp_ns for r, _ in rows] == [0, 2 * DT_NS, 3 * DT_NS, 4 * DT_NS, 5 * DT_NS]
    assert {r.object_id for r, _ in rows} == {2}
    raw = prediction_tensor(_stepped_prediction(2), 5, 0.4, torch.device("cpu"),
                            keep_extra=True)
    # (frame, prediction stamp, shift): own stamp, else the newest at or before; age 0.2 s
    # rounds to 0 steps, 0.4 s to 1
    expected = {0: (0, 0), 2 * DT_NS: (0, 1), 3 * DT_NS: (3 * DT_NS, 0),
                4 * DT_NS: (3 * DT_NS, 0), 5 * DT_NS: (3 * DT_NS, 1)}
    for inputs, published in rows:
        stamp, shift = expected[inputs.stamp_ns]
        assert (inputs.prediction_stamp_ns, inputs.shift) == (stamp, shift)
        want, _ = aligned_prediction(raw, inputs.stamp_ns - stamp, 0.4, 5)
        assert torch.equal(inputs.params, want)
        assert inputs.params.shape == (6, 2, 5)
        assert inputs.params[1, 0, 0].item() == pytest.approx(0.1 * shift)
        assert inputs.belief == belief
        assert inputs.betas == settings.betas_for("psrs-5beta")
        assert inputs.half == pytest.approx((4.75, 1.9))
        track = _object(inputs.stamp_ns)
        assert (inputs.vx_mps, inputs.vy_mps) == (25.0, -0.4)
        assert inputs.ego_note == "ego: /ego_plan"
        t = inputs.stamp_ns / NS
        for k, (x, y) in enumerate(inputs.ego_rel, start=1):
            assert x == pytest.approx(20.0 + EGO_VX * (t + 0.4 * k) - track.x)
            assert y == pytest.approx(0.0 - track.y)
        assert inputs.t_s == pytest.approx(t)
        assert published.collision_probability == 0.1
        assert published.built


def test_stale_plan_falls_back_like_the_monitor_and_bad_rows_are_skipped() -> None:
    settings = SfrsConfig()
    t = 2 * NS
    frame = Frame(t, "road", _ego(t), (_object(t), OTHER))
    old_plan = _plan(0, poses_n=31)  # 2 s old, covers 6 s
    risks = [RiskFrame(t, "road", (
        _risk(2, RiskStatus.ESTIMATED, "psrs", belief=(1.0,), p=0.0, detail=OUT_OF_REACH_NOTE),
        _risk(3, RiskStatus.ESTIMATED, "psrs-5beta")))]  # object 3 has no prediction
    preds = [PredictionFrame(t, "road", (make_prediction(2),))]
    rows, skipped = build_inputs([frame], [old_plan, _plan(t + DT_NS)], preds, risks, settings)
    assert [s.object_id for s in skipped] == [3]
    assert "no prediction" in skipped[0].reason
    (inputs, published), = rows
    assert not published.built
    assert inputs.betas == (1.0,)
    assert "constant-velocity" in inputs.ego_note  # the newer plan is from the future
    ego, obj = frame.ego, frame.objects[0]
    assert inputs.ego_rel[0] == pytest.approx((ego.x + EGO_VX * 0.4 - obj.x, -obj.y))
    # a generous plan age makes the old plan usable
    rows, _ = build_inputs([frame], [old_plan], preds, risks, settings, plan_max_age_s=3.0)
    assert rows[0][0].ego_note == "ego: /ego_plan"


def test_published_risk_of_the_node_scheme_is_reproduced_exactly() -> None:
    """A RiskMonitor's own outputs, checked: the scheme it runs gives its P_col to rounding."""
    settings = load_sfrs_config()
    monitor = RiskMonitor(settings, MonitorConfig())
    stamps = [k * DT_NS for k in range(8)]
    frames, plans, predictions, risks = [], [], [], []
    for t in stamps:
        frame = Frame(t, "road", _ego(t), (_object(t),))
        plan = _plan(t)
        pred = PredictionFrame(t, "road", (_stepped_prediction(2),) if t % (3 * DT_NS) == 0
                               else ())
        gate = GateFrame(t, "road", (GateResult(2, -1.0, False, GateStatus.IN_DOMAIN),))
        outs = monitor.add_plan(plan) + monitor.add_tracks(frame)
        outs += monitor.add_predictions(pred) + monitor.add_gate(gate)
        risks += [o.risks for o in outs]
        frames.append(frame)
        plans.append(plan)
        predictions.append(pred)
    risks += [o.risks for o in monitor.flush()]
    assert len(risks) == len(stamps)
    scheme = settings.grid.position_rounding
    check = check_reference(frames, plans, predictions, risks, settings, schemes=(scheme,),
                            samples=500, seed=3)
    estimated = sum(r.status == RiskStatus.ESTIMATED and r.method.startswith("psrs")
                    for f in risks for r in f.risks)
    assert estimated == len(check.rows) > 0
    assert check.summary.frames == len(stamps)
    assert any(r.inputs.shift == 1 for r in check.rows)
    assert any(r.published.collision_probability > 0 for r in check.rows)
    summary = check.summary.schemes[scheme]
    assert summary.max_abs_diff_published == pytest.approx(0.0, abs=1e-12)
    for row in check.rows:
        assert 0.0 <= row.reference.collision_probability <= 1.0
        assert row.reference.samples == 500
        assert row.schemes[scheme].step_probabilities == pytest.approx(
            row.published.step_probabilities, abs=1e-12)


# ----------------------------------------------------------------------------- summaries
def test_p_summary_on_known_numbers() -> None:
    s = p_summary([0.1, 0.5, 0.9, 0.0], [0.12, 0.4, 0.95, 0.0])
    assert s.rows == 4
    assert s.mean_abs_diff == pytest.approx((0.02 + 0.1 + 0.05 + 0.0) / 4)
    assert s.max_abs_diff == pytest.approx(0.1)
    assert s.within_0_05 == 3  # 0.05 itself counts
    empty = p_summary([], [])
    assert empty.rows == 0
    assert math.isnan(empty.mean_abs_diff)


def test_moment_summary_tolerance_is_the_larger_of_20_percent_and_0_1_m() -> None:
    # reference 10 m: tolerance 2 m; reference 0.2 m: tolerance 0.1 m; NaN rows are left out
    m = moment_summary([11.9, 12.1, 0.29, 0.31, math.nan], [10.0, 10.0, 0.2, 0.2, 1.0])
    assert m.rows == 4
    assert m.mean_abs_diff_m == pytest.approx((1.9 + 2.1 + 0.09 + 0.11) / 4)
    assert m.within_share == pytest.approx(0.5)


def test_summarize_published_and_schemes() -> None:
    rows = [
        ReferenceRow(_inputs(0.0), PublishedRisk(0.30, (0.3,) + (0.0,) * 4, True),
                     _ref(0.25, (10.0, 0.0), (1.0, 0.5)),
                     {"split": _scheme(0.40, (10.5, 0.05), (3.0, 0.5)),
                      "nearest": _scheme(0.0, (7.9, 0.0), (1.1, 0.1))}),
        ReferenceRow(_inputs(0.04), PublishedRisk(0.0, (0.0,) * 5, False),
                     _ref(0.01, (20.0, 1.0), (2.0, 0.2)),
                     {"split": _scheme(0.02, (20.0, 1.3), (2.1, 0.25)),
                      "nearest": _scheme(0.0, (20.0, 1.0), (2.0, 0.2))}),
    ]
    summary = summarize(rows, ("split", "nearest"), frames=7)
    assert (summary.frames, summary.rows) == (7, 2)
    pub = summary.published.p
    assert pub.mean_abs_diff == pytest.approx((0.05 + 0.01) / 2)
    assert pub.max_abs_diff == pytest.approx(0.05)
    assert pub.within_0_05 == 2
    assert summary.published.mean_x is None
    split = summary.schemes["split"]
    assert split.p.mean_abs_diff == pytest.approx((0.15 + 0.01) / 2)
    assert split.p.within_0_05 == 1
    assert split.max_abs_diff_published == pytest.approx(0.1)
    assert split.mean_x is not None
    assert split.std_x is not None
    assert split.mean_y is not None
    assert split.mean_x.mean_abs_diff_m == pytest.approx(0.25)
    assert split.mean_x.within_share == 1.0
    assert split.mean_y.mean_abs_diff_m == pytest.approx((0.05 + 0.3) / 2)
    assert split.mean_y.within_share == pytest.approx(0.5)  # 0.05 <= 0.1; 0.3 > 0.2
    assert split.std_x.mean_abs_diff_m == pytest.approx((2.0 + 0.1) / 2)
    assert split.std_x.within_share == pytest.approx(0.5)
    nearest = summary.schemes["nearest"]
    assert nearest.p.max_abs_diff == pytest.approx(0.25)
    assert nearest.mean_x is not None
    assert nearest.mean_x.within_share == pytest.approx(0.5)
    assert nearest.mean_x.mean_abs_diff_m == pytest.approx(2.1 / 2)
    payload = summary_payload(summary)
    assert {"frames", "rows", "mean_abs_diff", "max_abs_diff", "schemes"} <= set(payload)
    assert payload["schemes"]["split"]["within_0_05"] == 1
    assert set(payload["schemes"]["nearest"]) >= {"mean_abs_diff", "max_abs_diff",
                                                  "within_0_05"}
    details = rows_payload(rows)
    assert details[1]["built"] is False
    assert details[0]["schemes"]["split"]["p"] == 0.40
    table = format_table(rows, ("split", "nearest"))
    assert len(table.splitlines()) == 3
    assert "within 0.05: 2/2" in format_summary(summary)


def test_position_moments_from_cell_masses() -> None:
    x = np.array([0.0, 2.0, 4.0])
    y = np.array([-1.0, 0.0, 1.0])
    p = torch.zeros(2, 3, 3, dtype=torch.float64)
    p[0, 1, 1] = 0.5  # all at (2, 0), half the mass left the grid
    p[1, 0, 0] = 0.25
    p[1, 2, 2] = 0.25  # (0, -1) and (4, 1), equally
    mean, std = position_moments(p, x, y)
    np.testing.assert_allclose(mean, [[2.0, 0.0], [2.0, 0.0]])
    np.testing.assert_allclose(std, [[0.0, 0.0], [2.0, 1.0]])
    empty, _ = position_moments(torch.zeros(1, 3, 3, dtype=torch.float64), x, y)
    assert np.isnan(empty).all()


def test_plot_writes_one_png(tmp_path: Path) -> None:
    rows = [ReferenceRow(_inputs(t, oid), PublishedRisk(0.1, (0.1,) + (0.0,) * 4, True),
                         _ref(0.12), {"split": _scheme(0.2, (0.0, 0.0), (1.0, 1.0))})
            for oid in (2, 5) for t in (0.0, 0.04, 0.08)]
    path = tmp_path / "ref.png"
    plot_reference(rows, ("split",), path, "test")
    assert path.stat().st_size > 1000
    plot_reference([], (), path, "empty")
    assert path.is_file()


def test_no_rows_is_said_plainly() -> None:
    summary = summarize([], ("split",), frames=3)
    assert summary.rows == 0
    assert "rows 0" in format_summary(summary)
    payload = summary_payload(summary)
    assert payload["mean_abs_diff"] is None
    assert payload["schemes"]["split"]["within_0_05"] == 0
