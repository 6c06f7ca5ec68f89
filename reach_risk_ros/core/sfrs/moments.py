"""Mean-offset SFRS: grid cells that carry the mean of the mass they hold (the shipped scheme).

Why (issue 13, measured against the continuous Monte Carlo of ``reference.py``): ``nearest``
snaps every step's position to a cell, so the mean drifts (lateral motion below 1.25 m/s
freezes); ``split`` keeps the mean but adds f (1 - f) cell^2 of variance per step, about 4.5 m
of standard deviation along x at 2 s where the model has 0.9 m. And with the inputs on 1 m/s^2
and 0.5 m/s^2 cells, a narrow prediction (sigma_ay 0.02 m/s^2) between two inputs was moved to
the nearer one: a lateral mean error of up to 0.5 m at 2 s.

The scheme. A state is still a cell (ix, iy, ivx, ivy) of the DESIGN.md grid, but besides its
probability p it carries the probability-weighted mean offset of its mass from the cell
centre along x, y, vx and vy. Input u of step k moves the mass by the **conditional mean
acceleration of its input cell** abar_u(k) = E[a | a in cell u] under the eq. u-betas-assist
mixture (not by the cell centre), by eq. (propagate) on the state's mean velocity:

    v' = v + abar_u dt,   x' = x + (v + v') dt / 2          (continuous values)

The velocity cell of the successor is ``ivx + shift_vx[u]`` as on every scheme (admissibility
and the transition structure are unchanged: abar_u dt differs from the cell step by at most half
a velocity cell per step, and is carried in the offset); the position cell is the nearest cell
of x'. Masses that meet in one state are merged, first moments summed, so the mean is exact
(eq. propagate is affine) and no spread is invented; what is lost is the spread of the merged
masses inside one state (paths with the same final velocity cell and position cell).

P_col: each state's mass sits at its mean position; step k counts the mass whose mean lies
inside the Minkowski sum of the two bodies centred at the ego's exact planned position
(``collision.BodyPair``), optionally spread over a box of half-size ``smoothing`` (0: the point
test). No cell snapping of the ego: P_col moves continuously with the relative position.

Input cells are bounded (``grid.input_cells``): the mixture's mass beyond the input range is
not admissible, so beta -> infinity tends to the uniform distribution over admissible inputs.

Two implementations of one algorithm: the compiled CPU kernel ``_propagate_means`` and the
vectorised torch ``propagate_means_torch`` (other devices; the tests compare them to 1e-12).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from numba import njit
from numpy.typing import NDArray

from reach_risk_ros.core.sfrs.errors import OutOfGridError
from reach_risk_ros.core.sfrs.fast_inputs import _grid_cdf, _ndtr, _standardized
from reach_risk_ros.core.sfrs.grid import SfrsGrid
from reach_risk_ros.core.sfrs.inputs import ADMISSIBLE_MASS_FLOOR, InputTables

_INV_SQRT_TWO_PI = 1.0 / math.sqrt(2.0 * math.pi)
#: An input whose share of a state's eq. (u) row is at most this is skipped and the row is
#: renormalised over the others: far-tail inputs (1e-30 of mass) would each seed states that
#: cost as much as the likely ones. It changes the distribution by less than 63 x 1e-12 per
#: step in total variation (kernel and torch path alike).
PRUNE_SHARE = 1e-12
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
    mean_ax: NDArray[np.float64],
    mean_ay: NDArray[np.float64],
) -> None:
    """Eq. u-betas-assist on bounded input cells, with each cell's first moments.

    ``params``: [6, modes, steps]; ``betas``, ``belief``: [nbeta]; ``edges_x`` [nax + 1],
    ``edges_y`` [nay + 1]: finite cell edges. Outputs [steps, nax * nay] (u = ix * nay + iy):
    ``ptilde`` = sum_{m, beta} lambda b P(cell), ``m1x`` / ``m1y`` = sum lambda b E[a; cell]
    [m/s^2 times probability]; ``mean_ax``, ``mean_ay`` [steps]: the mixture means. The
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
    sn = np.empty(20)
    inv = np.empty(20)
    for s in range(steps):
        for u in range(ptilde.shape[1]):
            ptilde[s, u] = 0.0
            m1x[s, u] = 0.0
            m1y[s, u] = 0.0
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
                row = 0 if abs(r) < 0.3 else 1 if abs(r) < 0.75 else 2  # Genz's rule
                for i in range(ex):
                    hx[i] = _standardized(edges_x[i], mux, sx)
                    phx[i] = _ndtr(hx[i])
                for j in range(ey):
                    hy[j] = _standardized(edges_y[j], muy, sy)
                    phy[j] = _ndtr(hy[j])
                _grid_cdf(hx, hy, phx, phy, r, row, cdf, sn, inv)
                # Tallis on the edge grid: g1[i, j] = phi(hx_i) Phi((hy_j - r hx_i) / s),
                # g2[i, j] = phi(hy_j) Phi((hx_i - r hy_j) / s); per cell with A, B their
                # second differences, E[Z1; cell] = A + r B and E[Z2; cell] = B + r A
                srt = math.sqrt(max(1.0 - r * r, 1e-300))
                for i in range(ex):
                    fx = _phi(hx[i]) if sx > 0.0 else 0.0
                    for j in range(ey):
                        fy = _phi(hy[j]) if sy > 0.0 else 0.0
                        g1[i, j] = fx * _ndtr((hy[j] - r * hx[i]) / srt) if fx > 0.0 else 0.0
                        g2[i, j] = fy * _ndtr((hx[i] - r * hy[j]) / srt) if fy > 0.0 else 0.0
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
                        m1x[s, u] += weight * (mux * cell + sx * (a + r * bb))
                        m1y[s, u] += weight * (muy * cell + sy * (bb + r * a))


