"""Compiled CPU fast path of the sparse SFRS propagation (numba), same arithmetic as the torch one.

Why a compiled loop: ``SparsePropagator.step_padded`` evaluates p(k+1) = Phi(k) p(k) (eqs.
phi_u, transition-t) in separate vectorised passes (gather the offsets, multiply, bincount over
the index range, nonzero, gather), about 8 ns per (state, input, split cell) on one core. With
``position_rounding: split`` a psrs-5beta vehicle needs about 3 million of them (55 ms); this
module does each in one pass of a compiled loop.

What it computes is exactly ``SparsePropagator.propagate(start, tables)`` (positions after each
step and the mass leaving the grid per step; the last step only as a position marginal through
the displacement "slots"), on the same padded position grid, up to floating-point summation
order (tests: agreement to 1e-12 with the torch path and the dense reference).

Layout: padded position ``pos = (ix + pad_x) * nyp + (iy + pad_y)``, velocity pair ``w``; the
accumulator is w-major, ``acc[w * npos + pos]``, so the 2 x 2 split cells of one input lie in two
cache lines. States are kept sorted by (w, pos): the eq. (u) row of a velocity pair is computed
once per step, when the pair changes. The accumulator is owned by the propagator and returned to
zero by every step (so a ``CompiledPropagator`` must not be shared between threads).
"""

from __future__ import annotations

import numpy as np
import torch
from numba import njit
from numpy.typing import NDArray

from reach_risk_ros.core.sfrs.inputs import ADMISSIBLE_MASS_FLOOR, InputTables
from reach_risk_ros.core.sfrs.propagate import (
    Propagation,
    SparseDistribution,
    SparsePropagator,
)

_NO_POSITION = np.iinfo(np.int64).max


@njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
def _eq_u_row(  # noqa: PLR0917 (numba kernels take positional arrays)
    w: int,
    k: int,
    ptilde: NDArray[np.float64],
    admissible: NDArray[np.float64],
    explicit: NDArray[np.float64],
    is_explicit: NDArray[np.bool_],
    fallback: NDArray[np.float64],
    row: NDArray[np.float64],
) -> None:
    """Eq. (u) row p^u(w) of step k into ``row`` [nu] (factored form or an explicit table).

    Factored form with an admissible mass of at most ``ADMISSIBLE_MASS_FLOOR``: the one-hot
    row of the admissible input nearest to the step's mixture mean, in units of the input
    steps (first on ties), as ``inputs.normalised_input_table``. ``fallback`` [3 + 2 steps +
    2 nu]: floor, ax step, ay step [m/s^2], mean_ax, mean_ay [steps], input_ax, input_ay [nu]
    (``CompiledPropagator._tables``).
    """
    nu = row.shape[0]
    if is_explicit[k]:
        for u in range(nu):
            row[u] = explicit[k, w, u]
        return
    total = 0.0
    for u in range(nu):
        row[u] = admissible[w, u] * ptilde[k, u]
        total += row[u]
    if total > fallback[0]:
        inv = 1.0 / total
        for u in range(nu):
            row[u] *= inv
        return
    steps = ptilde.shape[0]
    mean_ax = fallback[3 + k]
    mean_ay = fallback[3 + steps + k]
    base = 3 + 2 * steps
    best = -1
    best_d = np.inf
    for u in range(nu):
        row[u] = 0.0
        if admissible[w, u] > 0.0:
            dx = (fallback[base + u] - mean_ax) / fallback[1]
            dy = (fallback[base + nu + u] - mean_ay) / fallback[2]
            d = dx * dx + dy * dy
            if best < 0 or d < best_d:
                best, best_d = u, d
    if best >= 0:
        row[best] = 1.0


@njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
def _spread_run(  # noqa: PLR0917 (numba kernels take positional arrays)
    src_pos: NDArray[np.int64],
    src_p: NDArray[np.float64],
    start: int,
    stop: int,
    ws: int,
    row: NDArray[np.float64],
    mass: float,
    nyp: int,
    nay: int,
    w_next: NDArray[np.int64],
    pos_offset: NDArray[np.int64],
    frac_x: NDArray[np.float64],
    frac_y: NDArray[np.float64],
    image: NDArray[np.float64],
    image_x: NDArray[np.float64],
    acc: NDArray[np.float64],
    lo: NDArray[np.int64],
    hi: NDArray[np.int64],
    npos: int,
) -> float:
    """One step of the states ``start:stop`` (all with velocity pair ``ws``) into ``acc``.

    The states' positions are drawn into a small dense image (their bounding box); per
    longitudinal input the image is split along x once (weights 1 - fx, fx), per input that
    result is split along y and added, scaled by p^u(ws), to the accumulator block of the next
    velocity pair. Same sums as the per-state 2 x 2 split, fewer scattered additions.
    Returns the mass whose next velocity leaves the velocity axes.
    """
    x0 = src_pos[start] // nyp
    x1 = src_pos[stop - 1] // nyp
    y0 = nyp
    y1 = 0
    for s in range(start, stop):
        iy = src_pos[s] % nyp
        y0 = min(y0, iy)
        y1 = max(y1, iy)
    bx = x1 - x0 + 1
    by = y1 - y0 + 1
    for i in range(bx):
        for j in range(by):
            image[i, j] = 0.0
    for s in range(start, stop):
        image[src_pos[s] // nyp - x0, src_pos[s] % nyp - y0] = src_p[s]
    origin = x0 * nyp + y0
    nax = row.shape[0] // nay
    left = 0.0
    for iax in range(nax):
        used = False
        for iay in range(nay):
            if row[iax * nay + iay] != 0.0:
                used = True
        if not used:
            continue
        fx = frac_x[ws, iax * nay]
        bxo = bx + 1 if fx > 0.0 else bx
        for i in range(bxo):
            for j in range(by):
                v = 0.0
                if i < bx:
                    v = (1.0 - fx) * image[i, j]
                if i >= 1:
                    v += fx * image[i - 1, j]
                image_x[i, j] = v
        for iay in range(nay):
            u = iax * nay + iay
            r = row[u]
            if r == 0.0:
                continue
            wn = w_next[ws, u]
            if wn < 0:
                left += mass * r
                continue
            fy = frac_y[ws, u]
            byo = by + 1 if fy > 0.0 else by
            target = origin + pos_offset[ws, u]
            base = wn * npos + target
            a = r * (1.0 - fy)
            b = r * fy
            for i in range(bxo):
                line = base + i * nyp
                acc[line] += a * image_x[i, 0]
                for j in range(1, by):
                    acc[line + j] += a * image_x[i, j] + b * image_x[i, j - 1]
                if byo > by:
                    acc[line + by] += b * image_x[i, by - 1]
            lo[wn] = min(lo[wn], target)
            last = target + (bxo - 1) * nyp + byo - 1
            hi[wn] = max(hi[wn], last)
    return left


@njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
def _propagate(  # noqa: PLR0917 (numba kernels take positional arrays)
    n0: int,
    pos_a: NDArray[np.int64],
    w_a: NDArray[np.int64],
    p_a: NDArray[np.float64],
    pos_b: NDArray[np.int64],
    w_b: NDArray[np.int64],
    p_b: NDArray[np.float64],
    acc: NDArray[np.float64],
    lo: NDArray[np.int64],
    hi: NDArray[np.int64],
    ptilde: NDArray[np.float64],
    admissible: NDArray[np.float64],
    explicit: NDArray[np.float64],
    is_explicit: NDArray[np.bool_],
    fallback: NDArray[np.float64],
    w_next: NDArray[np.int64],
    pos_offset: NDArray[np.int64],
    frac_x: NDArray[np.float64],
    frac_y: NDArray[np.float64],
    nyp: int,
    nay: int,
    slot_count: NDArray[np.int64],
    slot_offset: NDArray[np.int64],
    slot_of: NDArray[np.int64],
    combo_weight: NDArray[np.float64],
    position_inside: NDArray[np.bool_],
    npos: int,
    out_positions: NDArray[np.float64],
    out_left: NDArray[np.float64],
) -> None:
    """All steps; the start is in the ``_a`` buffers (n0 states sorted by (w, pos)).

    ``out_positions`` [steps, npos]: padded position marginal after each step;
    ``out_left`` [steps]: mass leaving the grid (velocity axes or positions) in each step.
    """
    steps, nu = ptilde.shape
    nw = w_next.shape[0]
    row = np.empty(nu)
    npx = npos // nyp + 1
    image = np.zeros((npx, nyp + 1))
    image_x = np.zeros((npx, nyp + 1))
    collapsed = np.empty(slot_offset.shape[1])
    n = n0
    src_pos, src_w, src_p = pos_a, w_a, p_a
    dst_pos, dst_w, dst_p = pos_b, w_b, p_b
    for k in range(steps):
        left = 0.0
        final = k == steps - 1
        start = 0
        while start < n:  # one run of states with the same velocity pair ws
            ws = src_w[start]
            stop = start + 1
            while stop < n and src_w[stop] == ws:
                stop += 1
            _eq_u_row(ws, k, ptilde, admissible, explicit, is_explicit, fallback, row)
            mass = 0.0
            for s in range(start, stop):
                mass += src_p[s]
            if final:
                n_slots = slot_count[ws]
                for sl in range(n_slots):
                    collapsed[sl] = 0.0
                for u in range(nu):
                    r = row[u]
                    if r == 0.0:
                        continue
                    if w_next[ws, u] < 0:
                        left += mass * r
                        continue
                    for c in range(4):
                        sl = slot_of[ws, u, c]
                        if sl >= 0:
                            collapsed[sl] += r * combo_weight[ws, u, c]
                for s in range(start, stop):
                    ps = src_p[s]
                    pp = src_pos[s]
                    for sl in range(n_slots):
                        out_positions[k, pp + slot_offset[ws, sl]] += ps * collapsed[sl]
                start = stop
                continue
            left += _spread_run(
                src_pos, src_p, start, stop, ws, row, mass, nyp, nay, w_next, pos_offset,
                frac_x, frac_y, image, image_x, acc, lo, hi, npos,
            )
            start = stop
        if final:
            for q in range(npos):
                if not position_inside[q]:
                    left += out_positions[k, q]
            out_left[k] = left
            break
        # compaction: the next states in (w, pos) order, the accumulator back to zero
        m = 0
        for wn in range(nw):
            if hi[wn] < 0:
                continue
            for q in range(lo[wn], hi[wn] + 1):
                v = acc[wn * npos + q]
                if v != 0.0:
                    acc[wn * npos + q] = 0.0
                    if position_inside[q]:
                        dst_pos[m] = q
                        dst_w[m] = wn
                        dst_p[m] = v
                        m += 1
                        out_positions[k, q] += v
                    else:
                        left += v
            lo[wn] = _NO_POSITION
            hi[wn] = -1
        out_left[k] = left
        n = m
        src_pos, dst_pos = dst_pos, src_pos
        src_w, dst_w = dst_w, src_w
        src_p, dst_p = dst_p, src_p


class CompiledPropagator:
    """The compiled CPU fast path of a ``SparsePropagator`` (float64, one thread).

    ``propagate(start, tables)`` returns the same ``Propagation`` as
    ``SparsePropagator.propagate(start, tables)`` with ``states=()``.
    """

    def __init__(self, propagator: SparsePropagator) -> None:
        g = propagator.grid
        if g.device.type != "cpu":
            raise ValueError("CompiledPropagator runs on the CPU; use SparsePropagator on GPUs")
        self.propagator = propagator
        self.grid = g
        nyp = propagator.nyp
        self.npos = propagator.nxp * nyp
        w = np.arange(g.nw)
        ivx, ivy = w // g.nvy, w % g.nvy
        disp_x = g.disp_x.numpy()[ivx]  # [nw, nu]
        disp_y = g.disp_y.numpy()[ivy]
        self.pos_offset = np.ascontiguousarray(disp_x * nyp + disp_y, dtype=np.int64)
        shift = (g.shift_vx * g.nvy + g.shift_vy).numpy()
        inside = g.velocity_inside.numpy()
        self.w_next = np.where(inside, w[:, None] + shift[None, :], -1).astype(np.int64)
        #: share moved one cell further along x / y per (w, u) (0 with nearest rounding)
        self.frac_x = np.ascontiguousarray(g.frac_x.numpy()[ivx], dtype=np.float64)
        self.frac_y = np.ascontiguousarray(g.frac_y.numpy()[ivy], dtype=np.float64)
        # the 2 x 2 split cells (bx, by) = (0, 0), (1, 0), (0, 1), (1, 1) of SparsePropagator
        # and their weights [nw, nu, 4]; nearest rounding: everything on the first
        self.combo_offset = np.array([0, nyp, 1, nyp + 1], dtype=np.int64)
        if propagator.combo_weight is not None:
            self.combo_weight = np.ascontiguousarray(propagator.combo_weight.numpy())
        else:
            self.combo_weight = np.zeros((g.nw, g.nu, 4))
            self.combo_weight[..., 0] = 1.0
        self._build_slots()
        self.admissible = np.ascontiguousarray(g.admissible_f64.numpy())
        self.position_inside = np.ascontiguousarray(propagator.position_inside.numpy())
        self.acc = np.zeros(g.nw * self.npos)
        self.lo = np.full(g.nw, _NO_POSITION, dtype=np.int64)
        self.hi = np.full(g.nw, -1, dtype=np.int64)
        capacity = g.n_states
        self.buffers = [
            (np.empty(capacity, np.int64), np.empty(capacity, np.int64), np.empty(capacity))
            for _ in range(2)
        ]
        self._warm_up()

    def _warm_up(self) -> None:
        """Compile (or load numba's on-disk cache of) the kernel now, not on the first frame:
        about 4 s the first time on a machine, 0.4 s from the cache afterwards."""
        g = self.grid
        ptilde = torch.full((2, g.nu), 1.0 / g.nu, dtype=torch.float64)
        zero = torch.zeros(2, dtype=torch.float64)
        w = g.nw // 2
        start = SparseDistribution(torch.tensor([(g.nx // 2 * g.ny + g.ny // 2) * g.nw + w]),
                                   torch.ones(1, dtype=torch.float64))
        self.propagate(start, InputTables(ptilde, {}, zero, zero))

    def _build_slots(self) -> None:
        """Distinct final-step position offsets per velocity pair and the slot of each split
        cell of each input (the last step needs only the position marginal)."""
        g = self.grid
        targets = self.pos_offset[:, :, None] + self.combo_offset[None, None, :]  # [nw, nu, C]
        used = self.combo_weight > 0.0
        per_w = [np.unique(targets[w][used[w]]) for w in range(g.nw)]
        n_slots = max(len(v) for v in per_w)
        self.slot_count = np.array([len(v) for v in per_w], dtype=np.int64)
        self.slot_offset = np.zeros((g.nw, n_slots), dtype=np.int64)
        #: [nw, nu, 4]: slot of each split cell of each input (-1 where its weight is 0)
        self.slot_of = np.full((g.nw, g.nu, targets.shape[2]), -1, dtype=np.int64)
        for w, values in enumerate(per_w):
            self.slot_offset[w, : len(values)] = values
            index = np.searchsorted(values, targets[w])  # [nu, C]
            self.slot_of[w] = np.where(used[w], index, -1)

    def _tables(
        self, tables: InputTables | torch.Tensor
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64]]:
        """(ptilde [steps, nu], explicit tables, which steps are explicit, fallback data)."""
        g = self.grid
        if isinstance(tables, InputTables):
            steps = tables.steps
            ptilde = tables.ptilde.detach().cpu().numpy()
            means = (tables.mean_ax.detach().cpu().numpy(), tables.mean_ay.detach().cpu().numpy())
            is_explicit = np.array([k in tables.explicit for k in range(steps)])
            explicit = np.zeros((steps, g.nw, g.nu) if is_explicit.any() else (steps, 1, 1))
            for k, table in tables.explicit.items():
                explicit[k] = table.detach().cpu().numpy()
        else:
            steps = int(tables.shape[0])
            ptilde = np.zeros((steps, g.nu))
            is_explicit = np.ones(steps, dtype=bool)
            explicit = tables.detach().cpu().numpy()
            means = (np.zeros(steps), np.zeros(steps))
        if not means[0].shape == means[1].shape == (steps,):
            raise ValueError(f"mean_ax / mean_ay must have shape ({steps},), got "
                             f"{means[0].shape} / {means[1].shape}")
        c = g.config
        fallback = np.concatenate([
            [ADMISSIBLE_MASS_FLOOR, c.ax_mps2.step, c.ay_mps2.step], means[0], means[1],
            g.input_ax, g.input_ay]).astype(np.float64)
        return (np.ascontiguousarray(ptilde, dtype=np.float64),
                np.ascontiguousarray(explicit, dtype=np.float64), is_explicit, fallback)

    def propagate(
        self, start: SparseDistribution, tables: InputTables | torch.Tensor
    ) -> Propagation:
        """Positions [steps, nx, ny] after each step and left-grid mass [steps] (eqs. as
        ``SparsePropagator.propagate`` with ``full_final=False``)."""
        g = self.grid
        prop = self.propagator
        ptilde, explicit, is_explicit, fallback = self._tables(tables)
        steps = ptilde.shape[0]
        padded = prop.to_padded(start.index).numpy()
        w0, pos0 = padded % g.nw, padded // g.nw
        order = np.lexsort((pos0, w0))
        (pos_a, w_a, p_a), (pos_b, w_b, p_b) = self.buffers
        n0 = len(order)
        pos_a[:n0], w_a[:n0] = pos0[order], w0[order]
        p_a[:n0] = start.prob.detach().cpu().numpy()[order]
        out_positions = np.zeros((steps, self.npos))
        out_left = np.zeros(steps)
        _propagate(
            n0, pos_a, w_a, p_a, pos_b, w_b, p_b, self.acc, self.lo, self.hi,
            ptilde, self.admissible, explicit, is_explicit, fallback, self.w_next,
            self.pos_offset,
            self.frac_x, self.frac_y, prop.nyp, g.nay, self.slot_count, self.slot_offset,
            self.slot_of, self.combo_weight, self.position_inside, self.npos, out_positions,
            out_left,
        )
        grid_view = out_positions.reshape(steps, prop.nxp, prop.nyp)[
            :, prop.pad_x : prop.pad_x + g.nx, prop.pad_y : prop.pad_y + g.ny
        ]
        return Propagation(
            torch.from_numpy(np.ascontiguousarray(grid_view)),
            torch.from_numpy(out_left),
            (),
        )
