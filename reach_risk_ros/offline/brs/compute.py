"""Offline computation of a value table from a ``BrsConfig`` (``reach-risk brs compute``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.core.brs.table import save_table
from reach_risk_ros.offline.brs.config import BrsConfig
from reach_risk_ros.offline.brs.dynamics import target_values
from reach_risk_ros.offline.brs.solver import settings_fingerprint, solve


@dataclass(frozen=True)
class ComputeReport:
    """What ``compute_table`` did: wall time [s], stored and solved node counts, steps, and
    where the wall time went (``timings``: seconds per part, counts; split scheme only)."""

    seconds: float
    states: int
    computed_states: int
    steps: int
    dt_s: float
    resumed_from_step: int
    cpu_seconds: float
    timings: dict[str, float]


def crop_padding(values: NDArray[Any], pad_cells: tuple[tuple[int, int], ...]) -> NDArray[Any]:
    """The stored region of a solution on the padded compute grid."""
    index = tuple(slice(p[0], values.shape[i] - p[1]) for i, p in enumerate(pad_cells))
    return np.ascontiguousarray(values[index])


def save_snapshots(
    path: Path, taus: list[float], values: list[NDArray[Any]], metadata: dict[str, Any]
) -> None:
    """V at times-to-go ``taus`` [s]: ``taus`` (K,), ``values`` (K, *stored grid) float32 and
    the table's ``metadata`` as JSON (one uncompressed .npz; read by ``load_snapshots``)."""
    import json

    np.savez(
        path,
        taus=np.asarray(taus, dtype=np.float64),
        values=np.stack(values) if values else np.zeros((0,)),
        metadata=np.frombuffer(json.dumps(metadata, sort_keys=True).encode(), dtype=np.uint8),
    )


def load_snapshots(path: Path) -> tuple[list[float], NDArray[np.float32], dict[str, Any]]:
    """(taus [s], values (K, *grid), metadata) written by ``save_snapshots``."""
    import json

    with np.load(path) as data:
        taus = [float(t) for t in data["taus"]]
        values = np.asarray(data["values"], dtype=np.float32)
        meta = json.loads(bytes(data["metadata"]).decode())
    return taus, values, meta


def compute_table(
    config: BrsConfig,
    out_path: Path,
    checkpoint_path: Path | None = None,
    progress: bool = True,
    *,
    snapshots_path: Path | None = None,
    snapshot_every_s: float = 0.2,
) -> ComputeReport:
    """Solve the BRT on the (padded) compute grid, crop, and write the table to ``out_path``.

    With ``checkpoint_path`` an interrupted solve resumes from its last checkpoint; the
    checkpoint is removed once the table is written. With ``snapshots_path`` V at the
    times-to-go 0, ``snapshot_every_s``, ..., horizon [s] is also written there (cropped,
    float32, ``save_snapshots``; the closed loop's time-varying value, not for the package).
    A resumed solve only has the snapshots of the steps it ran itself.
    """
    problem = config.problem()
    grid = problem.grid
    target = target_values(grid, config.vehicle_length_m, config.vehicle_width_m)
    meta = config.metadata()
    fingerprint = settings_fingerprint(meta)
    taus: list[float] = []
    if snapshots_path is not None:
        count = max(1, round(config.horizon_s / snapshot_every_s))
        taus = [config.horizon_s * k / count for k in range(count + 1)]
    result = solve(
        problem,
        target,
        config.horizon_s,
        config.solver,
        snapshot_taus=taus,
        checkpoint_path=checkpoint_path,
        fingerprint=fingerprint,
        progress=progress,
        cropped=config.pad_cells,
    )
    stored = crop_padding(result.values, config.pad_cells).astype(config.storage_dtype)
    meta["solve"] = {
        "steps": result.steps,
        "dt_s": result.dt_s,
        "seconds": result.seconds,
        "cpu_seconds": result.cpu_seconds,
        "resumed_from_step": result.resumed_from_step,
        "computed_grid": grid.as_dict(),
        "timings": result.timings,
    }
    save_table(out_path, stored, meta)
    if snapshots_path is not None:
        save_snapshots(
            snapshots_path,
            result.snapshot_taus,
            [crop_padding(v, config.pad_cells).astype(np.float32) for v in result.snapshots],
            meta,
        )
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
        timings=result.timings,
    )
