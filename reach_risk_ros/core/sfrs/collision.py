"""Collision region H(k), P_col, and the position-prediction accuracy (paper Table 4).

H(k) (README "Decisions"; the paper, section 4.2): the surrounding vehicle's centre
positions at which its body overlaps the ego's body at step k. For axis-aligned boxes that is
the Minkowski sum of the two boxes, a rectangle centred at the ego's exact planned position
with half sizes hx = (L_ego + L_sur) / 2 and hy = (W_ego + W_sur) / 2 (``half_extents``).
/tracks carries no heading, so the boxes are axis-aligned (the SFRS admits headings up to
5 degrees; a 4 m car turned 5 degrees is 0.35 m wider, which is not modelled). On the cell
grids (``nearest``, ``split``) each cell is weighted by the share of its area inside the
rectangle (``overlap_weights``); the mean-offset scheme spreads each state's mass over the box
of its own variance (``moments.py``). Both move continuously with the ego's position.

The five-cell cross (``occupancy_mask``: the nearest cell and its four neighbours) is the
paper's occupancy of ONE vehicle for the accuracy metric of Table 4, and only that.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from reach_risk_ros.core.sfrs.grid import SfrsGrid

#: Table-4 occupancy of one vehicle around its nearest cell (dx, dy): the cell and its four
#: neighbours along x and y
PLUS_SHAPE = ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1))
#: half sizes (hx, hy) [m] of the Minkowski sum of two 4 m x 2 m cars (paper section 5.3)
DEFAULT_HALF_EXTENTS = (4.0, 2.0)


def half_extents(
    ego_length_m: float, ego_width_m: float, other_length_m: float, other_width_m: float
) -> tuple[float, float]:
    """Half sizes (hx, hy) [m] of the Minkowski sum of two axis-aligned boxes: the two bodies
    overlap iff |x_other - x_ego| < hx and |y_other - y_ego| < hy (centre positions)."""
    return (ego_length_m + other_length_m) / 2.0, (ego_width_m + other_width_m) / 2.0


def _axis_overlap(
    centres: torch.Tensor, step: float, lo: float, hi: float
) -> torch.Tensor:
    """Share of each cell [c - step/2, c + step/2] inside [lo, hi]."""
    inside = (torch.minimum(centres + step / 2, torch.tensor(hi, dtype=centres.dtype))
              - torch.maximum(centres - step / 2, torch.tensor(lo, dtype=centres.dtype)))
    return inside.clamp(min=0.0) / step


def overlap_weights(
    grid: SfrsGrid, x_m: float, y_m: float, half: tuple[float, float] = DEFAULT_HALF_EXTENTS
) -> torch.Tensor:
    """H(k) on the cell grid: share of each cell's area inside the Minkowski rectangle of
    half sizes ``half`` [m] centred at the ego's position (x, y) [m, SFRS frame], [nx, ny]."""
    c = grid.config
    xs = torch.as_tensor(grid.x_values, dtype=torch.float64)
    ys = torch.as_tensor(grid.y_values, dtype=torch.float64)
    fx = _axis_overlap(xs, c.x_m.step, x_m - half[0], x_m + half[0])
    fy = _axis_overlap(ys, c.y_m.step, y_m - half[1], y_m + half[1])
    return (fx[:, None] * fy[None, :]).to(grid.device)


def overlap_masks(
    grid: SfrsGrid, positions: Sequence[tuple[float, float]],
    half: tuple[float, float] = DEFAULT_HALF_EXTENTS,
) -> torch.Tensor:
    """``overlap_weights`` for k = 1..steps, [steps, nx, ny]; ``positions``: ego (x, y) [m]."""
    return torch.stack([overlap_weights(grid, x, y, half) for x, y in positions])


def occupancy_mask(grid: SfrsGrid, x_m: float, y_m: float) -> torch.Tensor:
    """Table-4 occupancy of one vehicle: bool mask [nx, ny] of the nearest cell of (x, y)
    [m, SFRS frame] and its 4 neighbours (not the collision region: ``overlap_weights``)."""
    mask = torch.zeros(grid.nx, grid.ny, dtype=torch.bool, device=grid.device)
    ix, iy = grid.position_cell(x_m, y_m)
    for dx, dy in PLUS_SHAPE:
        if grid.contains_position(ix + dx, iy + dy):
            mask[ix + dx, iy + dy] = True
    return mask


def occupancy_masks(grid: SfrsGrid, positions: Sequence[tuple[float, float]]) -> torch.Tensor:
    """``occupancy_mask`` for k = 1..steps, [steps, nx, ny]; ``positions``: (x, y) per step."""
    return torch.stack([occupancy_mask(grid, x, y) for x, y in positions])


def step_collision_probabilities(positions: torch.Tensor, masks: torch.Tensor) -> torch.Tensor:
    """sum_i w_i(k) p_i(k) per step (w: the H(k) weights or a 0/1 mask), clipped to [0, 1];
    both [steps, nx, ny] -> [steps]."""
    return (positions * masks).sum(dim=(1, 2)).clamp(0.0, 1.0)


def collision_probability(step_probabilities: torch.Tensor) -> float:
    """P_col = 1 - prod_k (1 - sum_{i in H(k)} p_i(k)) (paper, eq. after transition-t)."""
    return float(1.0 - torch.prod(1.0 - step_probabilities))


def position_accuracy(
    grid: SfrsGrid, positions: torch.Tensor, true_positions: Sequence[tuple[float, float]]
) -> torch.Tensor:
    """Table-4 accuracy per step: the SFRS mass on the cells the vehicle really occupies.

    The occupied cells of the true position (x, y) [m, SFRS frame] are the same five-cell shape
    as H(k) (nearest cell and its four neighbours); ``positions``: [steps, nx, ny].
    """
    return step_collision_probabilities(positions, occupancy_masks(grid, true_positions))
