"""Position-prediction accuracy of the four SFRSs (Table 4), example distributions (Figs.
SFRS_LK, SFRS_LC) and belief dynamics (Fig. belief_update) on held-out simulated traffic.

Evaluation points (vehicle, t0) of the lower carriageway (drivingDirection 2): lane changing =
1.0 s before the vehicle's laneId changes (the maneuver is under way and crosses the marking
within the horizon); lane keeping = a random time of a vehicle whose laneId stays the same from
t0 - 4 s to t0 + 2 s. Each point needs 4 s of history (2 s for the predictor, 2 s for the belief
to update), 2 s of recorded future and a velocity on the SFRS axes. The belief and predictions
come from the online predictor and the core BeliefTracker fed every 0.2 s, like the monitor.
Accuracy (paper: "the vehicle would occupy the exact space state and four adjacent states"):
SFRS mass on the five cells of the true future position at 0.4, 1.2 and 2.0 s.
"""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from reach_risk_ros.core.sfrs.errors import OutOfGridError
from reach_risk_ros.core.sfrs.estimator import SfrsEstimate, SfrsEstimator
from reach_risk_ros.core.types import Frame, RoadGeometry
from reach_risk_ros.offline.highd.road_frame import (
    RoadTrack,
    frame_stamp_ns,
    lane_change_frames,
    road_frame_tracks,
    road_lane_markings,
)
from reach_risk_ros.offline.reproduce.accuracy import accuracy_per_step, true_offsets
from reach_risk_ros.offline.reproduce.cutin import other_rounding
from reach_risk_ros.offline.reproduce.data import test_recording
from reach_risk_ros.offline.reproduce.experiment_inputs import (
    METHOD_NAMES,
    METHODS,
    ExperimentInputs,
)
from reach_risk_ros.offline.reproduce.plots import plot_beliefs, plot_distributions
from reach_risk_ros.offline.reproduce.report import Claim, Section, Table, fmt
from reach_risk_ros.offline.reproduce.scenario import FRAME_ID

if TYPE_CHECKING:
    from reach_risk_ros.offline.reproduce.runner import ReproduceConfig

PAPER_TABLE4 = {  # method -> (2.0 LK, 2.0 LC, 1.2 LK, 1.2 LC, 0.4 LK, 0.4 LC)
    "hsrs": (43.08, 26.81, 79.45, 50.01, 100.00, 87.08),
    "psrs": (45.44, 30.47, 78.38, 50.48, 100.00, 86.22),
    "psrs-3beta": (48.64, 34.90, 80.23, 51.69, 100.00, 86.95),
    "psrs-5beta": (52.81, 38.58, 84.01, 55.63, 100.00, 88.39),
}
HORIZON_STEPS = ((2.0, 5), (1.2, 3), (0.4, 1))
HISTORY_S = 4.0
STEP_S = 0.2


@dataclass
class Point:
    """One evaluation point and what was measured there."""

    track_id: int
    row: int
    kind: str  # "LK" or "LC"
    accuracy: dict[str, list[float]] = field(default_factory=dict)
    estimates: dict[str, SfrsEstimate | None] = field(default_factory=dict)
    belief_times: list[float] = field(default_factory=list)
    beliefs: dict[str, list[tuple[float, ...]]] = field(default_factory=dict)


def _in_grid(track: RoadTrack, row: int) -> bool:
    return 20.6 <= float(track.vx[row]) <= 39.4 and abs(float(track.vy[row])) <= 2.3


def candidate_points(tracks: dict[int, RoadTrack], rate: float,
                     rng: np.random.Generator) -> tuple[list[Point], list[Point]]:
    """(lane-keeping, lane-changing) candidates of drivingDirection 2 (module doc)."""
    hist, fut = round(HISTORY_S * rate), round(2.0 * rate)
    keep: list[Point] = []
    change: list[Point] = []
    for tid, track in sorted(tracks.items()):
        if track.driving_direction != 2:
            continue
        n = track.frame.shape[0]
        for frame_no, _, _, _ in lane_change_frames(track):
            row = track.index_of_frame(frame_no) - round(1.0 * rate)
            if hist <= row < n - fut - 1 and _in_grid(track, row):
                change.append(Point(tid, row, "LC"))
        lanes = track.lane_id
        rows = [r for r in range(hist, n - fut - 1, round(rate))
                if np.all(lanes[r - hist : r + fut + 1] == lanes[r]) and _in_grid(track, r)]
        if rows:
            keep.append(Point(tid, int(rng.choice(rows)), "LK"))
    return keep, change


