"""Compiled value-table lookups: one numba loop over the states instead of many small numpy
operations.

:func:`table_values` computes what ``ValueTable`` computes with numpy (``_values_numpy``, the
reference the tests compare against): for each state the cell and fractions (the same
truncation and clipping), then per touched face of the smallest-face axes the multilinear
value in the linear axes, along a curvature-bounded axis the second-difference bound of
``LookupRule`` (the smaller face in the first and last cell, and behind the ego's centre when
``ahead_only``), and the smallest touched face. With no smallest-face and no curvature axis it
is the plain multilinear value. Sums run in float64 over the float32 table, in another order
than numpy's, so results agree to rounding (1e-12 m in the tests), not bit for bit.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray


@njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
def table_values(  # noqa: PLR0917 (numba kernels take positional arrays)
    flat: NDArray[np.float32],
    lo: NDArray[np.float64],
    inv_step: NDArray[np.float64],
    n: NDArray[np.int64],
    strides: NDArray[np.int64],
    states: NDArray[np.float64],
    linear_axes: NDArray[np.int64],
    min_axes: NDArray[np.int64],
    curv_axis: int,
    ahead_only: bool,
    node_snap: float,
    tolerance: float,
    values: NDArray[np.float64],
    inside: NDArray[np.bool_],
) -> None:
    """Fill ``values`` (N,) [m] and ``inside`` (N,) for ``states`` (N, 5).

    flat: the table's float32 values, row-major over ``n`` (5,) nodes; lo, inv_step: the
    grid's first node and 1 / step per axis; strides (5,) int64; linear_axes, min_axes: int64
    axis lists (together with curv_axis, -1 for none, every axis once); node_snap: along a
    smallest-face or curvature axis a fraction this close to a node counts as on it;
    tolerance: of the domain test, in cells. Outside the domain the nearest cell is
    extrapolated, as with numpy (callers use ``inside``).
    """
    cell = np.empty(5, np.int64)
    frac = np.empty(5, np.float64)
    n_lin = linear_axes.shape[0]
    n_min = min_axes.shape[0]
    stencil = 4 if curv_axis >= 0 else 1
    line = np.empty(4, np.float64)
    for r in range(states.shape[0]):
        ok = True
        base = 0
        for i in range(5):
            u = (states[r, i] - lo[i]) * inv_step[i]
            top = n[i] - 1.0
            if not (u >= -tolerance and u <= top + tolerance):  # NaN fails too
                ok = False
                if not np.isfinite(u):
                    u = 0.0
                u = min(max(u, -1.0), top + 1.0)
            k = int(u)  # truncation, as numpy's astype(int64)
            k = min(max(k, 0), n[i] - 2)
            cell[i] = k
            frac[i] = min(max(u - k, 0.0), 1.0)
            base += k * strides[i]
        inside[r] = ok
        best = np.inf
        for face in range(1 << n_min):
            offset = base
            touched = True
            for m in range(n_min):
                a = min_axes[m]
                if (face >> m) & 1:
                    touched = touched and frac[a] > node_snap
                    offset += strides[a]
                else:
                    touched = touched and frac[a] < 1.0 - node_snap
            if not touched:
                continue
            for j in range(stencil):
                at = offset
                if curv_axis >= 0:
                    node = min(max(cell[curv_axis] + j - 1, 0), n[curv_axis] - 1)
                    at += (node - cell[curv_axis]) * strides[curv_axis]
                total = 0.0
                for corner in range(1 << n_lin):
                    weight = 1.0
                    index = at
                    for b in range(n_lin):
                        a = linear_axes[b]
                        if (corner >> b) & 1:
                            weight *= frac[a]
                            index += strides[a]
                        else:
                            weight *= 1.0 - frac[a]
                    total += weight * flat[index]
                line[j] = total
            if curv_axis < 0:
                value = line[0]
            else:
                t = frac[curv_axis]
                lower, upper = line[1], line[2]
                k = cell[curv_axis]
                if t <= node_snap:
                    value = lower
                elif t >= 1.0 - node_snap:
                    value = upper
                elif k == 0 or k == n[curv_axis] - 2 or (ahead_only and states[r, 0] < 0.0):
                    value = min(lower, upper)
                else:
                    value = ((1.0 - t) * lower + t * upper - t * (1.0 - t) * (
                        max(line[0] - 2.0 * lower + upper, 0.0)
                        + max(lower - 2.0 * upper + line[3], 0.0)))
            best = min(best, value)
        values[r] = best
