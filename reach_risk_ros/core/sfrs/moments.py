"""Mean-offset SFRS: grid cells that carry the mean of the mass they hold (the shipped scheme).

Why (issue 13, measured against the continuous Monte Carlo of ``reference.py``): ``nearest``
snaps every step's position to a cell, so the mean drifts (lateral motion below 1.25 m/s
freezes); ``split`` keeps the mean but adds f (1 - f) cell^2 of variance per step, about 4.5 m
of standard deviation along x at 2 s where the model has 0.9 m. And with the inputs on 1 m/s^2
and 0.5 m/s^2 cells, a narrow prediction (sigma_ay 0.02 m/s^2) between two inputs was moved to
the nearer one: a lateral mean error of up to 0.5 m at 2 s.

The scheme. A state is still a cell (ix, iy, ivx, ivy) of the paper's grid, but besides its
probability p it carries the probability-weighted mean of its mass (offsets from the cell
centre along x, y, vx, vy) and, per axis, the covariance of position and velocity of that mass
(Cpp, Cpv, Cvv). Input u of step k acts with the **conditional mean and variance of the
acceleration in its input cell** under the eq. u-betas-assist mixture (abar_u(k), s_u(k)^2),
not as the cell centre. Eq. (propagate) on the moments, per axis:

    v' = v + abar dt,  p' = p + v dt + abar dt^2 / 2,
    Cvv' = Cvv + s^2 dt^2,  Cpv' = Cpv + Cvv dt + s^2 dt^3 / 2,
    Cpp' = Cpp + 2 Cpv dt + Cvv dt^2 + s^2 dt^4 / 4

The velocity cell of the successor is ``ivx + shift_vx[u]`` as on every scheme (admissibility
and the transition structure are unchanged; abar dt differs from the cell step by at most half
a velocity cell per step, which the offset carries); the position cell is the nearest cell of
the mean p'. Masses that meet in one state are merged with their first and second moments
(law of total variance), so the mean is exact (eq. propagate is affine) and the spread is
neither invented (``split``) nor lost (``nearest``, and a cells-only scheme with a narrow
prediction inside one input cell). What remains approximate: the within-cell variance of an
input neglects the correlation rho (the mean does not), and the x-y covariance inside a state
is not tracked.

P_col: each state's mass is spread uniformly over the box of its own variance (mean +-
sqrt(3 var), at most half a position cell, ``BOX_CAP_CELLS``) and the share inside the
Minkowski sum of the two bodies, centred at the ego's exact planned position
(``collision.half_extents``), is counted (the strict point test where the variance is 0). No
cell snapping of the ego: P_col moves continuously with the relative position.

Input cells are bounded (``grid.input_cells``): the mixture's mass beyond the input range is
not admissible, so beta -> infinity tends to the uniform distribution over admissible inputs.

Cost controls (both keep mass, mean and variance exact): inputs whose share of a row is at most
``PRUNE_SHARE`` are skipped and the row renormalised; a state lighter than ``LIGHT_MASS`` moves
once, with its row's mean and variance, into the velocity cell nearest its mean. The velocity
cell of a state is a label: its offset may exceed half a cell (by at most half a cell per step)
and admissibility is evaluated at the label's centre.

Two implementations of one algorithm: the compiled CPU kernel ``_propagate_means`` and the
vectorised torch ``propagate_means_torch`` (other devices; the tests compare them to 1e-12).
"""

from __future__ import annotations

import dataclasses
import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from numba import njit
from numpy.typing import NDArray

from reach_risk_ros.core.sfrs.fast_inputs import _ndtr, component_cdf
from reach_risk_ros.core.sfrs.grid import SfrsGrid, input_cell_edges
from reach_risk_ros.core.sfrs.inputs import ADMISSIBLE_MASS_FLOOR, InputTables, input_tables

_INV_SQRT_TWO_PI = 1.0 / math.sqrt(2.0 * math.pi)
#: An input whose share of a state's eq. (u) row is at most this is skipped and the row is
#: renormalised over the others: far-tail inputs (1e-30 of mass) would each seed states that
#: cost as much as the likely ones. It changes the distribution by less than 63 x 1e-12 per
#: step in total variation (kernel and torch path alike).
PRUNE_SHARE = 1e-12
#: A state lighter than this moves as one mass with its eq. (u) row's mean and variance of the
#: acceleration (law of total variance over the inputs) instead of once per input: the tails
#: of wide predictions hold most states (step 4 of a psrs-5beta vehicle: 1287 of 2279 states
#: under 1e-6, 1.7e-4 of the mass together) and cost as much as the likely ones. Their mean
#: and variance are kept exactly; only their shape is lost (P_col changes by < 1e-4).
LIGHT_MASS = 1e-6
#: A state's mass is spread over mean +- sqrt(3 var) in the collision test, at most this many
#: position cells to each side (keeps the out-of-reach test's widening bounded)
BOX_CAP_CELLS = 0.5
_RHO_LIMIT = 1.0 - 1e-9


@njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
def _phi(z: float) -> float:
    """Standard normal density (0 beyond |z| = 40)."""
    if abs(z) >= 40.0:
        return 0.0
    return _INV_SQRT_TWO_PI * math.exp(-0.5 * z * z)


@njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
def mixture_moment_tables(  # noqa: PLR0917 (numba kernels take positional arrays)
    params: NDArray[np.float64],
    betas: NDArray[np.float64],
    belief: NDArray[np.float64],
    edges_x: NDArray[np.float64],
    edges_y: NDArray[np.float64],
    ptilde: NDArray[np.float64],
    m1x: NDArray[np.float64],
    m1y: NDArray[np.float64],
    m2x: NDArray[np.float64],
    m2y: NDArray[np.float64],
    mean_ax: NDArray[np.float64],
    mean_ay: NDArray[np.float64],
) -> None:
    """Eq. u-betas-assist on bounded input cells, with each cell's first and second moments.

    ``params``: [6, modes, steps]; ``betas``, ``belief``: [nbeta]; ``edges_x`` [nax + 1],
    ``edges_y`` [nay + 1]: finite cell edges. Outputs [steps, nax * nay] (u = ix * nay + iy):
    ``ptilde`` = sum_{m, beta} lambda b P(cell), ``m1x`` / ``m1y`` = sum lambda b E[a; cell]
    [m/s^2 times probability], ``m2x`` / ``m2y`` = sum lambda b P(cell) (var_c + mean_c^2)
    with mean_c the component's exact conditional mean in the cell and var_c its conditional
    variance along that axis given only that axis's interval (the 1-D truncated normal; the
    coupling through rho is neglected in the variance, not in the mean); ``mean_ax``,
    ``mean_ay`` [steps]: the mixture means. The
    probabilities are ``fast_inputs``' Genz cell integrals (the bounded cells are the inner
    cells of an open-ended grid on these edges); the moments are Tallis' (1961) closed form:
    for standardised Z with correlation r, E[Z1; a1 < Z1 < b1, a2 < Z2 < b2] =
    phi(a1) [Phi((b2 - r a1) / s) - Phi((a2 - r a1) / s)] - phi(b1) [...] + r (the same with
    the roles of Z1 and Z2 swapped), s = sqrt(1 - r^2).
    """
    modes = params.shape[1]
    steps = params.shape[2]
    nbeta = betas.shape[0]
    ex = edges_x.shape[0]
    ey = edges_y.shape[0]
    nay = ey - 1
    hx = np.empty(ex)
    hy = np.empty(ey)
    phx = np.empty(ex)
    phy = np.empty(ey)
    cdf = np.empty((ex + 2, ey + 2))
    g1 = np.empty((ex, ey))
    g2 = np.empty((ex, ey))
    fhx = np.empty(ex)
    fhy = np.empty(ey)
    tvx = np.empty(ex - 1)
    tvy = np.empty(ey - 1)
    sn = np.empty(20)
    inv = np.empty(20)
    for s in range(steps):
        for u in range(ptilde.shape[1]):
            ptilde[s, u] = 0.0
            m1x[s, u] = 0.0
            m1y[s, u] = 0.0
            m2x[s, u] = 0.0
            m2y[s, u] = 0.0
        mean_ax[s] = 0.0
        mean_ay[s] = 0.0
        for m in range(modes):
            lam = params[0, m, s]
            mux = params[1, m, s]
            muy = params[2, m, s]
            mean_ax[s] += lam * mux
            mean_ay[s] += lam * muy
            for b in range(nbeta):
                weight = lam * belief[b]
                if weight <= 0.0:
                    continue
                sx = params[3, m, s] * betas[b]
                sy = params[4, m, s] * betas[b]
                r = 0.0 if sx <= 0.0 or sy <= 0.0 else params[5, m, s]
                r = min(max(r, -_RHO_LIMIT), _RHO_LIMIT)
                component_cdf(mux, muy, sx, sy, r, edges_x, edges_y, hx, hy, phx, phy, cdf,
                              sn, inv)
                # Tallis on the edge grid: g1[i, j] = phi(hx_i) Phi((hy_j - r hx_i) / s),
                # g2[i, j] = phi(hy_j) Phi((hx_i - r hy_j) / s); per cell with A, B their
                # second differences, E[Z1; cell] = A + r B and E[Z2; cell] = B + r A
                srt = math.sqrt(max(1.0 - r * r, 1e-300))
                for i in range(ex):
                    fhx[i] = _phi(hx[i]) if sx > 0.0 else 0.0
                for j in range(ey):
                    fhy[j] = _phi(hy[j]) if sy > 0.0 else 0.0
                for i in range(ex):
                    for j in range(ey):
                        g1[i, j] = (fhx[i] * _ndtr((hy[j] - r * hx[i]) / srt)
                                    if fhx[i] > 0.0 else 0.0)
                        g2[i, j] = (fhy[j] * _ndtr((hx[i] - r * hy[j]) / srt)
                                    if fhy[j] > 0.0 else 0.0)
                # 1-D conditional variances per interval (they do not depend on the other axis)
                for i in range(ex - 1):
                    tvx[i] = sx * sx * _truncated_variance(hx[i], hx[i + 1], phx[i], phx[i + 1],
                                                           fhx[i], fhx[i + 1])
                for j in range(nay):
                    tvy[j] = sy * sy * _truncated_variance(hy[j], hy[j + 1], phy[j], phy[j + 1],
                                                           fhy[j], fhy[j + 1])
                for i in range(ex - 1):
                    for j in range(nay):
                        cell = max(cdf[i + 2, j + 2] - cdf[i + 1, j + 2] - cdf[i + 2, j + 1]
                                   + cdf[i + 1, j + 1], 0.0)
                        if cell <= 0.0:
                            continue
                        u = i * nay + j
                        ptilde[s, u] += weight * cell
                        a = g1[i, j + 1] - g1[i, j] - g1[i + 1, j + 1] + g1[i + 1, j]
                        bb = g2[i + 1, j] - g2[i, j] - g2[i + 1, j + 1] + g2[i, j + 1]
                        ex1 = mux * cell + sx * (a + r * bb)  # E[a_x; cell]
                        ey1 = muy * cell + sy * (bb + r * a)
                        m1x[s, u] += weight * ex1
                        m1y[s, u] += weight * ey1
                        m2x[s, u] += weight * (cell * tvx[i] + ex1 * ex1 / cell)
                        m2y[s, u] += weight * (cell * tvy[j] + ey1 * ey1 / cell)


@njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
def _truncated_variance(  # noqa: PLR0917 (numba helper, positional)
    a: float, b: float, pa: float, pb: float, fa: float, fb: float
) -> float:
    """Variance of a standard normal conditioned on (a, b) (``pa``, ``pb`` = Phi(a), Phi(b),
    ``fa``, ``fb`` = phi(a), phi(b)), clamped to [0, 1] (truncation only shrinks it); 0 where
    the interval carries no mass."""
    mass = pb - pa
    if mass <= 1e-300:
        return 0.0
    ta = a * fa if fa > 0.0 else 0.0
    tb = b * fb if fb > 0.0 else 0.0
    mean = (fa - fb) / mass
    return min(max(1.0 + (ta - tb) / mass - mean * mean, 0.0), 1.0)


