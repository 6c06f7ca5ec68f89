"""Post-hoc sigma calibration of an acceleration predictor (no paper counterpart).

Why. The T-LSTMa's stage 2 is trained on the NLL of positions whose spread is
sigma~ = sigma dt^2 / 2 of the current step only (the paper's section 3.1,
:mod:`reach_risk_ros.core.predict.gaussian`), so the acceleration sigma of step j absorbs the
position error accumulated over steps 0..j. Read as the distribution of that step's
acceleration, as the SFRS and the belief do, it is far too wide from step 1 on (the 1-sigma
interval covers 97-100 % of the observed accelerations), and at step 0 its errors are
heavy-tailed (lane-change onsets, leaders braking): on held-out traffic the share inside
|z| <= 1 is ~85 % but inside |z| <= 2 only ~90 %. No single factor on the sigmas calibrates
both levels (measured: 10 pp off at best for a_y), so a scale alone cannot do it.

What. Per step j the calibration replaces every maneuver mode N(mu, diag(s) Sigma diag(s))
by a two-component scale mixture with the same mean and correlation:

    p(a) = sum_m lambda_m^j sum_c w_jc N(a; mu_m^j, sigma_m^j * s_jc, rho_m^j),

w_j0 + w_j1 = 1 (a "core" and a "tail"), s_jc = (s_x, s_y) per-axis factors. The output table
therefore has 2 M modes per step, component-major (modes c M .. c M + M - 1 are the M
maneuvers with component c); the maneuver of mode i is ``i % M``. Steps beyond the fitted
ones use the last fitted step.

Fit (:func:`reach_risk_ros.offline.predict.calibration_fit.fit_step`, offline, on recordings
kept apart from training and testing):
maximum likelihood of the observed accelerations under the full mixture, then the same NLL
plus ``penalty`` x the squared misses of the 68.27 % and 95.45 % central-interval coverage of
each axis's PIT (smoothed with a logistic of width 0.01), started from the ML fit. Both are
Nelder-Mead from fixed starts on a seeded subsample, so a fit is deterministic. Measured: the
penalised fit costs ~0.05 nats of NLL against pure ML, whose 1-sigma intervals came out 4-9 pp
too wide; the shipped fit (6 recordings x 120 s) puts every step and axis within 4.4 pp of
nominal on 2 held-out recordings and within 8.5 pp on bags/highway_60s (one simulator seed;
docs/predict/README.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from reach_risk_ros.core.predict.errors import PredictError

FloatArray = NDArray[np.float64]
NOMINAL_LEVELS = (0.6827, 0.9545)  # central-interval probability of 1 and 2 sigma (1-D)
SCHEMES = ("fitted", "paper")  # predictor_node sigma_calibration values


@dataclass(frozen=True)
class SigmaCalibration:
    """Per-step scale-mixture calibration (module docstring).

    ``weights[j][c]``: w_jc (each step sums to 1); ``scales[j][c]``: (s_x, s_y) [-];
    ``fitted_on``: what data the fit used (recorded in the checkpoint).
    """

    weights: tuple[tuple[float, ...], ...]
    scales: tuple[tuple[tuple[float, float], ...], ...]
    fitted_on: str = ""

    def __post_init__(self) -> None:
        """Validate shapes, positivity and normalisation."""
        if not self.weights or len(self.weights) != len(self.scales):
            raise PredictError("sigma calibration: weights and scales need one entry per step")
        for w, s in zip(self.weights, self.scales, strict=True):
            if len(w) != len(s) or not w:
                raise PredictError("sigma calibration: one scale pair per component")
            if any(not math.isfinite(v) or v < 0.0 for v in w) or abs(sum(w) - 1.0) > 1e-9:
                raise PredictError(f"sigma calibration: weights {w} must be >= 0, sum 1")
            if any(not (math.isfinite(v) and v > 0.0) for pair in s for v in pair):
                raise PredictError(f"sigma calibration: scales {s} must be finite and > 0")

    @property
    def components(self) -> int:
        """Components per maneuver (all steps have the same count)."""
        return len(self.weights[0])

    def step_arrays(self, steps: int) -> tuple[FloatArray, FloatArray]:
        """(steps, C) weights and (steps, C, 2) scales; steps past the fit repeat the last."""
        idx = np.minimum(np.arange(steps), len(self.weights) - 1)
        w = np.asarray(self.weights, np.float64)[idx]
        s = np.asarray(self.scales, np.float64)[idx]
        return w, s

    def apply(self, table: torch.Tensor) -> torch.Tensor:
        """Calibrated table (B, C M, 6, K) from a model table (B, M, 6, K).

        Rows: probability, mu_ax, mu_ay, sigma_ax, sigma_ay, rho. Mode c M + m is maneuver m
        with component c: probability lambda_m w_jc, sigmas times s_jc, mean and rho as is.
        """
        steps = table.shape[-1]
        w_np, s_np = self.step_arrays(steps)
        w = torch.as_tensor(w_np.T, dtype=table.dtype, device=table.device)  # (C, K)
        s = torch.as_tensor(s_np.transpose(1, 2, 0), dtype=table.dtype,
                            device=table.device)  # (C, 2, K)
        parts = []
        for c in range(self.components):
            part = table.clone()
            part[:, :, 0] = table[:, :, 0] * w[c]
            part[:, :, 3:5] = table[:, :, 3:5] * s[c]
            parts.append(part)
        return torch.cat(parts, dim=1)

    def to_dict(self) -> dict[str, Any]:
        """Plain data for the checkpoint."""
        return {"weights": [list(w) for w in self.weights],
                "scales": [[list(p) for p in s] for s in self.scales],
                "fitted_on": self.fitted_on}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SigmaCalibration:
        """Inverse of :meth:`to_dict` (PredictError on malformed data)."""
        try:
            return cls(
                weights=tuple(tuple(float(v) for v in w) for w in data["weights"]),
                scales=tuple(tuple((float(p[0]), float(p[1])) for p in s)
                             for s in data["scales"]),
                fitted_on=str(data.get("fitted_on", "")),
            )
        except (KeyError, TypeError, IndexError, ValueError) as err:
            raise PredictError(f"malformed sigma calibration ({err})") from err


def resolve(scheme: str, calibration: SigmaCalibration | None,
            source: str) -> SigmaCalibration | None:
    """The calibration a node uses for ``scheme`` (``fitted`` or ``paper``); ``source`` names
    the checkpoint in the error when ``fitted`` is asked of one without a calibration."""
    if scheme not in SCHEMES:
        raise PredictError(f"sigma_calibration {scheme!r}: choose one of {list(SCHEMES)}")
    if scheme == "paper":
        return None
    if calibration is None:
        raise PredictError(
            f"{source} has no sigma calibration; add one with `reach-risk predict calibrate "
            f"--models-dir DIR` (docs/predict/README.md) or set sigma_calibration to 'paper'")
    return calibration


def describe(calibration: SigmaCalibration | None) -> Sequence[str]:
    """One line per step for logs and reports ('paper' rule when None)."""
    if calibration is None:
        return ("paper rule: sigmas as the model outputs them",)
    return tuple(
        f"step {j}: " + ", ".join(f"w {w:.3f} x ({s[0]:.3f}, {s[1]:.3f})"
                                  for w, s in zip(ws, ss, strict=True))
        for j, (ws, ss) in enumerate(zip(calibration.weights, calibration.scales, strict=True)))
