"""The per-object estimate of the risk monitor (issue 17, item 2): for each vehicle of a
frame its status, P_col and, when built, its SFRS (the rules are in
:mod:`reach_risk_ros.core.sfrs.monitor`).

:class:`ObjectRiskEstimator` reads the frame's inputs from a
:class:`~reach_risk_ros.core.sfrs.synchronizer.FrameSynchronizer` (gate answers, the ego plan,
each vehicle's predictions and belief) and computes :meth:`ObjectRiskEstimator.frame_output`;
:meth:`~ObjectRiskEstimator.object_risk` is one vehicle, public for tools that need the full
estimate (``keep_estimates`` puts it into every :class:`MonitorOutput`).
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import torch

from reach_risk_ros.core.sfrs.collision import half_extents
from reach_risk_ros.core.sfrs.errors import OutOfGridError
from reach_risk_ros.core.sfrs.estimator import SfrsEstimate, SfrsEstimator
from reach_risk_ros.core.sfrs.inputs import InputTables
from reach_risk_ros.core.sfrs.monitor_config import MonitorConfig
from reach_risk_ros.core.types import (
    EgoPlan,
    Frame,
    GateResult,
    GateStatus,
    RiskFrame,
    RiskResult,
    RiskStatus,
    Track,
)

if TYPE_CHECKING:
    from reach_risk_ros.core.sfrs.synchronizer import FrameSynchronizer

_NS = 1_000_000_000

#: ``detail`` of a vehicle whose SFRS was not built because the ego is out of its reach
OUT_OF_REACH_NOTE = ("SFRS not built: H(k) misses every cell the vehicle can reach in the "
                     "horizon, P_col = 0 exactly")


@dataclass(frozen=True)
class RiskCell:
    """One SFRS position cell above the marker threshold: step k, road-frame centre, mass."""

    object_id: int
    step: int
    x_m: float
    y_m: float
    probability: float


@dataclass(frozen=True)
class MonitorOutput:
    """Result of one frame: the risks, the marker cells and per-frame statistics.

    ``frames_skipped``: frames received since the previous output and not computed (policy
    ``latest``); ``frames_lost``: frames reported lost before the monitor since then.
    """

    risks: RiskFrame
    cells: tuple[RiskCell, ...]
    compute_ms: float
    status_counts: dict[str, int] = field(default_factory=dict)
    frames_skipped: int = 0
    frames_lost: int = 0
    #: per object id its full SFRS estimate (None: not built), only with ``keep_estimates``
    estimates: dict[int, SfrsEstimate | None] = field(default_factory=dict)


@dataclass(frozen=True)
class FrameContext:
    """What every object of a frame shares: the frame, whether the ego is physical, the ego's
    road-frame positions at steps 1..steps with their source, the gate answers by object."""

    frame: Frame
    ego_ok: bool
    ego_road: Sequence[tuple[float, float]]
    ego_note: str
    gates: dict[int, GateResult]


class ObjectRiskEstimator:
    """Per-object decisions and SFRS estimates of one frame (reads ``inputs``)."""

    def __init__(self, config: MonitorConfig, estimator: SfrsEstimator, betas: Sequence[float],
                 inputs: FrameSynchronizer, keep_estimates: bool = False) -> None:
        self.config = config
        self.estimator = estimator
        self.grid = estimator.grid
        self.betas = tuple(betas)
        self.inputs = inputs
        #: True: every output carries each object's full estimate (``MonitorOutput.estimates``)
        self.keep_estimates = keep_estimates
        #: False: outputs carry no marker cells (the node turns it off while nobody subscribes
        #: to /risk_markers; collecting them costs about 0.3 ms per SFRS)
        self.emit_cells = True
        self._pool: ThreadPoolExecutor | None = None
        if self.config.threads > 1:
            self._pool = ThreadPoolExecutor(max_workers=self.config.threads,
                                            thread_name_prefix="sfrs",
                                            initializer=self.estimator.prepare_thread)
            for _ in range(self.config.threads):  # start the workers (and their buffers) now
                self._pool.submit(int).result()

    def ego_positions(self, frame: Frame) -> tuple[list[tuple[float, float]], str]:
        """Ego (x, y) [m, road frame] at steps 1..steps and a note on where they came from."""
        plan = self.inputs.plan_at(frame.stamp_ns)
        return planned_ego_positions(frame, plan, self.grid.dt_s, self.grid.steps,
                                     self.config.plan_max_age_s, self.config.expected_frame_id)

    def frame_output(self, frame: Frame) -> MonitorOutput:
        """Every object of ``frame``, in input order (a thread pool when ``threads`` > 1)."""
        start = time.perf_counter()
        gate_frame = self.inputs.gate_frame(frame.stamp_ns)
        gates = {g.object_id: g for g in gate_frame.results} if gate_frame else {}
        ego_ok = frame.ego.is_physical()
        ego_road, ego_note = self.ego_positions(frame) if ego_ok else ([], "")
        context = FrameContext(frame, ego_ok, ego_road, ego_note, gates)
        risks: list[RiskResult] = []
        cells: list[RiskCell] = []
        if self._pool is not None and len(frame.objects) > 1:
            # each object's risk depends only on the frame and the state before it: the same
            # results in any order; map keeps the input order
            results = list(self._pool.map(lambda t: self.object_risk(context, t),
                                          frame.objects))
        else:
            results = [self.object_risk(context, track) for track in frame.objects]
        for track, (risk, estimate) in zip(frame.objects, results, strict=True):
            risks.append(risk)
            if estimate is not None and self.emit_cells:
                cells.extend(self._cells(track, estimate))
        counts = Counter(r.status.name for r in risks)
        estimates = ({t.id: e for t, (_, e) in zip(frame.objects, results, strict=True)}
                     if self.keep_estimates else {})
        return MonitorOutput(
            RiskFrame(frame.stamp_ns, frame.frame_id, tuple(risks)),
            tuple(cells),
            (time.perf_counter() - start) * 1e3,
            dict(counts),
            estimates=estimates,
        )

    def object_risk(
        self, context: FrameContext, track: Track
    ) -> tuple[RiskResult, SfrsEstimate | None]:
        """One vehicle's status, P_col and (when built) its full SFRS estimate."""
        frame, ego_ok, ego_road, ego_note = (
            context.frame, context.ego_ok, context.ego_road, context.ego_note
        )
        method = self.config.method
        expected = self.config.expected_frame_id
        if expected and frame.frame_id != expected:
            return self._fixed(track.id, RiskStatus.INVALID_INPUT, method,
                               f"/tracks frame_id {frame.frame_id!r}, expected {expected!r} "
                               "(expected_frame_id): not mixed with the road frame"), None
        if not ego_ok or not track.is_physical():
            what = "ego" if not ego_ok else f"object {track.id}"
            return self._fixed(track.id, RiskStatus.INVALID_INPUT, method,
                               f"{what} track is not finite or not physical"), None
        gate = context.gates.get(track.id)
        brs_value = math.nan
        if gate is not None:
            brs_value = gate.value
            if gate.verified_safe and gate.status == GateStatus.IN_DOMAIN:
                return self._fixed(track.id, RiskStatus.SAFE_BY_BRS, method,
                                   "verified safe by the BRS value function", brs_value), None
        belief: tuple[float, ...] = ()
        history = self.inputs.prediction_history(track.id)
        usable = [h for h in history if h[0] <= frame.stamp_ns]
        stored = max(usable, key=lambda h: h[0]) if usable else None
        max_age_ns = round(self.config.prediction_max_age_s * _NS)
        fresh = stored is not None and frame.stamp_ns - stored[0] <= max_age_ns
        if method != "hsrs" and fresh and stored is not None:
            tracker = self.inputs.belief_tracker(track.id)
            belief_t = (
                tracker.belief if tracker is not None
                else torch.full((len(self.betas),), 1.0 / len(self.betas), dtype=torch.float64,
                                device=self.grid.device)
            )
            prediction, shift = aligned_prediction(stored[1], frame.stamp_ns - stored[0],
                                                   self.grid.dt_s, self.grid.steps)

            def tables() -> InputTables:
                return self.estimator.psrs_tables(prediction, self.betas, belief_t)

            status, used, belief = RiskStatus.ESTIMATED, method, tuple(belief_t.tolist())
            detail = ego_note
            if stored[0] != frame.stamp_ns:
                detail = (f"prediction of {(frame.stamp_ns - stored[0]) / _NS:.3f} s ago "
                          f"(stamp {stored[0]} ns), aligned by {shift} step(s); {detail}")
        else:
            def tables() -> InputTables:
                return self.estimator.hsrs_tables(
                    track.ax if math.isfinite(track.ax) else 0.0,
                    track.ay if math.isfinite(track.ay) else 0.0)

            used = "hsrs"
            if method == "hsrs":
                status, detail = RiskStatus.ESTIMATED, ego_note
            else:
                error = self.inputs.prediction_error(track.id)
                if error is not None:
                    why = f"invalid prediction ({error})"
                elif stored is None:
                    why = "no prediction" + (" at or before this frame" if history else "")
                else:
                    age_s = (frame.stamp_ns - stored[0]) / _NS
                    why = (f"prediction too old ({age_s:.2f} s > "
                           f"{self.config.prediction_max_age_s:.2f} s)")
                status, detail = RiskStatus.DEGRADED, f"HSRS fallback: {why}; {ego_note}"
        ego_rel = [(x - track.x, y - track.y) for x, y in ego_road]
        half = half_extents(frame.ego.length, frame.ego.width, track.length, track.width)
        if not all(math.isfinite(c) for xy in ego_rel for c in xy):
            # finite inputs whose difference or extrapolation overflows (|x| ~ 1e308)
            return self._fixed(track.id, RiskStatus.INVALID_INPUT, method,
                               f"ego position relative to object {track.id} is not finite "
                               "(coordinates too large)", brs_value), None
        try:
            if not self.config.build_out_of_reach and self.estimator.out_of_reach(
                    track.vx, track.vy, ego_rel, half):
                # exact: no reachable cell overlaps H(k), so P_col = 0 for any prediction
                estimate = None
                p, steps, outside = 0.0, (0.0,) * self.grid.steps, 0.0
                detail = f"{detail}; {OUT_OF_REACH_NOTE}"
            else:
                estimate = self.estimator.estimate(track.vx, track.vy, tables(), ego_rel, half)
                p, steps, outside = (estimate.collision_probability,
                                     estimate.step_probabilities, estimate.left_grid)
        except OutOfGridError as err:
            return self._fixed(track.id, RiskStatus.OUT_OF_GRID, used, str(err), brs_value), None
        return RiskResult(
            object_id=track.id,
            collision_probability=p,
            step_probabilities=steps,
            alert=p >= self.config.alert_threshold,
            status=status,
            method=used,
            belief=belief,
            brs_value=brs_value,
            probability_outside_grid=outside,
            detail=detail,
        ), estimate

    def _fixed(
        self, object_id: int, status: RiskStatus, method: str, detail: str,
        brs_value: float = math.nan,
    ) -> RiskResult:
        return RiskResult(
            object_id=object_id,
            collision_probability=0.0,
            step_probabilities=(),
            alert=False,
            status=status,
            method=method,
            belief=(),
            brs_value=brs_value,
            detail=detail,
        )

    def _cells(self, track: Track, estimate: SfrsEstimate) -> list[RiskCell]:
        positions = estimate.positions
        hits = (positions > self.config.marker_min_probability).nonzero().tolist()
        return [
            RiskCell(
                object_id=track.id,
                step=k + 1,
                x_m=track.x + float(self.grid.x_values[ix]),
                y_m=track.y + float(self.grid.y_values[iy]),
                probability=float(positions[k, ix, iy]),
            )
            for k, ix, iy in hits
        ]


