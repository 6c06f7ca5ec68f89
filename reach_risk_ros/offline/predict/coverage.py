"""Coverage of predicted acceleration distributions by the accelerations observed afterwards.

For every prediction issued at t_p and every step j = 0..4 (0.4 s each) the observed
acceleration is a_j = (v(t_p + (j+1) dt) - v(t_p + j dt)) / dt from the tracked velocities
(as :mod:`reach_risk_ros.core.sfrs.belief` does); a prediction is used only when the vehicle
is tracked until t_p + 5 dt. It is compared with

* the most probable maneuver of that step (largest lambda_m^j) and its correlated bivariate
  normal: share of observations inside the 1-sigma region (Mahalanobis d^2 <= 2.2958, the
  68.27 % ellipse of a 2-D normal) and the 2-sigma region (d^2 <= 6.1801, 95.45 %); per axis
  the share with |z| <= 1 and |z| <= 2 (marginal normals); the mean negative log-likelihood
  [nats, density in (m/s^2)^-2]; and the factor on both sigmas that would make the 1-sigma
  ellipse cover 68.27 % (sqrt of the 68.27 % quantile of d^2 over 2.2958);
* the full predictive mixture (all modes, weights lambda_m^j normalised): per axis the
  probability integral transform (PIT) u = F(a) of the mixture's own marginal CDF, coverage =
  share with |2u - 1| <= 0.6827 and <= 0.9545 (the central 68.27 % / 95.45 % intervals of the
  marginal), and the mixture's mean NLL. This is the distribution the SFRS consumes, and the
  only meaningful one once a sigma calibration splits each maneuver into several modes
  (:mod:`reach_risk_ros.core.predict.calibration`).

Frames for simulated traffic: every 0.2 s, the lowest track id present is the frame's ego and
is not predicted in that frame (:func:`traffic_frames`).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.core.predict.errors import PredictError
from reach_risk_ros.core.types import AccelPrediction, Frame
from reach_risk_ros.offline.highd.road_frame import RoadTrack, frame_stamp_ns

if TYPE_CHECKING:
    from reach_risk_ros.core.predict.online import OnlinePredictor

FloatArray = NDArray[np.float64]
FRAME_ID = "road"

STEPS = 5
STEP_S = 0.2  # frame period of the online predictor [s]
NOMINAL_1 = 0.6827  # probability mass within 1 sigma (1-D) / the 68.27 % 2-D ellipse
NOMINAL_2 = 0.9545  # within 2 sigma / the 95.45 % 2-D ellipse
D2_1 = 2.2958  # chi^2_2 quantile of 0.6827: d^2 bound of the 68.27 % ellipse
D2_2 = 6.1801  # chi^2_2 quantile of 0.9545


@dataclass
class CalibrationData:
    """Predictions and the accelerations observed afterwards, one row per prediction.

    ``params``: (N, modes, 6, steps), rows per mode: maneuver probability, mu_ax, mu_ay [m/s^2],
    sigma_ax, sigma_ay [m/s^2], rho; ``observed``: (N, steps, 2) observed (ax, ay) [m/s^2].
    """

    name: str
    params: list[FloatArray] = field(default_factory=list)
    observed: list[FloatArray] = field(default_factory=list)

    def add(self, params: FloatArray, observed: FloatArray) -> None:
        """Append one prediction's (modes, 6, steps) table and its (steps, 2) observations."""
        self.params.append(params)
        self.observed.append(observed)

    def __len__(self) -> int:
        return len(self.params)

    def arrays(self) -> tuple[FloatArray, FloatArray]:
        """(N, modes, 6, steps) and (N, steps, 2) (N = 0: empty arrays of those ranks)."""
        if not self.params:
            return np.zeros((0, 3, 6, STEPS)), np.zeros((0, STEPS, 2))
        return np.stack(self.params), np.stack(self.observed)


@dataclass(frozen=True)
class StepCalibration:
    """Calibration numbers of one step (or all steps pooled); shares in [0, 1]."""

    n: int
    ellipse_1: float  # most probable maneuver: share with d^2 <= 2.2958
    ellipse_2: float  # ... d^2 <= 6.1801
    ax_1: float  # ... |z_ax| <= 1
    ax_2: float  # ... |z_ax| <= 2
    ay_1: float
    ay_2: float
    nll: float  # mean NLL of the most probable maneuver's normal [nats]
    sigma_scale_68: float  # factor on both sigmas giving a 68.27 % 1-sigma ellipse [-]
    sigma_scale_95: float  # factor on both sigmas giving a 95.45 % 2-sigma ellipse [-]
    mix_ax_1: float  # mixture PIT: share with |2 F(ax) - 1| <= 0.6827
    mix_ax_2: float  # ... <= 0.9545
    mix_ay_1: float
    mix_ay_2: float
    mix_nll: float  # mean NLL of the mixture [nats]
    sigma_ax_median: float  # median sigma_ax of the most probable maneuver [m/s^2]
    sigma_ay_median: float  # median sigma_ay [m/s^2]


