"""Propagation and likelihoods against analytic results, loops and scipy."""

from __future__ import annotations

import numpy as np
import torch
from scipy.stats import multivariate_normal

from reach_risk_ros.core.predict.gaussian import bivariate_nll, mixture_nll, propagate


def test_propagate_constant_acceleration_is_exact() -> None:
    dt, k = 0.4, 8
    accel = torch.tensor([[0.7, -0.3]], dtype=torch.float64).expand(k, 2)
    v0 = torch.tensor([25.0, 0.5], dtype=torch.float64)
    pos = propagate(accel, v0, dt)
    t = dt * torch.arange(1, k + 1, dtype=torch.float64)[:, None]
    torch.testing.assert_close(pos, v0 * t + 0.5 * accel * t**2, rtol=0, atol=1e-12)


def test_propagate_matches_the_paper_recursion() -> None:
    rng = np.random.default_rng(0)
    accel = rng.normal(size=(4, 3, 6, 2))
    v0 = rng.normal(size=(4, 3, 2)) * 10
    dt = 0.4
    out = propagate(torch.as_tensor(accel), torch.as_tensor(v0), dt).numpy()
    ref = np.zeros_like(accel)
    v, y = v0.copy(), np.zeros_like(v0)
    for k in range(accel.shape[-2]):
        v_next = v + accel[..., k, :] * dt  # eq. (propagate)
        y = y + (v_next + v) * dt / 2
        ref[..., k, :] = y
        v = v_next
    np.testing.assert_allclose(out, ref, atol=1e-12)


def test_bivariate_nll_matches_scipy() -> None:
    rng = np.random.default_rng(1)
    for _ in range(10):
        mu = rng.normal(size=2)
        sigma = rng.uniform(0.1, 3.0, 2)
        rho = rng.uniform(-0.95, 0.95)
        point = rng.normal(size=2) * 2
        cov = [
            [sigma[0] ** 2, rho * sigma[0] * sigma[1]],
            [rho * sigma[0] * sigma[1], sigma[1] ** 2],
        ]
        ref = -multivariate_normal(mu, cov).logpdf(point)
        got = bivariate_nll(
            torch.tensor(point),
            torch.tensor(mu),
            torch.tensor(sigma),
            torch.tensor(rho, dtype=torch.float64),
        )
        assert abs(float(got) - ref) < 1e-9 * max(1.0, abs(ref))


def test_mixture_nll_matches_weighted_sum_of_densities() -> None:
    rng = np.random.default_rng(2)
    b, m, k = 3, 3, 4
    point = rng.normal(size=(b, k, 2))
    mu = rng.normal(size=(b, m, k, 2))
    sigma = rng.uniform(0.3, 2.0, (b, m, k, 2))
    rho = rng.uniform(-0.8, 0.8, (b, m, k))
    w = rng.dirichlet(np.ones(m), size=(b, k)).transpose(0, 2, 1)  # (b, m, k)
    got = mixture_nll(*(torch.tensor(a) for a in (point, np.log(w), mu, sigma, rho))).numpy()
    for i in range(b):
        for j in range(k):
            dens = 0.0
            for mm in range(m):
                s = sigma[i, mm, j]
                r = rho[i, mm, j]
                cov = [[s[0] ** 2, r * s[0] * s[1]], [r * s[0] * s[1], s[1] ** 2]]
                dens += w[i, mm, j] * multivariate_normal(mu[i, mm, j], cov).pdf(point[i, j])
            assert abs(got[i, j] + np.log(dens)) < 1e-7 * max(1.0, abs(np.log(dens)))
