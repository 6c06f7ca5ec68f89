"""Metrics against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from reach_risk_ros.core.predict.config import PredictorConfig
from reach_risk_ros.core.predict.errors import PredictError
from reach_risk_ros.core.predict.models import PredictorOutput
from reach_risk_ros.offline.predict.metrics import evaluate_output, f1_scores, metric_key

CFG = PredictorConfig()


def test_horizon_steps() -> None:
    assert [CFG.horizon_step_count(h) for h in (1.0, 2.0, 3.0)] == [3, 5, 8]
    with pytest.raises(PredictError, match="needs 9 steps"):
        CFG.horizon_step_count(3.5)


def _output(mu: torch.Tensor, probs: list[float], b: int) -> PredictorOutput:
    k = CFG.horizon_steps
    log_m = torch.log(torch.tensor(probs)).view(1, 3, 1).expand(b, 3, k)
    return PredictorOutput(
        log_maneuver=log_m,
        mu_pos=mu,
        sigma_pos=torch.ones(b, 3, k, 2),
        rho_pos=torch.zeros(b, 3, k),
    )


def test_errors_use_the_most_probable_mode() -> None:
    b, k = 4, CFG.horizon_steps
    future = torch.zeros(b, k, 2)
    mu = torch.zeros(b, 3, k, 2)
    mu[:, 0, :, 0] = 3.0  # keep mode (weight 0.2) is off by 3 m
    mu[:, 1, :, 1] = torch.arange(1, k + 1, dtype=torch.float32)  # left mode: error k * 1 m
    out = _output(mu, [0.2, 0.7, 0.1], b)
    label = torch.tensor([1, 1, 0, 2])
    r = evaluate_output(out, future, label, CFG, predicts_maneuvers=True)
    assert r[metric_key("ade_m", 2.0, "overall")] == pytest.approx(3.0)  # mean of 1..5
    assert r[metric_key("fde_m", 2.0, "overall")] == pytest.approx(5.0)
    assert r[metric_key("rmse_m", 2.0, "overall")] == pytest.approx(math.sqrt(11.0))
    assert r[metric_key("fde_m", 3.0, "overall")] == pytest.approx(8.0)
    assert r[metric_key("ade_m", 1.0, "left")] == pytest.approx(2.0)
    # NLL: per step, mixture of three unit Gaussians
    step = 1
    dens = sum(
        w * math.exp(-0.5 * d2) / (2 * math.pi)
        for w, d2 in ((0.2, 9.0), (0.7, float(step**2)), (0.1, 0.0))
    )
    r1 = evaluate_output(out, future, label, CFG, predicts_maneuvers=True, horizons_s=(0.4,))
    assert r1[metric_key("nll", 0.4, "overall")] == pytest.approx(-math.log(dens), rel=1e-6)
    # predicted class LEFT everywhere: F1(left) = 2*2/(2*2+2+0), F1(keep) = F1(right) = 0
    assert r[metric_key("lc_f1_pct", 2.0, "left")] == pytest.approx(100 * 4 / 6)
    assert r[metric_key("lc_f1_pct", 2.0, "overall")] == pytest.approx(100 * 4 / 18)
    no_lc = evaluate_output(out, future, label, CFG, predicts_maneuvers=False)
    assert math.isnan(no_lc[metric_key("lc_f1_pct", 2.0, "overall")])


def test_f1_by_hand() -> None:
    predicted = np.array([0, 0, 1, 2, 2, 1])
    truth = np.array([0, 1, 1, 2, 0, 1])
    f1 = f1_scores(predicted, truth)
    assert f1[0] == pytest.approx(2 * 1 / (2 * 1 + 1 + 1))
    assert f1[1] == pytest.approx(2 * 2 / (2 * 2 + 0 + 1))
    assert f1[2] == pytest.approx(2 * 1 / (2 * 1 + 1 + 0))


def test_empty_group_is_nan() -> None:
    b, k = 2, CFG.horizon_steps
    out = _output(torch.zeros(b, 3, k, 2), [0.8, 0.1, 0.1], b)
    r = evaluate_output(
        out, torch.zeros(b, k, 2), torch.tensor([0, 0]), CFG, predicts_maneuvers=True
    )
    assert math.isnan(r[metric_key("ade_m", 2.0, "left")])
    assert r[metric_key("ade_m", 2.0, "keep")] == 0.0


def test_spread_summaries_match_hand_computed_paired_t_interval() -> None:
    from scipy.stats import t as student_t

    from reach_risk_ros.offline.predict.pipeline import format_spread_table, spread_summaries

    key = "ade_m_2s_overall"
    ref = [0.10, 0.12, 0.11]
    other = [0.13, 0.16, 0.12]  # differences 0.03, 0.04, 0.01
    noisy = [0.09, 0.14, 0.10]  # differences -0.01, 0.02, -0.01: interval contains 0
    per = {"A": [{key: v} for v in ref], "B": [{key: v} for v in other],
           "C": [{key: v} for v in noisy]}
    out = spread_summaries(per, "A")
    b = out["B"]["ade_m"]
    assert b.mean == pytest.approx(np.mean(other))
    assert b.sd == pytest.approx(np.std(other, ddof=1))
    d = np.array(other) - np.array(ref)
    assert b.diff_mean == pytest.approx(d.mean())
    half = student_t.ppf(0.975, 2) * d.std(ddof=1) / np.sqrt(3)
    assert b.diff_half_width_95 == pytest.approx(half)
    assert b.difference_resolved() == (abs(d.mean()) > half)
    assert not out["C"]["ade_m"].difference_resolved()
    assert out["A"]["ade_m"].diff_mean == 0.0
    assert not math.isfinite(out["B"]["nll"].mean)  # metric missing -> nan, shown as n/a
    table = format_spread_table(out, "A", [1, 2, 3])
    assert "| C | +0.000 ± 0.043 | n/a |" in table
    with pytest.raises(PredictError, match="reference"):
        spread_summaries(per, "Z")
