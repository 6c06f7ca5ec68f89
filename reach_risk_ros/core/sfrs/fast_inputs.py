"""Compiled CPU fast path of the psrs input probabilities (numba), same arithmetic as bvn.py.

Why: ``mode_cell_probabilities`` + ``mixture_input_probabilities`` evaluate the exact cell
integrals of 5 steps x 3 maneuvers x 5 betas bivariate normals over the 9 x 7 input cells in
some 40 torch operations on tensors of a few thousand elements, where the per-operation
overhead dominates (about 1 ms per vehicle). ``mixture_tables`` does the same in one compiled
loop: per distribution the standardised interior edges, Phi_2 on the interior edge grid
(Genz's |rho| < 0.925 quadrature or his |rho| >= 0.925 expansion, as ``bvn._grid_cdf_low``
and ``bvn._upper_orthant_high``), the marginals on the open outer edges, the cell differences
and the mixture sum of eq. u-betas-assist, plus the mixture means.

Same results as the torch reference (``rectangle_probabilities`` on open-ended edges) up to
floating-point rounding (tests: ``test/core/sfrs/test_fast_inputs.py``, agreement to 1e-14;
observed at most 8e-16 on 3000 random predictions). Same conventions: degenerate modes (a
sigma of 0) take rho = 0 and put their mass on the cell [lo, hi) containing the mean,
standardised edges are clamped to +-40. Two deliberate differences, both far below 1e-14:
the Gauss-Legendre rule (6, 12 or 20 nodes) is Genz's choice per distribution from its own
|rho| (the vectorised reference takes the largest |rho| of the batch; the rules agree to
2e-16 on Phi_2), and the quadrature is skipped where every exponent is below -40 (the
integral term is then below 1e-18).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

_TWO_PI = 2.0 * math.pi
_SQRT_TWO_PI = math.sqrt(_TWO_PI)
_SQRT1_2 = math.sqrt(0.5)
_CLAMP = 40.0
_LOW_LIMIT = 0.925
_NEGLIGIBLE = 40.0  # exp(-40) = 4.2e-18


def _legendre_table() -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gauss-Legendre nodes and weights for 6, 12 and 20 points, rows 0, 1, 2 (zero padded)."""
    nodes = np.zeros((3, 20))
    weights = np.zeros((3, 20))
    for row, points in enumerate((6, 12, 20)):
        x, w = np.polynomial.legendre.leggauss(points)
        nodes[row, :points] = x
        weights[row, :points] = w
    return nodes, weights


LEGENDRE_NODES, LEGENDRE_WEIGHTS = _legendre_table()


@njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
def _ndtr(x: float) -> float:
    """Standard normal CDF, the formula of torch.special.ndtr on the CPU (to 1 ulp)."""
    return (1.0 + math.erf(x * _SQRT1_2)) * 0.5


@njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
def _standardized(edge: float, mean: float, sigma: float) -> float:
    """``bvn.standardized_edges`` for one finite edge: clamped (edge - mean) / sigma, or the
    sigma = 0 limit (+inf above the mean, -inf at or below)."""
    diff = edge - mean
    if sigma > 0.0:
        return min(max(diff / sigma, -_CLAMP), _CLAMP)
    return math.inf if diff > 0.0 else -math.inf


@njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
def _orthant_high(h: float, k: float, r: float) -> float:
    """``bvn._upper_orthant_high`` for one finite (h, k), |r| >= 0.925: P(X > h, Y > k)."""
    negative = r < 0.0
    if negative:
        k = -k
    hk = h * k
    bvn = 0.0
    if abs(r) < 1.0:
        a_s = (1.0 - r) * (1.0 + r)
        a = math.sqrt(a_s)
        bs = (h - k) * (h - k)
        c = (4.0 - hk) / 8.0
        d = (12.0 - hk) / 16.0
        val = (
            a
            * math.exp(-(bs / a_s + hk) / 2.0)
            * (1.0 - c * (bs - a_s) * (1.0 - d * bs / 5.0) / 3.0 + c * d * a_s * a_s / 5.0)
        )
        if hk > -160.0:
            b = math.sqrt(bs)
            val = val - (
                math.exp(-hk / 2.0)
                * _SQRT_TWO_PI
                * _ndtr(-b / a)
                * b
                * (1.0 - c * bs * (1.0 - d * bs / 5.0) / 3.0)
            )
        half = a / 2.0
        total = 0.0
        for q in range(20):
            xh = half * (LEGENDRE_NODES[2, q] + 1.0)
            xs = xh * xh
            rs = math.sqrt(1.0 - xs)
            term = math.exp(-bs / (2.0 * xs) - hk / (1.0 + rs)) / rs - math.exp(
                -(bs / xs + hk) / 2.0
            ) * (1.0 + c * xs * (1.0 + d * xs))
            total += term * LEGENDRE_WEIGHTS[2, q]
        val = val + half * total
        bvn = -val / _TWO_PI
    if not negative:
        out = bvn + _ndtr(-max(h, k))
    else:
        out = -bvn
        if k > h:
            out += _ndtr(k) - _ndtr(h) if h < 0.0 else _ndtr(-h) - _ndtr(-k)
    return max(out, 0.0)


@njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
def _edge_cdf(hx: float, hy: float) -> float:
    """Phi_2(hx, hy; r) where hx or hy is infinite (``bvn.bvn_cdf``'s edge values)."""
    if hx == -math.inf or hy == -math.inf:
        return 0.0
    if hx == math.inf:
        return _ndtr(_CLAMP if hy == math.inf else hy)
    return _ndtr(hx)


@njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
def _grid_cdf(  # noqa: PLR0917 (numba kernels take positional arrays)
    hx: NDArray[np.float64],
    hy: NDArray[np.float64],
    phx: NDArray[np.float64],
    phy: NDArray[np.float64],
    r: float,
    row: int,
    cdf: NDArray[np.float64],
    sn: NDArray[np.float64],
    inv: NDArray[np.float64],
) -> None:
    """Phi_2 on the padded edge grid into ``cdf`` [Ex, Ey] (0 on the -inf edges, the marginals
    on the +inf edges); ``hx``, ``hy``: interior standardised edges, ``phx``, ``phy``: their
    Phi; ``row``: the Legendre rule of the |r| < 0.925 branch (0, 1, 2 = 6, 12, 20 nodes);
    ``sn``, ``inv`` [20]: scratch."""
    nx = hx.shape[0]
    ny = hy.shape[0]
    for i in range(nx + 2):
        cdf[i, 0] = 0.0
    for j in range(ny + 2):
        cdf[0, j] = 0.0
    for i in range(nx):
        cdf[i + 1, ny + 1] = phx[i]
    for j in range(ny):
        cdf[nx + 1, j + 1] = phy[j]
    cdf[nx + 1, ny + 1] = 1.0
    low = abs(r) < _LOW_LIMIT
    points = 6 if row == 0 else 12 if row == 1 else 20
    asr = math.asin(r)
    factor = asr / (2.0 * _TWO_PI)
    if low:
        for q in range(points):
            sn[q] = math.sin(asr * (LEGENDRE_NODES[row, q] + 1.0) / 2.0)
            inv[q] = 1.0 / (1.0 - sn[q] * sn[q])
    for i in range(nx):
        x = hx[i]
        for j in range(ny):
            y = hy[j]
            if not (math.isfinite(x) and math.isfinite(y)):
                value = _edge_cdf(x, y)
            elif low:
                hk = x * y
                hs = (x * x + y * y) / 2.0
                integral = 0.0
                # every exponent is <= -(1 - |r|) hs; beyond _NEGLIGIBLE the term is < 1e-18
                if (1.0 - abs(r)) * hs <= _NEGLIGIBLE:
                    for q in range(points):
                        integral += (
                            math.exp((sn[q] * hk - hs) * inv[q]) * LEGENDRE_WEIGHTS[row, q]
                        )
                value = min(max(integral * factor + phx[i] * phy[j], 0.0), 1.0)
            else:
                value = min(max(_orthant_high(-x, -y, r), 0.0), 1.0)
            cdf[i + 1, j + 1] = value


@njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
def component_cdf(  # noqa: PLR0917 (numba kernels take positional arrays)
    mux: float,
    muy: float,
    sx: float,
    sy: float,
    r: float,
    edges_x: NDArray[np.float64],
    edges_y: NDArray[np.float64],
    hx: NDArray[np.float64],
    hy: NDArray[np.float64],
    phx: NDArray[np.float64],
    phy: NDArray[np.float64],
    cdf: NDArray[np.float64],
    sn: NDArray[np.float64],
    inv: NDArray[np.float64],
) -> None:
    """One bivariate normal (means, sigmas, correlation r) on the finite edges: its
    standardised edges ``hx``, ``hy``, their Phi ``phx``, ``phy`` and Phi_2 on the padded edge
    grid ``cdf`` [Ex + 2, Ey + 2] (``_grid_cdf``; Genz's Legendre rule chosen from |r|)."""
    row = 0 if abs(r) < 0.3 else 1 if abs(r) < 0.75 else 2  # Genz's rule
    for i in range(edges_x.shape[0]):
        hx[i] = _standardized(edges_x[i], mux, sx)
        phx[i] = _ndtr(hx[i])
    for j in range(edges_y.shape[0]):
        hy[j] = _standardized(edges_y[j], muy, sy)
        phy[j] = _ndtr(hy[j])
    _grid_cdf(hx, hy, phx, phy, r, row, cdf, sn, inv)


@njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
def mixture_tables(  # noqa: PLR0917 (numba kernels take positional arrays)
    params: NDArray[np.float64],
    betas: NDArray[np.float64],
    belief: NDArray[np.float64],
    inner_x: NDArray[np.float64],
    inner_y: NDArray[np.float64],
    ptilde: NDArray[np.float64],
    mean_ax: NDArray[np.float64],
    mean_ay: NDArray[np.float64],
) -> None:
    """Eq. u-betas-assist on open-ended input cells, written into the outputs.

    ``params``: [6, modes, steps] (``inputs.prediction_tensor``); ``betas``, ``belief``:
    [nbeta]; ``inner_x`` [Ex - 2], ``inner_y`` [Ey - 2]: the finite input cell edges (the
    outermost cells are unbounded); outputs ``ptilde`` [steps, (Ex - 1) * (Ey - 1)] (cell u =
    ix * (Ey - 1) + iy), ``mean_ax``, ``mean_ay`` [steps] (``inputs.mixture_mean``).
    """
    modes = params.shape[1]
    steps = params.shape[2]
    nbeta = betas.shape[0]
    nx = inner_x.shape[0]
    ny = inner_y.shape[0]
    nay = ny + 1
    hx = np.empty(nx)
    hy = np.empty(ny)
    phx = np.empty(nx)
    phy = np.empty(ny)
    cdf = np.empty((nx + 2, ny + 2))
    sn = np.empty(20)
    inv = np.empty(20)
    for s in range(steps):
        for u in range(ptilde.shape[1]):
            ptilde[s, u] = 0.0
        mean_ax[s] = 0.0
        mean_ay[s] = 0.0
        for m in range(modes):
            lam = params[0, m, s]
            mean_ax[s] += lam * params[1, m, s]
            mean_ay[s] += lam * params[2, m, s]
            for b in range(nbeta):
                sx = params[3, m, s] * betas[b]
                sy = params[4, m, s] * betas[b]
                r = 0.0 if sx <= 0.0 or sy <= 0.0 else params[5, m, s]
                component_cdf(params[1, m, s], params[2, m, s], sx, sy, r, inner_x, inner_y,
                              hx, hy, phx, phy, cdf, sn, inv)
                weight = lam * belief[b]
                for i in range(nx + 1):
                    for j in range(nay):
                        cell = cdf[i + 1, j + 1] - cdf[i, j + 1] - cdf[i + 1, j] + cdf[i, j]
                        ptilde[s, i * nay + j] += weight * max(cell, 0.0)


def warm_up() -> NDArray[np.float64]:
    """Compile (or load numba's on-disk cache of) ``mixture_tables`` now, not on the first
    prediction: about 2 s the first time on a machine, under 0.5 s from the cache. Returns
    the ptilde [1, 6] of the two maneuvers it used (rho 0.3 and 0.95: both branches)."""
    params = np.zeros((6, 2, 1))
    params[0] = 0.5
    params[3:5] = 1.0
    params[5, :, 0] = (0.3, 0.95)
    ptilde = np.empty((1, 6))
    mixture_tables(params, np.ones(1), np.ones(1), np.array([-0.5, 0.5]), np.array([0.0]),
                   ptilde, np.empty(1), np.empty(1))
    return ptilde
