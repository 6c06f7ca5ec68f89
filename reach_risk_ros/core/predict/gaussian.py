"""Propagation of accelerations to positions and bivariate-normal likelihoods (torch).

* :func:`propagate` is eq. (propagate) of section 3.1: v^{k+1} = v^k + mu^{k+1} dt,
  y^{k+1} = y^k + (v^{k+1} + v^k) dt / 2 (exact for an acceleration constant over each step).
* Position spread of an acceleration model follows the paper: sigma~ = sigma dt^2 / 2 per step
  (only the current step's acceleration spread, no accumulation), the correlation rho unchanged
  (scaling both sigmas scales the covariance by (dt^2/2)^2, so the correlation stays rho; the
  paper's "correlation as rho dt^2/2" would not be a correlation).
* :func:`bivariate_nll` is -log f of eq. (PDF); :func:`mixture_nll` is eq. (nll-revised) per
  step, -log sum_m P(m) f_m(y).
"""

from __future__ import annotations

import math

import torch

LOG_2PI = math.log(2.0 * math.pi)


def propagate(accel: torch.Tensor, velocity: torch.Tensor, dt_s: float) -> torch.Tensor:
    """Positions (..., K, 2) [m] relative to the start from accelerations (..., K, 2) [m/s^2]
    applied over steps of ``dt_s`` and the initial velocity (..., 2) [m/s] (eq. propagate)."""
    v = velocity.unsqueeze(-2) + torch.cumsum(accel, dim=-2) * dt_s  # v^1..v^K
    v_prev = torch.cat([velocity.unsqueeze(-2), v[..., :-1, :]], dim=-2)
    return torch.cumsum((v + v_prev) * (0.5 * dt_s), dim=-2)


def propagated_sigma(sigma_accel: torch.Tensor, dt_s: float) -> torch.Tensor:
    """Position standard deviation sigma~ = sigma dt^2 / 2 [m] (section 3.1)."""
    return sigma_accel * (0.5 * dt_s * dt_s)


def bivariate_nll(
    point: torch.Tensor, mu: torch.Tensor, sigma: torch.Tensor, rho: torch.Tensor
) -> torch.Tensor:
    """-log of the bivariate normal density (eq. PDF) at ``point``.

    ``point``, ``mu``, ``sigma`` (..., 2); ``rho`` (...); returns (...) in nats.
    """
    z = (point - mu) / sigma
    one_m_r2 = (1.0 - rho * rho).clamp_min(1e-6)
    quad = (z[..., 0] ** 2 + z[..., 1] ** 2 - 2.0 * rho * z[..., 0] * z[..., 1]) / one_m_r2
    return (
        LOG_2PI
        + torch.log(sigma[..., 0])
        + torch.log(sigma[..., 1])
        + 0.5 * torch.log(one_m_r2)
        + 0.5 * quad
    )


def mixture_nll(
    point: torch.Tensor,
    log_weight: torch.Tensor,
    mu: torch.Tensor,
    sigma: torch.Tensor,
    rho: torch.Tensor,
) -> torch.Tensor:
    """-log sum_m w_m N(point; mu_m, sigma_m, rho_m) per step (eq. nll-revised).

    ``point`` (B, K, 2); ``log_weight`` (B, M, K) log maneuver probabilities; ``mu``,
    ``sigma`` (B, M, K, 2); ``rho`` (B, M, K). Returns (B, K).
    """
    per_mode = bivariate_nll(point.unsqueeze(1), mu, sigma, rho)  # (B, M, K)
    return -torch.logsumexp(log_weight - per_mode, dim=1)
