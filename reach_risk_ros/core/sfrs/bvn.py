"""Bivariate normal CDF and rectangle probabilities, vectorised in torch (float64).

Genz's (2004) refinement of the Drezner and Wesolowsky (1990) method: Gauss-Legendre
quadrature of the Plackett/Sheppard integral over asin(rho) for |rho| < 0.925, and an
asymptotic expansion plus quadrature in sqrt(1 - rho^2) for |rho| >= 0.925. Absolute error
below 1e-14 on the tested cases (``test/core/sfrs/test_bvn.py`` compares with an adaptive
quadrature of the exact integral). No sampling anywhere.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import torch

_TWO_PI = 2.0 * math.pi
_CLAMP = 40.0


@lru_cache(maxsize=16)
def _legendre(
    points: int, dtype: torch.dtype = torch.float64, device: str = "cpu"
) -> tuple[torch.Tensor, torch.Tensor]:
    """Gauss-Legendre nodes and weights on [-1, 1] as tensors (cached per dtype/device)."""
    nodes, weights = np.polynomial.legendre.leggauss(points)
    return (
        torch.tensor(nodes, dtype=dtype, device=device),
        torch.tensor(weights, dtype=dtype, device=device),
    )


def normal_cdf(x: torch.Tensor) -> torch.Tensor:
    """Standard normal CDF Phi(x), elementwise."""
    out: torch.Tensor = torch.special.ndtr(x)
    return out


def _upper_orthant_low(h: torch.Tensor, k: torch.Tensor, r: torch.Tensor) -> torch.Tensor:
    """Genz's |r| < 0.925 branch: Gauss-Legendre over theta in [0, asin r].

    6, 12 or 20 nodes for max |r| below 0.3, 0.75 or 0.925 (Genz's choice).
    """
    r_max = float(r.abs().max()) if r.numel() else 0.0
    node_t, weight_t = _legendre(
        6 if r_max < 0.3 else 12 if r_max < 0.75 else 20, h.dtype, str(h.device)
    )
    hk = (h * k).unsqueeze(-1)
    hs = ((h * h + k * k) / 2.0).unsqueeze(-1)
    asr = torch.asin(r)
    sn = torch.sin(asr.unsqueeze(-1) * (node_t + 1.0) / 2.0)
    integral = torch.exp((sn * hk - hs) / (1.0 - sn * sn)) @ weight_t
    return integral * asr / (2.0 * _TWO_PI) + normal_cdf(-h) * normal_cdf(-k)


def _upper_orthant(h: torch.Tensor, k: torch.Tensor, r: torch.Tensor) -> torch.Tensor:
    """P(X > h, Y > k) for a standard bivariate normal with correlation r; finite h, k.

    All inputs broadcast to one shape; |r| <= 1.
    """
    h, k, r = torch.broadcast_tensors(h, k, r)  # type: ignore[no-untyped-call]
    low = r.abs() < 0.925
    if bool(low.all()):
        return _upper_orthant_low(h, k, r)
    out = torch.empty_like(h)
    if bool(low.any()):
        out[low] = _upper_orthant_low(h[low], k[low], r[low])
    high = ~low
    out[high] = _upper_orthant_high(h[high], k[high], r[high])
    return out


def _upper_orthant_high(h: torch.Tensor, k: torch.Tensor, r: torch.Tensor) -> torch.Tensor:
    """Genz's |r| >= 0.925 branch of the upper-orthant probability."""
    negative = r < 0
    k = torch.where(negative, -k, k)
    hk = h * k
    bvn = torch.zeros_like(h)
    inner = r.abs() < 1.0
    if bool(inner.any()):
        hi, ki, hki, ri = h[inner], k[inner], hk[inner], r[inner]
        a_s = (1.0 - ri) * (1.0 + ri)
        a = torch.sqrt(a_s)
        bs = (hi - ki) ** 2
        c = (4.0 - hki) / 8.0
        d = (12.0 - hki) / 16.0
        val = (
            a
            * torch.exp(-(bs / a_s + hki) / 2.0)
            * (1.0 - c * (bs - a_s) * (1.0 - d * bs / 5.0) / 3.0 + c * d * a_s * a_s / 5.0)
        )
        b = torch.sqrt(bs)
        tail = (
            torch.exp(-hki / 2.0)
            * math.sqrt(_TWO_PI)
            * normal_cdf(-b / a)
            * b
            * (1.0 - c * bs * (1.0 - d * bs / 5.0) / 3.0)
        )
        val = val - torch.where(hki > -160.0, tail, torch.zeros_like(tail))
        half = (a / 2.0).unsqueeze(-1)
        node_t, weight_t = _legendre(20, h.dtype, str(h.device))
        xs = (half * (node_t + 1.0)) ** 2
        rs = torch.sqrt(1.0 - xs)
        bs_, hk_, c_, d_ = (v.unsqueeze(-1) for v in (bs, hki, c, d))
        terms = torch.exp(-bs_ / (2.0 * xs) - hk_ / (1.0 + rs)) / rs - torch.exp(
            -(bs_ / xs + hk_) / 2.0
        ) * (1.0 + c_ * xs * (1.0 + d_ * xs))
        val = val + half.squeeze(-1) * (terms @ weight_t)
        bvn[inner] = -val / _TWO_PI
    positive_part = bvn + normal_cdf(-torch.maximum(h, k))
    neg = -bvn
    extra = torch.where(
        h < 0,
        normal_cdf(k) - normal_cdf(h),
        normal_cdf(-h) - normal_cdf(-k),
    )
    neg = neg + torch.where(k > h, extra, torch.zeros_like(extra))
    return torch.where(negative, neg, positive_part).clamp(min=0.0)


def bvn_cdf(h: torch.Tensor, k: torch.Tensor, rho: torch.Tensor) -> torch.Tensor:
    """Phi_2(h, k; rho) = P(X <= h, Y <= k), standard bivariate normal with correlation rho.

    ``h``, ``k`` may be +-inf; shapes broadcast; float64. |rho| <= 1 is the caller's duty.
    """
    h, k, rho = (
        t.contiguous() for t in torch.broadcast_tensors(h, k, rho)  # type: ignore[no-untyped-call]
    )
    finite = torch.isfinite(h) & torch.isfinite(k)
    if bool(finite.all()):
        return _upper_orthant(-h, -k, rho).clamp(0.0, 1.0)
    zero = torch.zeros_like(h)
    hf = torch.where(finite, h, zero)
    kf = torch.where(finite, k, zero)
    inner = _upper_orthant(-hf, -kf, rho)
    # infinite arguments: Phi_2(-inf, .) = 0, Phi_2(+inf, k) = Phi(k), Phi_2(h, +inf) = Phi(h)
    edge = torch.where(
        (h == -math.inf) | (k == -math.inf),
        zero,
        torch.where(
            h == math.inf,
            normal_cdf(torch.where(k == math.inf, torch.full_like(k, 40.0), k)),
            normal_cdf(torch.where(h == math.inf, torch.full_like(h, 40.0), h)),
        ),
    )
    return torch.where(finite, inner.clamp(0.0, 1.0), edge)


def _grid_cdf_low(hx: torch.Tensor, hy: torch.Tensor, r: torch.Tensor) -> torch.Tensor:
    """Phi_2(hx_i, hy_j; r) on the outer grid, finite arguments, max |r| < 0.925.

    ``hx``: [B, Ex], ``hy``: [B, Ey], ``r``: [B]; returns [B, Ex, Ey]. The same quadrature as
    ``_upper_orthant_low`` with the r-only factors computed once per distribution.
    """
    r_max = float(r.abs().max()) if r.numel() else 0.0
    node_t, weight_t = _legendre(
        6 if r_max < 0.3 else 12 if r_max < 0.75 else 20, hx.dtype, str(hx.device)
    )
    asr = torch.asin(r)  # [B]
    sn = torch.sin(asr[:, None] * (node_t + 1.0) / 2.0)  # [B, n]
    inv = 1.0 / (1.0 - sn * sn)
    hk = hx[:, :, None] * hy[:, None, :]  # [B, Ex, Ey]
    hs = (hx[:, :, None] ** 2 + hy[:, None, :] ** 2) / 2.0
    arg = (sn[:, None, None, :] * hk[..., None] - hs[..., None]) * inv[:, None, None, :]
    integral = torch.exp(arg) @ weight_t  # [B, Ex, Ey]
    product = normal_cdf(hx)[:, :, None] * normal_cdf(hy)[:, None, :]
    return (integral * (asr / (2.0 * _TWO_PI))[:, None, None] + product).clamp(0.0, 1.0)


def standardized_edges(
    edges: torch.Tensor, mean: torch.Tensor, sigma: torch.Tensor
) -> torch.Tensor:
    """(edges - mean) / sigma with the sigma = 0 limit: +inf above the mean, -inf at or below.

    Finite values are clamped to +-40 (Phi(-40) underflows to 0 in float64, so the clamp is
    exact) to keep a tiny positive sigma from producing overflowing exponents.

    ``edges``: [E]; ``mean``, ``sigma``: [...]; returns [..., E]. With sigma = 0 the whole mass
    sits in the cell [lo, hi) that contains the mean.
    """
    diff = edges - mean.unsqueeze(-1)
    s = sigma.unsqueeze(-1)
    safe = torch.where(s > 0, s, torch.ones_like(s))
    limit = torch.where(diff > 0, math.inf, -math.inf).to(diff.dtype)
    scaled = (diff / safe).clamp(-_CLAMP, _CLAMP)
    return torch.where(torch.isfinite(diff), torch.where(s > 0, scaled, limit), diff)


def rectangle_probabilities(
    edges_x: torch.Tensor,
    edges_y: torch.Tensor,
    *,
    mu_x: torch.Tensor,
    mu_y: torch.Tensor,
    sigma_x: torch.Tensor,
    sigma_y: torch.Tensor,
    rho: torch.Tensor,
) -> torch.Tensor:
    """Exact probabilities of the cells [ex_i, ex_i+1) x [ey_j, ey_j+1) (eq. u-assist integral).

    ``edges_x``: [Ex] ascending (may start at -inf and end at +inf), ``edges_y``: [Ey];
    the distribution parameters have one shape [...]; returns [..., Ex - 1, Ey - 1], >= 0.
    """
    hx = standardized_edges(edges_x, mu_x, sigma_x)  # [..., Ex]
    hy = standardized_edges(edges_y, mu_y, sigma_y)  # [..., Ey]
    degenerate = (sigma_x <= 0) | (sigma_y <= 0)
    r = torch.where(degenerate, torch.zeros_like(rho), rho)
    open_ends = bool(
        edges_x[0] == -math.inf
        and edges_x[-1] == math.inf
        and edges_y[0] == -math.inf
        and edges_y[-1] == math.inf
    )
    if open_ends and edges_x.numel() > 2 and edges_y.numel() > 2:
        # Phi_2 at -inf is 0, at +inf the marginal Phi: only the interior needs the 2D CDF
        hx_in, hy_in = hx[..., 1:-1], hy[..., 1:-1]
        batch = r.shape
        if (
            bool(torch.isfinite(hx_in).all() and torch.isfinite(hy_in).all())
            and r.numel() > 0
            and float(r.abs().max()) < 0.925
        ):
            inner = _grid_cdf_low(
                hx_in.reshape(-1, hx_in.shape[-1]), hy_in.reshape(-1, hy_in.shape[-1]),
                r.reshape(-1),
            ).reshape(*batch, hx_in.shape[-1], hy_in.shape[-1])
        else:
            inner = bvn_cdf(hx_in[..., :, None], hy_in[..., None, :], r[..., None, None])
        marg_x = normal_cdf(hx[..., 1:-1])
        marg_y = normal_cdf(hy[..., 1:-1])
        ones = torch.ones_like(marg_x[..., :1])
        top = torch.cat((inner, marg_x.unsqueeze(-1)), dim=-1)  # [..., Ex-2, Ey-1]
        last = torch.cat((marg_y, ones), dim=-1).unsqueeze(-2)  # [..., 1, Ey-1]
        body = torch.cat((top, last), dim=-2)  # [..., Ex-1, Ey-1]
        cdf = torch.nn.functional.pad(body, (1, 0, 1, 0))
    else:
        cdf = bvn_cdf(hx.unsqueeze(-1), hy.unsqueeze(-2), r[..., None, None])  # [..., Ex, Ey]
    cells = cdf[..., 1:, 1:] - cdf[..., :-1, 1:] - cdf[..., 1:, :-1] + cdf[..., :-1, :-1]
    return cells.clamp(min=0.0)