def _evaluate_recording(res: ExperimentInputs, points: list[Point], tracks: dict[int, RoadTrack],
                        road: RoadGeometry, *, rate: float, estimator: SfrsEstimator,
                        split_estimator: SfrsEstimator | None = None) -> None:
    from reach_risk_ros.core.predict.online import OnlinePredictor
    from reach_risk_ros.core.sfrs.belief import BeliefTracker
    from reach_risk_ros.core.sfrs.inputs import prediction_tensor

    assert res.model is not None
    grid = estimator.grid
    predictor = OnlinePredictor(res.model, calibration=res.calibration)
    predictor.set_road(road)
    every = round(STEP_S * rate)
    hist = round(HISTORY_S * rate)
    by_frame: dict[int, list[Point]] = {}
    windows: list[tuple[int, int, Point]] = []
    for p in points:
        t = tracks[p.track_id]
        end = int(t.frame[p.row])
        start = end - hist
        windows.append((start, end, p))
        by_frame.setdefault(end, []).append(p)
    first = min(w[0] for w in windows) - 2 * every
    last = max(w[1] for w in windows)
    # align the 0.2 s clock with every evaluation frame: visit each needed frame exactly
    frames_needed = sorted({f for s, e, _ in windows for f in range(e, s - every, -every)}
                           | set(range(first, last + 1, every)))
    trackers: dict[tuple[int, int], dict[str, BeliefTracker]] = {}
    direction = [t for t in tracks.values() if t.driving_direction == 2]
    active_ids = {p.track_id for p in points}
    for frame_no in frames_needed:
        present = [t for t in direction if t.frame[0] <= frame_no <= t.frame[-1]]
        if len(present) < 2:
            continue
        ego = next((t for t in present if t.track_id not in active_ids), present[0])
        objects = tuple(t.track_at(frame_no - int(t.frame[0])) for t in present if t is not ego)
        stamp = frame_stamp_ns(frame_no, rate)
        frame = Frame(stamp, FRAME_ID, ego.track_at(frame_no - int(ego.frame[0])), objects)
        with torch.inference_mode():
            predictions = {pr.object_id: pr
                           for pr in predictor.update(frame).predictions.predictions}
        for start, end, p in windows:
            if not start <= frame_no <= end or (end - frame_no) % every:
                continue
            key = (p.track_id, p.row)
            obj = next((o for o in objects if o.id == p.track_id), None)
            if obj is None:
                continue
            mine = trackers.setdefault(key, {
                m: BeliefTracker(grid, res.settings.betas_for(m), res.settings.belief)
                for m in ("psrs-3beta", "psrs-5beta")})
            for tracker in mine.values():
                tracker.observe(stamp, obj.vx, obj.vy)
            pred = predictions.get(p.track_id)
            params = (prediction_tensor(pred, grid.steps, grid.dt_s, grid.device)
                      if pred is not None else None)
            if params is not None:
                for tracker in mine.values():
                    tracker.add_prediction(stamp, params)
            p.belief_times.append((frame_no - end) / rate)
            for m, tracker in mine.items():
                p.beliefs.setdefault(m, []).append(tuple(float(b) for b in tracker.belief))
            if frame_no != end or params is None:
                continue
            track = tracks[p.track_id]
            offsets = true_offsets(track, p.row, grid.steps, grid.dt_s, rate)
            if offsets is None:
                continue
            zero_ego = [(0.0, 0.0)] * grid.steps
            for m in METHODS:
                betas: tuple[float, ...] = ()
                belief = torch.ones(1, dtype=torch.float64)
                if m == "hsrs":
                    tables = estimator.hsrs_tables(obj.ax, obj.ay)
                else:
                    betas = res.settings.betas_for(m)
                    belief = mine[m].belief if m in mine else belief
                    tables = estimator.psrs_tables(params, betas, belief)
                try:
                    est = estimator.estimate(obj.vx, obj.vy, tables, zero_ego)
                except OutOfGridError:
                    p.accuracy.clear()
                    break
                p.estimates[m] = est
                p.accuracy[m] = accuracy_per_step(grid, est, offsets)
                if split_estimator is not None:
                    split_tables = (split_estimator.hsrs_tables(obj.ax, obj.ay) if m == "hsrs"
                                    else split_estimator.psrs_tables(params, betas, belief))
                    p.accuracy[f"split:{m}"] = accuracy_per_step(
                        grid, split_estimator.estimate(obj.vx, obj.vy, split_tables, zero_ego),
                        offsets)


