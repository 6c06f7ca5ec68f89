"""Calibration of the shipped acceleration predictors: data, fitting and the report
(``reach-risk predict calibrate`` and ``reach-risk predict calibration``; no paper counterpart).

Data sets (all simulated, none used in training: the checkpoints were trained on seeds 1..36,
docs/predict/README.md):

* **fit**: calibration recordings, seeds 2001.. (ids 71..), where ``predict calibrate`` fits the
  :class:`~reach_risk_ros.core.predict.calibration.SigmaCalibration`;
* **held-out traffic**: the test recordings of the reproduction, seeds 1001.. (ids 51..);
* **a replayed bag**: the /tracks and /road of a rosbag2 bag (``bags/highway_60s`` by
  default), every frame fed to the online predictor as the node does, the observed
  accelerations taken from the bag's own later frames.

Measures per step and axis (:mod:`reach_risk_ros.offline.predict.coverage`): coverage of the
central 68.27 % / 95.45 % intervals of the full predictive mixture (PIT), its NLL, the PIT
histogram, and for the paper's rule also the most probable maneuver's 2-D ellipses.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.core.predict.calibration import NOMINAL_LEVELS, SigmaCalibration
from reach_risk_ros.core.predict.errors import PredictError
from reach_risk_ros.core.predict.models import Predictor
from reach_risk_ros.core.predict.smoothing import HistorySmoothing
from reach_risk_ros.core.types import Frame, RoadGeometry
from reach_risk_ros.offline.highd.reader import Recording
from reach_risk_ros.offline.highd.road_frame import road_frame_tracks, road_lane_markings
from reach_risk_ros.offline.predict.coverage import (
    FRAME_ID,
    CalibrationData,
    collect,
    mixture_log_density,
    mixture_pit,
    prediction_array,
    traffic_frames,
)

FloatArray = NDArray[np.float64]
FIT_SEED_BASE = 2000
FIT_ID_BASE = 70
TOLERANCE_PP = 5.0  # target: every step and axis within 5 pp of nominal
PIT_BINS = 10
STEPS = 5


@lru_cache(maxsize=8)
def fit_recording(index: int, duration_s: float, noise_sigma_m: float = 0.0) -> Recording:
    """Calibration recording ``index`` (1-based): seed 2000 + index, id 70 + index; tracking
    noise N(0, ``noise_sigma_m``^2) [m] on the positions when > 0."""
    from reach_risk_ros.offline.sim.traffic import traffic_recording

    return traffic_recording(duration_s, FIT_SEED_BASE + index, FIT_ID_BASE + index,
                             noise_sigma_m)


def recordings_data(model: Predictor, recordings: Sequence[Recording], name: str,
                    calibration: SigmaCalibration | None = None, *,
                    smoothing: HistorySmoothing | None = None) -> CalibrationData:
    """Predictions of ``model`` on ``recordings`` (both directions, frames every 0.2 s);
    ``smoothing`` of the position histories as the node's ``history_smoothing_window``."""
    from reach_risk_ros.core.predict.online import OnlinePredictor

    data = CalibrationData(name)
    for rec in recordings:
        tracks = road_frame_tracks(rec)
        for direction in (1, 2):
            mine = [t for t in tracks.values() if t.driving_direction == direction]
            if not mine:
                continue
            predictor = OnlinePredictor(model, _settings(model, smoothing),
                                        calibration=calibration)
            predictor.set_road(RoadGeometry(0, FRAME_ID, road_lane_markings(rec, direction),
                                            float(rec.speed_limit_mps)))
            collect(predictor, list(traffic_frames(mine, rec.frame_rate_hz)),
                    {t.track_id: t for t in mine}, rec.frame_rate_hz, data)
    return data


def _settings(model: Predictor, smoothing: HistorySmoothing | None) -> Any:
    """The online defaults with ``smoothing``."""
    from reach_risk_ros.core.predict.online import OnlinePredictorConfig

    return OnlinePredictorConfig(published_steps=model.config.published_steps, smoothing=smoothing)


def bag_data(model: Predictor, frames: Sequence[Frame], road: RoadGeometry, name: str, *,
             calibration: SigmaCalibration | None = None,
             steps: int = STEPS,
             smoothing: HistorySmoothing | None = None) -> CalibrationData:
    """Predictions of ``model`` on every frame of a bag; the observed a_j of an object from
    its velocities in the frames stamped t_p + j dt (exact stamps; rows with a missing frame
    are left out)."""
    import torch

    from reach_risk_ros.core.predict.online import OnlinePredictor

    velocity: dict[tuple[int, int], tuple[float, float]] = {}
    for frame in frames:
        for track in (frame.ego, *frame.objects):
            velocity[(track.id, frame.stamp_ns)] = (track.vx, track.vy)
    predictor = OnlinePredictor(model, _settings(model, smoothing), calibration=calibration)
    predictor.set_road(road)
    data = CalibrationData(name)
    for frame in frames:
        with torch.inference_mode():
            predictions = predictor.update(frame).predictions.predictions
        for prediction in predictions:
            dt_ns = round(prediction.dt_s * 1e9)
            v = [velocity.get((prediction.object_id, frame.stamp_ns + j * dt_ns))
                 for j in range(steps + 1)]
            if any(x is None for x in v):
                continue
            arr = np.asarray(v, np.float64)
            data.add(prediction_array(prediction, steps), np.diff(arr, axis=0) / prediction.dt_s)
    return data