#: the bounded edges of each grid in use (constant per grid)
_EDGES: weakref.WeakKeyDictionary[SfrsGrid, tuple[NDArray[np.float64], NDArray[np.float64]]] = (
    weakref.WeakKeyDictionary())


def _bounded_edges(grid: SfrsGrid) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Finite input-cell edges [nax + 1], [nay + 1] (``grid.input_cell_edges``, bounded)."""
    c = grid.config
    return (np.ascontiguousarray(input_cell_edges(c.ax_mps2, True)),
            np.ascontiguousarray(input_cell_edges(c.ay_mps2, True)))


def cell_moments(  # noqa: PLR0917 (the five tables of mixture_moment_tables, in order)
    grid: SfrsGrid, ptilde: NDArray[np.float64], m1x: NDArray[np.float64],
    m1y: NDArray[np.float64], m2x: NDArray[np.float64], m2y: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Per step and input [steps, nu]: abar = E[a | cell] (m1 / ptilde, clipped into the cell;
    the cell centre where it carries no mass) and the within-cell variance (m2 / ptilde -
    abar^2, clamped to [0, width^2 / 4], the most any distribution on the cell can have)."""
    ex, ey = _bounded_edges(grid)
    lo_x = np.repeat(ex[:-1], grid.nay)
    hi_x = np.repeat(ex[1:], grid.nay)
    lo_y = np.tile(ey[:-1], grid.nax)
    hi_y = np.tile(ey[1:], grid.nax)
    has = ptilde > 1e-300
    safe = np.where(has, ptilde, 1.0)
    abar_x = np.where(has, np.clip(m1x / safe, lo_x, hi_x), grid.input_ax[None, :])
    abar_y = np.where(has, np.clip(m1y / safe, lo_y, hi_y), grid.input_ay[None, :])
    var_x = np.where(has, np.clip(m2x / safe - abar_x**2, 0.0, (hi_x - lo_x) ** 2 / 4), 0.0)
    var_y = np.where(has, np.clip(m2y / safe - abar_y**2, 0.0, (hi_y - lo_y) ** 2 / 4), 0.0)
    return abar_x, abar_y, var_x, var_y


def moment_tables(
    grid: SfrsGrid, params: torch.Tensor | NDArray[np.float64], betas: Sequence[float],
    belief: torch.Tensor | NDArray[np.float64],
) -> tuple[NDArray[np.float64], ...]:
    """(ptilde, abar_x, abar_y, var_x, var_y [steps, nu], mean_ax, mean_ay [steps]) of a
    prediction [6, modes, steps] on the bounded input cells (numpy, compiled)."""
    p = np.ascontiguousarray(
        params.detach().cpu().numpy() if isinstance(params, torch.Tensor) else params,
        dtype=np.float64)
    b = np.ascontiguousarray(
        belief.detach().cpu().numpy() if isinstance(belief, torch.Tensor) else belief,
        dtype=np.float64).reshape(-1)
    from reach_risk_ros.core.sfrs.mean_kernel import cell_moments_compiled  # (imports moments)

    steps = p.shape[2]
    edges = _EDGES.get(grid)
    if edges is None:
        edges = _EDGES.setdefault(grid, _bounded_edges(grid))
    ex, ey = edges
    ptilde, m1x, m1y, m2x, m2y, abar_x, abar_y, var_x, var_y = (
        np.empty((steps, grid.nu)) for _ in range(9))
    mean_ax = np.empty(steps)
    mean_ay = np.empty(steps)
    mixture_moment_tables(p, np.asarray(betas, dtype=np.float64).reshape(-1), b, ex, ey,
                          ptilde, m1x, m1y, m2x, m2y, mean_ax, mean_ay)
    # cell_moments, compiled (the same bits; test_mean_kernel)
    cell_moments_compiled(ex, ey, grid.input_ax, grid.input_ay, ptilde, m1x, m1y, m2x, m2y,
                          abar_x, abar_y, var_x, var_y)
    return ptilde, abar_x, abar_y, var_x, var_y, mean_ax, mean_ay


def psrs_mean_tables(
    grid: SfrsGrid, params: torch.Tensor, betas: Sequence[float], belief: torch.Tensor
) -> InputTables:
    """Eq. (u) tables with each cell's conditional mean acceleration and within-cell variance
    (``InputTables.abar_*``, ``avar_*``)."""
    ptilde, abar_x, abar_y, var_x, var_y, mean_ax, mean_ay = moment_tables(
        grid, params, betas, belief)
    dev = grid.device

    def tensor(a: NDArray[np.float64]) -> torch.Tensor:
        return torch.from_numpy(a).to(dev)

    tables = input_tables(grid, tensor(ptilde), tensor(mean_ax), tensor(mean_ay),
                          build_explicit=False)
    return dataclasses.replace(tables, abar_x=tensor(abar_x), abar_y=tensor(abar_y),
                               avar_x=tensor(var_x), avar_y=tensor(var_y))


# ---------------------------------------------------------------------------- propagation
@dataclass(frozen=True)
class MeanStart:
    """Initial state: the cell of the origin and of (vx, vy), with the exact offsets."""

    ix: int
    iy: int
    ivx: int
    ivy: int
    offsets: tuple[float, float, float, float]  # x, y, vx, vy [m, m, m/s, m/s]