def position_section(res: ExperimentInputs, out: Path, options: ReproduceConfig) -> Section:
    """Table 4 over held-out simulated trajectories, with example figures."""
    start = time.perf_counter()
    section = Section("Position-prediction accuracy (Table 4), Figs. SFRS_LK, SFRS_LC, "
                      "belief_update")
    if res.model is None:
        section.intro = f"Not run: no T-LSTMa checkpoint ({res.missing.get('tlstma')})."
        section.claims.append(Claim("confidence_raises_accuracy", "confidence awareness raises "
                                    "position accuracy", False, {}, "not run: no predictor"))
        return section
    per_kind = 15 if options.quick else 100
    recordings = 1 if options.quick else 5
    duration = 60.0 if options.quick else 120.0
    rng = np.random.default_rng(options.seed)
    estimator = SfrsEstimator(res.settings)
    other_name, other_settings = other_rounding(res)
    split_estimator = SfrsEstimator(other_settings)
    done: list[Point] = []
    from tqdm import tqdm

    keep_all: list[tuple[int, Point]] = []
    change_all: list[tuple[int, Point]] = []
    for i in range(1, recordings + 1):
        rec = test_recording(i, duration)
        tracks = road_frame_tracks(rec)
        keep, change = candidate_points(tracks, rec.frame_rate_hz, rng)
        keep_all += [(i, p) for p in keep]
        change_all += [(i, p) for p in change]
    pick_k = rng.permutation(len(keep_all))[:per_kind]
    pick_c = rng.permutation(len(change_all))[:per_kind]
    chosen = [keep_all[j] for j in pick_k] + [change_all[j] for j in pick_c]
    for i in tqdm(range(1, recordings + 1), desc="Table 4 recordings",
                  disable=not options.progress):
        points = [p for r, p in chosen if r == i]
        if not points:
            continue
        rec = test_recording(i, duration)
        tracks = road_frame_tracks(rec)
        road = RoadGeometry(0, FRAME_ID, road_lane_markings(rec, 2), rec.speed_limit_mps)
        _evaluate_recording(res, points, tracks, road, rate=rec.frame_rate_hz,
                            estimator=estimator, split_estimator=split_estimator)
        done += [p for p in points if len(p.accuracy) == 2 * len(METHODS)]
    mean: dict[tuple[str, str, int], float] = {}
    counts = {k: sum(p.kind == k for p in done) for k in ("LK", "LC")}
    for m in (*METHODS, *(f"split:{m}" for m in METHODS)):
        for kind in ("LK", "LC"):
            for _, steps in HORIZON_STEPS:
                values = [p.accuracy[m][steps - 1] for p in done if p.kind == kind]
                mean[(m, kind, steps)] = (100.0 * statistics.fmean(values) if values
                                          else float("nan"))
    rows = []
    for m in METHODS:
        cells = []
        for j, (_, steps) in enumerate(HORIZON_STEPS):
            for q, kind in enumerate(("LK", "LC")):
                cells.append(f"{PAPER_TABLE4[m][2 * j + q]:.2f} / {fmt(mean[(m, kind, steps)])}")
        rows.append((METHOD_NAMES[m], *cells))
    section.tables.append(Table(
        "Table 4: average position accuracy [%], paper / ours",
        ("method", *(f"{h} s {k} (paper / ours)" for h, _ in HORIZON_STEPS for k in ("LK", "LC"))),
        tuple(rows),
        note=f"Ours: {counts['LK']} lane-keeping and {counts['LC']} lane-changing points of "
        f"{recordings} held-out simulated recordings ({duration:.0f} s each; paper: 100 highD "
        "trajectories each)."))
    rows_s = []
    for m in METHODS:
        rows_s.append((METHOD_NAMES[m], *(
            f"{PAPER_TABLE4[m][2 * j + q]:.2f} / {fmt(mean[(f'split:{m}', kind, steps)])}"
            for j, (_, steps) in enumerate(HORIZON_STEPS) for q, kind in enumerate(("LK", "LC")))))
    section.tables.append(Table(
        f"Sensitivity: Table 4 with {other_name} position rounding, paper / ours",
        ("method", *(f"{h} s {k} (paper / ours)" for h, _ in HORIZON_STEPS for k in ("LK", "LC"))),
        tuple(rows_s)))
    examples = {k: next((p for p in done if p.kind == k), None) for k in ("LK", "LC")}
    from reach_risk_ros.core.sfrs.grid import SfrsGrid

    grid = SfrsGrid(res.settings.grid, res.settings.constraints)
    panels = {}
    for kind, p in examples.items():
        if p is None:
            continue
        rec = test_recording(1 + next(r for r, q in chosen if q is p) - 1, duration)
        track = road_frame_tracks(rec)[p.track_id]
        name = "sfrs_lk.png" if kind == "LK" else "sfrs_lc.png"
        acc = ", ".join(f"{METHOD_NAMES[m]} {100 * p.accuracy[m][-1]:.0f}%"
                        for m in METHODS)
        plot_distributions(p.estimates, (float(track.x[p.row]), float(track.y[p.row])),
                           ego_xy=None, path=out / name,
                           title=f"{kind} example (vehicle {p.track_id}), 2.0 s accuracy: {acc}",
                           grid=grid)
        section.figures.append((name, f"Fig. SFRS_{kind}: SFRS position cells > 0.01, "
                                f"{'lane keeping' if kind == 'LK' else 'lane change'} example"))
        for m in ("psrs-3beta", "psrs-5beta"):
            panels[f"{kind} {METHOD_NAMES[m]}"] = (p.belief_times, p.beliefs.get(m, []),
                                                  res.settings.betas_for(m))
    if panels:
        plot_beliefs(panels, out / "belief_update.png",
                     "belief over β in the 4 s before the evaluation time (t = 0)")
        section.figures.append(("belief_update.png", "Fig. belief_update: belief dynamics"))

    def gain(kind: str) -> float:
        return mean[("psrs-5beta", kind, 5)] - mean[("psrs", kind, 5)]

    raises = all(mean[(a, k, 5)] > mean[("psrs", k, 5)]
                 for a in ("psrs-3beta", "psrs-5beta") for k in ("LK", "LC"))
    section.claims.append(Claim(
        "confidence_raises_accuracy", "confidence awareness (PSRS-3β, PSRS-5β) raises the 2.0 s "
        "position accuracy over PSRS in lane keeping and lane changing", raises,
        {f"acc_2s_{k}_{m}": mean[(m, k, 5)] for m in METHODS for k in ("LK", "LC")}))
    section.claims.append(Claim(
        "confidence_gain_largest_in_lane_changes", "the gain of PSRS-5β over PSRS at 2.0 s is "
        "positive and larger in lane changes than in lane keeping (paper: +8.11 vs +7.37 pp)",
        gain("LC") > 0.0 and gain("LC") > gain("LK"),
        {"gain_pp_LK": gain("LK"), "gain_pp_LC": gain("LC"), "paper_gain_pp_LK": 7.37,
         "paper_gain_pp_LC": 8.11}))
    section.claims.append(Claim(
        "hsrs_worst_at_2s", "HSRS has the lowest 2.0 s accuracy (LK and LC)",
        all(mean[("hsrs", k, 5)] < min(mean[(m, k, 5)] for m in METHODS if m != "hsrs")
            for k in ("LK", "LC")),
        {f"acc_2s_{k}_hsrs": mean[("hsrs", k, 5)] for k in ("LK", "LC")}))
    section.intro = f"Shipped SFRS settings ({res.rounding} position rounding)."
    section.text = (
        "Why ours differ. (1) Data: smooth simulated IDM/MOBIL trajectories instead of highD; "
        "lane keeping is easier to predict than on highD (our LK numbers are higher). (2) With "
        "nearest-cell rounding (the paper's formulation) a lateral speed below 1.25 m/s does "
        "not move the SFRS "
        "laterally, so in lane changes the prediction-based SFRSs (narrow input distributions) "
        "stay in the old lane while the vehicle leaves it; the sensitivity table shows the "
        "effect of this one choice. (3) The 5-cell occupancy (+-2 m, +-1 m) makes 0.4 s nearly "
        "always 100 %. (4) The predictor was trained on simulated recordings only "
        "(docs/predict/README.md); its sigmas are narrow, so the belief over β moves little and "
        "the three PSRS variants are close.")
    section.seconds = time.perf_counter() - start
    return section
