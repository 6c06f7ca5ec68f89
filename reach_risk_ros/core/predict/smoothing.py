"""Causal smoothing of the 5 Hz position histories before the features (noisy tracks).

The predictors see each vehicle's last 2 s as 11 positions 0.2 s apart (``features.Scene``).
With tracking noise of sigma [m] on every position (highD: about 0.05 m), the implicit velocity
of two neighbouring samples, (p_j - p_{j-1}) / h, has sigma sqrt(2) sigma / h (0.35 m/s for
0.05 m, h = 0.2 s), as large as a lane change's lateral velocity; models trained on noise-free
tracks read it as motion. :class:`HistorySmoothing` replaces every history sample j by the
value at j of a least-squares polynomial (degree 1 or 2) fitted to the valid samples
j - k + 1 .. j (k = ``window``): **causal** (sample j uses no later sample), exact for a track
that is a polynomial of that degree (a straight constant-velocity track stays unchanged with
degree 1), and what a simple tracker delivers. Applied in :func:`features.encode_scene` to every
vehicle of the scene, so the dataset / evaluation and the online predictor share it.

Noise reduction with i.i.d. N(0, sigma^2) positions and a full window of k samples (degree 1,
tau = sample index - mean index, S = sum tau^2 = k (k^2 - 1) / 12):

* velocity (the fitted slope): var = sigma^2 / (h^2 S), against 2 sigma^2 / h^2 for the
  backward difference: **variance reduced by k (k^2 - 1) / 6** (k = 3: 4, 5: 20, 7: 56);
* position at the window's end: var = sigma^2 (1 / k + tau_end^2 / S) = sigma^2 (4k - 2) /
  (k (k + 1)) (k = 3: 0.83, 5: 0.60, 7: 0.46 of the raw variance).

For any degree both follow from the weights e^T (X^T X)^-1 X^T of the fit
(:meth:`HistorySmoothing.variance_factors`). The price is lag under acceleration: with a
constant acceleration a, degree 1 is off by -a h^2 (k - 1)(k - 2) / 12 (behind the
acceleration; for a lateral 1 m/s^2: -0.7 cm with k = 3, -4 cm with k = 5); degree 2 has no
such bias and reduces the noise less.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.core.predict.errors import PredictError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class HistorySmoothing:
    """Causal local least-squares fit over the last ``window`` history samples (module
    docstring). ``window`` >= ``degree`` + 2 (a window of degree + 1 samples interpolates,
    i.e. smooths nothing); ``degree`` 1 (line) or 2 (quadratic)."""

    window: int = 5
    degree: int = 1

    def __post_init__(self) -> None:
        """Reject a degree other than 1 or 2 and a window too short to smooth."""
        if self.degree not in (1, 2):
            raise PredictError(f"history smoothing degree must be 1 or 2 (got {self.degree})")
        if self.window < self.degree + 2:
            raise PredictError(
                f"history smoothing window must be >= degree + 2 = {self.degree + 2} samples "
                f"(got {self.window}); use no smoothing instead of a shorter window"
            )

    def describe(self) -> str:
        """Short text, e.g. ``line over 5 samples``."""
        return f"{('line', 'quadratic')[self.degree - 1]} over {self.window} samples"

    def smooth(
        self, values: FloatArray, valid: NDArray[np.bool_], dt_s: float
    ) -> tuple[FloatArray, FloatArray]:
        """Smoothed ``values`` (V, T, D) [m] and their velocity (V, T, D) [m/s].

        ``valid`` (V, T): samples that exist (the others neither enter a fit nor are changed;
        their value is returned as given). ``dt_s`` [s] is the sample spacing h. A sample with
        fewer than degree + 2 valid samples in its window (the first samples of a history) is
        fitted with a line when it has 3 and otherwise kept as it is; its velocity is then
        the backward difference (0 without a valid predecessor).
        """
        values = np.asarray(values, np.float64)
        v_count, t_count, _ = values.shape
        out = values.copy()
        vel = np.zeros_like(values)
        if v_count == 0 or t_count == 0:
            return out, vel
        k = self.window
        # Window of sample j: j - k + 1 .. j (lag 0 .. k-1); padded before the first sample.
        lags = np.arange(k)
        idx = np.arange(t_count)[:, None] - lags[None, :]  # (T, k)
        inside = idx >= 0
        idx_c = np.clip(idx, 0, t_count - 1)
        w = valid[:, idx_c] & inside[None]  # (V, T, k)
        y = values[:, idx_c, :]  # (V, T, k, D)
        count = w.sum(axis=2)  # (V, T)
        tau = -lags.astype(np.float64)  # time of each window sample relative to j [samples]
        full = valid & (count >= self.degree + 2)
        whole = full & (count == k)  # every sample of the window: fixed weights (fast path)
        line = valid & ~full & (count >= 3)  # degree 2 with 3 samples: a line
        if np.any(whole):
            coef = np.einsum("ak,nkd->nad", _full_window_weights(k, self.degree), y[whole])
            out[whole] = coef[:, 0, :]
            vel[whole] = coef[:, 1, :] / dt_s
        for degree, usable in ((self.degree, full & ~whole), (1, line)):
            if not np.any(usable):
                continue
            x = np.stack([tau**p for p in range(degree + 1)], axis=1)  # (k, degree + 1)
            wf = w[usable].astype(np.float64)  # (N, k)
            normal = np.einsum("nk,ka,kb->nab", wf, x, x)
            rhs = np.einsum("nk,ka,nkd->nad", wf, x, y[usable])
            coef = np.linalg.solve(normal, rhs)  # (N, degree + 1, D)
            out[usable] = coef[:, 0, :]
            vel[usable] = coef[:, 1, :] / dt_s
        kept = valid & ~full & ~line
        kept[:, 0] = False
        kept[:, 1:] &= valid[:, :-1]
        vel[:, 1:][kept[:, 1:]] = ((values[:, 1:] - values[:, :-1]) / dt_s)[kept[:, 1:]]
        return out, vel

    def variance_factors(self) -> tuple[float, float]:
        """(position, velocity) variance of a full-window fit relative to the raw sample
        (sigma^2) and the raw backward difference (2 sigma^2 / h^2), for i.i.d. noise."""
        tau = -np.arange(self.window, dtype=np.float64)
        x = np.stack([tau**p for p in range(self.degree + 1)], axis=1)
        cov = np.linalg.inv(x.T @ x)  # coefficient covariance / sigma^2
        return float(cov[0, 0]), float(cov[1, 1]) / 2.0


@lru_cache(maxsize=16)
def _full_window_weights(window: int, degree: int) -> FloatArray:
    """(degree + 1, window) least-squares weights of the coefficients on the samples at
    tau = 0, -1, .., -(window - 1) (the pseudo-inverse of the design matrix)."""
    tau = -np.arange(window, dtype=np.float64)
    weights: FloatArray = np.linalg.pinv(np.stack([tau**p for p in range(degree + 1)], axis=1))
    return weights


#: The node's and the evaluation's default (docs/predict/README.md, "Noisy tracks").
DEFAULT_SMOOTHING: HistorySmoothing | None = None


def parse_smoothing(window: int, degree: int = 1) -> HistorySmoothing | None:
    """None for ``window`` 0 (off); otherwise :class:`HistorySmoothing` (which checks it)."""
    if window == 0:
        return None
    if window < 0:
        raise PredictError(f"history smoothing window must be >= 0 (got {window}; 0 = off)")
    return HistorySmoothing(window, degree)


#: Parameter value "use the smoothing the checkpoint records" (window -1, degree 0).
FROM_CHECKPOINT_WINDOW = -1
FROM_CHECKPOINT_DEGREE = 0


def resolve_smoothing(window: int, degree: int, trained: tuple[int, int] | None,
                      source: str) -> HistorySmoothing | None:
    """The history smoothing to run a checkpoint with (issue 18).

    ``window`` / ``degree``: the parameters (``history_smoothing_window`` /
    ``history_smoothing_degree``); -1 / 0 follow the checkpoint. ``trained``: the checkpoint's
    record (window, degree), window 0 = trained on raw histories; None = not recorded (older
    checkpoints: then -1 means off, and explicit values are taken as given, as measured in
    docs/predict/README.md). A recorded setting and an explicit parameter that differs from it
    raise :class:`PredictError` naming ``source`` (the checkpoint file) and the parameter.
    """
    if window < FROM_CHECKPOINT_WINDOW or degree < FROM_CHECKPOINT_DEGREE:
        raise PredictError(
            f"history_smoothing_window {window} / history_smoothing_degree {degree}: the window "
            "must be >= 0 (0 = off) or -1 (the checkpoint's), the degree 1, 2 or 0 (the "
            "checkpoint's)")
    if trained is None:
        w = 0 if window == FROM_CHECKPOINT_WINDOW else window
        return parse_smoothing(w, 1 if degree == FROM_CHECKPOINT_DEGREE else degree)
    t_window, t_degree = trained
    recorded = "none" if t_window == 0 else f"window {t_window}, degree {t_degree}"
    fix = ("set it to -1 (follow the checkpoint) or to the trained value, or use a checkpoint "
           "trained with the smoothing you want (`reach-risk predict train --smoothing-window`)")
    if window not in (FROM_CHECKPOINT_WINDOW, t_window):
        raise PredictError(
            f"parameter history_smoothing_window {window} contradicts {source}, which was "
            f"trained with history smoothing {recorded}: {fix}")
    effective = t_window
    if effective > 0 and degree not in (FROM_CHECKPOINT_DEGREE, t_degree):
        raise PredictError(
            f"parameter history_smoothing_degree {degree} contradicts {source}, which was "
            f"trained with history smoothing {recorded}: {fix}")
    return parse_smoothing(effective, t_degree if effective > 0 else 1)