def mean_start(grid: SfrsGrid, vx_mps: float, vy_mps: float) -> MeanStart:
    """The vehicle at the SFRS origin with velocity (vx, vy): nearest velocity cell and the
    exact remainder as its offset. OutOfGridError outside the velocity axes (as
    ``SfrsGrid.initial_state``)."""
    c = grid.config
    grid.initial_state(vx_mps, vy_mps)  # the origin and the velocity axes: OutOfGridError
    ix, iy = grid.position_cell(0.0, 0.0)
    ivx, ivy = (min(max(math.floor((v - axis.min) / axis.step + 0.5), 0), axis.size - 1)
                for v, axis in ((vx_mps, c.vx_mps), (vy_mps, c.vy_mps)))
    return MeanStart(ix, iy, ivx, ivy, (0.0 - float(grid.x_values[ix]),
                                        0.0 - float(grid.y_values[iy]),
                                        vx_mps - float(grid.vx_values[ivx]),
                                        vy_mps - float(grid.vy_values[ivy])))


@dataclass(frozen=True)
class MeanPropagation:
    """Result of a mean-offset propagation.

    ``positions`` [steps, nx, ny]: position marginals (mass per cell); ``left_grid`` [steps];
    ``step_probabilities`` [steps]: mass inside the collision region per step;
    ``mean_xy``, ``std_xy`` [steps, 2]: mean and standard deviation of the position [m] over
    the states' mean positions (the within-state spread is not counted).
    """

    positions: torch.Tensor
    left_grid: torch.Tensor
    step_probabilities: torch.Tensor
    mean_xy: NDArray[np.float64]
    std_xy: NDArray[np.float64]


@njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
def _axis_share(m: float, var: float, lo: float, hi: float, cap: float) -> float:
    """Share of a state's mass inside (lo, hi) along one axis: its mass spread uniformly over
    the box of its own variance, mean +- sqrt(3 var) (at most ``cap``); the strict point test
    lo < m < hi where the variance is 0."""
    half = min(math.sqrt(3.0 * var), cap) if var > 0.0 else 0.0
    if half <= 1e-12:
        return 1.0 if lo < m < hi else 0.0
    return max(0.0, min(m + half, hi) - max(m - half, lo)) / (2.0 * half)


@njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
def _step_state(  # noqa: PLR0917 (numba helper, positional)
    x: float, v: float, cxx: float, cxv: float, cvv: float, a: float, s2: float, dt: float,
    out: NDArray[np.float64], o: int,
) -> None:
    """Eq. (propagate) for the mean and covariance of (position, velocity) along one axis with
    an acceleration of mean ``a`` and variance ``s2``, independent of the state; writes x', v',
    Cxx', Cxv', Cvv' into out[o : o + 5]."""
    out[o] = x + v * dt + a * dt * dt / 2.0
    out[o + 1] = v + a * dt
    out[o + 2] = cxx + 2.0 * dt * cxv + dt * dt * cvv + s2 * dt**4 / 4.0
    out[o + 3] = cxv + dt * cvv + s2 * dt**3 / 2.0
    out[o + 4] = cvv + s2 * dt * dt


@njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
def _propagate_means(  # noqa: PLR0917 (one compiled loop, positional arrays)
    start: NDArray[np.float64],
    axes: NDArray[np.float64],
    shape: NDArray[np.int64],
    shift_vx: NDArray[np.int64],
    shift_vy: NDArray[np.int64],
    admissible: NDArray[np.float64],
    ptilde: NDArray[np.float64],
    accel: NDArray[np.float64],
    fallback: NDArray[np.float64],
    region: NDArray[np.float64],
    acc: NDArray[np.float64],
    mark: NDArray[np.bool_],
    touched: NDArray[np.int64],
    out_positions: NDArray[np.float64],
    out_left: NDArray[np.float64],
    out_hit: NDArray[np.float64],
    out_moments: NDArray[np.float64],
) -> None:
    """All steps of the mean-offset SFRS (module docstring) in one compiled loop.

    A state row (``start`` [12] and the sources): linear index, probability, then per axis
    (x, then y) the mean offsets from the cell centre of position and velocity and the
    central moments Cpp, Cpv, Cvv of that axis. ``axes`` [9]: x_min, x_step, y_min, y_step,
    vx_min, vx_step, vy_min, vy_step, dt. ``shape`` [4]: nx, ny, nvx, nvy. ``admissible``
    [nw, nu] (0 / 1); ``ptilde`` [steps, nu]; ``accel`` [4, steps, nu]: abar_x, abar_y,
    var_x, var_y of each input cell; ``fallback`` [3 + 2 steps + 2 nu] as
    ``kernel._eq_u_row``. ``region`` [steps, 6]: ego x, y, Minkowski half sizes hx, hy, and
    the caps of a state's box half sizes. Scratch: ``acc`` [n_states, 11] (zero on entry and
    exit: mass and mass-weighted raw moments about the cell centres), ``mark`` [n_states]
    (False), ``touched`` [n_states]. Outputs: ``out_positions`` [steps, nx * ny], ``out_left``,
    ``out_hit`` [steps], ``out_moments`` [steps, 5] (mass, sum p x, sum p y, sum p (x^2 +
    Cxx), sum p (y^2 + Cyy)). The last step is not merged into states: its masses are counted
    where they land (all that P_col, the marginal and the moments need).
    """
    nx, ny, nvx, nvy = shape[0], shape[1], shape[2], shape[3]
    x_min, x_step, y_min, y_step = axes[0], axes[1], axes[2], axes[3]
    vx_min, vx_step, vy_min, vy_step, dt = axes[4], axes[5], axes[6], axes[7], axes[8]
    nu = ptilde.shape[1]
    steps = ptilde.shape[0]
    nw = nvx * nvy
    w_step = np.full(nw, -1, np.int64)
    w_total = np.empty(nw)
    w_only = np.empty(nw, np.int64)
    w_row = np.zeros((nw, 5))  # collapsed row: staying share, mean ax, ay, var ax, ay
    floor = fallback[0]
    step_ax = fallback[1]
    step_ay = fallback[2]
    nxt = np.empty(10)
    src_i = np.empty(1, np.int64)
    src = np.empty((1, 11))
    src_i[0] = int(start[0])
    for c in range(11):
        src[0, c] = start[1 + c]
    n_src = 1
    for k in range(steps):
        n_t = 0
        left = 0.0
        last = k == steps - 1
        ex, ey, hx, hy, cap_x, cap_y = (region[k, 0], region[k, 1], region[k, 2],
                                        region[k, 3], region[k, 4], region[k, 5])
        hit = 0.0
        for s in range(n_src):
            idx = src_i[s]
            p = src[s, 0]
            w = idx % nw
            pos = idx // nw
            ix = pos // ny
            iy = pos % ny
            ivx = w // nvy
            ivy = w % nvy
            x = x_min + ix * x_step + src[s, 1]
            vx = vx_min + ivx * vx_step + src[s, 2]
            y = y_min + iy * y_step + src[s, 6]
            vy = vy_min + ivy * vy_step + src[s, 7]
            if w_step[w] != k:  # the eq. (u) row of this velocity pair at this step, once
                w_step[w] = k
                total = 0.0
                for u in range(nu):
                    total += admissible[w, u] * ptilde[k, u]
                only = -1
                if total <= floor:  # nearest admissible input to the mixture mean (beta -> 0)
                    best = math.inf
                    mx = fallback[3 + k]
                    my = fallback[3 + steps + k]
                    for u in range(nu):
                        if admissible[w, u] > 0.0:
                            dax = (fallback[3 + 2 * steps + u] - mx) / step_ax
                            day = (fallback[3 + 2 * steps + nu + u] - my) / step_ay
                            d = dax * dax + day * day
                            if d < best:
                                best = d
                                only = u
                else:
                    cut = total * PRUNE_SHARE
                    kept = 0.0
                    st = 0.0
                    m_ax = 0.0
                    m_ay = 0.0
                    q_ax = 0.0
                    q_ay = 0.0
                    for u in range(nu):
                        if admissible[w, u] > 0.0 and ptilde[k, u] > cut:
                            pu = ptilde[k, u]
                            kept += pu
                            jvx = ivx + shift_vx[u]
                            jvy = ivy + shift_vy[u]
                            if 0 <= jvx < nvx and 0 <= jvy < nvy:  # the collapsed row
                                st += pu
                                m_ax += pu * accel[0, k, u]
                                m_ay += pu * accel[1, k, u]
                                q_ax += pu * (accel[2, k, u] + accel[0, k, u] ** 2)
                                q_ay += pu * (accel[3, k, u] + accel[1, k, u] ** 2)
                    total = kept
                    w_row[w, 0] = st / total
                    if st > 0.0:
                        w_row[w, 1] = m_ax / st
                        w_row[w, 2] = m_ay / st
                        w_row[w, 3] = max(q_ax / st - w_row[w, 1] ** 2, 0.0)
                        w_row[w, 4] = max(q_ay / st - w_row[w, 2] ** 2, 0.0)
                w_total[w] = total
                w_only[w] = only
            total = w_total[w]
            only = w_only[w]
            cut = total * PRUNE_SHARE
            # a light state moves once, with its row's mean and variance (LIGHT_MASS)
            light = only < 0 and p < LIGHT_MASS
            for u in range(nu if light else 0, nu + 1 if light else nu):
                if u == nu:
                    q = p * w_row[w, 0]
                    left += p - q
                    if q <= 0.0:
                        continue
                    ax = w_row[w, 1]
                    ay = w_row[w, 2]
                    sx2 = w_row[w, 3]
                    sy2 = w_row[w, 4]
                elif only >= 0:
                    if u != only:
                        continue
                    q = p
                    ax = fallback[3 + 2 * steps + u]
                    ay = fallback[3 + 2 * steps + nu + u]
                    sx2 = 0.0
                    sy2 = 0.0
                else:
                    if admissible[w, u] == 0.0 or ptilde[k, u] <= cut:
                        continue
                    q = p * ptilde[k, u] / total
                    ax = accel[0, k, u]
                    ay = accel[1, k, u]
                    sx2 = accel[2, k, u]
                    sy2 = accel[3, k, u]
                if u < nu:
                    jvx = ivx + shift_vx[u]
                    jvy = ivy + shift_vy[u]
                    if jvx < 0 or jvx >= nvx or jvy < 0 or jvy >= nvy:
                        left += q
                        continue
                _step_state(x, vx, src[s, 3], src[s, 4], src[s, 5], ax, sx2, dt, nxt, 0)
                _step_state(y, vy, src[s, 8], src[s, 9], src[s, 10], ay, sy2, dt, nxt, 5)
                if u == nu:  # the velocity cell nearest the mean next velocity
                    jvx = min(max(math.floor((nxt[1] - vx_min) / vx_step + 0.5), 0), nvx - 1)
                    jvy = min(max(math.floor((nxt[6] - vy_min) / vy_step + 0.5), 0), nvy - 1)
                jx = math.floor((nxt[0] - x_min) / x_step + 0.5)
                jy = math.floor((nxt[5] - y_min) / y_step + 0.5)
                if jx < 0 or jx >= nx or jy < 0 or jy >= ny:
                    left += q
                    continue
                if last:  # the last step needs no merged states: its masses directly
                    out_positions[k, jx * ny + jy] += q
                    hit += q * (_axis_share(nxt[0], nxt[2], ex - hx, ex + hx, cap_x)
                                * _axis_share(nxt[5], nxt[7], ey - hy, ey + hy, cap_y))
                    out_moments[k, 0] += q
                    out_moments[k, 1] += q * nxt[0]
                    out_moments[k, 2] += q * nxt[5]
                    out_moments[k, 3] += q * (nxt[0] * nxt[0] + nxt[2])
                    out_moments[k, 4] += q * (nxt[5] * nxt[5] + nxt[7])
                    continue
                j = ((jx * ny + jy) * nvx + jvx) * nvy + jvy
                if not mark[j]:
                    mark[j] = True
                    touched[n_t] = j
                    n_t += 1
                dx = nxt[0] - (x_min + jx * x_step)
                dvx = nxt[1] - (vx_min + jvx * vx_step)
                dy = nxt[5] - (y_min + jy * y_step)
                dvy = nxt[6] - (vy_min + jvy * vy_step)
                acc[j, 0] += q
                acc[j, 1] += q * dx
                acc[j, 2] += q * dvx
                acc[j, 3] += q * (nxt[2] + dx * dx)
                acc[j, 4] += q * (nxt[3] + dx * dvx)
                acc[j, 5] += q * (nxt[4] + dvx * dvx)
                acc[j, 6] += q * dy
                acc[j, 7] += q * dvy
                acc[j, 8] += q * (nxt[7] + dy * dy)
                acc[j, 9] += q * (nxt[8] + dy * dvy)
                acc[j, 10] += q * (nxt[9] + dvy * dvy)
        out_left[k] = left
        if last:
            out_hit[k] = hit
            break
        src_i = np.empty(n_t, np.int64)
        src = np.empty((n_t, 11))
        for t in range(n_t):
            j = touched[t]
            p = acc[j, 0]
            src_i[t] = j
            src[t, 0] = p
            inv = 1.0 / p if p > 0.0 else 0.0
            for o in (1, 6):  # x block, y block: means, then central moments
                mp = acc[j, o] * inv
                mv = acc[j, o + 1] * inv
                src[t, o] = mp
                src[t, o + 1] = mv
                src[t, o + 2] = max(acc[j, o + 2] * inv - mp * mp, 0.0)
                src[t, o + 3] = acc[j, o + 3] * inv - mp * mv
                src[t, o + 4] = max(acc[j, o + 4] * inv - mv * mv, 0.0)
            for c in range(11):
                acc[j, c] = 0.0
            mark[j] = False
            pos = j // nw
            jx = pos // ny
            jy = pos % ny
            out_positions[k, pos] += p
            x = x_min + jx * x_step + src[t, 1]
            y = y_min + jy * y_step + src[t, 6]
            hit += p * (_axis_share(x, src[t, 3], ex - hx, ex + hx, cap_x)
                        * _axis_share(y, src[t, 8], ey - hy, ey + hy, cap_y))
            out_moments[k, 0] += p
            out_moments[k, 1] += p * x
            out_moments[k, 2] += p * y
            out_moments[k, 3] += p * (x * x + src[t, 3])
            out_moments[k, 4] += p * (y * y + src[t, 8])
        out_hit[k] = hit
        n_src = n_t


