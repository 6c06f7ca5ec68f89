"""The SFRS state grid, the discrete inputs and the per-state input admissibility.

State (x, y, vx, vy) [m, m, m/s, m/s] in a frame whose origin is the surrounding vehicle's
current position (axes parallel to the road frame). Linear state index
``((ix * ny + iy) * nvx + ivx) * nvy + ivy``; velocity-pair index ``w = ivx * nvy + ivy``;
input index ``u = iax * nay + iay``.

Dynamics per step of ``dt`` (docs/design.md): v' = v + a dt, exactly ``a dt / dv`` velocity
cells (checked at construction); position x' = x + (vx + vx') dt / 2 snapped to the nearest
cell, ties rounded up (the default grid has no ties). Because the grid starts on cell centres,
the snapped displacement depends only on (v, a), so it is tabulated per (velocity, input).

Input cells (integral bounds of eq. u-assist): the boundaries between two discrete
accelerations are their midpoints. ``input_cells: bounded`` (shipped): the outermost cells end
half a step beyond the extreme inputs, so density beyond the input range is not admissible and
beta -> infinity tends to the uniform distribution over the admissible inputs (the paper,
eq. PDF-beta; README "Decisions"). ``open``: the outermost cells extend to -inf and +inf (an
acceleration beyond the range saturates at the extreme input; as beta grows the mass piles up
there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from reach_risk_ros.core.sfrs.config import Axis, ConstraintConfig, GridConfig
from reach_risk_ros.core.sfrs.errors import OutOfGridError, SfrsConfigError

_SNAP_EPS = 1e-9


def snap_half_up(q: NDArray[np.float64]) -> NDArray[np.int64]:
    """Nearest integer, ties up (tolerant to 1e-9 float noise)."""
    return np.floor(q + 0.5 + _SNAP_EPS).astype(np.int64)


def _cell_shift(
    axis_input: Axis, axis_velocity: Axis, dt_s: float, name: str
) -> NDArray[np.int64]:
    values = axis_input.min + np.arange(axis_input.size) * axis_input.step
    shifts = values * dt_s / axis_velocity.step
    whole = np.round(shifts)
    if np.max(np.abs(shifts - whole)) > 1e-9:
        raise SfrsConfigError(
            f"grid: {name} * dt_s must be whole velocity cells (got {shifts.tolist()})"
        )
    return whole.astype(np.int64)


def input_cell_edges(axis: Axis, bounded: bool) -> NDArray[np.float64]:
    """Input cell edges: midpoints, and the outer edges half a step beyond the extreme inputs
    (``bounded``) or at -inf / +inf."""
    values = axis.min + np.arange(axis.size) * axis.step
    mids = (values[1:] + values[:-1]) / 2.0
    if bounded:
        return np.concatenate(([values[0] - axis.step / 2], mids, [values[-1] + axis.step / 2]))
    return np.concatenate(([-math.inf], mids, [math.inf]))


def _interpolation_weights(
    values: NDArray[np.floating[Any]], v: float, name: str
) -> list[tuple[int, float]]:
    """Neighbouring indices of ``v`` on an axis and their linear-interpolation weights."""


    lo, hi = float(values[0]), float(values[-1])
    if not (math.isfinite(v) and lo - 1e-9 <= v <= hi + 1e-9):
        raise OutOfGridError(f"{name} = {v:.3f} m/s lies outside the SFRS grid [{lo}, {hi}]")
    if len(values) == 1:
        return [(0, 1.0)]
    q = min(max((v - lo) / float(values[1] - values[0]), 0.0), len(values) - 1.0)
    i0 = min(math.floor(q + 1e-9), len(values) - 1)
    frac = q - i0
    if frac < 1e-9 or i0 == len(values) - 1:
        return [(i0, 1.0)]
    if frac > 1.0 - 1e-9:
        return [(i0 + 1, 1.0)]
    return [(i0, 1.0 - frac), (i0 + 1, frac)]


@dataclass(frozen=True)
class SnappedState:
    """An initial distribution over at most four grid states: linear indices and weights."""

    indices: tuple[int, ...]
    weights: tuple[float, ...]


class SfrsGrid:
    """Grid, inputs and admissibility tables (torch tensors on ``device``, float64/int64).

    Tables:
      ``shift_vx[u]``, ``shift_vy[u]``: velocity-cell shifts of input u, [nu];
      ``disp_x[ivx, u]``: x-cell displacement, [nvx, nu]; ``disp_y[ivy, u]``: [nvy, nu];
      ``frac_x``, ``frac_y``: with ``position_rounding: split`` the share that moves one cell
      further (the displacement is then the floor), else 0;
      ``admissible[w, u]``: bool, [nvx * nvy, nu] (named constraints, config/sfrs.yaml);
      ``edges_ax`` [nax + 1], ``edges_ay`` [nay + 1]: input cell boundaries (with +-inf).
    """

    def __init__(
        self,
        config: GridConfig | None = None,
        constraints: ConstraintConfig | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        self.config = config or GridConfig()
        self.constraints = constraints or ConstraintConfig()
        self.device = torch.device(device)
        c = self.config
        self.nx, self.ny = c.x_m.size, c.y_m.size
        self.nvx, self.nvy = c.vx_mps.size, c.vy_mps.size
        self.nax, self.nay = c.ax_mps2.size, c.ay_mps2.size
        self.nu = self.nax * self.nay
        self.nw = self.nvx * self.nvy
        self.n_states = self.nx * self.ny * self.nw
        self.dt_s = c.dt_s
        self.steps = c.steps
        self.x_values = c.x_m.min + np.arange(self.nx) * c.x_m.step
        self.y_values = c.y_m.min + np.arange(self.ny) * c.y_m.step
        self.vx_values = c.vx_mps.min + np.arange(self.nvx) * c.vx_mps.step
        self.vy_values = c.vy_mps.min + np.arange(self.nvy) * c.vy_mps.step
        self.ax_values = c.ax_mps2.min + np.arange(self.nax) * c.ax_mps2.step
        self.ay_values = c.ay_mps2.min + np.arange(self.nay) * c.ay_mps2.step
        # per input u = iax * nay + iay
        self.input_ax = np.repeat(self.ax_values, self.nay)
        self.input_ay = np.tile(self.ay_values, self.nax)
        sx = _cell_shift(c.ax_mps2, c.vx_mps, c.dt_s, "ax")
        sy = _cell_shift(c.ay_mps2, c.vy_mps, c.dt_s, "ay")
        shift_vx = np.repeat(sx, self.nay)
        shift_vy = np.tile(sy, self.nax)
        vx_next = self.vx_values[:, None] + self.input_ax[None, :] * c.dt_s  # [nvx, nu]
        vy_next = self.vy_values[:, None] + self.input_ay[None, :] * c.dt_s  # [nvy, nu]
        qx = (self.vx_values[:, None] + vx_next) * c.dt_s / 2.0 / c.x_m.step  # in cells
        qy = (self.vy_values[:, None] + vy_next) * c.dt_s / 2.0 / c.y_m.step
        # mean_offset (core/sfrs/moments.py) moves mass by its own mean; the tables below are
        # the nearest-cell ones, used by the legacy propagators and the support bounds
        if c.position_rounding in ("nearest", "mean_offset"):
            disp_x, disp_y = snap_half_up(qx), snap_half_up(qy)
            frac_x, frac_y = np.zeros_like(qx), np.zeros_like(qy)
        elif c.position_rounding == "split":
            disp_x = np.floor(qx + _SNAP_EPS).astype(np.int64)
            disp_y = np.floor(qy + _SNAP_EPS).astype(np.int64)
            frac_x = np.clip(qx - disp_x, 0.0, 1.0)
            frac_y = np.clip(qy - disp_y, 0.0, 1.0)
            frac_x[frac_x < _SNAP_EPS] = 0.0
            frac_y[frac_y < _SNAP_EPS] = 0.0
        else:
            raise SfrsConfigError(f"unknown position_rounding {c.position_rounding!r}")
        self.split_positions = c.position_rounding == "split"
        #: True with ``position_rounding: mean_offset`` (core/sfrs/moments.py)
        self.mean_offset = c.position_rounding == "mean_offset"
        self.admissible_np = self._admissibility(vx_next, vy_next, shift_vx, shift_vy)
        dev = self.device
        self.shift_vx = torch.as_tensor(shift_vx, device=dev)
        self.shift_vy = torch.as_tensor(shift_vy, device=dev)
        self.disp_x = torch.as_tensor(disp_x, device=dev)
        self.disp_y = torch.as_tensor(disp_y, device=dev)
        #: with "split": share of the mass moved one cell further, [nvx, nu] / [nvy, nu]
        self.frac_x = torch.as_tensor(frac_x, device=dev)
        self.frac_y = torch.as_tensor(frac_y, device=dev)
        self.admissible = torch.as_tensor(self.admissible_np, device=dev)
        self.admissible_f64 = self.admissible.to(torch.float64)
        ivx_next = np.arange(self.nvx)[:, None, None] + shift_vx[None, None, :]
        ivy_next = np.arange(self.nvy)[None, :, None] + shift_vy[None, None, :]
        velocity_inside = (
            (ivx_next >= 0) & (ivx_next < self.nvx) & (ivy_next >= 0) & (ivy_next < self.nvy)
        ).reshape(self.nw, self.nu)
        #: [nw, nu] True where the next velocity stays on the velocity axes
        self.velocity_inside = torch.as_tensor(velocity_inside, device=dev)
        #: True when every admissible input keeps the velocity on the axes (no test needed)
        self.admissible_keeps_velocity = not bool((self.admissible_np & ~velocity_inside).any())
        bounded = c.input_cells == "bounded"
        self.edges_ax = torch.as_tensor(input_cell_edges(c.ax_mps2, bounded), device=dev)
        self.edges_ay = torch.as_tensor(input_cell_edges(c.ay_mps2, bounded), device=dev)
        self.input_ax_t = torch.as_tensor(self.input_ax, device=dev)
        self.input_ay_t = torch.as_tensor(self.input_ay, device=dev)

    # ----------------------------------------------------------------- admissibility
    def constraint_masks(
        self,
        vx_next: NDArray[np.float64],
        vy_next: NDArray[np.float64],
        shift_vx: NDArray[np.int64],
        shift_vy: NDArray[np.int64],
    ) -> dict[str, NDArray[np.bool_]]:
        """Each enabled named constraint as a bool mask [nvx, nvy, nu] (True = admissible)."""
        k = self.constraints
        shape = (self.nvx, self.nvy, self.nu)
        vx = self.vx_values[:, None, None]
        vy = self.vy_values[None, :, None]
        vxn = np.broadcast_to(vx_next[:, None, :], shape)
        vyn = np.broadcast_to(vy_next[None, :, :], shape)
        ax = self.input_ax[None, None, :]
        ay = self.input_ay[None, None, :]
        masks: dict[str, NDArray[np.bool_]] = {}
        if k.next_velocity_in_grid:
            ivx_next = np.arange(self.nvx)[:, None, None] + shift_vx[None, None, :]
            ivy_next = np.arange(self.nvy)[None, :, None] + shift_vy[None, None, :]
            masks["next_velocity_in_grid"] = np.broadcast_to(
                (ivx_next >= 0) & (ivx_next < self.nvx) & (ivy_next >= 0) & (ivy_next < self.nvy),
                shape,
            )
        if k.max_acceleration:
            friction = np.hypot(ax, ay) <= k.friction_circle_mps2 + 1e-9
            power = (ax <= 0) | (ax * vx <= k.power_per_mass_w_per_kg + 1e-9)
            masks["max_acceleration"] = np.broadcast_to(friction & power, shape)
        if k.forward_motion:
            masks["forward_motion"] = vxn >= k.min_speed_mps - 1e-9
        if k.max_steering_angle:
            heading = np.abs(np.arctan2(vyn, vxn))
            within = heading <= math.radians(k.max_heading_deg) + 1e-12
            turning_back = np.abs(vyn) < np.abs(np.broadcast_to(vy, shape)) - 1e-12
            masks["max_steering_angle"] = within | turning_back
        return masks

    def _admissibility(
        self,
        vx_next: NDArray[np.float64],
        vy_next: NDArray[np.float64],
        shift_vx: NDArray[np.int64],
        shift_vy: NDArray[np.int64],
    ) -> NDArray[np.bool_]:
        mask = np.ones((self.nvx, self.nvy, self.nu), dtype=bool)
        for m in self.constraint_masks(vx_next, vy_next, shift_vx, shift_vy).values():
            mask &= m
        empty = np.argwhere(~mask.any(axis=2))
        if len(empty):
            ivx, ivy = empty[0]
            raise SfrsConfigError(
                f"SFRS constraints leave no admissible input at vx={self.vx_values[ivx]:.2f}, "
                f"vy={self.vy_values[ivy]:.2f} m/s ({len(empty)} velocity pairs); relax them"
            )
        return mask.reshape(self.nw, self.nu)

    # ----------------------------------------------------------------- indexing
    def linear_index(
        self, ix: torch.Tensor, iy: torch.Tensor, ivx: torch.Tensor, ivy: torch.Tensor
    ) -> torch.Tensor:
        """Linear state index of component indices (any equal shapes)."""
        return ((ix * self.ny + iy) * self.nvx + ivx) * self.nvy + ivy

    def decompose(
        self, index: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Component indices (ix, iy, ivx, ivy) of linear state indices."""
        ivy = index % self.nvy
        rest = index // self.nvy
        ivx = rest % self.nvx
        rest = rest // self.nvx
        return rest // self.ny, rest % self.ny, ivx, ivy

    def position_cell(self, x_m: float, y_m: float) -> tuple[int, int]:
        """Nearest (ix, iy) of a position in the SFRS frame; may lie outside the grid."""
        c = self.config
        ix = math.floor((x_m - c.x_m.min) / c.x_m.step + 0.5 + _SNAP_EPS)
        iy = math.floor((y_m - c.y_m.min) / c.y_m.step + 0.5 + _SNAP_EPS)
        return ix, iy

    def contains_position(self, ix: int, iy: int) -> bool:
        """True when (ix, iy) is a grid cell."""
        return 0 <= ix < self.nx and 0 <= iy < self.ny

    def initial_state(self, vx_mps: float, vy_mps: float) -> SnappedState:
        """Initial distribution of a vehicle at the SFRS origin with velocity (vx, vy).

        Position: the cell of (0, 0). Velocity: split over the two neighbouring cells of each
        velocity axis with linear-interpolation weights (keeps the mean velocity; a velocity
        on a grid value gets weight 1). Raises OutOfGridError outside the velocity axes.
        """


        ix, iy = self.position_cell(0.0, 0.0)
        if not self.contains_position(ix, iy):
            raise OutOfGridError("the SFRS origin (0, 0) is not a cell of the grid")
        vx_parts = _interpolation_weights(self.vx_values, vx_mps, "vx")
        vy_parts = _interpolation_weights(self.vy_values, vy_mps, "vy")
        indices: list[int] = []
        weights: list[float] = []
        for ivx, wx in vx_parts:
            for ivy, wy in vy_parts:
                if wx * wy > 0:
                    indices.append(((ix * self.ny + iy) * self.nvx + ivx) * self.nvy + ivy)
                    weights.append(wx * wy)
        return SnappedState(tuple(indices), tuple(weights))
