"""Regular 5D grid of the relative state (x_rel, y_rel, psi_rel, v_ego, v_sur)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.core.brs.errors import BrsConfigError

AXIS_NAMES: tuple[str, ...] = ("x_rel", "y_rel", "psi_rel", "v_ego", "v_sur")
AXIS_UNITS: tuple[str, ...] = ("m", "m", "rad", "m/s", "m/s")


@dataclass(frozen=True)
class Grid:
    """Axis-aligned grid: ``lo[i] + k * step(i)``, k = 0..n[i]-1, nodes on both ends.

    Units per axis: m, m, rad, m/s, m/s (``AXIS_UNITS``). Any number of axes is allowed so
    that the validation problems of lower dimension share the solver.
    """

    lo: tuple[float, ...]
    hi: tuple[float, ...]
    n: tuple[int, ...]

    def __post_init__(self) -> None:
        if not (len(self.lo) == len(self.hi) == len(self.n)) or not self.n:
            raise BrsConfigError(f"grid lo/hi/n lengths differ: {self.lo}, {self.hi}, {self.n}")
        for lo, hi, n in zip(self.lo, self.hi, self.n, strict=True):
            if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo and n >= 3):
                raise BrsConfigError(f"bad grid axis lo={lo}, hi={hi}, n={n} (need hi>lo, n>=3)")

    @staticmethod
    def from_steps(lo: tuple[float, ...], hi: tuple[float, ...], step: tuple[float, ...]) -> Grid:
        """Grid from bounds and spacing; (hi - lo) must be a multiple of the step (1e-6 tol)."""
        counts = []
        for a, b, h in zip(lo, hi, step, strict=True):
            cells = (b - a) / h
            if h <= 0.0 or abs(cells - round(cells)) > 1e-6:
                raise BrsConfigError(f"axis {a}..{b} is not a multiple of step {h}")
            counts.append(round(cells) + 1)
        return Grid(tuple(lo), tuple(hi), tuple(counts))

    @property
    def ndim(self) -> int:
        """Number of axes."""
        return len(self.n)

    @property
    def shape(self) -> tuple[int, ...]:
        """Array shape of a value function on this grid."""
        return self.n

    @property
    def size(self) -> int:
        """Number of grid nodes."""
        return int(np.prod(self.n))

    def step(self, axis: int) -> float:
        """Spacing of ``axis``."""
        return (self.hi[axis] - self.lo[axis]) / (self.n[axis] - 1)

    @property
    def steps(self) -> tuple[float, ...]:
        """Spacing of every axis."""
        return tuple(self.step(i) for i in range(self.ndim))

    def axis(self, axis: int) -> NDArray[np.float64]:
        """Node coordinates of ``axis``, shape (n[axis],)."""
        return np.linspace(self.lo[axis], self.hi[axis], self.n[axis])

    def as_dict(self) -> dict[str, list[float] | list[int]]:
        """Plain dict for the table metadata."""
        return {"lo": list(self.lo), "hi": list(self.hi), "n": list(self.n)}

    def pad_axes(self, pad_cells: tuple[tuple[int, int], ...]) -> Grid:
        """A wider grid with ``pad_cells[i] = (below, above)`` extra nodes on axis i."""
        steps = self.steps
        lo = tuple(a - p[0] * h for a, p, h in zip(self.lo, pad_cells, steps, strict=True))
        hi = tuple(b + p[1] * h for b, p, h in zip(self.hi, pad_cells, steps, strict=True))
        n = tuple(k + p[0] + p[1] for k, p in zip(self.n, pad_cells, strict=True))
        return Grid(lo, hi, n)