def _fallback_data(grid: SfrsGrid, tables: InputTables) -> NDArray[np.float64]:
    c = grid.config
    return np.concatenate([
        [ADMISSIBLE_MASS_FLOOR, c.ax_mps2.step, c.ay_mps2.step],
        tables.mean_ax.detach().cpu().numpy(), tables.mean_ay.detach().cpu().numpy(),
        grid.input_ax, grid.input_ay]).astype(np.float64)


def _accel(grid: SfrsGrid, tables: InputTables) -> NDArray[np.float64]:
    """[4, steps, nu]: abar_x, abar_y, var_x, var_y of the tables; cell centres and variance 0
    where the tables have none (HSRS: its discrete inputs act as such)."""
    steps = tables.steps
    out = np.zeros((4, steps, grid.nu))
    out[0] = grid.input_ax[None, :]
    out[1] = grid.input_ay[None, :]
    for row, value in enumerate((tables.abar_x, tables.abar_y, tables.avar_x, tables.avar_y)):
        if value is not None:
            out[row] = value.detach().cpu().numpy()
    return out


def region_table(
    grid: SfrsGrid, ego_positions: Sequence[tuple[float, float]], half_x_m: float,
    half_y_m: float,
) -> NDArray[np.float64]:
    """[steps, 6] rows (ego x, ego y, hx, hy, cap x, cap y) for ``_propagate_means``: the caps
    of a state's box are half a position cell (``BOX_CAP_CELLS``)."""
    c = grid.config
    cap_x, cap_y = BOX_CAP_CELLS * c.x_m.step, BOX_CAP_CELLS * c.y_m.step
    return np.array([[x, y, half_x_m, half_y_m, cap_x, cap_y] for x, y in ego_positions],
                    dtype=np.float64).reshape(-1, 6)


def _moments_to_stats(moments: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                             NDArray[np.float64]]:
    mass = np.where(moments[:, 0] > 0, moments[:, 0], 1.0)
    mean = moments[:, 1:3] / mass[:, None]
    var = np.maximum(moments[:, 3:5] / mass[:, None] - mean**2, 0.0)
    return mean, np.sqrt(var)


def _start_row(grid: SfrsGrid, start: MeanStart) -> NDArray[np.float64]:
    index = ((start.ix * grid.ny + start.iy) * grid.nvx + start.ivx) * grid.nvy + start.ivy
    ox, oy, ovx, ovy = start.offsets
    return np.array([index, 1.0, ox, ovx, 0.0, 0.0, 0.0, oy, ovy, 0.0, 0.0, 0.0])


