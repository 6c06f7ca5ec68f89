"""Fitting the post-hoc sigma calibration (offline; the model and its application are
:mod:`reach_risk_ros.core.predict.calibration`, whose docstring gives the mixture, the fit and
the measured coverage).

:func:`fit_calibration` fits per step a core/tail scale mixture by maximum likelihood of the
observed accelerations, then the NLL plus a penalty on the 1- and 2-sigma coverage misses.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.core.predict.calibration import NOMINAL_LEVELS, SigmaCalibration
from reach_risk_ros.core.predict.errors import PredictError
from reach_risk_ros.offline.predict.coverage import mixture_log_density, mixture_pit

FloatArray = NDArray[np.float64]
SMOOTH_WIDTH = 0.01  # logistic width of the smoothed coverage in the penalty [-]
DEFAULT_PENALTY = 100.0  # weight of the squared coverage misses against the NLL [nats]


def expand_params(params: FloatArray, weights: FloatArray, scales: FloatArray) -> FloatArray:
    """Numpy twin of :meth:`SigmaCalibration.apply` for one step's rows.

    ``params`` (N, M, 6); ``weights`` (C,); ``scales`` (C, 2); returns (N, C M, 6).
    """
    parts = []
    for c in range(weights.shape[0]):
        part = params.copy()
        part[:, :, 0] = params[:, :, 0] * weights[c]
        part[:, :, 3:5] = params[:, :, 3:5] * scales[c]
        parts.append(part)
    return np.concatenate(parts, axis=1)


def _unpack(theta: FloatArray) -> tuple[FloatArray, FloatArray]:
    """theta = (logit w_tail, log s_core_x, log s_core_y, log s_tail_x, log s_tail_y)."""
    tail = 1.0 / (1.0 + math.exp(-float(theta[0])))
    return np.array([1.0 - tail, tail]), np.exp(theta[1:5].reshape(2, 2))


def _nll(theta: FloatArray, params: FloatArray, observed: FloatArray) -> float:
    w, s = _unpack(theta)
    return -float(np.mean(mixture_log_density(expand_params(params, w, s), observed)))


def _coverage_penalty(theta: FloatArray, params: FloatArray, observed: FloatArray) -> float:
    from scipy.special import expit

    w, s = _unpack(theta)
    central = np.abs(2.0 * mixture_pit(expand_params(params, w, s), observed) - 1.0)
    return float(sum((float(np.mean(expit((level - central[:, axis]) / SMOOTH_WIDTH))) - level)
                     ** 2 for axis in (0, 1) for level in NOMINAL_LEVELS))


def fit_step(params: FloatArray, observed: FloatArray,
             penalty: float = DEFAULT_PENALTY) -> tuple[FloatArray, FloatArray]:
    """Weights (2,) and scales (2, 2) of one step (module docstring: ML, then penalised).

    ``params`` (N, M, 6) the model's rows of that step, ``observed`` (N, 2) [m/s^2].
    """
    from scipy.optimize import minimize

    if params.shape[0] < 100:
        raise PredictError(f"sigma calibration needs >= 100 observations per step "
                           f"(got {params.shape[0]})")
    start = np.array([-2.0, math.log(0.5), math.log(0.5), math.log(2.0), math.log(2.0)])
    options = {"maxiter": 3000, "xatol": 1e-4, "fatol": 1e-7}
    ml = minimize(_nll, start, args=(params, observed), method="Nelder-Mead", options=options)

    def objective(theta: FloatArray) -> float:
        return _nll(theta, params, observed) + penalty * _coverage_penalty(theta, params,
                                                                           observed)

    best = minimize(objective, ml.x, method="Nelder-Mead", options=options)
    w, s = _unpack(best.x)
    order = np.argsort(s.prod(axis=1))  # core (narrower) first
    return w[order], s[order]


def fit_calibration(params: FloatArray, observed: FloatArray, fitted_on: str, *,
                    penalty: float = DEFAULT_PENALTY, max_rows: int = 10000,
                    seed: int = 0, progress: Any = None) -> SigmaCalibration:
    """Fit every step. ``params`` (N, M, 6, K), ``observed`` (N, K, 2); at most ``max_rows``
    rows (a seeded subsample) per step; ``progress(j)`` is called after each step."""
    rows = params.shape[0]
    pick = (np.sort(np.random.default_rng(seed).choice(rows, max_rows, replace=False))
            if rows > max_rows else np.arange(rows))
    weights: list[tuple[float, ...]] = []
    scales: list[tuple[tuple[float, float], ...]] = []
    for j in range(params.shape[-1]):
        w, s = fit_step(params[pick, :, :, j], observed[pick, j], penalty)
        weights.append(tuple(float(v) for v in w))
        scales.append(tuple((float(p[0]), float(p[1])) for p in s))
        if progress is not None:
            progress(j)
    return SigmaCalibration(tuple(weights), tuple(scales), fitted_on)
