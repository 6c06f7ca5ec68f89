"""BRS: value-table lookup latency (batch of 32, single query) and HJI solve time.

Lookups are timed on one core against scipy's RegularGridInterpolator (the slow reference,
same table, same run). The solve figure is either a fresh solve of ``--solve-config`` (e.g.
config/brs.yaml for the paper grid, minutes) or, by default, a small grid solved now plus the
paper-grid time recorded in the shipped table's metadata when it was computed.
"""

from __future__ import annotations

import argparse
import functools
import math
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from reach_risk_ros.offline.brs.config import BrsConfig


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``reach-risk bench brs``."""
    parser.add_argument("--table", type=Path, default=None, help="default: the shipped table")
    parser.add_argument("--repeats", type=int, default=2000, help="lookups per figure")
    parser.add_argument(
        "--solve-config", type=Path, default=None,
        help="also run `brs compute` on this config and time it (config/brs.yaml: minutes)",
    )
    parser.add_argument("--threads", type=int, default=1, help="torch threads for the solve")
    parser.add_argument(
        "--compare-lookups", default="",
        help="comma-separated other lookups (core/brs/table.py LOOKUPS) timed in the same run "
        "after the gate's: keys lookup_batch32_us_per_query__NAME, lookup_single_us__NAME",
    )


def _time_per_call(call: Callable[[], object], repeats: int) -> tuple[float, float]:
    """(CPU seconds, wall seconds) per call of ``call``.

    The CPU time of this process is the figure quoted (the machine is shared, and wall time
    then includes the time other processes held the core); wall time is reported next to it.
    """
    for _ in range(max(10, repeats // 10)):
        call()
    cpu, wall = time.process_time(), time.perf_counter()
    for _ in range(repeats):
        call()
    return (time.process_time() - cpu) / repeats, (time.perf_counter() - wall) / repeats


def run(args: argparse.Namespace) -> dict[str, float]:
    """Measure and return the figures (keys carry units)."""
    import torch
    from scipy.interpolate import RegularGridInterpolator

    from reach_risk_ros.core.brs.table import ValueTable, default_table_path, load_table

    torch.set_num_threads(args.threads)
    table = load_table(args.table or default_table_path())
    grid = table.grid
    rng = np.random.default_rng(0)
    lo, hi = np.array(grid.lo), np.array(grid.hi)
    batch = lo + rng.uniform(size=(32, 5)) * (hi - lo)
    one = [float(v) for v in batch[0]]
    one_row = batch[:1].copy()
    reference = RegularGridInterpolator(
        [grid.axis(i) for i in range(5)], table.values, method="linear"
    )
    figures: dict[str, float] = {}
    batch_s, batch_wall = _time_per_call(lambda: table.lookup(batch), args.repeats)
    figures["lookup_batch32_us_per_query"] = batch_s / 32 * 1e6
    figures["lookup_batch32_wall_us_per_query"] = batch_wall / 32 * 1e6
    one_s, one_wall = _time_per_call(lambda: table.lookup_one(one), args.repeats)
    figures["lookup_single_us"] = one_s * 1e6
    figures["lookup_single_wall_us"] = one_wall * 1e6
    row_s, _ = _time_per_call(lambda: table.lookup(one_row), args.repeats)
    figures["lookup_single_via_batch_path_us"] = row_s * 1e6
    for name in [n.strip() for n in args.compare_lookups.split(",") if n.strip()]:
        other = ValueTable(table.values, grid, table.metadata, table.path, lookup=name)
        other_s, _ = _time_per_call(functools.partial(other.lookup, batch), args.repeats)
        figures[f"lookup_batch32_us_per_query__{name}"] = other_s / 32 * 1e6
        other_s, _ = _time_per_call(functools.partial(other.lookup_one, one), args.repeats)
        figures[f"lookup_single_us__{name}"] = other_s * 1e6
    ref_s, _ = _time_per_call(lambda: reference(batch), max(50, args.repeats // 10))
    figures["scipy_reference_batch32_us_per_query"] = ref_s / 32 * 1e6
    figures["lookup_batch32_speedup_vs_scipy_ratio"] = ref_s / batch_s
    figures["table_states"] = float(grid.size)
    recorded = table.metadata.get("solve", {}).get("seconds")
    if recorded is not None:
        figures["paper_grid_solve_recorded_s"] = float(recorded)

    from reach_risk_ros.offline.brs.compute import compute_table
    from reach_risk_ros.offline.brs.config import load_config

    with tempfile.TemporaryDirectory() as tmp:
        if args.solve_config is not None:
            config = load_config(args.solve_config)
            report = compute_table(config, Path(tmp) / "bench.npz", progress=True)
            figures["solve_s"] = report.seconds
            figures["solve_states"] = float(report.computed_states)
            figures["solve_steps"] = float(report.steps)
        small = _small_config()
        start = time.process_time()
        report = compute_table(small, Path(tmp) / "small.npz", progress=False)
        figures["small_grid_solve_cpu_s"] = time.process_time() - start
        figures["small_grid_solve_wall_s"] = report.seconds
        figures["small_grid_states"] = float(report.computed_states)
        figures["small_grid_node_steps_per_s"] = report.computed_states * report.steps / max(
            report.seconds, 1e-9
        )
    return figures


def _small_config() -> BrsConfig:
    """A coarse 5-D grid of the shipped model, solved in seconds."""
    from dataclasses import replace

    from reach_risk_ros.commands.brs import DEFAULT_CONFIG
    from reach_risk_ros.core.brs.grid import Grid
    from reach_risk_ros.offline.brs.config import load_config
    from reach_risk_ros.offline.brs.solver import SolverConfig

    base = load_config(DEFAULT_CONFIG)
    grid = Grid.from_steps(
        (-10.0, -4.0, -math.pi / 4, 20.0, 20.0), (40.0, 4.0, math.pi / 4, 40.0, 40.0),
        (2.0, 0.8, math.pi / 8, 2.0, 2.0),
    )
    return replace(base, grid=grid, pad_cells=((0, 0),) * 5, solver=SolverConfig(),
                   storage_dtype="float32")