class MeanPropagator:
    """Compiled mean-offset propagation on one grid (CPU). Owns about 50 MB of scratch: one
    instance per thread. ``reference=True`` runs ``_propagate_means`` (the kernel before issue
    14) instead of ``mean_kernel.propagate_means_fast``; both give the same bits."""

    def __init__(self, grid: SfrsGrid, reference: bool = False) -> None:
        from reach_risk_ros.core.sfrs.mean_kernel import propagate_means_fast  # (imports moments)

        self.grid = grid
        self.reference = reference
        self._fast_kernel = propagate_means_fast
        c = grid.config
        self.axes = np.array([c.x_m.min, c.x_m.step, c.y_m.min, c.y_m.step, c.vx_mps.min,
                              c.vx_mps.step, c.vy_mps.min, c.vy_mps.step, c.dt_s])
        self.shape = np.array([grid.nx, grid.ny, grid.nvx, grid.nvy], dtype=np.int64)
        self.shift_vx = np.ascontiguousarray(grid.shift_vx.cpu().numpy(), dtype=np.int64)
        self.shift_vy = np.ascontiguousarray(grid.shift_vy.cpu().numpy(), dtype=np.int64)
        self.admissible = np.ascontiguousarray(grid.admissible_f64.cpu().numpy())
        self.acc = np.zeros((grid.n_states, 11))
        self.mark = np.zeros(grid.n_states, dtype=np.bool_)
        self.touched = np.empty(grid.n_states, dtype=np.int64)
        self.w_list = np.empty((grid.nw, grid.nu), dtype=np.int64)
        self.slot = np.full(grid.n_states, -1, dtype=np.int64)

    def propagate(
        self, start: MeanStart, tables: InputTables, region: NDArray[np.float64]
    ) -> MeanPropagation:
        """Propagate ``start`` over the steps of ``tables``; ``region`` from ``region_table``."""
        g = self.grid
        steps = tables.steps
        out_positions = np.zeros((steps, g.nx * g.ny))
        out_left = np.zeros(steps)
        out_hit = np.zeros(steps)
        out_moments = np.zeros((steps, 5))
        inputs = (
            _start_row(g, start), self.axes, self.shape, self.shift_vx, self.shift_vy,
            self.admissible,
            np.ascontiguousarray(tables.ptilde.detach().cpu().numpy(), dtype=np.float64),
            _accel(g, tables), _fallback_data(g, tables), np.ascontiguousarray(region),
            self.acc)
        if self.reference:
            _propagate_means(*inputs, self.mark, self.touched, out_positions, out_left, out_hit,
                             out_moments)
        else:
            self._fast_kernel(*inputs, self.slot, self.touched, self.w_list, out_positions,
                              out_left, out_hit, out_moments)
        mean, std = _moments_to_stats(out_moments)
        return MeanPropagation(
            torch.from_numpy(out_positions.reshape(steps, g.nx, g.ny)),
            torch.from_numpy(out_left), torch.from_numpy(np.minimum(out_hit, 1.0)), mean, std)


def _share_torch(m: torch.Tensor, var: torch.Tensor, lo: float, hi: float,
                 cap: float) -> torch.Tensor:
    """``_axis_share`` vectorised."""
    half = torch.sqrt(3.0 * var.clamp(min=0.0)).clamp(max=cap)
    point = ((m > lo) & (m < hi)).to(m.dtype)
    spread = ((m + half).clamp(max=hi) - (m - half).clamp(min=lo)).clamp(min=0.0) / (
        2.0 * half.clamp(min=1e-300))
    return torch.where(half <= 1e-12, point, spread)