def prediction_array(prediction: AccelPrediction, steps: int = STEPS) -> FloatArray:
    """(modes, 6, steps) table of ``prediction`` (rows as in :class:`CalibrationData`)."""
    if any(mode.steps < steps for mode in prediction.modes):
        raise PredictError(f"prediction of {prediction.object_id} has fewer than {steps} steps")
    return np.array([[m.probability[:steps], m.mu_ax[:steps], m.mu_ay[:steps],
                      m.sigma_ax[:steps], m.sigma_ay[:steps], m.rho[:steps]]
                     for m in prediction.modes], dtype=np.float64)


def observed_accelerations(track: RoadTrack, frame_no: int, dt_s: float, rate_hz: float,
                           steps: int = STEPS) -> FloatArray | None:
    """(steps, 2) a_j = (v(t_p + (j+1) dt) - v(t_p + j dt)) / dt [m/s^2] from ``track``'s
    velocities, t_p = recording frame ``frame_no``; None when the track does not cover
    t_p .. t_p + steps dt. ``dt_s`` must be a whole number of frames at ``rate_hz`` [Hz]."""
    every_f = dt_s * rate_hz
    every = round(every_f)
    if every < 1 or abs(every - every_f) > 1e-6:
        raise PredictError(f"step {dt_s} s is not a whole number of frames at {rate_hz} Hz")
    row = int(frame_no) - int(track.frame[0])
    if row < 0 or row + steps * every >= track.frame.shape[0]:
        return None
    idx = row + every * np.arange(steps + 1)
    v = np.stack([track.vx[idx], track.vy[idx]], axis=1)
    return np.asarray(np.diff(v, axis=0) / dt_s, dtype=np.float64)


def _bivariate(a: FloatArray, p: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray,
                                                          FloatArray]:
    """z_ax, z_ay, d^2 and log-density of observations ``a`` (..., 2) under normals ``p``
    (..., 5: mu_ax, mu_ay, sigma_ax, sigma_ay, rho), broadcast over the leading axes."""
    zx = (a[..., 0] - p[..., 0]) / p[..., 2]
    zy = (a[..., 1] - p[..., 1]) / p[..., 3]
    rho = np.clip(p[..., 4], -0.999999, 0.999999)
    one = 1.0 - rho * rho
    d2 = (zx * zx - 2.0 * rho * zx * zy + zy * zy) / one
    logpdf = -d2 / 2.0 - np.log(2.0 * math.pi * p[..., 2] * p[..., 3] * np.sqrt(one))
    return zx, zy, d2, logpdf


def _mixture_weights(params: FloatArray) -> FloatArray:
    """(N, modes) mode probabilities of ``params`` (N, modes, 6), clipped at 0 and normalised
    per row (a row summing to 0 is left as is)."""
    w = np.clip(params[:, :, 0], 0.0, None)
    total = w.sum(axis=1, keepdims=True)
    return np.asarray(w / np.where(total > 0.0, total, 1.0), np.float64)


def mixture_log_density(params: FloatArray, observed: FloatArray) -> FloatArray:
    """log sum_i w_i N2(a; mode i) [nats, density in (m/s^2)^-2] per row.

    ``params`` (N, modes, 6) (weights normalised here), ``observed`` (N, 2).
    """
    _, _, _, mode_logpdf = _bivariate(observed[:, None, :], params[:, :, 1:])
    with np.errstate(divide="ignore"):
        lw = np.log(_mixture_weights(params)) + mode_logpdf
    peak = lw.max(axis=1, keepdims=True)
    return np.asarray(peak[:, 0] + np.log(np.exp(lw - peak).sum(axis=1)), np.float64)


def mixture_pit(params: FloatArray, observed: FloatArray) -> FloatArray:
    """(N, 2) per-axis PIT u = F(a) of the mixture's marginal CDFs (weights normalised)."""
    from scipy.special import ndtr

    w = _mixture_weights(params)
    ux = (w * ndtr((observed[:, None, 0] - params[:, :, 1]) / params[:, :, 3])).sum(axis=1)
    uy = (w * ndtr((observed[:, None, 1] - params[:, :, 2]) / params[:, :, 4])).sum(axis=1)
    return np.stack([ux, uy], axis=1)


