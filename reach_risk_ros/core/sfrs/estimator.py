"""One SFRS risk estimate: input probabilities, propagation and P_col for one vehicle."""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from reach_risk_ros.core.sfrs.collision import (
    collision_probability,
    occupancy_masks,
    step_collision_probabilities,
)
from reach_risk_ros.core.sfrs.config import SfrsSettings
from reach_risk_ros.core.sfrs.fast_inputs import warm_up as fast_inputs_warm_up
from reach_risk_ros.core.sfrs.grid import SfrsGrid
from reach_risk_ros.core.sfrs.hsrs import gamma_matrix, hsrs_input_probabilities
from reach_risk_ros.core.sfrs.inputs import InputTables, input_tables, psrs_input_tables
from reach_risk_ros.core.sfrs.kernel import CompiledPropagator
from reach_risk_ros.core.sfrs.propagate import Propagation, SparsePropagator, initial_distribution
from reach_risk_ros.core.sfrs.support import SupportBounds


@dataclass(frozen=True)
class SfrsEstimate:
    """SFRS of one vehicle and its collision risk with the ego.

    ``positions``: [steps, nx, ny] position marginals p(k), k = 1..steps;
    ``step_probabilities``: sum over H(k) per step; ``left_grid``: total mass that left the grid.
    """

    positions: torch.Tensor
    step_probabilities: tuple[float, ...]
    collision_probability: float
    left_grid: float


class SfrsEstimator:
    """Builds SFRSs on one grid (tables precomputed once; torch on ``device``).

    Propagation: on the CPU the compiled kernel (``core/sfrs/kernel.py``), on other devices the
    torch ``SparsePropagator``; both equal the dense reference (tests). ``compiled=False``
    forces the torch path on the CPU too (benchmark baseline, cross-checks). Thread-safe for
    ``estimate`` / ``propagate``: each thread uses its own compiled propagator (its buffers are
    per instance; ``prepare_thread`` creates it ahead of use).
    """

    def __init__(
        self, settings: SfrsSettings, device: str | torch.device = "cpu", compiled: bool = True
    ) -> None:
        self.settings = settings
        self.grid = SfrsGrid(settings.grid, settings.constraints, device)
        self.propagator = SparsePropagator(self.grid)
        self.compiled: CompiledPropagator | None = (
            CompiledPropagator(self.propagator)
            if compiled and self.grid.device.type == "cpu" else None
        )
        self._local = threading.local()
        if self.compiled is not None:
            self._local.compiled = self.compiled
            fast_inputs_warm_up()  # compile / load the input-table kernel now, not per frame
        self.gamma = gamma_matrix(self.grid, settings.hsrs)
        self.support = SupportBounds(self.grid)

    def prepare_thread(self) -> None:
        """Create this thread's compiled propagator now (about 0.1 s and 25 MB of buffers)."""
        self._thread_propagator()

    def _thread_propagator(self) -> CompiledPropagator | None:
        if self.compiled is None:
            return None
        mine: CompiledPropagator | None = getattr(self._local, "compiled", None)
        if mine is None:
            mine = CompiledPropagator(self.propagator)
            self._local.compiled = mine
        return mine

    @property
    def steps(self) -> int:
        """Number of SFRS steps."""
        return self.grid.steps

    def psrs_tables(
        self, params: torch.Tensor, betas: Sequence[float], belief: torch.Tensor
    ) -> InputTables:
        """Eq. (u) tables from a prediction ([6, modes, >= steps]) and the belief [nbeta]; on
        the CPU by the compiled ``fast_inputs`` kernel unless ``compiled=False``."""
        compiled = self.compiled is not None
        return psrs_input_tables(self.grid, params[:, :, : self.steps], betas, belief,
                                 compiled=compiled, build_explicit=not compiled)

    def hsrs_tables(self, ax_mps2: float, ay_mps2: float) -> InputTables:
        """HSRS eq. (u) tables from the measured acceleration."""
        pi = hsrs_input_probabilities(self.grid, self.gamma, ax_mps2, ay_mps2, self.steps)
        zero = torch.zeros(self.steps, dtype=torch.float64, device=self.grid.device)
        return input_tables(self.grid, pi, zero, zero, build_explicit=self.compiled is None)

    def out_of_reach(
        self, vx_mps: float, vy_mps: float, ego_positions: Sequence[tuple[float, float]]
    ) -> bool:
        """True when no state the vehicle can reach overlaps H(k) at any step: P_col = 0
        exactly, whatever the prediction (``support.py``); OutOfGridError like ``propagate``."""
        return self.support.misses(self.grid.initial_state(vx_mps, vy_mps), ego_positions)

    def propagate(
        self, vx_mps: float, vy_mps: float, tables: InputTables | torch.Tensor
    ) -> Propagation:
        """Propagate a vehicle at the SFRS origin with velocity (vx, vy); OutOfGridError."""
        start = initial_distribution(self.grid, self.grid.initial_state(vx_mps, vy_mps))
        compiled = self._thread_propagator()
        if compiled is not None:
            return compiled.propagate(start, tables)
        return self.propagator.propagate(start, tables)

    def estimate(
        self,
        vx_mps: float,
        vy_mps: float,
        tables: InputTables | torch.Tensor,
        ego_positions: Sequence[tuple[float, float]],
    ) -> SfrsEstimate:
        """SFRS and P_col; ``ego_positions``: ego (x, y) [m] at steps 1..steps, SFRS frame."""
        with torch.inference_mode():
            result = self.propagate(vx_mps, vy_mps, tables)
            masks = occupancy_masks(self.grid, ego_positions)
            steps = step_collision_probabilities(result.positions, masks)
            return SfrsEstimate(
                positions=result.positions,
                step_probabilities=tuple(float(v) for v in steps),
                collision_probability=collision_probability(steps),
                left_grid=float(result.left_grid.sum()),
            )