def planned_ego_positions(  # noqa: PLR0917 (the monitor's and the reference check's inputs)
    frame: Frame, plan: EgoPlan | None, dt_s: float, steps: int, plan_max_age_s: float,
    expected_frame_id: str = "",
) -> tuple[list[tuple[float, float]], str]:
    """Ego (x, y) [m, road frame] at steps 1..steps after ``frame`` and a note on the source.

    From ``plan`` (the newest /ego_plan at or before the frame; linear interpolation in time)
    when it is at most ``plan_max_age_s`` old, covers the horizon and is in
    ``expected_frame_id`` ("" accepts any), else a constant-velocity extrapolation of the ego
    track (said in the note).
    """
    if plan is not None and expected_frame_id and plan.frame_id != expected_frame_id:
        positions, _ = planned_ego_positions(frame, None, dt_s, steps, plan_max_age_s)
        return positions, (f"ego: /ego_plan in frame {plan.frame_id!r} ignored "
                           f"(expected_frame_id {expected_frame_id!r}), constant-velocity "
                           "extrapolation")
    dt_ns = round(dt_s * _NS)
    times = [frame.stamp_ns + k * dt_ns for k in range(1, steps + 1)]
    max_age_ns = round(plan_max_age_s * _NS)
    usable = plan is not None and len(plan.poses) >= 2
    if plan is not None and usable and frame.stamp_ns - plan.stamp_ns <= max_age_ns:
        stamps = [p.stamp_ns for p in plan.poses]
        if stamps[0] <= frame.stamp_ns + dt_ns and stamps[-1] >= times[-1]:
            positions = []
            for t in times:
                j = max(1, min(len(stamps) - 1, _bisect(stamps, t)))
                a, b = plan.poses[j - 1], plan.poses[j]
                span = b.stamp_ns - a.stamp_ns
                s = (t - a.stamp_ns) / span if span > 0 else 0.0
                positions.append((a.x + s * (b.x - a.x), a.y + s * (b.y - a.y)))
            if all(math.isfinite(c) for xy in positions for c in xy):
                return positions, "ego: /ego_plan"
        note = "ego: /ego_plan does not cover the horizon, constant-velocity extrapolation"
    elif plan is None:
        note = "ego: no /ego_plan, constant-velocity extrapolation"
    else:
        note = "ego: /ego_plan stale or too short, constant-velocity extrapolation"
    ego = frame.ego
    return [(ego.x + ego.vx * k * dt_s, ego.y + ego.vy * k * dt_s)
            for k in range(1, steps + 1)], note


