"""One SFRS risk estimate: input probabilities, propagation and P_col for one vehicle."""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from reach_risk_ros.core.sfrs.collision import (
    DEFAULT_HALF_EXTENTS,
    collision_probability,
    overlap_masks,
    step_collision_probabilities,
)
from reach_risk_ros.core.sfrs.config import SfrsConfig
from reach_risk_ros.core.sfrs.fast_inputs import warm_up as fast_inputs_warm_up
from reach_risk_ros.core.sfrs.grid import SfrsGrid
from reach_risk_ros.core.sfrs.hsrs import gamma_matrix, hsrs_input_probabilities
from reach_risk_ros.core.sfrs.inputs import InputTables, input_tables, psrs_input_tables
from reach_risk_ros.core.sfrs.inputs import warm_up as validation_warm_up
from reach_risk_ros.core.sfrs.kernel import CompiledPropagator
from reach_risk_ros.core.sfrs.moments import (
    BOX_CAP_CELLS,
    MeanPropagation,
    MeanPropagator,
    mean_start,
    propagate_means_torch,
    psrs_mean_tables,
    region_table,
)
from reach_risk_ros.core.sfrs.propagate import Propagation, SparsePropagator, initial_distribution
from reach_risk_ros.core.sfrs.support import SupportBounds


@dataclass(frozen=True)
class SfrsEstimate:
    """SFRS of one vehicle and its collision risk with the ego.

    ``positions``: [steps, nx, ny] position marginals p(k), k = 1..steps;
    ``step_probabilities``: mass inside H(k) per step; ``left_grid``: total mass that left the
    grid; ``mean_xy`` / ``std_xy``: [steps, 2] position mean and standard deviation [m] (the
    mean-offset scheme only, else None).
    """

    positions: torch.Tensor
    step_probabilities: tuple[float, ...]
    collision_probability: float
    left_grid: float
    mean_xy: np.ndarray | None = None
    std_xy: np.ndarray | None = None