def _share(mask: FloatArray | NDArray[np.bool_]) -> float:
    return float(np.mean(mask)) if mask.size else math.nan


def step_calibration(params: FloatArray, observed: FloatArray) -> StepCalibration:
    """Calibration numbers of one step: ``params`` (N, modes, 6), ``observed`` (N, 2)."""
    n = params.shape[0]
    if n == 0:
        nan = math.nan
        return StepCalibration(0, *([nan] * 16))
    top = np.argmax(params[:, :, 0], axis=1)
    best = params[np.arange(n), top, 1:]  # (N, 5)
    zx, zy, d2, logpdf = _bivariate(observed, best)
    # the factor s on both sigmas that brings the 68.27 % (95.45 %) quantile of d^2 to 2.2958
    # (6.1801): scaling both sigmas by s scales d^2 by 1 / s^2
    scale_68 = math.sqrt(float(np.quantile(d2, NOMINAL_1)) / D2_1)
    scale_95 = math.sqrt(float(np.quantile(d2, NOMINAL_2)) / D2_2)
    # mixture: log sum_m w_m N2(a; m) and per-axis marginal CDFs
    mix_logpdf = mixture_log_density(params, observed)
    central = np.abs(2.0 * mixture_pit(params, observed) - 1.0)
    cx, cy = central[:, 0], central[:, 1]
    return StepCalibration(
        n=n,
        ellipse_1=_share(d2 <= D2_1), ellipse_2=_share(d2 <= D2_2),
        ax_1=_share(np.abs(zx) <= 1.0), ax_2=_share(np.abs(zx) <= 2.0),
        ay_1=_share(np.abs(zy) <= 1.0), ay_2=_share(np.abs(zy) <= 2.0),
        nll=float(-np.mean(logpdf)), sigma_scale_68=scale_68, sigma_scale_95=scale_95,
        mix_ax_1=_share(cx <= NOMINAL_1), mix_ax_2=_share(cx <= NOMINAL_2),
        mix_ay_1=_share(cy <= NOMINAL_1), mix_ay_2=_share(cy <= NOMINAL_2),
        mix_nll=float(-np.mean(mix_logpdf)),
        sigma_ax_median=float(np.median(best[:, 2])),
        sigma_ay_median=float(np.median(best[:, 3])),
    )


def summarize(data: CalibrationData) -> tuple[list[StepCalibration], StepCalibration]:
    """Per-step numbers (j = 0..steps-1) and all steps pooled."""
    params, observed = data.arrays()
    steps = params.shape[-1]
    per_step = [step_calibration(params[:, :, :, j], observed[:, j]) for j in range(steps)]
    pooled = step_calibration(
        np.concatenate([params[:, :, :, j] for j in range(steps)]),
        np.concatenate([observed[:, j] for j in range(steps)]))
    return per_step, pooled


def collect(predictor: OnlinePredictor, frames: Sequence[tuple[Frame, int | None]],
            tracks: Mapping[int, RoadTrack], rate_hz: float, data: CalibrationData) -> None:
    """Feed ``frames`` (frame, its recording frame number or None for warm-up frames) to
    ``predictor`` in order; add every prediction with a fully observed future to ``data``."""
    import torch

    for frame, frame_no in frames:
        with torch.inference_mode():
            predictions = predictor.update(frame).predictions.predictions
        if frame_no is None:
            continue
        for prediction in predictions:
            track = tracks.get(prediction.object_id)
            if track is None:
                continue
            observed = observed_accelerations(track, frame_no, prediction.dt_s, rate_hz)
            if observed is not None:
                data.add(prediction_array(prediction), observed)


def traffic_frames(tracks: Sequence[RoadTrack], rate_hz: float,
                   step_s: float = STEP_S) -> Iterator[tuple[Frame, int]]:
    """Frames every ``step_s`` [s] over ``tracks`` (one driving direction): the lowest id
    present is the ego, every other present vehicle an object; (frame, frame number)."""
    every = max(1, round(step_s * rate_hz))
    first = min(int(t.frame[0]) for t in tracks)
    last = max(int(t.frame[-1]) for t in tracks)
    ordered = sorted(tracks, key=lambda t: t.track_id)
    for frame_no in range(first, last + 1, every):
        present = [t for t in ordered if t.frame[0] <= frame_no <= t.frame[-1]]
        if not present:
            continue
        ego, *others = (t.track_at(frame_no - int(t.frame[0])) for t in present)
        yield Frame(frame_stamp_ns(frame_no, rate_hz), FRAME_ID, ego, tuple(others)), frame_no
