"""Bivariate normal CDF and cell integrals against an exact quadrature and scipy."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy import integrate
from scipy.stats import multivariate_normal, norm

from reach_risk_ros.core.sfrs.bvn import bvn_cdf, rectangle_probabilities


def _reference(h: float, k: float, r: float) -> float:
    """Phi(h)Phi(k) + 1/(2 pi) int_0^{asin r} exp(-(h^2+k^2-2hk sin t)/(2 cos^2 t)) dt."""

    def integrand(t: float) -> float:
        return math.exp(-(h * h + k * k - 2 * h * k * math.sin(t)) / (2 * math.cos(t) ** 2))

    value, _ = integrate.quad(integrand, 0.0, math.asin(r), epsabs=1e-15, epsrel=1e-13,
                              limit=200)
    return float(norm.cdf(h) * norm.cdf(k) + value / (2 * math.pi))


def test_matches_exact_quadrature_on_random_cases() -> None:
    rng = np.random.default_rng(7)
    n = 600
    h = rng.uniform(-6, 6, n)
    k = rng.uniform(-6, 6, n)
    r = np.concatenate(
        [
            rng.uniform(-0.92, 0.92, n // 2),
            rng.choice([-1, 1], n // 2) * rng.uniform(0.92, 0.99999, n // 2),
        ]
    )
    got = bvn_cdf(torch.tensor(h), torch.tensor(k), torch.tensor(r)).numpy()
    want = np.array([_reference(a, b, c) for a, b, c in zip(h, k, r, strict=True)])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13)


def test_matches_scipy_multivariate_normal() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        h, k = rng.uniform(-3, 3, 2)
        r = rng.uniform(-0.95, 0.95)
        cov = np.array([[1.0, r], [r, 1.0]])
        want = multivariate_normal(mean=[0, 0], cov=cov, abseps=1e-10, releps=1e-10).cdf([h, k])
        got = float(bvn_cdf(torch.tensor(h), torch.tensor(k), torch.tensor(r)))
        assert got == pytest.approx(want, abs=1e-7)


def test_limits_and_special_correlations() -> None:
    x = torch.tensor([-1.3, 0.0, 0.7, 2.1], dtype=torch.float64)
    phi = torch.special.ndtr(x)
    inf = torch.full_like(x, math.inf)
    torch.testing.assert_close(bvn_cdf(x, inf, torch.zeros_like(x)), phi, rtol=0, atol=1e-15)
    torch.testing.assert_close(bvn_cdf(inf, x, torch.full_like(x, 0.5)), phi, rtol=0, atol=1e-15)
    assert bool((bvn_cdf(-inf, x, torch.zeros_like(x)) == 0).all())
    # rho = 0: product; rho = 1: Phi(min); rho = -1: max(0, Phi(h) + Phi(k) - 1)
    y = torch.tensor([0.4, -0.2, 1.5, -2.0], dtype=torch.float64)
    torch.testing.assert_close(bvn_cdf(x, y, torch.zeros_like(x)), phi * torch.special.ndtr(y),
                               rtol=0, atol=1e-15)
    torch.testing.assert_close(bvn_cdf(x, y, torch.ones_like(x)),
                               torch.special.ndtr(torch.minimum(x, y)), rtol=0, atol=1e-15)
    torch.testing.assert_close(
        bvn_cdf(x, y, -torch.ones_like(x)),
        (phi + torch.special.ndtr(y) - 1).clamp(min=0), rtol=0, atol=1e-15,
    )


def _cells(mu_x: float, mu_y: float, sx: float, sy: float, rho: float) -> torch.Tensor:
    ex = torch.tensor([-math.inf, -0.5, 0.5, 1.5, math.inf], dtype=torch.float64)
    ey = torch.tensor([-math.inf, -0.25, 0.25, math.inf], dtype=torch.float64)
    f = torch.tensor
    return rectangle_probabilities(
        ex, ey, mu_x=f(mu_x, dtype=torch.float64), mu_y=f(mu_y, dtype=torch.float64),
        sigma_x=f(sx, dtype=torch.float64), sigma_y=f(sy, dtype=torch.float64),
        rho=f(rho, dtype=torch.float64),
    )


def test_rectangles_sum_to_one_and_match_integration() -> None:
    cells = _cells(0.3, -0.1, 0.7, 0.4, 0.6)
    assert float(cells.sum()) == pytest.approx(1.0, abs=1e-14)
    cov = np.array([[0.49, 0.6 * 0.7 * 0.4], [0.6 * 0.7 * 0.4, 0.16]])
    pdf = multivariate_normal(mean=[0.3, -0.1], cov=cov).pdf
    want, _ = integrate.dblquad(lambda y, x: pdf([x, y]), 0.5, 1.5, -0.25, 0.25, epsabs=1e-12)
    assert float(cells[2, 1]) == pytest.approx(want, abs=1e-10)


def test_zero_sigma_puts_all_mass_in_the_cell_of_the_mean() -> None:
    cells = _cells(1.0, 0.0, 0.0, 0.0, 0.3)
    expected = torch.zeros(4, 3, dtype=torch.float64)
    expected[2, 1] = 1.0
    torch.testing.assert_close(cells, expected, rtol=0, atol=0)
    # a mean on a boundary belongs to the upper cell [lo, hi)
    cells = _cells(0.5, 0.25, 0.0, 0.0, 0.0)
    assert float(cells[2, 2]) == 1.0
    # one degenerate axis: the other keeps its normal marginal
    cells = _cells(0.0, 0.0, 0.0, 0.5, 0.9)
    marg = torch.special.ndtr(torch.tensor([-0.5, 0.5], dtype=torch.float64))
    torch.testing.assert_close(cells[1], torch.stack([marg[0], marg[1] - marg[0], 1 - marg[1]]),
                               rtol=0, atol=1e-15)


def test_high_correlation_rectangles_match_integration() -> None:
    cells = _cells(0.2, 0.1, 0.9, 0.3, -0.97)  # |rho| >= 0.925: Genz's second branch
    assert float(cells.sum()) == pytest.approx(1.0, abs=1e-14)
    c = -0.97 * 0.9 * 0.3
    pdf = multivariate_normal(mean=[0.2, 0.1], cov=[[0.81, c], [c, 0.09]]).pdf
    want, _ = integrate.dblquad(lambda y, x: pdf([x, y]), -0.5, 0.5, -0.25, 0.25, epsabs=1e-12)
    assert float(cells[1, 1]) == pytest.approx(want, abs=1e-9)
