"""Offline computation of a value table from a ``BrsConfig`` (``reach-risk brs compute``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.core.brs.config import BrsConfig
from reach_risk_ros.core.brs.dynamics import target_values
from reach_risk_ros.core.brs.solver import settings_fingerprint, solve
from reach_risk_ros.core.brs.table import save_table


@dataclass(frozen=True)
class ComputeReport:
    """What ``compute_table`` did: wall time [s], stored and solved node counts, steps."""

    seconds: float
    states: int
    computed_states: int
    steps: int
    dt_s: float
    resumed_from_step: int
    cpu_seconds: float


def crop_padding(values: NDArray[Any], pad_cells: tuple[tuple[int, int], ...]) -> NDArray[Any]:
    """The stored region of a solution on the padded compute grid."""
    index = tuple(slice(p[0], values.shape[i] - p[1]) for i, p in enumerate(pad_cells))
    return np.ascontiguousarray(values[index])


def compute_table(
    config: BrsConfig,
    out_path: Path,
    checkpoint_path: Path | None = None,
    progress: bool = True,
) -> ComputeReport:
    """Solve the BRT on the (padded) compute grid, crop, and write the table to ``out_path``.

    With ``checkpoint_path`` an interrupted solve resumes from its last checkpoint; the
    checkpoint is removed once the table is written.
    """
    problem = config.problem()
    grid = problem.grid
    target = target_values(grid, config.vehicle_length_m, config.vehicle_width_m)
    meta = config.metadata()
    fingerprint = settings_fingerprint(meta)
    result = solve(
        problem,
        target,
        config.horizon_s,
        config.solver,
        checkpoint_path=checkpoint_path,
        fingerprint=fingerprint,
        progress=progress,
    )
    stored = crop_padding(result.values, config.pad_cells).astype(config.storage_dtype)
    meta["solve"] = {
        "steps": result.steps,
        "dt_s": result.dt_s,
        "seconds": result.seconds,
        "cpu_seconds": result.cpu_seconds,
        "resumed_from_step": result.resumed_from_step,
        "computed_grid": grid.as_dict(),
    }
    save_table(out_path, stored, meta)
    if checkpoint_path is not None and checkpoint_path.exists():
        checkpoint_path.unlink()
    return ComputeReport(
        seconds=result.seconds,
        states=int(stored.size),
        computed_states=grid.size,
        steps=result.steps,
        dt_s=result.dt_s,
        resumed_from_step=result.resumed_from_step,
        cpu_seconds=result.cpu_seconds,
    )