def propagate_means_torch(
    grid: SfrsGrid, start: MeanStart, tables: InputTables, region: NDArray[np.float64]
) -> MeanPropagation:
    """The same algorithm as ``MeanPropagator`` vectorised in torch on ``grid.device`` (GPUs;
    the reference the compiled kernel is tested against)."""
    g = grid
    c = g.config
    dev = g.device
    f64 = torch.float64
    dt = c.dt_s
    steps = tables.steps
    accel = torch.as_tensor(_accel(g, tables), device=dev)
    ptilde = tables.ptilde.to(dev, f64)
    adm = g.admissible_f64
    row = torch.as_tensor(_start_row(g, start), dtype=f64, device=dev)
    idx = row[:1].to(torch.int64)
    state = row[1:][None, :]  # [S, 11]
    positions, left_all, hits, moments = [], [], [], []
    reg = torch.as_tensor(region, dtype=f64, device=dev)
    for k in range(steps):
        w = idx % g.nw
        pos = idx // g.nw
        ix, iy = (pos // g.ny).to(f64), (pos % g.ny).to(f64)  # int * float would be float32
        ivx, ivy = w // g.nvy, w % g.nvy
        x = (c.x_m.min + ix * c.x_m.step + state[:, 1])[:, None]
        vx = (c.vx_mps.min + ivx.to(f64) * c.vx_mps.step + state[:, 2])[:, None]
        y = (c.y_m.min + iy * c.y_m.step + state[:, 6])[:, None]
        vy = (c.vy_mps.min + ivy.to(f64) * c.vy_mps.step + state[:, 7])[:, None]
        rows = adm[w] * ptilde[k]  # [S, nu]
        total = rows.sum(dim=1)
        usable = total > ADMISSIBLE_MASS_FLOOR
        rows = torch.where(rows > total[:, None] * PRUNE_SHARE, rows, 0.0)
        total = rows.sum(dim=1)
        q = rows * (state[:, 0] / torch.where(usable, total, 1.0))[:, None]
        light = usable & (state[:, 0] < LIGHT_MASS)
        ax, ay, sx2, sy2 = (accel[i, k].expand_as(q).clone() for i in range(4))
        if not bool(usable.all()):
            dist = (((g.input_ax_t - tables.mean_ax[k]) / c.ax_mps2.step) ** 2
                    + ((g.input_ay_t - tables.mean_ay[k]) / c.ay_mps2.step) ** 2)
            bad = (~usable).nonzero().flatten()
            nearest = torch.where(g.admissible[w[bad]], dist, math.inf).argmin(dim=1)
            q[bad] = 0.0
            q[bad, nearest] = state[bad, 0]
            ax[bad, nearest] = g.input_ax_t[nearest]
            ay[bad, nearest] = g.input_ay_t[nearest]
            sx2[bad, nearest] = 0.0
            sy2[bad, nearest] = 0.0
        jvx = ivx[:, None] + g.shift_vx[None, :]
        jvy = ivy[:, None] + g.shift_vy[None, :]
        vel_in = (jvx >= 0) & (jvx < g.nvx) & (jvy >= 0) & (jvy < g.nvy)
        # light states (LIGHT_MASS): one move with the row's mean and variance, column nu
        kept = rows * vel_in
        stay = kept.sum(dim=1)
        safe = torch.where(stay > 0, stay, 1.0)
        row_ax = (kept * ax).sum(dim=1) / safe
        row_ay = (kept * ay).sum(dim=1) / safe
        row_vx = ((kept * (sx2 + ax * ax)).sum(dim=1) / safe - row_ax**2).clamp(min=0.0)
        row_vy = ((kept * (sy2 + ay * ay)).sum(dim=1) / safe - row_ay**2).clamp(min=0.0)
        light_q = torch.where(light, state[:, 0] * stay / torch.where(usable, total, 1.0), 0.0)
        light_left = torch.where(light, state[:, 0] - light_q, 0.0).sum()
        q = torch.where(light[:, None], 0.0, q)
        q = torch.cat([q, light_q[:, None]], dim=1)
        ax = torch.cat([ax, row_ax[:, None]], dim=1)
        ay = torch.cat([ay, row_ay[:, None]], dim=1)
        sx2 = torch.cat([sx2, row_vx[:, None]], dim=1)
        sy2 = torch.cat([sy2, row_vy[:, None]], dim=1)
        cxx, cxv, cvv = (state[:, i][:, None] for i in (3, 4, 5))
        cyy, cyw, cww = (state[:, i][:, None] for i in (8, 9, 10))
        xn = x + vx * dt + ax * dt * dt / 2
        vxn = vx + ax * dt
        cxx_n = cxx + 2 * dt * cxv + dt * dt * cvv + sx2 * dt**4 / 4
        cxv_n = cxv + dt * cvv + sx2 * dt**3 / 2
        cvv_n = cvv + sx2 * dt * dt
        yn = y + vy * dt + ay * dt * dt / 2
        vyn = vy + ay * dt
        cyy_n = cyy + 2 * dt * cyw + dt * dt * cww + sy2 * dt**4 / 4
        cyw_n = cyw + dt * cww + sy2 * dt**3 / 2
        cww_n = cww + sy2 * dt * dt
        near_vx = torch.floor((vxn[:, -1] - c.vx_mps.min) / c.vx_mps.step + 0.5).to(
            torch.int64).clamp(0, g.nvx - 1)
        near_vy = torch.floor((vyn[:, -1] - c.vy_mps.min) / c.vy_mps.step + 0.5).to(
            torch.int64).clamp(0, g.nvy - 1)
        jvx = torch.cat([jvx, near_vx[:, None]], dim=1)
        jvy = torch.cat([jvy, near_vy[:, None]], dim=1)
        jx = torch.floor((xn - c.x_m.min) / c.x_m.step + 0.5).to(torch.int64)
        jy = torch.floor((yn - c.y_m.min) / c.y_m.step + 0.5).to(torch.int64)
        inside = ((jvx >= 0) & (jvx < g.nvx) & (jvy >= 0) & (jvy < g.nvy)
                  & (jx >= 0) & (jx < g.nx) & (jy >= 0) & (jy < g.ny))
        used = inside & (q > 0)
        left_all.append((q * (~inside)).sum() + light_left)
        qu = q[used]
        if k == steps - 1:  # as the kernel: the last step's masses where they land, unmerged
            mass = qu
            pos = (jx * g.ny + jy)[used]
            px, py, vxx, vyy = xn[used], yn[used], cxx_n[used], cyy_n[used]
        else:
            j = (((jx * g.ny + jy) * g.nvx + jvx) * g.nvy + jvy)[used]
            dx = xn[used] - (c.x_m.min + jx[used].to(f64) * c.x_m.step)
            dvx = vxn[used] - (c.vx_mps.min + jvx[used].to(f64) * c.vx_mps.step)
            dy = yn[used] - (c.y_m.min + jy[used].to(f64) * c.y_m.step)
            dvy = vyn[used] - (c.vy_mps.min + jvy[used].to(f64) * c.vy_mps.step)
            contrib = torch.stack([
                qu, qu * dx, qu * dvx, qu * (cxx_n[used] + dx * dx),
                qu * (cxv_n[used] + dx * dvx), qu * (cvv_n[used] + dvx * dvx),
                qu * dy, qu * dvy, qu * (cyy_n[used] + dy * dy),
                qu * (cyw_n[used] + dy * dvy), qu * (cww_n[used] + dvy * dvy),
            ], dim=1)
            idx, inverse = torch.unique(j, return_inverse=True)
            summed = torch.zeros(len(idx), 11, dtype=f64, device=dev).index_add_(
                0, inverse, contrib)
            mass = summed[:, 0]
            raw = summed / mass[:, None]
            state = torch.empty_like(summed)
            state[:, 0] = mass
            for o in (1, 6):
                mp, mv = raw[:, o], raw[:, o + 1]
                state[:, o], state[:, o + 1] = mp, mv
                state[:, o + 2] = (raw[:, o + 2] - mp * mp).clamp(min=0.0)
                state[:, o + 3] = raw[:, o + 3] - mp * mv
                state[:, o + 4] = (raw[:, o + 4] - mv * mv).clamp(min=0.0)
            pos = idx // g.nw
            px = c.x_m.min + (pos // g.ny).to(f64) * c.x_m.step + state[:, 1]
            py = c.y_m.min + (pos % g.ny).to(f64) * c.y_m.step + state[:, 6]
            vxx, vyy = state[:, 3], state[:, 8]
        positions.append(torch.bincount(pos, weights=mass, minlength=g.nx * g.ny)
                         .reshape(g.nx, g.ny))
        ex, ey, hx, hy, cap_x, cap_y = (float(v) for v in reg[k])
        share = (_share_torch(px, vxx, ex - hx, ex + hx, cap_x)
                 * _share_torch(py, vyy, ey - hy, ey + hy, cap_y))
        hits.append((mass * share).sum())
        moments.append(torch.stack([mass.sum(), (mass * px).sum(), (mass * py).sum(),
                                    (mass * (px * px + vxx)).sum(),
                                    (mass * (py * py + vyy)).sum()]))
    mean, std = _moments_to_stats(torch.stack(moments).cpu().numpy())
    return MeanPropagation(torch.stack(positions), torch.stack(left_all),
                           torch.stack(hits).clamp(max=1.0), mean, std)
