"""Problems with known solutions, solved by the same solver to validate it.

* ``IntegratorPursuit``: 2D relative state z = z_ego - z_sur of two simple integrators,
  z' = u - d with |u| <= a_ego (ego avoids) and |d| <= a_sur (pursuer), a_sur > a_ego; target the
  disk |z| <= r. H = max_u min_d p . (u - d) = (a_ego - a_sur) |p| and the exact value is
  V(z, tau) = |z| - r - (a_sur - a_ego) tau (a signed distance at every tau).
* ``RigidRotation``: z' = omega J z (J the 90-degree rotation), no inputs; target a disk centred
  off the origin. The exact tube value is V(z, tau) = min_{s in [0, tau]} l(R(omega s) z),
  evaluated by ``rotation_reference`` on a fine grid of s. This exercises state-dependent
  characteristic speeds and the min with the target.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray

from reach_risk_ros.core.brs.grid import Grid

Tensor = torch.Tensor
FloatArray = NDArray[np.float64]


def _axes(grid: Grid, dtype: torch.dtype, device: torch.device) -> dict[str, Tensor]:
    x = torch.as_tensor(grid.axis(0), dtype=dtype, device=device).reshape(-1, 1)
    y = torch.as_tensor(grid.axis(1), dtype=dtype, device=device).reshape(1, -1)
    return {"x": x, "y": y}


def mesh(grid: Grid) -> tuple[FloatArray, FloatArray]:
    """(X, Y) node coordinates of a 2D grid, each grid.shape."""
    x, y = np.meshgrid(grid.axis(0), grid.axis(1), indexing="ij")
    return x, y


@dataclass(frozen=True)
class IntegratorPursuit:
    """z' = u - d, |u| <= a_ego, |d| <= a_sur on a 2D ``grid`` (module doc)."""

    grid: Grid
    a_ego: float
    a_sur: float

    def coefficients(self, dtype: torch.dtype, device: torch.device) -> dict[str, Tensor]:
        """No state dependence; the axes are returned for symmetry with other problems."""
        return _axes(self.grid, dtype, device)

    def hamiltonian(self, c: dict[str, Tensor], p: Sequence[Tensor]) -> Tensor:
        """(a_ego - a_sur) |p|."""
        return (self.a_ego - self.a_sur) * torch.hypot(p[0], p[1])

    def flux_kinks(self, c: dict[str, Tensor], p: Sequence[Tensor], axis: int) -> list[Tensor]:
        """(a_ego - a_sur) |p| is concave in p_axis with its kink at p_axis = 0."""
        return [torch.zeros_like(p[axis])]

    def dissipation(self, c: dict[str, Tensor]) -> tuple[Tensor, ...]:
        """|f_i| <= a_ego + a_sur."""
        bound = torch.as_tensor(self.a_ego + self.a_sur, dtype=c["x"].dtype)
        return bound, bound

    def exact(self, radius: float, tau: float) -> FloatArray:
        """V(z, tau) = |z| - r - (a_sur - a_ego) tau on the grid."""
        x, y = mesh(self.grid)
        return np.hypot(x, y) - radius - (self.a_sur - self.a_ego) * tau


@dataclass(frozen=True)
class RigidRotation:
    """z' = omega (-y, x) on a 2D ``grid`` (module doc); ``omega`` [rad/s]."""

    grid: Grid
    omega: float

    def coefficients(self, dtype: torch.dtype, device: torch.device) -> dict[str, Tensor]:
        """Node coordinates as broadcastable (n0, 1) and (1, n1) tensors."""
        return _axes(self.grid, dtype, device)

    def hamiltonian(self, c: dict[str, Tensor], p: Sequence[Tensor]) -> Tensor:
        """p . f = omega (-y p_x + x p_y)."""
        return self.omega * (-c["y"] * p[0] + c["x"] * p[1])

    def dissipation(self, c: dict[str, Tensor]) -> tuple[Tensor, ...]:
        """|f_x| = omega |y|, |f_y| = omega |x|."""
        return abs(self.omega) * c["y"].abs(), abs(self.omega) * c["x"].abs()


def disk_target(grid: Grid, centre: tuple[float, float], radius: float) -> FloatArray:
    """Signed distance to a disk on a 2D grid, grid.shape."""
    x, y = mesh(grid)
    return np.hypot(x - centre[0], y - centre[1]) - radius


def rotation_reference(
    grid: Grid,
    omega: float,
    centre: tuple[float, float],
    radius: float,
    tau: float,
    *,
    samples: int = 2001,
) -> FloatArray:
    """min over s in [0, tau] of l(R(omega s) z) with ``samples`` values of s."""
    x, y = mesh(grid)
    best = np.full(x.shape, np.inf)
    for s in np.linspace(0.0, tau, samples):
        c, si = np.cos(omega * s), np.sin(omega * s)
        xr, yr = c * x - si * y, si * x + c * y
        best = np.minimum(best, np.hypot(xr - centre[0], yr - centre[1]) - radius)
    return best