class SfrsEstimator:
    """Builds SFRSs on one grid (tables precomputed once; torch on ``device``).

    Propagation: on the CPU the compiled kernel (``core/sfrs/kernel.py``), on other devices the
    torch ``SparsePropagator``; both equal the dense reference (tests). ``compiled=False``
    forces the torch path on the CPU too (benchmark baseline, cross-checks);
    ``reference_kernel=True`` runs the mean-offset kernel before issue 14 (same bits, slower).
    Thread-safe for ``estimate`` / ``propagate``: each thread uses its own compiled propagator
    (its buffers are per instance; ``prepare_thread`` creates it ahead of use).
    """

    def __init__(
        self, settings: SfrsConfig, device: str | torch.device = "cpu", compiled: bool = True,
        reference_kernel: bool = False,
    ) -> None:
        self.settings = settings
        self.reference_kernel = reference_kernel  # the mean-offset kernel before issue 14
        self.grid = SfrsGrid(settings.grid, settings.constraints, device)
        self.propagator = SparsePropagator(self.grid)
        on_cpu = compiled and self.grid.device.type == "cpu"
        self.means: MeanPropagator | None = None
        self.compiled: CompiledPropagator | None = None
        self._local = threading.local()
        if self.grid.mean_offset:
            if on_cpu:
                self.means = MeanPropagator(self.grid, reference_kernel)
                self._local.means = self.means
                self._warm_up_means()
        elif on_cpu:
            self.compiled = CompiledPropagator(self.propagator)
            self._local.compiled = self.compiled
        if on_cpu:
            fast_inputs_warm_up()  # compile / load the input-table kernel now, not per frame
            validation_warm_up()  # and the prediction validation (prediction_tensor)
        self.gamma = gamma_matrix(self.grid, settings.hsrs)
        self.support = SupportBounds(self.grid)

    def _warm_up_means(self) -> None:
        """Compile (or load numba's cache of) the mean-offset kernels now, not per frame."""
        params = torch.zeros(6, 1, self.steps, dtype=torch.float64)
        params[0] = 1.0
        params[3:5] = 0.5
        vx = float(self.grid.vx_values[len(self.grid.vx_values) // 2])
        one = torch.ones(1, dtype=torch.float64)
        self.estimate(vx, 0.0, self.psrs_tables(params, (1.0,), one),
                      [(10.0, 0.0)] * self.steps)

    def prepare_thread(self) -> None:
        """Create this thread's compiled propagator now (about 0.1 s and 25 MB of buffers)."""
        self._thread_propagator()
        self._thread_means()

    def _thread_means(self) -> MeanPropagator | None:
        if self.means is None:
            return None
        mine: MeanPropagator | None = getattr(self._local, "means", None)
        if mine is None:
            mine = MeanPropagator(self.grid, self.reference_kernel)
            self._local.means = mine
        return mine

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
        if self.grid.mean_offset:
            return psrs_mean_tables(self.grid, params[:, :, : self.steps], betas, belief)
        compiled = self.compiled is not None
        return psrs_input_tables(self.grid, params[:, :, : self.steps], betas, belief,
                                 compiled=compiled, build_explicit=not compiled)

    def hsrs_tables(self, ax_mps2: float, ay_mps2: float) -> InputTables:
        """HSRS eq. (u) tables from the measured acceleration."""
        pi = hsrs_input_probabilities(self.grid, self.gamma, ax_mps2, ay_mps2, self.steps)
        zero = torch.zeros(self.steps, dtype=torch.float64, device=self.grid.device)
        explicit = self.compiled is None and not self.grid.mean_offset  # the torch cell path
        return input_tables(self.grid, pi, zero, zero, build_explicit=explicit)

    def out_of_reach(
        self, vx_mps: float, vy_mps: float, ego_positions: Sequence[tuple[float, float]],
        half: tuple[float, float] = DEFAULT_HALF_EXTENTS,
    ) -> bool:
        """True when no state the vehicle can reach overlaps H(k) (half sizes ``half`` [m]) at
        any step: P_col = 0 exactly, whatever the prediction (``support.py``); OutOfGridError
        like ``propagate``."""
        if self.grid.mean_offset:
            c = self.grid.config
            caps = (BOX_CAP_CELLS * c.x_m.step, BOX_CAP_CELLS * c.y_m.step)
            return self.support.misses_continuous(vx_mps, vy_mps, ego_positions, half, caps)
        return self.support.misses(self.grid.initial_state(vx_mps, vy_mps), ego_positions, half)

    def propagate(
        self, vx_mps: float, vy_mps: float, tables: InputTables | torch.Tensor
    ) -> Propagation:
        """Propagate a vehicle at the SFRS origin with velocity (vx, vy); OutOfGridError."""
        start = initial_distribution(self.grid, self.grid.initial_state(vx_mps, vy_mps))
        compiled = self._thread_propagator()
        if compiled is not None:
            return compiled.propagate(start, tables)
        return self.propagator.propagate(start, tables)

    def propagate_means(
        self, vx_mps: float, vy_mps: float, tables: InputTables,
        ego_positions: Sequence[tuple[float, float]],
        half: tuple[float, float] = DEFAULT_HALF_EXTENTS,
    ) -> MeanPropagation:
        """Mean-offset SFRS (``moments.py``) with its collision mass per step; compiled on the
        CPU, torch elsewhere or with ``compiled=False``."""
        start = mean_start(self.grid, vx_mps, vy_mps)
        region = region_table(self.grid, ego_positions, half[0], half[1])
        means = self._thread_means()
        if means is not None:
            return means.propagate(start, tables, region)
        return propagate_means_torch(self.grid, start, tables, region)

    def estimate(
        self,
        vx_mps: float,
        vy_mps: float,
        tables: InputTables | torch.Tensor,
        ego_positions: Sequence[tuple[float, float]],
        half: tuple[float, float] = DEFAULT_HALF_EXTENTS,
    ) -> SfrsEstimate:
        """SFRS and P_col; ``ego_positions``: ego (x, y) [m] at steps 1..steps, SFRS frame;
        ``half``: half sizes of the two bodies' Minkowski sum [m] (``collision.half_extents``)."""
        with torch.inference_mode():
            if self.grid.mean_offset:
                if not isinstance(tables, InputTables):
                    raise TypeError("the mean-offset SFRS takes InputTables, not dense tables")
                mp = self.propagate_means(vx_mps, vy_mps, tables, ego_positions, half)
                steps = mp.step_probabilities
                return SfrsEstimate(
                    positions=mp.positions,
                    step_probabilities=tuple(float(v) for v in steps),
                    collision_probability=collision_probability(steps),
                    left_grid=float(mp.left_grid.sum()),
                    mean_xy=mp.mean_xy,
                    std_xy=mp.std_xy,
                )
            result = self.propagate(vx_mps, vy_mps, tables)
            masks = overlap_masks(self.grid, ego_positions, half)
            steps = step_collision_probabilities(result.positions, masks)
            return SfrsEstimate(
                positions=result.positions,
                step_probabilities=tuple(float(v) for v in steps),
                collision_probability=collision_probability(steps),
                left_grid=float(result.left_grid.sum()),
            )
