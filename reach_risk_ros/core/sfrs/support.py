"""Cells an SFRS can reach at all: a cheap, exact test for P_col = 0 before building it.

For every initial velocity cell and step k, ``SupportBounds`` holds the range of x cells and of
y cells that any state of the grid Markov chain can occupy after k steps, whatever the input
probabilities: a dynamic programme over the velocity index of each axis with the grid's own
displacement tables (``disp`` plus one cell where ``split`` moves a share further), over every
input whether admissible or not. The support of p(k) therefore lies inside the box
[x_lo, x_hi] x [y_lo, y_hi] (a superset: admissibility and the joint coupling only remove
states). When the ego's occupancy H(k) misses that box at every step, every term
sum_{i in H(k)} p_i(k) of P_col is exactly 0 and the SFRS need not be built.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.core.sfrs.collision import PLUS_SHAPE
from reach_risk_ros.core.sfrs.grid import SfrsGrid, SnappedState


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

    def misses(self, state: SnappedState, ego_positions: Sequence[tuple[float, float]]) -> bool:
        """True when H(k) of the ego (x, y) [m, SFRS frame] per step lies outside the box of
        every step: then P_col is exactly 0 for this start state."""
        g = self.grid
        for (x_lo, x_hi, y_lo, y_hi), (x, y) in zip(self.boxes(state), ego_positions,
                                                     strict=True):
            cx, cy = g.position_cell(x, y)
            for dx, dy in PLUS_SHAPE:
                jx, jy = cx + dx, cy + dy
                if g.contains_position(jx, jy) and x_lo <= jx <= x_hi and y_lo <= jy <= y_hi:
                    return False
        return True