def _bounded_edges(grid: SfrsGrid) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Finite input-cell edges [nax + 1], [nay + 1]: midpoints, outer cells half a step wide."""
    c = grid.config
    ex = np.concatenate(([grid.ax_values[0] - c.ax_mps2.step / 2],
                         (grid.ax_values[1:] + grid.ax_values[:-1]) / 2,
                         [grid.ax_values[-1] + c.ax_mps2.step / 2]))
    ey = np.concatenate(([grid.ay_values[0] - c.ay_mps2.step / 2],
                         (grid.ay_values[1:] + grid.ay_values[:-1]) / 2,
                         [grid.ay_values[-1] + c.ay_mps2.step / 2]))
    return np.ascontiguousarray(ex), np.ascontiguousarray(ey)


def cell_means(
    grid: SfrsGrid, ptilde: NDArray[np.float64], m1x: NDArray[np.float64],
    m1y: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """abar_u(k) = m1 / ptilde per step and input [steps, nu], clipped into the cell (the cell
    centre where the cell carries no mass)."""
    ex, ey = _bounded_edges(grid)
    lo_x = np.repeat(ex[:-1], grid.nay)
    hi_x = np.repeat(ex[1:], grid.nay)
    lo_y = np.tile(ey[:-1], grid.nax)
    hi_y = np.tile(ey[1:], grid.nax)
    has = ptilde > 1e-300
    safe = np.where(has, ptilde, 1.0)
    abar_x = np.where(has, np.clip(m1x / safe, lo_x, hi_x), grid.input_ax[None, :])
    abar_y = np.where(has, np.clip(m1y / safe, lo_y, hi_y), grid.input_ay[None, :])
    return abar_x, abar_y


def moment_tables(
    grid: SfrsGrid, params: torch.Tensor | NDArray[np.float64], betas: Sequence[float],
    belief: torch.Tensor | NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
           NDArray[np.float64], NDArray[np.float64]]:
    """(ptilde, abar_x, abar_y [steps, nu], mean_ax, mean_ay [steps]) of a prediction
    [6, modes, steps] on the bounded input cells (numpy, compiled)."""
    p = np.ascontiguousarray(
        params.detach().cpu().numpy() if isinstance(params, torch.Tensor) else params,
        dtype=np.float64)
    b = np.ascontiguousarray(
        belief.detach().cpu().numpy() if isinstance(belief, torch.Tensor) else belief,
        dtype=np.float64).reshape(-1)
    steps = p.shape[2]
    ex, ey = _bounded_edges(grid)
    ptilde = np.empty((steps, grid.nu))
    m1x = np.empty((steps, grid.nu))
    m1y = np.empty((steps, grid.nu))
    mean_ax = np.empty(steps)
    mean_ay = np.empty(steps)
    mixture_moment_tables(p, np.asarray(betas, dtype=np.float64).reshape(-1), b, ex, ey,
                          ptilde, m1x, m1y, mean_ax, mean_ay)
    abar_x, abar_y = cell_means(grid, ptilde, m1x, m1y)
    return ptilde, abar_x, abar_y, mean_ax, mean_ay


def psrs_mean_tables(
    grid: SfrsGrid, params: torch.Tensor, betas: Sequence[float], belief: torch.Tensor
) -> InputTables:
    """Eq. (u) tables with the cells' conditional mean accelerations (``InputTables.abar_*``)."""
    from reach_risk_ros.core.sfrs.inputs import input_tables  # noqa: PLC0415 (cycle-free)

    ptilde, abar_x, abar_y, mean_ax, mean_ay = moment_tables(grid, params, betas, belief)
    dev = grid.device
    tables = input_tables(grid, torch.from_numpy(ptilde).to(dev),
                          torch.from_numpy(mean_ax).to(dev), torch.from_numpy(mean_ay).to(dev),
                          build_explicit=False)
    return InputTables(tables.ptilde, {}, tables.mean_ax, tables.mean_ay,
                       tables.fallback_steps, torch.from_numpy(abar_x).to(dev),
                       torch.from_numpy(abar_y).to(dev))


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
    ix, iy = grid.position_cell(0.0, 0.0)
    if not grid.contains_position(ix, iy):
        raise OutOfGridError("the SFRS origin (0, 0) is not a cell of the grid")
    cells = []
    for name, v, axis, values in (("vx", vx_mps, c.vx_mps, grid.vx_values),
                                  ("vy", vy_mps, c.vy_mps, grid.vy_values)):
        lo, hi = float(values[0]), float(values[-1])
        if not (math.isfinite(v) and lo - 1e-9 <= v <= hi + 1e-9):
            raise OutOfGridError(f"{name} = {v:.3f} m/s lies outside the SFRS grid [{lo}, {hi}]")
        cells.append(min(max(math.floor((v - axis.min) / axis.step + 0.5), 0), len(values) - 1))
    ivx, ivy = cells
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
def _overlap(x: float, y: float, ex: float, ey: float, hx: float, hy: float,
             bx: float, by: float) -> float:
    """Share of a box of half-size (bx, by) at (x, y) inside the rectangle of half-size
    (hx, hy) at (ex, ey); with bx = by = 0 the strict point test |x - ex| < hx, |y - ey| < hy."""
    if bx > 0.0:
        fx = max(0.0, min(x + bx, ex + hx) - max(x - bx, ex - hx)) / (2.0 * bx)
    else:
        fx = 1.0 if abs(x - ex) < hx else 0.0
    if fx == 0.0:
        return 0.0
    if by > 0.0:
        fy = max(0.0, min(y + by, ey + hy) - max(y - by, ey - hy)) / (2.0 * by)
    else:
        fy = 1.0 if abs(y - ey) < hy else 0.0
    return fx * fy


@njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
def _propagate_means(  # noqa: PLR0912, PLR0915, PLR0917 (one compiled loop, positional arrays)
    start: NDArray[np.float64],
    axes: NDArray[np.float64],
    shape: NDArray[np.int64],
    shift_vx: NDArray[np.int64],
    shift_vy: NDArray[np.int64],
    admissible: NDArray[np.float64],
    ptilde: NDArray[np.float64],
    abar_x: NDArray[np.float64],
    abar_y: NDArray[np.float64],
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

    ``start`` [6]: linear state index, probability, offsets x, y, vx, vy. ``axes`` [9]: x_min,
    x_step, y_min, y_step, vx_min, vx_step, vy_min, vy_step, dt. ``shape`` [4]: nx, ny, nvx,
    nvy. ``admissible`` [nw, nu] (0 / 1); ``ptilde``, ``abar_x``, ``abar_y`` [steps, nu];
    ``fallback`` [3 + 2 steps + 2 nu] as ``kernel._eq_u_row``. ``region`` [steps, 6]: ego x, y,
    half sizes hx, hy of the Minkowski sum, smoothing bx, by. Scratch: ``acc`` [n_states, 5]
    (zero on entry and exit), ``mark`` [n_states] (False), ``touched`` [n_states].
    Outputs: ``out_positions`` [steps, nx * ny], ``out_left``, ``out_hit`` [steps],
    ``out_moments`` [steps, 5] (mass, sum p x, sum p y, sum p x^2, sum p y^2 of the states).
    The last step is not merged into states: its masses are counted where they land (what
    P_col, the marginal and the moments need).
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
    floor = fallback[0]
    step_ax = fallback[1]
    step_ay = fallback[2]
    src_i = np.empty(1, np.int64)
    src = np.empty((1, 5))
    src_i[0] = int(start[0])
    for c in range(5):
        src[0, c] = start[1 + c]
    n_src = 1
    for k in range(steps):
        n_t = 0
        left = 0.0
        last = k == steps - 1
        ex, ey, hx, hy, bx, by = (region[k, 0], region[k, 1], region[k, 2], region[k, 3],
                                  region[k, 4], region[k, 5])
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
            y = y_min + iy * y_step + src[s, 2]
            vx = vx_min + ivx * vx_step + src[s, 3]
            vy = vy_min + ivy * vy_step + src[s, 4]
            if w_step[w] != k:  # the row of this velocity pair at this step, once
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
                    for u in range(nu):
                        if admissible[w, u] > 0.0 and ptilde[k, u] > cut:
                            kept += ptilde[k, u]
                    total = kept
                w_total[w] = total
                w_only[w] = only
            total = w_total[w]
            only = w_only[w]
            cut = total * PRUNE_SHARE
            for u in range(nu):
                if only >= 0:
                    if u != only:
                        continue
                    q = p
                    ax = fallback[3 + 2 * steps + u]
                    ay = fallback[3 + 2 * steps + nu + u]
                else:
                    if admissible[w, u] == 0.0 or ptilde[k, u] <= cut:
                        continue
                    q = p * ptilde[k, u] / total
                    ax = abar_x[k, u]
                    ay = abar_y[k, u]
                jvx = ivx + shift_vx[u]
                jvy = ivy + shift_vy[u]
                if jvx < 0 or jvx >= nvx or jvy < 0 or jvy >= nvy:
                    left += q
                    continue
                vxn = vx + ax * dt
                vyn = vy + ay * dt
                xn = x + (vx + vxn) * dt / 2.0
                yn = y + (vy + vyn) * dt / 2.0
                jx = int(math.floor((xn - x_min) / x_step + 0.5))
                jy = int(math.floor((yn - y_min) / y_step + 0.5))
                if jx < 0 or jx >= nx or jy < 0 or jy >= ny:
                    left += q
                    continue
                if last:  # the last step needs no merged states: its masses directly
                    out_positions[k, jx * ny + jy] += q
                    hit += q * _overlap(xn, yn, ex, ey, hx, hy, bx, by)
                    out_moments[k, 0] += q
                    out_moments[k, 1] += q * xn
                    out_moments[k, 2] += q * yn
                    out_moments[k, 3] += q * xn * xn
                    out_moments[k, 4] += q * yn * yn
                    continue
                j = ((jx * ny + jy) * nvx + jvx) * nvy + jvy
                if not mark[j]:
                    mark[j] = True
                    touched[n_t] = j
                    n_t += 1
                acc[j, 0] += q
                acc[j, 1] += q * (xn - (x_min + jx * x_step))
                acc[j, 2] += q * (yn - (y_min + jy * y_step))
                acc[j, 3] += q * (vxn - (vx_min + jvx * vx_step))
                acc[j, 4] += q * (vyn - (vy_min + jvy * vy_step))
        out_left[k] = left
        if last:
            out_hit[k] = hit
            break
        src_i = np.empty(n_t, np.int64)
        src = np.empty((n_t, 5))
        hit = 0.0
        for t in range(n_t):
            j = touched[t]
            p = acc[j, 0]
            src_i[t] = j
            src[t, 0] = p
            for c in range(1, 5):
                src[t, c] = acc[j, c] / p if p > 0.0 else 0.0
                acc[j, c] = 0.0
            acc[j, 0] = 0.0
            mark[j] = False
            pos = j // nw
            jx = pos // ny
            jy = pos % ny
            out_positions[k, pos] += p
            x = x_min + jx * x_step + src[t, 1]
            y = y_min + jy * y_step + src[t, 2]
            hit += p * _overlap(x, y, ex, ey, hx, hy, bx, by)
            out_moments[k, 0] += p
            out_moments[k, 1] += p * x
            out_moments[k, 2] += p * y
            out_moments[k, 3] += p * x * x
            out_moments[k, 4] += p * y * y
        out_hit[k] = hit
        n_src = n_t


def _fallback_data(grid: SfrsGrid, tables: InputTables) -> NDArray[np.float64]:
    c = grid.config
    return np.concatenate([
        [ADMISSIBLE_MASS_FLOOR, c.ax_mps2.step, c.ay_mps2.step],
        tables.mean_ax.detach().cpu().numpy(), tables.mean_ay.detach().cpu().numpy(),
        grid.input_ax, grid.input_ay]).astype(np.float64)


def _abar(grid: SfrsGrid, tables: InputTables) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The tables' conditional means, or the cell centres (HSRS: discrete inputs as such)."""
    if tables.abar_x is not None and tables.abar_y is not None:
        return (np.ascontiguousarray(tables.abar_x.detach().cpu().numpy(), dtype=np.float64),
                np.ascontiguousarray(tables.abar_y.detach().cpu().numpy(), dtype=np.float64))
    steps = tables.steps
    return (np.ascontiguousarray(np.broadcast_to(grid.input_ax, (steps, grid.nu))),
            np.ascontiguousarray(np.broadcast_to(grid.input_ay, (steps, grid.nu))))


def region_table(
    ego_positions: Sequence[tuple[float, float]], half_x_m: float, half_y_m: float,
    smoothing: tuple[float, float],
) -> NDArray[np.float64]:
    """[steps, 6] rows (ego x, ego y, hx, hy, bx, by) for ``_propagate_means``."""
    return np.array([[x, y, half_x_m, half_y_m, smoothing[0], smoothing[1]]
                     for x, y in ego_positions], dtype=np.float64).reshape(-1, 6)


def _moments_to_stats(moments: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                             NDArray[np.float64]]:
    mass = np.where(moments[:, 0] > 0, moments[:, 0], 1.0)
    mean = moments[:, 1:3] / mass[:, None]
    var = np.maximum(moments[:, 3:5] / mass[:, None] - mean**2, 0.0)
    return mean, np.sqrt(var)


class MeanPropagator:
    """Compiled mean-offset propagation on one grid (CPU). Owns about 22 MB of scratch: one
    instance per thread."""

    def __init__(self, grid: SfrsGrid) -> None:
        self.grid = grid
        c = grid.config
        self.axes = np.array([c.x_m.min, c.x_m.step, c.y_m.min, c.y_m.step, c.vx_mps.min,
                              c.vx_mps.step, c.vy_mps.min, c.vy_mps.step, c.dt_s])
        self.shape = np.array([grid.nx, grid.ny, grid.nvx, grid.nvy], dtype=np.int64)
        self.shift_vx = np.ascontiguousarray(grid.shift_vx.cpu().numpy(), dtype=np.int64)
        self.shift_vy = np.ascontiguousarray(grid.shift_vy.cpu().numpy(), dtype=np.int64)
        self.admissible = np.ascontiguousarray(grid.admissible_f64.cpu().numpy())
        self.acc = np.zeros((grid.n_states, 5))
        self.mark = np.zeros(grid.n_states, dtype=np.bool_)
        self.touched = np.empty(grid.n_states, dtype=np.int64)

    def propagate(
        self, start: MeanStart, tables: InputTables, region: NDArray[np.float64]
    ) -> MeanPropagation:
        """Propagate ``start`` over the steps of ``tables``; ``region`` from ``region_table``."""
        g = self.grid
        steps = tables.steps
        abar_x, abar_y = _abar(g, tables)
        first = np.array([((start.ix * g.ny + start.iy) * g.nvx + start.ivx) * g.nvy
                          + start.ivy, 1.0, *start.offsets], dtype=np.float64)
        out_positions = np.zeros((steps, g.nx * g.ny))
        out_left = np.zeros(steps)
        out_hit = np.zeros(steps)
        out_moments = np.zeros((steps, 5))
        _propagate_means(
            first, self.axes, self.shape, self.shift_vx, self.shift_vy, self.admissible,
            np.ascontiguousarray(tables.ptilde.detach().cpu().numpy(), dtype=np.float64),
            abar_x, abar_y, _fallback_data(g, tables), np.ascontiguousarray(region),
            self.acc, self.mark, self.touched, out_positions, out_left, out_hit, out_moments)
        mean, std = _moments_to_stats(out_moments)
        return MeanPropagation(
            torch.from_numpy(out_positions.reshape(steps, g.nx, g.ny)),
            torch.from_numpy(out_left), torch.from_numpy(np.minimum(out_hit, 1.0)), mean, std)


def propagate_means_torch(  # noqa: PLR0915 (one algorithm, kept in one place)
    grid: SfrsGrid, start: MeanStart, tables: InputTables, region: NDArray[np.float64]
) -> MeanPropagation:
    """The same algorithm as ``MeanPropagator`` vectorised in torch on ``grid.device`` (GPUs;
    the reference the compiled kernel is tested against)."""
    g = grid
    c = g.config
    dev = g.device
    f64 = torch.float64
    steps = tables.steps
    abar_x_np, abar_y_np = _abar(g, tables)
    abar_x = torch.as_tensor(abar_x_np, device=dev)
    abar_y = torch.as_tensor(abar_y_np, device=dev)
    ptilde = tables.ptilde.to(dev, f64)
    adm = g.admissible_f64
    idx = torch.tensor([((start.ix * g.ny + start.iy) * g.nvx + start.ivx) * g.nvy + start.ivy],
                       device=dev)
    state = torch.tensor([[1.0, *start.offsets]], dtype=f64, device=dev)  # [S, 5]
    positions, left_all, hits, moments = [], [], [], []
    reg = torch.as_tensor(region, dtype=f64, device=dev)
    for k in range(steps):
        w = idx % g.nw
        pos = idx // g.nw
        ix, iy = (pos // g.ny).to(f64), (pos % g.ny).to(f64)  # int * float would be float32
        ivx, ivy = w // g.nvy, w % g.nvy
        x = c.x_m.min + ix * c.x_m.step + state[:, 1]
        y = c.y_m.min + iy * c.y_m.step + state[:, 2]
        vx = c.vx_mps.min + ivx.to(f64) * c.vx_mps.step + state[:, 3]
        vy = c.vy_mps.min + ivy.to(f64) * c.vy_mps.step + state[:, 4]
        rows = adm[w] * ptilde[k]  # [S, nu]
        total = rows.sum(dim=1)
        usable = total > ADMISSIBLE_MASS_FLOOR
        rows = torch.where(rows > total[:, None] * PRUNE_SHARE, rows, 0.0)
        total = rows.sum(dim=1)
        q = rows * (state[:, 0] / torch.where(usable, total, 1.0))[:, None]
        ax = abar_x[k].expand_as(q).clone()
        ay = abar_y[k].expand_as(q).clone()
        if not bool(usable.all()):
            dist = (((g.input_ax_t - tables.mean_ax[k]) / c.ax_mps2.step) ** 2
                    + ((g.input_ay_t - tables.mean_ay[k]) / c.ay_mps2.step) ** 2)
            bad = (~usable).nonzero().flatten()
            nearest = torch.where(g.admissible[w[bad]], dist, math.inf).argmin(dim=1)
            q[bad] = 0.0
            q[bad, nearest] = state[bad, 0]
            ax[bad, nearest] = g.input_ax_t[nearest]
            ay[bad, nearest] = g.input_ay_t[nearest]
        jvx = ivx[:, None] + g.shift_vx[None, :]
        jvy = ivy[:, None] + g.shift_vy[None, :]
        vxn = vx[:, None] + ax * c.dt_s
        vyn = vy[:, None] + ay * c.dt_s
        xn = x[:, None] + (vx[:, None] + vxn) * c.dt_s / 2.0
        yn = y[:, None] + (vy[:, None] + vyn) * c.dt_s / 2.0
        jx = torch.floor((xn - c.x_m.min) / c.x_m.step + 0.5).to(torch.int64)
        jy = torch.floor((yn - c.y_m.min) / c.y_m.step + 0.5).to(torch.int64)
        inside = ((jvx >= 0) & (jvx < g.nvx) & (jvy >= 0) & (jvy < g.nvy)
                  & (jx >= 0) & (jx < g.nx) & (jy >= 0) & (jy < g.ny))
        used = inside & (q > 0)
        left_all.append((q * (~inside)).sum())
        qu = q[used]
        if k == steps - 1:  # as the kernel: the last step's masses where they land, unmerged
            mass = qu
            pos = (jx * g.ny + jy)[used]
            px, py = xn[used], yn[used]
        else:
            j = (((jx * g.ny + jy) * g.nvx + jvx) * g.nvy + jvy)[used]
            contrib = torch.stack([
                qu,
                qu * (xn[used] - (c.x_m.min + jx[used].to(f64) * c.x_m.step)),
                qu * (yn[used] - (c.y_m.min + jy[used].to(f64) * c.y_m.step)),
                qu * (vxn[used] - (c.vx_mps.min + jvx[used].to(f64) * c.vx_mps.step)),
                qu * (vyn[used] - (c.vy_mps.min + jvy[used].to(f64) * c.vy_mps.step)),
            ], dim=1)
            idx, inverse = torch.unique(j, return_inverse=True)
            summed = torch.zeros(len(idx), 5, dtype=f64, device=dev).index_add_(
                0, inverse, contrib)
            mass = summed[:, 0]
            state = torch.cat([mass[:, None], summed[:, 1:] / mass[:, None]], dim=1)
            pos = idx // g.nw
            px = c.x_m.min + (pos // g.ny).to(f64) * c.x_m.step + state[:, 1]
            py = c.y_m.min + (pos % g.ny).to(f64) * c.y_m.step + state[:, 2]
        positions.append(torch.bincount(pos, weights=mass, minlength=g.nx * g.ny)
                         .reshape(g.nx, g.ny))
        ex, ey, hx, hy, bx, by = (float(v) for v in reg[k])
        fx = (((px + bx).clamp(max=ex + hx) - (px - bx).clamp(min=ex - hx)).clamp(min=0.0)
              / (2 * bx)) if bx > 0 else ((px - ex).abs() < hx).to(f64)
        fy = (((py + by).clamp(max=ey + hy) - (py - by).clamp(min=ey - hy)).clamp(min=0.0)
              / (2 * by)) if by > 0 else ((py - ey).abs() < hy).to(f64)
        hits.append((mass * fx * fy).sum())
        moments.append(torch.stack([mass.sum(), (mass * px).sum(), (mass * py).sum(),
                                    (mass * px * px).sum(), (mass * py * py).sum()]))
    mean, std = _moments_to_stats(torch.stack(moments).cpu().numpy())
    return MeanPropagation(torch.stack(positions), torch.stack(left_all),
                           torch.stack(hits).clamp(max=1.0), mean, std)
