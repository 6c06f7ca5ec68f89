"""Collision probability P_col and the position-prediction accuracy (paper Table 4).

H(k) (DESIGN.md section 3): the grid cell nearest the ego's position at step k and its four
neighbours along x and y, in the SFRS frame (origin at the surrounding vehicle's position at
the current time). Cells outside the grid are dropped from H(k).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from reach_risk_ros.core.sfrs.grid import SfrsGrid

#: H(k) around the nearest cell (dx, dy): the cell and its four neighbours along x and y
PLUS_SHAPE = ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1))


def occupancy_mask(grid: SfrsGrid, x_m: float, y_m: float) -> torch.Tensor:
    """Bool mask [nx, ny] of the nearest cell of (x, y) [m, SFRS frame] and its 4 neighbours."""
    mask = torch.zeros(grid.nx, grid.ny, dtype=torch.bool, device=grid.device)
    ix, iy = grid.position_cell(x_m, y_m)
    for dx, dy in PLUS_SHAPE:
        if grid.contains_position(ix + dx, iy + dy):
            mask[ix + dx, iy + dy] = True
    return mask


def occupancy_masks(grid: SfrsGrid, positions: Sequence[tuple[float, float]]) -> torch.Tensor:
    """H(k) for k = 1..steps as masks [steps, nx, ny]; ``positions``: (x, y) per step [m]."""
    return torch.stack([occupancy_mask(grid, x, y) for x, y in positions])


def step_collision_probabilities(positions: torch.Tensor, masks: torch.Tensor) -> torch.Tensor:
    """sum_{i in H(k)} p_i(k) per step, clipped to [0, 1]; both [steps, nx, ny] -> [steps]."""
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
