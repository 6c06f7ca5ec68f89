"""Cells an SFRS can reach at all: a cheap, exact test for P_col = 0 before building it.

For every initial velocity cell and step k, ``SupportBounds`` holds the range of x cells and of
y cells that any state of the grid Markov chain can occupy after k steps, whatever the input
probabilities: a dynamic programme over the velocity index of each axis with the grid's own
displacement tables (``disp`` plus one cell where ``split`` moves a share further), over every
input whether admissible or not. The support of p(k) therefore lies inside the box
[x_lo, x_hi] x [y_lo, y_hi] (a superset: admissibility and the joint coupling only remove
states). When no cell of positive H(k) weight (the Minkowski rectangle of the two bodies,
``collision.py``) lies in that box at any step, every term of P_col is exactly 0 and the SFRS
need not be built. ``misses_continuous`` is the same test for the mean-offset scheme.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.core.sfrs.collision import DEFAULT_HALF_EXTENTS
from reach_risk_ros.core.sfrs.grid import SfrsGrid, SnappedState, input_cell_edges


def _axis_ranges(
    disp: NDArray[np.int64], reach: NDArray[np.int64], shift: NDArray[np.int64], steps: int
) -> NDArray[np.int64]:
    """[n_velocity, steps, 2]: min and max cell offset after k = 1..steps steps per start cell
    ((1, 0), an empty range, once no state is left).

    ``disp`` [nv, nu]: cell displacement (floor); ``reach`` [nv, nu]: 1 where a share moves one
    cell further; ``shift`` [nu]: velocity-cell shift of each input.
    """
    nv = disp.shape[0]
    big = np.iinfo(np.int64).max // 4
    out = np.zeros((nv, steps, 2), dtype=np.int64)
    target = np.arange(nv)[:, None] + shift[None, :]  # [nv, nu]
    valid = (target >= 0) & (target < nv)
    for start in range(nv):
        lo = np.full(nv, big)
        hi = np.full(nv, -big)
        lo[start] = hi[start] = 0
        for k in range(steps):
            new_lo = np.full(nv, big)
            new_hi = np.full(nv, -big)
            alive = lo < big
            for v in np.nonzero(alive)[0]:
                t = target[v][valid[v]]
                np.minimum.at(new_lo, t, lo[v] + disp[v][valid[v]])
                np.maximum.at(new_hi, t, hi[v] + disp[v][valid[v]] + reach[v][valid[v]])
            lo, hi = new_lo, new_hi
            if not (lo < big).any():
                # every input leaves the velocity axis: no state is left from step k on; the
                # empty range lo > hi (a box that contains no cell; merged with other start
                # cells in ``boxes`` it only widens theirs, still a superset)
                out[start, k:] = (1, 0)
                break
            out[start, k] = (lo[lo < big].min(), hi[hi > -big].max())
    return out


class SupportBounds:
    """Per start velocity cell, the x / y cell ranges reachable after each step (see module)."""

    def __init__(self, grid: SfrsGrid) -> None:
        self.grid = grid
        reach_x = (grid.frac_x.numpy() > 0).astype(np.int64)
        reach_y = (grid.frac_y.numpy() > 0).astype(np.int64)
        #: per start velocity cell and step k: [lo, hi] cell offsets, nested lists [nv][steps][2]
        self.x = _axis_ranges(grid.disp_x.numpy(), reach_x, grid.shift_vx.numpy(),
                              grid.steps).tolist()
        self.y = _axis_ranges(grid.disp_y.numpy(), reach_y, grid.shift_vy.numpy(),
                              grid.steps).tolist()
        c = grid.config
        #: (lowest, highest) bounded input [m/s^2] of ax and ay (``misses_continuous``)
        self._input_bounds = tuple((float(e[0]), float(e[-1])) for e in (
            input_cell_edges(c.ax_mps2, True), input_cell_edges(c.ay_mps2, True)))

    def boxes(self, state: SnappedState) -> list[tuple[int, int, int, int]]:
        """Per step, (ix_lo, ix_hi, iy_lo, iy_hi) containing the support of p(k). Plain Python:
        ``misses`` calls it for every vehicle of every frame."""
        g = self.grid
        starts = []
        for index in state.indices:
            rest, ivy = divmod(index, g.nvy)
            rest, ivx = divmod(rest, g.nvx)
            ix, iy = divmod(rest, g.ny)
            starts.append((ix, iy, self.x[ivx], self.y[ivy]))
        return [(min(ix + xr[k][0] for ix, _, xr, _ in starts),
                 max(ix + xr[k][1] for ix, _, xr, _ in starts),
                 min(iy + yr[k][0] for _, iy, _, yr in starts),
                 max(iy + yr[k][1] for _, iy, _, yr in starts)) for k in range(g.steps)]

    def misses(
        self, state: SnappedState, ego_positions: Sequence[tuple[float, float]],
        half: tuple[float, float] = DEFAULT_HALF_EXTENTS,
    ) -> bool:
        """True when H(k) of the ego (x, y) [m, SFRS frame] per step (the Minkowski rectangle
        of half sizes ``half``, area-weighted cells) has no cell of positive weight inside the
        box of any step: then P_col is exactly 0 for this start state."""
        g = self.grid
        c = g.config
        hx, hy = half
        for (bx_lo, bx_hi, by_lo, by_hi), (x, y) in zip(self.boxes(state), ego_positions,
                                                         strict=True):
            x_lo, y_lo = max(bx_lo, 0), max(by_lo, 0)
            x_hi, y_hi = min(bx_hi, g.nx - 1), min(by_hi, g.ny - 1)
            if x_lo > x_hi or y_lo > y_hi:
                continue
            # a cell has positive weight iff its open square meets the open rectangle
            box_x = (g.x_values[x_lo] - c.x_m.step / 2, g.x_values[x_hi] + c.x_m.step / 2)
            box_y = (g.y_values[y_lo] - c.y_m.step / 2, g.y_values[y_hi] + c.y_m.step / 2)
            if box_x[0] < x + hx and box_x[1] > x - hx and box_y[0] < y + hy and box_y[1] > y - hy:
                return False
        return True

    def misses_continuous(
        self, vx_mps: float, vy_mps: float, ego_positions: Sequence[tuple[float, float]],
        half: tuple[float, float] = DEFAULT_HALF_EXTENTS,
        smoothing: tuple[float, float] = (0.0, 0.0),
    ) -> bool:
        """The test for the mean-offset scheme (``moments.py``): its states sit at continuous
        mean positions reached by eq. (propagate) with accelerations inside the bounded input
        range [a_min - step/2, a_max + step/2] (merging takes convex combinations, so the
        extreme accelerations bound every mean). True when, at every step, the interval of
        reachable x or of reachable y, widened by ``smoothing`` (the cap of the box a state's
        mass is spread over in the collision test, ``moments.BOX_CAP_CELLS``), misses the open
        rectangle."""
        g = self.grid
        c = g.config
        g.initial_state(vx_mps, vy_mps)  # OutOfGridError outside the velocity axes or not finite
        dt = c.dt_s
        bounds = self._input_bounds
        hx, hy = half
        for k, (ex, ey) in enumerate(ego_positions, start=1):
            # position after k steps of constant a: v0 k dt + a (k dt)^2 / 2 (eq. propagate is
            # exact for piecewise-constant accelerations and monotone in each of them)
            t = k * dt
            xs = [vx_mps * t + a * t * t / 2 for a in bounds[0]]
            ys = [vy_mps * t + a * t * t / 2 for a in bounds[1]]
            if (min(xs) - smoothing[0] < ex + hx and max(xs) + smoothing[0] > ex - hx
                    and min(ys) - smoothing[1] < ey + hy and max(ys) + smoothing[1] > ey - hy):
                return False
        return True
