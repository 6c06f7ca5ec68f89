"""Published SFRS risks against the continuous Monte Carlo reference (``reference.py``).

For every /collision_risk entry with status ESTIMATED and a psrs* method, the inputs are
rebuilt exactly as ``monitor.RiskMonitor`` used them:

* prediction: the object's prediction of the frame's own stamp, else the newest one at or
  before it (``inputs.prediction_tensor`` with ``keep_extra``), aligned to the frame's steps by
  ``monitor.aligned_prediction``;
* belief: the published ``risk.belief`` (the belief the monitor used), betas:
  ``settings.betas_for(risk.method)``;
* ego positions at steps k = 1..steps: ``monitor.planned_ego_positions`` with the newest
  /ego_plan at or before the frame and ``plan_max_age_s``, relative to the object's track
  (x, y) (the SFRS frame);
* Minkowski half sizes from the ego's and the object's sizes (``collision.half_extents``), the
  object's (vx, vy) as the initial velocity.

Per row: the published P_col, the Monte Carlo reference (P_col, its standard error, per-step
position mean and standard deviation) and, optionally, P_col recomputed on the grid for each
requested ``position_rounding`` scheme (one ``SfrsEstimator`` per scheme). ``summarize`` gives
per scheme (and for the published values) the mean and largest |P - P_ref|, the rows within
0.05, and at the last step (2 s) the position mean and standard deviation against the
reference. ROS-free: core types in, dataclasses out.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from reach_risk_ros.core.sfrs.collision import half_extents
from reach_risk_ros.core.sfrs.config import ROUNDINGS, SfrsConfig
from reach_risk_ros.core.sfrs.errors import OutOfGridError, PredictionError
from reach_risk_ros.core.sfrs.estimator import SfrsEstimator
from reach_risk_ros.core.sfrs.inputs import prediction_tensor
from reach_risk_ros.core.sfrs.monitor import (
    OUT_OF_REACH_NOTE,
    MonitorConfig,
    aligned_prediction,
    planned_ego_positions,
)
from reach_risk_ros.core.types import (
    AccelPrediction,
    EgoPlan,
    Frame,
    PredictionFrame,
    RiskFrame,
    RiskStatus,
)
from reach_risk_ros.offline.sfrs.reference import ReferenceResult, reference_collision

FloatArray = NDArray[np.float64]

_NS = 1_000_000_000
#: |P_grid - P_ref| counted as agreeing (``PSummary.within_0_05``)
P_TOLERANCE = 0.05
#: position moments agree within this share of the reference value ...
POSITION_REL_TOLERANCE = 0.2
#: ... or this many metres, whichever is larger
POSITION_ABS_TOLERANCE_M = 0.1


@dataclass(frozen=True)
class RowInputs:
    """The monitor's inputs of one (frame, object): what the reference and the grid get.

    ``t_s``: frame time [s] since the first input frame; ``index``: the object's position in
    the frame; ``params``: aligned prediction [6, modes, steps] (CPU float64);
    ``prediction_stamp_ns`` / ``shift``: which prediction and by how many steps it was aligned;
    ``vx_mps``, ``vy_mps``: the object's velocity; ``ego_rel``: ego (x, y) [m] at steps
    1..steps in the SFRS frame (ego minus the object's current position); ``half``: Minkowski
    half sizes (hx, hy) [m]; ``ego_note``: where the ego positions came from.
    """

    stamp_ns: int
    t_s: float
    object_id: int
    index: int
    method: str
    params: torch.Tensor
    prediction_stamp_ns: int
    shift: int
    betas: tuple[float, ...]
    belief: tuple[float, ...]
    vx_mps: float
    vy_mps: float
    ego_rel: tuple[tuple[float, float], ...]
    half: tuple[float, float]
    ego_note: str


@dataclass(frozen=True)
class PublishedRisk:
    """What /collision_risk said for the row: P_col, per-step masses, and whether the SFRS was
    built (False: out of reach, P_col exactly 0 without propagation)."""

    collision_probability: float
    step_probabilities: tuple[float, ...]
    built: bool


@dataclass(frozen=True)
class SchemeResult:
    """Grid SFRS of one ``position_rounding`` scheme: P_col, per-step masses in H(k), and the
    position mean / standard deviation [steps, 2] [m] of the mass still in the grid (NaN where
    none is)."""

    collision_probability: float
    step_probabilities: tuple[float, ...]
    mean_xy: FloatArray
    std_xy: FloatArray


@dataclass(frozen=True)
class ReferenceRow:
    """One checked (frame, object): inputs, published risk, reference, recomputed schemes."""

    inputs: RowInputs
    published: PublishedRisk
    reference: ReferenceResult
    schemes: dict[str, SchemeResult] = field(default_factory=dict)


@dataclass(frozen=True)
class SkippedRisk:
    """An ESTIMATED psrs risk for which the inputs could not be rebuilt, and why."""

    stamp_ns: int
    object_id: int
    reason: str


@dataclass(frozen=True)
class PSummary:
    """|P - P_ref| over the rows: mean, largest, and the number of rows within 0.05."""

    rows: int
    mean_abs_diff: float
    max_abs_diff: float
    within_0_05: int


@dataclass(frozen=True)
class MomentSummary:
    """One position moment (mean or std of x or y [m]) at the last step against the reference:
    rows compared (both finite), mean |difference| [m], share within max(20 %, 0.1 m)."""

    rows: int
    mean_abs_diff_m: float
    within_share: float


@dataclass(frozen=True)
class SchemeSummary:
    """Summary of one scheme (or of the published values, which have no positions: the moment
    summaries are then None). ``max_abs_diff_published``: largest |P_scheme - P_published|
    (0 up to rounding for the scheme the node runs)."""

    p: PSummary
    mean_x: MomentSummary | None = None
    mean_y: MomentSummary | None = None
    std_x: MomentSummary | None = None
    std_y: MomentSummary | None = None
    max_abs_diff_published: float | None = None
    #: per step k = 1..steps: mean |difference| [m] of (mean x, mean y, std x, std y)
    per_step: tuple[tuple[float, float, float, float], ...] = ()


@dataclass(frozen=True)
class ReferenceSummary:
    """Per scheme and for the published values; ``frames``: risk frames seen, ``rows``."""

    frames: int
    rows: int
    published: SchemeSummary
    schemes: dict[str, SchemeSummary]


@dataclass(frozen=True)
class ReferenceCheck:
    """Everything ``check_reference`` computed."""

    rows: tuple[ReferenceRow, ...]
    skipped: tuple[SkippedRisk, ...]
    summary: ReferenceSummary
    schemes: tuple[str, ...]


# ---------------------------------------------------------------------------------- inputs
def _is_psrs(method: str) -> bool:
    return method.startswith("psrs")


class _Predictions:
    """Per object, its predictions sorted by stamp."""

    def __init__(self, frames: Sequence[PredictionFrame]) -> None:
        by_object: dict[int, dict[int, AccelPrediction]] = {}
        for frame in frames:
            for prediction in frame.predictions:
                by_object.setdefault(prediction.object_id, {})[frame.stamp_ns] = prediction
        self._stamps = {oid: sorted(p) for oid, p in by_object.items()}
        self._by_object = by_object

    def latest(self, object_id: int, stamp_ns: int) -> tuple[int, AccelPrediction] | None:
        """The newest prediction of ``object_id`` at or before ``stamp_ns``."""
        stamps = self._stamps.get(object_id)
        if not stamps:
            return None
        i = bisect.bisect_right(stamps, stamp_ns)
        if i == 0:
            return None
        return stamps[i - 1], self._by_object[object_id][stamps[i - 1]]


def _latest_plan(plans: Sequence[EgoPlan], stamps: Sequence[int], stamp_ns: int) -> EgoPlan | None:
    i = bisect.bisect_right(stamps, stamp_ns)
    return plans[i - 1] if i > 0 else None


def build_inputs(
    frames: Sequence[Frame],
    plans: Sequence[EgoPlan],
    predictions: Sequence[PredictionFrame],
    risks: Sequence[RiskFrame],
    settings: SfrsConfig,
    *,
    plan_max_age_s: float | None = None,
    expected_frame_id: str | None = None,
) -> tuple[list[tuple[RowInputs, PublishedRisk]], list[SkippedRisk]]:
    """The inputs of every ESTIMATED psrs* risk, as the monitor built them (module docstring).

    ``frames``: /tracks; ``plans``: /ego_plan; ``predictions``: /predictions; ``risks``:
    /collision_risk (matched to ``frames`` by stamp; risks are in the frame's object order).
    ``plan_max_age_s`` [s], ``expected_frame_id``: default the ``MonitorConfig()`` ones (as
    the node's). Returns the rows in
    risk-frame order and the risks whose inputs could not be rebuilt.
    """
    g = settings.grid
    defaults = MonitorConfig()
    max_plan = defaults.plan_max_age_s if plan_max_age_s is None else plan_max_age_s
    frame_id = defaults.expected_frame_id if expected_frame_id is None else expected_frame_id
    by_stamp = {f.stamp_ns: f for f in frames}
    t0 = min((f.stamp_ns for f in frames), default=0)
    ordered_plans = sorted(plans, key=lambda p: p.stamp_ns)
    plan_stamps = [p.stamp_ns for p in ordered_plans]
    history = _Predictions(predictions)
    rows: list[tuple[RowInputs, PublishedRisk]] = []
    skipped: list[SkippedRisk] = []
    for risk_frame in risks:
        wanted = [(i, r) for i, r in enumerate(risk_frame.risks)
                  if r.status == RiskStatus.ESTIMATED and _is_psrs(r.method)]
        if not wanted:
            continue
        frame = by_stamp.get(risk_frame.stamp_ns)
        if frame is None:
            skipped.extend(SkippedRisk(risk_frame.stamp_ns, r.object_id, "no /tracks frame")
                           for _, r in wanted)
            continue
        plan = _latest_plan(ordered_plans, plan_stamps, frame.stamp_ns)
        ego_road, ego_note = planned_ego_positions(frame, plan, g.dt_s, g.steps, max_plan,
                                                   frame_id)
        for index, risk in wanted:
            if index >= len(frame.objects) or frame.objects[index].id != risk.object_id:
                skipped.append(SkippedRisk(frame.stamp_ns, risk.object_id,
                                           f"risk {index} does not match the frame's objects"))
                continue
            track = frame.objects[index]
            found = history.latest(track.id, frame.stamp_ns)
            betas = settings.betas_for(risk.method)
            why = ""
            if found is None:
                why = "no prediction at or before the frame"
            elif len(risk.belief) != len(betas):
                why = f"belief has {len(risk.belief)} entries, {risk.method} {len(betas)} betas"
            else:
                try:
                    raw = prediction_tensor(found[1], g.steps, g.dt_s, torch.device("cpu"),
                                            keep_extra=True)
                except PredictionError as err:
                    why = f"invalid prediction: {err}"
            if found is None or why:
                skipped.append(SkippedRisk(frame.stamp_ns, track.id, why))
                continue
            stamp = found[0]
            params, shift = aligned_prediction(raw, frame.stamp_ns - stamp, g.dt_s, g.steps)
            rel = tuple((x - track.x, y - track.y) for x, y in ego_road)
            inputs = RowInputs(
                stamp_ns=frame.stamp_ns,
                t_s=(frame.stamp_ns - t0) / _NS,
                object_id=track.id,
                index=index,
                method=risk.method,
                params=params,
                prediction_stamp_ns=stamp,
                shift=shift,
                betas=betas,
                belief=risk.belief,
                vx_mps=track.vx,
                vy_mps=track.vy,
                ego_rel=rel,
                half=half_extents(frame.ego.length, frame.ego.width, track.length,
                                  track.width),
                ego_note=ego_note,
            )
            published = PublishedRisk(risk.collision_probability, risk.step_probabilities,
                                      built=OUT_OF_REACH_NOTE not in risk.detail)
            rows.append((inputs, published))
    return rows, skipped


# ------------------------------------------------------------------------------ computation
def position_moments(
    positions: torch.Tensor, x_values: FloatArray, y_values: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Mean and standard deviation [steps, 2] [m] of x and y from cell masses
    ``positions`` [steps, nx, ny] at the cell centres ``x_values`` [nx], ``y_values`` [ny]
    (normalised by the mass in the grid; NaN at a step without mass)."""
    p = positions.detach().cpu().numpy().astype(np.float64)
    mass = p.sum(axis=(1, 2))
    with np.errstate(invalid="ignore", divide="ignore"):
        norm = np.where(mass > 0, mass, np.nan)
        px, py = p.sum(axis=2), p.sum(axis=1)
        mean = np.stack([px @ x_values / norm, py @ y_values / norm], axis=1)
        second = np.stack([px @ x_values**2 / norm, py @ y_values**2 / norm], axis=1)
    std = np.sqrt(np.maximum(second - mean**2, 0.0))
    return mean, std


class SchemeEstimators:
    """One ``SfrsEstimator`` per ``position_rounding`` scheme, built once (a few s each)."""

    def __init__(self, settings: SfrsConfig, schemes: Sequence[str]) -> None:
        unknown = [s for s in schemes if s not in ROUNDINGS]
        if unknown:
            raise ValueError(f"unknown position_rounding scheme(s) {unknown}; one of {ROUNDINGS}")
        self.estimators = {
            s: SfrsEstimator(dataclasses.replace(
                settings, grid=dataclasses.replace(settings.grid, position_rounding=s)))
            for s in schemes
        }

    def estimate(self, scheme: str, inputs: RowInputs) -> SchemeResult:
        """Grid P_col and position moments of one scheme for one row (OutOfGridError)."""
        est = self.estimators[scheme]
        belief = torch.tensor(inputs.belief, dtype=torch.float64)
        tables = est.psrs_tables(inputs.params, inputs.betas, belief)
        result = est.estimate(inputs.vx_mps, inputs.vy_mps, tables, list(inputs.ego_rel),
                              inputs.half)
        if result.mean_xy is not None and result.std_xy is not None:
            mean = np.asarray(result.mean_xy, dtype=np.float64)
            std = np.asarray(result.std_xy, dtype=np.float64)
        else:
            mean, std = position_moments(result.positions, est.grid.x_values.astype(np.float64),
                                         est.grid.y_values.astype(np.float64))
        return SchemeResult(result.collision_probability, result.step_probabilities, mean, std)


def check_reference(
    frames: Sequence[Frame],
    plans: Sequence[EgoPlan],
    predictions: Sequence[PredictionFrame],
    risks: Sequence[RiskFrame],
    settings: SfrsConfig,
    *,
    schemes: Sequence[str] = (),
    samples: int = 20000,
    seed: int = 0,
    plan_max_age_s: float | None = None,
    expected_frame_id: str | None = None,
    on_progress: Callable[[int, int], None] | None = None,
    step_correlation: float | None = None,
) -> ReferenceCheck:
    """Rows of ``build_inputs`` with the Monte Carlo reference (``samples`` per row, seed
    ``seed + row index``) and the grid P_col of each scheme in ``schemes``; their summary.

    ``on_progress(done, total)`` is called after each row (progress bars).
    """
    built, skipped = build_inputs(frames, plans, predictions, risks, settings,
                                  plan_max_age_s=plan_max_age_s,
                                  expected_frame_id=expected_frame_id)
    estimators = SchemeEstimators(settings, schemes) if schemes else None
    rows: list[ReferenceRow] = []
    for n, (inputs, published) in enumerate(built):
        reference = reference_collision(
            inputs.params, inputs.betas, inputs.belief, settings.grid, settings.constraints,
            inputs.vx_mps, inputs.vy_mps, inputs.ego_rel, inputs.half[0], inputs.half[1],
            samples=samples, seed=seed + n, step_correlation=step_correlation,
        )
        results: dict[str, SchemeResult] = {}
        try:
            if estimators is not None:
                results = {s: estimators.estimate(s, inputs) for s in schemes}
        except OutOfGridError as err:
            skipped.append(SkippedRisk(inputs.stamp_ns, inputs.object_id, str(err)))
        else:
            rows.append(ReferenceRow(inputs, published, reference, results))
        if on_progress is not None:
            on_progress(n + 1, len(built))
    summary = summarize(rows, schemes, frames=len(risks))
    return ReferenceCheck(tuple(rows), tuple(skipped), summary, tuple(schemes))


# -------------------------------------------------------------------------------- summaries
def p_summary(values: Sequence[float], references: Sequence[float]) -> PSummary:
    """|value - reference| statistics (NaN mean / max for no rows)."""
    diff = np.abs(np.asarray(values, dtype=np.float64) - np.asarray(references, np.float64))
    if diff.size == 0:
        return PSummary(0, math.nan, math.nan, 0)
    return PSummary(int(diff.size), float(diff.mean()), float(diff.max()),
                    int((diff <= P_TOLERANCE).sum()))


def moment_summary(values: Sequence[float], references: Sequence[float]) -> MomentSummary:
    """A position moment against the reference over the rows where both are finite: mean
    |difference| [m] and the share within max(20 % of |reference|, 0.1 m)."""
    v = np.asarray(values, dtype=np.float64)
    r = np.asarray(references, dtype=np.float64)
    ok = np.isfinite(v) & np.isfinite(r)
    if not bool(ok.any()):
        return MomentSummary(0, math.nan, math.nan)
    diff = np.abs(v[ok] - r[ok])
    tol = np.maximum(POSITION_REL_TOLERANCE * np.abs(r[ok]), POSITION_ABS_TOLERANCE_M)
    return MomentSummary(int(ok.sum()), float(diff.mean()), float((diff <= tol).mean()))


def summarize(
    rows: Sequence[ReferenceRow], schemes: Sequence[str], *, frames: int = 0
) -> ReferenceSummary:
    """Summary of the published values and of each scheme against the reference; position
    moments at the last step."""
    ref_p = [r.reference.collision_probability for r in rows]
    pub_p = [r.published.collision_probability for r in rows]
    published = SchemeSummary(p_summary(pub_p, ref_p))
    out: dict[str, SchemeSummary] = {}
    for scheme in schemes:
        have = [r for r in rows if scheme in r.schemes]
        p = p_summary([r.schemes[scheme].collision_probability for r in have],
                      [r.reference.collision_probability for r in have])

        def moment(kind: str, axis: int, have: list[ReferenceRow] = have,
                   scheme: str = scheme) -> MomentSummary:
            mine = [float(getattr(r.schemes[scheme], kind)[-1, axis]) for r in have]
            ref = [float(getattr(r.reference, kind)[-1, axis]) for r in have]
            return moment_summary(mine, ref)

        vs_pub = p_summary([r.schemes[scheme].collision_probability for r in have],
                           [r.published.collision_probability for r in have]).max_abs_diff
        steps = int(have[0].reference.mean_xy.shape[0]) if have else 0

        def step_diff(kind: str, axis: int, k: int, have: list[ReferenceRow] = have,
                      scheme: str = scheme) -> float:
            d = [abs(float(getattr(r.schemes[scheme], kind)[k, axis])
                     - float(getattr(r.reference, kind)[k, axis])) for r in have]
            d = [v for v in d if math.isfinite(v)]
            return float(np.mean(d)) if d else math.nan

        per_step = tuple(tuple(step_diff(kind, axis, k) for kind, axis in
                               (("mean_xy", 0), ("mean_xy", 1), ("std_xy", 0), ("std_xy", 1)))
                         for k in range(steps))
        out[scheme] = SchemeSummary(p, moment("mean_xy", 0), moment("mean_xy", 1),
                                    moment("std_xy", 0), moment("std_xy", 1), vs_pub,
                                    per_step)  # type: ignore[arg-type]
    return ReferenceSummary(frames, len(rows), published, out)


# ------------------------------------------------------------------------------ reporting
def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def _moment_dict(m: MomentSummary | None) -> dict[str, Any] | None:
    if m is None:
        return None
    return {"rows": m.rows, "mean_abs_diff_m": _finite(m.mean_abs_diff_m),
            "within_share": _finite(m.within_share)}


def summary_payload(summary: ReferenceSummary) -> dict[str, Any]:
    """The ``--json`` object: ``frames``, ``rows``, ``mean_abs_diff`` / ``max_abs_diff`` /
    ``within_0_05`` of the published P_col, and ``schemes`` -> scheme -> its statistics (NaN
    written as null)."""
    def scheme(s: SchemeSummary) -> dict[str, Any]:
        return {
            "mean_abs_diff": _finite(s.p.mean_abs_diff),
            "max_abs_diff": _finite(s.p.max_abs_diff),
            "within_0_05": s.p.within_0_05,
            "max_abs_diff_published": (None if s.max_abs_diff_published is None
                                       else _finite(s.max_abs_diff_published)),
            "last_step": {"mean_x": _moment_dict(s.mean_x), "mean_y": _moment_dict(s.mean_y),
                          "std_x": _moment_dict(s.std_x), "std_y": _moment_dict(s.std_y)},
            "per_step_mean_abs_diff_m": [
                dict(zip(("mean_x", "mean_y", "std_x", "std_y"),
                         (_finite(v) for v in row), strict=True)) for row in s.per_step],
        }

    return {
        "frames": summary.frames,
        "rows": summary.rows,
        "mean_abs_diff": _finite(summary.published.p.mean_abs_diff),
        "max_abs_diff": _finite(summary.published.p.max_abs_diff),
        "within_0_05": summary.published.p.within_0_05,
        "schemes": {name: scheme(s) for name, s in summary.schemes.items()},
    }


def _xy(values: FloatArray) -> list[list[float | None]]:
    return [[_finite(float(v)) for v in row] for row in np.asarray(values)]


def rows_payload(rows: Sequence[ReferenceRow]) -> list[dict[str, Any]]:
    """Every row as plain JSON values (probabilities, reference, per-step moments [m])."""
    out = []
    for r in rows:
        i, ref = r.inputs, r.reference
        out.append({
            "stamp_ns": i.stamp_ns, "t_s": i.t_s, "object_id": i.object_id,
            "method": i.method, "prediction_stamp_ns": i.prediction_stamp_ns, "shift": i.shift,
            "belief": list(i.belief), "vx_mps": i.vx_mps, "vy_mps": i.vy_mps,
            "ego_rel": [list(xy) for xy in i.ego_rel], "half": list(i.half),
            "published": r.published.collision_probability,
            "published_steps": list(r.published.step_probabilities),
            "built": r.published.built,
            "reference": ref.collision_probability,
            "reference_stderr": ref.collision_probability_stderr,
            "reference_steps": list(ref.step_probabilities),
            "reference_mean_xy": _xy(ref.mean_xy), "reference_std_xy": _xy(ref.std_xy),
            "reference_fallbacks": ref.fallbacks,
            "schemes": {s: {"p": v.collision_probability,
                            "steps": list(v.step_probabilities),
                            "mean_xy": _xy(v.mean_xy), "std_xy": _xy(v.std_xy)}
                        for s, v in r.schemes.items()},
        })
    return out


def format_table(rows: Sequence[ReferenceRow], schemes: Sequence[str]) -> str:
    """One line per row: t [s], object, published P, reference P +- stderr, each scheme."""
    head = f"{'t [s]':>7} {'obj':>5} {'published':>9} {'reference':>17}" + "".join(
        f" {s:>11}" for s in schemes)
    lines = [head]
    for r in rows:
        ref = r.reference
        line = (f"{r.inputs.t_s:7.2f} {r.inputs.object_id:5d} "
                f"{r.published.collision_probability:9.4f} "
                f"{ref.collision_probability:8.4f} +-{ref.collision_probability_stderr:6.4f}")
        line += "".join(f" {r.schemes[s].collision_probability:11.4f}" if s in r.schemes
                        else f" {'-':>11}" for s in schemes)
        lines.append(line)
    return "\n".join(lines)


def format_summary(summary: ReferenceSummary) -> str:
    """Human-readable summary (P_col differences; last-step position moments per scheme)."""
    def p_line(name: str, s: SchemeSummary) -> str:
        extra = ("" if s.max_abs_diff_published is None
                 else f", max |P - published| {s.max_abs_diff_published:.2e}")
        return (f"{name:>11}: |P - P_ref| mean {s.p.mean_abs_diff:.4f}, max "
                f"{s.p.max_abs_diff:.4f}, within {P_TOLERANCE}: {s.p.within_0_05}/{s.p.rows}"
                + extra)

    if summary.rows == 0:
        return (f"frames {summary.frames}, rows 0: no ESTIMATED psrs risk, nothing to compare "
                "(e.g. every vehicle verified safe by the BRS)")
    lines = [f"frames {summary.frames}, rows {summary.rows}",
             p_line("published", summary.published)]
    lines += [p_line(name, s) for name, s in summary.schemes.items()]
    if summary.schemes:
        lines.append("last step, position against the reference: mean |diff| [m] "
                     "(share within max(20 %, 0.1 m))")
        for name, s in summary.schemes.items():
            parts = []
            for label, m in (("mean x", s.mean_x), ("mean y", s.mean_y), ("std x", s.std_x),
                             ("std y", s.std_y)):
                if m is not None and m.rows:
                    parts.append(f"{label} {m.mean_abs_diff_m:.3f} ({m.within_share:.0%})")
                elif m is not None:
                    parts.append(f"{label} -")
            lines.append(f"{name:>11}: " + ", ".join(parts))
        lines.append("per step k, position against the reference: mean |diff| [m] of "
                     "mean x / mean y / std x / std y")
        for name, s in summary.schemes.items():
            cells = [f"k{k + 1} " + "/".join(f"{v:.3f}" for v in row)
                     for k, row in enumerate(s.per_step)]
            lines.append(f"{name:>11}: " + "  ".join(cells))
    return "\n".join(lines)


SCHEME_COLOURS = {"mean_offset": "#2ca02c", "split": "#ff7f0e", "nearest": "#9467bd"}


def plot_reference(rows: Sequence[ReferenceRow], schemes: Sequence[str], path: Path,
                   title: str) -> None:
    """PNG: P_col against time [s], one panel per object with rows: published, the reference
    with a +-2 standard-error band, and each recomputed scheme."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    objects = sorted({r.inputs.object_id for r in rows})
    n = max(1, len(objects))
    cols = min(3, n)
    nrows = math.ceil(n / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(max(5.5 * cols, 8.0), 3.2 * nrows),
                             squeeze=False)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    for ax, oid in zip(axes.flat, objects, strict=False):
        mine = sorted((r for r in rows if r.inputs.object_id == oid), key=lambda r: r.inputs.t_s)
        t = np.array([r.inputs.t_s for r in mine])
        ref = np.array([r.reference.collision_probability for r in mine])
        se = np.array([r.reference.collision_probability_stderr for r in mine])
        ax.fill_between(t, ref - 2 * se, ref + 2 * se, color="k", alpha=0.2, lw=0,
                        label="reference +-2 se")
        ax.plot(t, ref, "-", color="k", lw=1.2, label="reference (Monte Carlo)")
        ax.plot(t, [r.published.collision_probability for r in mine], "o", ms=3,
                color="#d62728", label="published")
        for s in schemes:
            ax.plot(t, [r.schemes[s].collision_probability if s in r.schemes else math.nan
                        for r in mine], "--", lw=1.0, color=SCHEME_COLOURS.get(s),
                    label=f"grid {s}")
        ax.set(xlabel="t [s]", ylabel="P_col", title=f"object {oid}", ylim=(-0.02, 1.02))
        ax.legend(fontsize=7)
    if not objects:
        axes[0, 0].text(0.5, 0.5, "no ESTIMATED psrs risks", ha="center", va="center")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