@dataclass(frozen=True)
class AxisCoverage:
    """Coverage of one step (or all pooled) of one data set; shares in [0, 1]."""

    n: int
    central: tuple[tuple[float, float], tuple[float, float]]  # [axis][level] (68, 95)
    nll: float  # mean NLL of the full mixture [nats]
    pit_hist: tuple[tuple[float, ...], tuple[float, ...]]  # [axis] densities of PIT_BINS bins

    def worst_miss_pp(self) -> float:
        """Largest |coverage - nominal| over both axes and levels [percentage points]."""
        return max(abs(100.0 * (self.central[a][k] - NOMINAL_LEVELS[k]))
                   for a in (0, 1) for k in (0, 1))


def axis_coverage(params: FloatArray, observed: FloatArray) -> AxisCoverage:
    """``params`` (N, modes, 6) rows of one step (or pooled), ``observed`` (N, 2)."""
    n = params.shape[0]
    if n == 0:
        nan = (math.nan, math.nan)
        return AxisCoverage(0, (nan, nan), math.nan, ((), ()))
    pit = mixture_pit(params, observed)
    central = np.abs(2.0 * pit - 1.0)
    cov = tuple(tuple(float(np.mean(central[:, a] <= level)) for level in NOMINAL_LEVELS)
                for a in (0, 1))
    hist = tuple(tuple(float(h) for h in np.histogram(pit[:, a], bins=PIT_BINS,
                                                      range=(0.0, 1.0), density=True)[0])
                 for a in (0, 1))
    return AxisCoverage(n, (cov[0], cov[1]),  # type: ignore[arg-type]
                        -float(np.mean(mixture_log_density(params, observed))),
                        (hist[0], hist[1]))


def coverage_by_step(data: CalibrationData) -> tuple[list[AxisCoverage], AxisCoverage]:
    """Per step and pooled over the steps."""
    params, observed = data.arrays()
    steps = params.shape[-1]
    per = [axis_coverage(params[:, :, :, j], observed[:, j]) for j in range(steps)]
    pooled = axis_coverage(np.concatenate([params[:, :, :, j] for j in range(steps)]),
                           np.concatenate([observed[:, j] for j in range(steps)]))
    return per, pooled


@dataclass
class ReportRow:
    """One (model, scheme, data set) of the report."""

    model: str
    scheme: str  # "fitted" or "paper"
    data: str
    steps: list[AxisCoverage]
    pooled: AxisCoverage

    def within_target(self) -> bool:
        """Every step and axis within TOLERANCE_PP of both nominal levels."""
        return all(s.n > 0 and s.worst_miss_pp() <= TOLERANCE_PP for s in self.steps)

    def to_dict(self) -> dict[str, Any]:
        """JSON form (shares in percent)."""
        def one(c: AxisCoverage) -> dict[str, Any]:
            return {"n": c.n, "ax_68_95_pct": [100.0 * v for v in c.central[0]],
                    "ay_68_95_pct": [100.0 * v for v in c.central[1]], "nll": c.nll,
                    "worst_miss_pp": c.worst_miss_pp() if c.n else None,
                    "pit_hist_ax": list(c.pit_hist[0]), "pit_hist_ay": list(c.pit_hist[1])}
        return {"model": self.model, "scheme": self.scheme, "data": self.data,
                "within_target": self.within_target(),
                "steps": [one(s) for s in self.steps], "pooled": one(self.pooled)}


def markdown_table(rows: Sequence[ReportRow]) -> str:
    """One line per row and step: coverage per axis and level, NLL, worst miss."""
    lines = ["| model | sigmas | data | step | n | a_x 68 / 95 % | a_y 68 / 95 % | NLL [nats] "
             "| worst miss [pp] |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        labelled = [(f"{j} ({0.4 * j:.1f}-{0.4 * (j + 1):.1f} s)", s)
                    for j, s in enumerate(r.steps)] + [("all", r.pooled)]
        for label, s in labelled:
            lines.append(
                f"| {r.model} | {r.scheme} | {r.data} | {label} | {s.n} | "
                f"{100 * s.central[0][0]:.1f} / {100 * s.central[0][1]:.1f} | "
                f"{100 * s.central[1][0]:.1f} / {100 * s.central[1][1]:.1f} | {s.nll:.2f} | "
                f"{s.worst_miss_pp():.1f} |")
    return "\n".join(lines)


