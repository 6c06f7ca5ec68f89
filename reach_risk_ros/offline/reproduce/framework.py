"""The framework per frame, through the core (no ROS): predictor -> BRS gate -> SFRS monitor.

For every frame of a :class:`~reach_risk_ros.offline.reproduce.scenario.Scenario`, in the order
the nodes see them: the ego plan, the /tracks frame (belief observation), the online
predictor's /predictions, the BRS gate (``gated``) or an empty gate frame (``gated=False``:
the SFRS is built for every vehicle, as in the paper's four-method comparisons), then the risk
monitor processes the frame. The time of each step is measured per frame.

Warm-up: the predictor needs 2 s of history and the simulated cut-ins start at t = 0, so
``warmup_s`` seconds of frames are prepended in which every vehicle of the first frame drives
backwards in time at its t = 0 velocity (constant velocity, zero acceleration). Their outputs
are dropped; times are reported relative to the scenario's first frame.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import torch

from reach_risk_ros.core.brs.relative import gate_frame
from reach_risk_ros.core.brs.table import ValueTable
from reach_risk_ros.core.predict.calibration import SigmaCalibration
from reach_risk_ros.core.predict.models import Predictor
from reach_risk_ros.core.predict.online import OnlinePredictor
from reach_risk_ros.core.sfrs.config import SfrsConfig
from reach_risk_ros.core.sfrs.estimator import SfrsEstimate
from reach_risk_ros.core.sfrs.monitor import MonitorConfig, MonitorOutput, RiskMonitor
from reach_risk_ros.core.types import (
    EgoPlan,
    Frame,
    GateFrame,
    PlanPose,
    RiskResult,
    RiskStatus,
    Track,
)
from reach_risk_ros.offline.highd.road_frame import NS_PER_S
from reach_risk_ros.offline.reproduce.scenario import Scenario


@dataclass
class FrameResult:
    """Outcome for the target vehicle in one frame (t [s] from the scenario start)."""

    t_s: float
    frame: Frame
    risk: RiskResult
    belief: tuple[float, ...]
    estimate: SfrsEstimate | None
    brs_ms: float
    predict_ms: float
    sfrs_ms: float


@dataclass
class PipelineRun:
    """One method over one scenario."""

    method: str
    gated: bool
    target_id: int
    results: list[FrameResult] = field(default_factory=list)

    def times(self) -> list[float]:
        """Frame times [s]."""
        return [r.t_s for r in self.results]

    def probabilities(self) -> list[float]:
        """P_col of the target per frame."""
        return [r.risk.collision_probability for r in self.results]

    def at(self, t_s: float) -> FrameResult:
        """The frame nearest ``t_s``."""
        return min(self.results, key=lambda r: abs(r.t_s - t_s))

    def sfrs_built(self) -> int:
        """Frames in which an SFRS was built for the target (ESTIMATED or DEGRADED)."""
        return sum(r.risk.status in (RiskStatus.ESTIMATED, RiskStatus.DEGRADED)
                   for r in self.results)


def _backwards(track: Track, dt_s: float) -> Track:
    return replace(track, x=track.x - track.vx * dt_s, y=track.y - track.vy * dt_s,
                   ax=0.0, ay=0.0)


def warmup_frames(first: Frame, warmup_s: float, step_s: float) -> list[Frame]:
    """Constant-velocity frames before ``first`` (stamps shifted later by the caller)."""
    n = round(warmup_s / step_s)
    out = []
    for j in range(n, 0, -1):
        dt = j * step_s
        out.append(Frame(first.stamp_ns - round(dt * NS_PER_S), first.frame_id,
                         _backwards(first.ego, dt),
                         tuple(_backwards(o, dt) for o in first.objects)))
    return out


def _cv_plan(frame: Frame, horizon_s: float = 2.0, step_s: float = 0.2) -> EgoPlan:
    n = round(horizon_s / step_s)
    ego = frame.ego
    return EgoPlan(frame.stamp_ns, frame.frame_id, tuple(
        PlanPose(frame.stamp_ns + round(k * step_s * NS_PER_S), ego.x + ego.vx * k * step_s,
                 ego.y + ego.vy * k * step_s) for k in range(n + 1)))


def _shift(frame: Frame, offset_ns: int) -> Frame:
    return replace(frame, stamp_ns=frame.stamp_ns + offset_ns)


def _shift_plan(plan: EgoPlan, offset_ns: int) -> EgoPlan:
    return EgoPlan(plan.stamp_ns + offset_ns, plan.frame_id, tuple(
        PlanPose(p.stamp_ns + offset_ns, p.x, p.y) for p in plan.poses))


def run_pipeline(
    scenario: Scenario,
    settings: SfrsConfig,
    method: str,
    target_id: int,
    *,
    table: ValueTable | None = None,
    model: Predictor | None = None,
    gated: bool = False,
    gate_margin_m: float = 0.0,
    alert_threshold: float = 0.05,
    warmup_s: float = 2.0,
    step_s: float = 0.2,
    calibration: SigmaCalibration | None = None,
) -> PipelineRun:
    """Run ``method`` over ``scenario``; the results of ``target_id`` per frame.

    ``calibration``: the predictor's sigma calibration (None: the paper's rule, raw sigmas).

    ``gated`` needs ``table``; methods other than hsrs need ``model`` (an acceleration model).
    """
    if gated and table is None:
        raise ValueError("a gated run needs a BRS value table")
    if method != "hsrs" and model is None:
        raise ValueError(f"method {method!r} needs a predictor")
    offset_ns = round(warmup_s * NS_PER_S) - scenario.frames[0].stamp_ns
    warm = [(_shift(f, offset_ns), None) for f in
            warmup_frames(scenario.frames[0], warmup_s, step_s)]
    real = [(_shift(f, offset_ns), _shift_plan(p, offset_ns))
            for f, p in zip(scenario.frames, scenario.plans, strict=True)]
    predictor = (OnlinePredictor(model, calibration=calibration)
                 if model is not None and method != "hsrs" else None)
    if predictor is not None:
        predictor.set_road(scenario.road)
    # every frame's SFRS is kept for the accuracy figures, also when the ego is out of reach
    # (keep_estimates: the full SFRS of every object comes with each output)
    monitor = RiskMonitor(settings, MonitorConfig(method=method,
                                                  alert_threshold=alert_threshold,
                                                  build_out_of_reach=True),
                          keep_estimates=True)
    run = PipelineRun(method, gated, target_id)
    start_ns = round(warmup_s * NS_PER_S)
    for frame, plan in warm + real:
        monitor.add_plan(plan if plan is not None else _cv_plan(frame))
        outputs: list[MonitorOutput] = list(monitor.add_tracks(frame))
        t0 = time.perf_counter()
        predict_ms = 0.0
        if predictor is not None:
            with torch.inference_mode():
                predictions = predictor.update(frame).predictions
            predict_ms = (time.perf_counter() - t0) * 1e3
            outputs += monitor.add_predictions(predictions)
        t0 = time.perf_counter()
        if gated and table is not None:
            gates = gate_frame(table, frame, gate_margin_m)
        else:
            gates = GateFrame(frame.stamp_ns, frame.frame_id, ())
        brs_ms = (time.perf_counter() - t0) * 1e3 if gated else 0.0
        outputs += monitor.add_gate(gates)
        for out in outputs:
            if out.risks.stamp_ns != frame.stamp_ns or frame.stamp_ns < start_ns:
                continue
            for obj, risk in zip(frame.objects, out.risks.risks, strict=True):
                if obj.id != target_id:
                    continue
                run.results.append(FrameResult(
                    t_s=(frame.stamp_ns - start_ns) / NS_PER_S,
                    frame=frame,
                    risk=risk,
                    belief=monitor.belief_of(target_id),
                    estimate=out.estimates.get(target_id),
                    brs_ms=brs_ms,
                    predict_ms=predict_ms,
                    sfrs_ms=out.compute_ms,
                ))
    monitor.flush()
    return run