def aligned_prediction(
    params: torch.Tensor, age_ns: int, dt_s: float, steps: int
) -> tuple[torch.Tensor, int]:
    """A prediction made ``age_ns`` before this frame, aligned to this frame's steps.

    ``params`` [6, modes, n]: its step j covers [t_p + j dt, t_p + (j + 1) dt). This frame's
    step k then starts (age + k dt) after it: the prediction is shifted by
    ``shift = round(age / dt)`` steps (0 for ages below dt / 2, so lockstep replays, where every
    prediction is this frame's own, are unchanged). Steps beyond the predicted ones hold the
    last predicted step (the predictor publishes ``published_steps``; publish more than the
    SFRS's 5 to avoid that). Returns ([6, modes, steps], shift).
    """
    shift = max(0, round(age_ns / (dt_s * _NS)))
    n = int(params.shape[2])
    if shift == 0 and n == steps:
        return params, 0
    index = torch.clamp(torch.arange(steps, device=params.device) + shift, max=n - 1)
    return params[:, :, index].contiguous(), shift


def _bisect(stamps: Sequence[int], t: int) -> int:
    lo, hi = 0, len(stamps)
    while lo < hi:
        mid = (lo + hi) // 2
        if stamps[mid] < t:
            lo = mid + 1
        else:
            hi = mid
    return lo
