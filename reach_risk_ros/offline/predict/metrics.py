"""Evaluation metrics of the paper's Tables 2 and 3: RMSE, ADE, FDE, NLL, LC-F1.

For a horizon H the model steps 1..n with n = ceil(H / 0.4 s) are used (1 s -> 3 steps ending
at 1.2 s, 2 s -> 5 steps ending at 2.0 s, 3 s -> 8 steps ending at 3.2 s; the model's 0.4 s steps,
aligned with the SFRS, do not fall on 1 s and 3 s). Per sample the point prediction is the mean
trajectory of the most probable maneuver (the maneuver probabilities averaged over steps
1..n), as in Deo & Trivedi (2018). With e_k the displacement error [m] at step k:

* ADE = mean over samples and steps of e_k; FDE = mean over samples of e_n;
* RMSE = sqrt(mean over samples and steps of e_k^2);
* NLL = mean over samples and steps of -log sum_m P(m) N(y_k; mu_mk, Sigma_mk) [nats]
  (eq. nll-revised per step, positions in metres);
* LC-F1 [%]: F1 score of the predicted maneuver (the argmax above) against the label,
  one-vs-rest per maneuver; the "overall" value is the mean of the three (macro F1).

Per-maneuver rows restrict the samples to that true maneuver (LC-F1 there is that class's F1).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from reach_risk_ros.core.predict.config import PredictorConfig
from reach_risk_ros.core.predict.gaussian import mixture_nll
from reach_risk_ros.core.predict.models import PredictorOutput
from reach_risk_ros.core.types import Maneuver

HORIZONS_S = (1.0, 2.0, 3.0)
GROUPS = ("overall", "keep", "left", "right")
METRICS = ("rmse_m", "ade_m", "fde_m", "nll", "lc_f1_pct")


def metric_key(metric: str, horizon_s: float, group: str) -> str:
    """JSON key of one number, e.g. ``ade_m_2s_overall``."""
    return f"{metric}_{horizon_s:g}s_{group}"


def f1_scores(predicted: np.ndarray, truth: np.ndarray) -> dict[int, float]:
    """One-vs-rest F1 [0..1] per maneuver value; NaN where the class never occurs at all."""
    out: dict[int, float] = {}
    for m in Maneuver:
        tp = float(np.sum((predicted == m.value) & (truth == m.value)))
        fp = float(np.sum((predicted == m.value) & (truth != m.value)))
        fn = float(np.sum((predicted != m.value) & (truth == m.value)))
        out[m.value] = math.nan if tp + fp + fn == 0 else 2.0 * tp / (2.0 * tp + fp + fn)
    return out


def evaluate_output(
    output: PredictorOutput,
    future: torch.Tensor,
    label: torch.Tensor,
    config: PredictorConfig,
    *,
    predicts_maneuvers: bool,
    horizons_s: tuple[float, ...] = HORIZONS_S,
) -> dict[str, float]:
    """Every metric for every horizon and group (keys from :func:`metric_key`).

    ``future`` (B, K, 2) true positions [m] relative to the current one; ``label`` (B,).
    Groups without samples give NaN; LC-F1 is NaN for models that predict no maneuver.
    """
    result: dict[str, float] = {}
    labels = label.cpu().numpy()
    b_idx = torch.arange(future.shape[0])
    for horizon in horizons_s:
        n = config.horizon_step_count(horizon)
        mean_p = torch.exp(output.log_maneuver[:, :, :n]).mean(dim=-1)  # (B, M)
        best = torch.argmax(mean_p, dim=1)
        point = output.mu_pos[b_idx, best, :n, :]  # (B, n, 2)
        err = torch.linalg.norm(point - future[:, :n, :], dim=-1)  # (B, n)
        nll = mixture_nll(
            future[:, :n, :],
            output.log_maneuver[:, :, :n],
            output.mu_pos[:, :, :n, :],
            output.sigma_pos[:, :, :n, :],
            output.rho_pos[:, :, :n],
        )
        predicted = best.cpu().numpy()
        f1 = f1_scores(predicted, labels)
        for group in GROUPS:
            if group == "overall":
                mask = np.ones(labels.shape[0], bool)
                group_f1 = float(np.nanmean(list(f1.values()))) if labels.size else math.nan
            else:
                value = Maneuver[group.upper()].value
                mask = labels == value
                group_f1 = f1[value]
            rows = torch.as_tensor(mask)
            if not bool(rows.any()):
                values = dict.fromkeys(METRICS, math.nan)
            else:
                e = err[rows]
                values = {
                    "rmse_m": float(torch.sqrt((e**2).mean())),
                    "ade_m": float(e.mean()),
                    "fde_m": float(e[:, -1].mean()),
                    "nll": float(nll[rows].mean()),
                    "lc_f1_pct": 100.0 * group_f1 if predicts_maneuvers else math.nan,
                }
            for metric, v in values.items():
                result[metric_key(metric, horizon, group)] = v
    return result