def plot_pit(rows: Sequence[ReportRow], path: Path) -> None:
    """PIT histograms: one panel per (row, axis), one line per step; flat = calibrated."""
    from reach_risk_ros.offline.reproduce.plots import pyplot, save

    plt = pyplot()
    fig, axes = plt.subplots(len(rows), 2, figsize=(9.0, 2.3 * len(rows)), squeeze=False)
    centres = (np.arange(PIT_BINS) + 0.5) / PIT_BINS
    colours = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd")
    for i, r in enumerate(rows):
        for a, name in enumerate(("a_x", "a_y")):
            ax = axes[i][a]
            for j, s in enumerate(r.steps):
                ax.plot(centres, s.pit_hist[a], marker="o", ms=2.5, lw=1.0,
                        color=colours[j % len(colours)], label=f"step {j}")
            ax.axhline(1.0, color="k", ls="--", lw=0.8)
            ax.set(ylim=(0.0, max(3.0, *(max(s.pit_hist[a], default=0.0) for s in r.steps))),
                   xlabel="PIT u = F(a)", ylabel="density")
            miss = max(s.worst_miss_pp() for s in r.steps)
            ax.set_title(f"{r.model}, {r.scheme} sigmas, {r.data}: {name} "
                         f"(worst miss {miss:.1f} pp)", fontsize=7)
            if i == 0 and a == 0:
                ax.legend(fontsize=6, ncol=5)
    fig.suptitle("Probability integral transform of the observed accelerations under the "
                 "predicted mixture (dashed: uniform = calibrated; U shape: too narrow, "
                 "hump: too wide)", fontsize=8)
    save(fig, path)


def fit_data(model: Predictor, recordings: int, duration_s: float,
             progress: Callable[[int], None] | None = None,
             noise_sigma_m: float = 0.0, *,
             smoothing: HistorySmoothing | None = None) -> CalibrationData:
    """The model's raw predictions on the calibration recordings 1..``recordings`` (position
    noise ``noise_sigma_m`` [m] when > 0); ``progress(i)`` after recording i is simulated and
    predicted."""
    if recordings < 1:
        raise PredictError("need at least one calibration recording")
    noise = f", position noise {noise_sigma_m:g} m" if noise_sigma_m > 0.0 else ""
    data = CalibrationData(f"fit recordings (seeds {FIT_SEED_BASE + 1}.."
                           f"{FIT_SEED_BASE + recordings}{noise})")
    for i in range(1, recordings + 1):
        part = recordings_data(model, [fit_recording(i, duration_s, noise_sigma_m)], data.name,
                               smoothing=smoothing)
        data.params.extend(part.params)
        data.observed.extend(part.observed)
        if progress is not None:
            progress(i)
    return data


def independent_position_coverage(data: CalibrationData, samples: int = 200,
                                  seed: int = 0) -> list[tuple[tuple[float, float],
                                                               tuple[float, float]]]:
    """Per step k: per-axis central 68.27 / 95.45 % coverage of the observed displacement at
    the end of step k when the per-step accelerations are drawn **independently** from the
    published distributions, as the SFRS's Markov chain composes them (Monte Carlo,
    ``samples`` draws per prediction, seeded).

    With constant acceleration a_j over step j (dt = 0.4 s) the displacement at (k + 1) dt
    relative to constant velocity is sum_{j <= k} a_j dt^2 (k - j + 1/2); the observed one uses
    the observed a_j. Returns ``[k][axis] = (share within 68.27 %, share within 95.45 %)``.
    """
    params, observed = data.arrays()  # (N, modes, 6, K), (N, K, 2)
    n, _, _, steps = params.shape
    if n == 0:
        return []
    rng = np.random.default_rng(seed)
    dt = 0.4
    weights = np.array([[(k - j + 0.5) * dt * dt if j <= k else 0.0 for j in range(steps)]
                        for k in range(steps)])
    draws = np.empty((n, samples, steps, 2))
    for j in range(steps):
        p = params[:, :, :, j]
        w = np.clip(p[:, :, 0], 0.0, None)
        cum = np.cumsum(w / w.sum(axis=1, keepdims=True), axis=1)
        mode = np.minimum((rng.random((n, samples, 1)) > cum[:, None, :]).sum(axis=2),
                          p.shape[1] - 1)
        chosen = np.take_along_axis(p, mode[:, :, None], axis=1)  # (N, S, 6)
        z1, z2 = rng.standard_normal((2, n, samples))
        rho = np.clip(chosen[..., 5], -0.999999, 0.999999)
        draws[:, :, j, 0] = chosen[..., 1] + chosen[..., 3] * z1
        draws[:, :, j, 1] = chosen[..., 2] + chosen[..., 4] * (rho * z1 + np.sqrt(1 - rho ** 2)
                                                               * z2)
    predicted = np.einsum("kj,nsjc->nskc", weights, draws)
    actual = np.einsum("kj,njc->nkc", weights, observed)
    out = []
    for k in range(steps):
        u = (predicted[:, :, k, :] < actual[:, None, k, :]).mean(axis=1)  # (N, 2)
        central = np.abs(2.0 * u - 1.0)
        out.append(tuple((float(np.mean(central[:, a] <= NOMINAL_LEVELS[0])),
                          float(np.mean(central[:, a] <= NOMINAL_LEVELS[1]))) for a in (0, 1)))
    return out  # type: ignore[return-value]
