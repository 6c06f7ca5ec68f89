"""Grid refinement study of the HJI schemes on two exactly solvable cases (issue 16, item 1).

Both cases are solved by ``solver.solve`` on a reduced domain of the shipped problem and
compared with their exact values at the nodes of the coarsest level (every level contains
them), so that the numbers of all levels and schemes refer to the same states:

* ``aligned``: the full relative model (paper section 4.2, the shipped input bounds), compared
  on y_rel = psi_rel = 0, x_rel > 4.5 m with ``longitudinal.aligned_following_value`` (both
  brake; exact);
* ``crossing``: the same model with the lateral inputs off (a_lat_max = 0): the surrounding
  crosses the lane at v_sur sin(psi_rel) with psi_rel = 9 deg, compared on the nodes where the
  two bounds of ``crossing.crossing_bounds`` agree within 0.01 m (exact there).

Reduced domain: x_rel -10..40 m, y_rel -4..4 m, psi_rel -18..18 deg (crossing: 0..18;
psi' <= 0.11 rad/s moves at most 12 deg in 2 s, so psi = 0 does not see the faces),
v_ego 26..36 m/s (saturated), v_sur stored 24..32 m/s and solved on 14..38 m/s (the pursuer
never meets a face within 2 s, like the shipped 10..46). Per case the figures are the largest
optimistic error max(V_solver - V_exact) [m], the mean |error| where |V_exact| < 3 m, and the
share and count of compared nodes with V_solver > margin although V_exact <= 0 (false safe).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.core.brs.grid import Grid
from reach_risk_ros.offline.brs.compute import crop_padding
from reach_risk_ros.offline.brs.config import BrsConfig
from reach_risk_ros.offline.brs.crossing import SpeedLimits, crossing_bounds
from reach_risk_ros.offline.brs.dynamics import RelativeProblem, target_values
from reach_risk_ros.offline.brs.longitudinal import aligned_following_value
from reach_risk_ros.offline.brs.solver import SolverConfig, solve

FloatArray = NDArray[np.float64]
MARGINS_M: tuple[float, ...] = (0.0, 0.5, 1.0, 2.5)
X_RANGE, Y_RANGE = (-10.0, 40.0), (-4.0, 4.0)
V_EGO_RANGE, V_SUR_RANGE = (26.0, 36.0), (24.0, 32.0)
V_SUR_PAD_M_S = (10.0, 6.0)  # solved on 14..38 m/s
CROSSING_PSI_DEG = 9.0
ALIGNED_PSI_DEG = (-18.0, 18.0)
TIGHT_M = 0.01


@dataclass(frozen=True)
class Level:
    """Grid spacing of one refinement level: x_rel, y_rel [m], speeds [m/s], psi_rel [deg]."""

    name: str
    x_step: float
    y_step: float
    v_step: float
    psi_step_deg: float = 9.0


LEVELS: dict[str, Level] = {
    lv.name: lv
    for lv in (
        Level("x1-v1", 1.0, 0.8, 1.0),
        Level("x0.5-v1", 0.5, 0.4, 1.0),
        Level("x1-v0.5", 1.0, 0.8, 0.5),
        Level("x0.5-v0.5", 0.5, 0.4, 0.5),
        Level("x1-v1-p4.5", 1.0, 0.8, 1.0, 4.5),
        Level("x1-v1-p3", 1.0, 0.8, 1.0, 3.0),
        Level("x1-v1-p1.5", 1.0, 0.8, 1.0, 1.5),
        Level("x0.5-v1-p3", 0.5, 0.4, 1.0, 3.0),
    )
}
# scheme names of the study: solver scheme, "+gpsi" = Godunov's flux along psi_rel
STUDY_SCHEMES: tuple[str, ...] = ("lf", "sl_speed", "lf+gpsi", "sl_speed+gpsi")
COMPARE = Level("compare", 1.0, 0.8, 1.0)  # the nodes every level contains


def study_grid(
    level: Level, psi_deg: tuple[float, float]
) -> tuple[Grid, tuple[tuple[int, int], ...]]:
    """Stored grid of ``level`` and the v_sur padding (cells) of the reduced domain."""
    psi = (math.radians(psi_deg[0]), math.radians(psi_deg[1]))
    grid = Grid.from_steps(
        (X_RANGE[0], Y_RANGE[0], psi[0], V_EGO_RANGE[0], V_SUR_RANGE[0]),
        (X_RANGE[1], Y_RANGE[1], psi[1], V_EGO_RANGE[1], V_SUR_RANGE[1]),
        (level.x_step, level.y_step, math.radians(level.psi_step_deg), level.v_step,
         level.v_step),
    )
    pads = ((0, 0), (0, 0), (0, 0), (0, 0),
            (round(V_SUR_PAD_M_S[0] / level.v_step), round(V_SUR_PAD_M_S[1] / level.v_step)))
    return grid, pads


def _nodes(grid: Grid, coords: Sequence[FloatArray]) -> tuple[NDArray[np.int64], ...]:
    """Indices of the given node coordinates (each 1D) on ``grid`` (must be nodes)."""
    out = []
    for axis, values in enumerate(coords):
        k = (np.asarray(values) - grid.lo[axis]) / grid.step(axis)
        index = np.round(k).astype(np.int64)
        if np.abs(k - index).max() > 1e-6:
            raise ValueError(f"axis {axis}: comparison coordinates are not nodes of the grid")
        out.append(index)
    return tuple(out)


def error_figures(stored: FloatArray, exact: FloatArray) -> dict[str, float]:
    """Largest optimistic error (over all nodes, and over those with V_exact >= -1 m, where an
    error can decide the gate), mean |error| near the boundary, false-safe shares/counts and
    ``margin_needed_m``: the largest V_solver where V_exact <= 0, i.e. the smallest gate
    margin with no false-safe node (0 if none is positive)."""
    error = stored - exact
    near = np.abs(exact) < 3.0
    relevant = exact >= -1.0
    unsafe = exact <= 0.0
    out = {
        "nodes": float(error.size),
        "max_optimistic_error_m": float(error.max()),
        "max_optimistic_error_exact_above_-1m_m": (
            float(error[relevant].max()) if relevant.any() else 0.0
        ),
        "margin_needed_m": max(0.0, float(stored[unsafe].max())) if unsafe.any() else 0.0,
        "max_pessimistic_error_m": float(-error.min()),
        "mean_abs_error_near_boundary_m": float(np.abs(error[near]).mean()) if near.any() else 0.0,
    }
    for margin in MARGINS_M:
        wrong = (stored > margin) & (exact <= 0.0)
        out[f"false_safe_share_margin_{margin:g}m"] = float(wrong.mean())
        out[f"false_safe_nodes_margin_{margin:g}m"] = float(wrong.sum())
    return out


def _solve(problem: RelativeProblem, config: BrsConfig, pads: tuple[tuple[int, int], ...],
           settings: SolverConfig, progress: bool) -> tuple[FloatArray, float]:
    target = target_values(problem.grid, config.vehicle_length_m, config.vehicle_width_m)
    result = solve(problem, target, config.horizon_s, settings, progress=progress)
    return crop_padding(result.values, pads).astype(np.float64), result.seconds


def aligned_case(
    base: BrsConfig, level: Level, settings: SolverConfig, progress: bool = True,
    compare: Level = COMPARE,
) -> dict[str, float]:
    """Solve the full model on ``level`` and compare on the exact aligned slice at the nodes
    of ``compare`` (must be nodes of ``level``)."""
    grid, pads = study_grid(level, ALIGNED_PSI_DEG)
    config = replace(base, grid=grid, pad_cells=pads, speed_boundary="saturate")
    problem = config.problem()
    values, seconds = _solve(problem, config, pads, settings, progress)
    cmp_grid, _ = study_grid(compare, ALIGNED_PSI_DEG)
    xs = cmp_grid.axis(0)[cmp_grid.axis(0) > 4.5]
    ve, vs = cmp_grid.axis(3), cmp_grid.axis(4)
    ix, iy, ip, ie, js = _nodes(grid, (xs, np.zeros(1), np.zeros(1), ve, vs))
    stored = values[np.ix_(ix, iy, ip, ie, js)].reshape(-1)
    X, VE, VS = np.meshgrid(xs, ve, vs, indexing="ij")
    b = config.bounds
    exact = aligned_following_value(
        X.ravel(), VE.ravel(), VS.ravel(), horizon_s=config.horizon_s, brake_mps2=-b.a_sur_min,
        v_ego_floor=problem.grid.lo[3], v_sur_floor=problem.grid.lo[4],
        length_m=config.vehicle_length_m, width_m=config.vehicle_width_m, dt_s=1e-3,
    )
    return {**error_figures(stored, exact), "solve_s": seconds,
            "solved_nodes": float(problem.grid.size)}


def crossing_case(
    base: BrsConfig, level: Level, settings: SolverConfig, progress: bool = True,
    compare: Level = COMPARE,
) -> dict[str, float]:
    """Solve the model without lateral inputs on ``level``; compare where the bounds agree,
    at the nodes of ``compare`` with psi_rel = 9 deg."""
    grid, pads = study_grid(level, (0.0, 18.0))
    config = replace(base, grid=grid, pad_cells=pads, speed_boundary="saturate")
    problem = RelativeProblem(replace(config.bounds, a_lat_max=0.0), config.compute_grid,
                              "saturate")
    values, seconds = _solve(problem, config, pads, settings, progress)
    cmp_grid, _ = study_grid(compare, (0.0, 18.0))
    coords = (cmp_grid.axis(0), cmp_grid.axis(1), np.array([math.radians(CROSSING_PSI_DEG)]),
              cmp_grid.axis(3), cmp_grid.axis(4))
    stored = values[np.ix_(*_nodes(grid, coords))].reshape(-1)
    mesh = [m.ravel() for m in np.meshgrid(*coords, indexing="ij")]
    exact, tight = crossing_exact(config, problem.grid, mesh)
    figures = error_figures(stored[tight], exact[tight])
    return {**figures, "tight_share": float(tight.mean()), "solve_s": seconds,
            "solved_nodes": float(problem.grid.size)}


def crossing_exact(config: BrsConfig, compute_grid: Grid, mesh: Sequence[FloatArray]
                   ) -> tuple[FloatArray, NDArray[np.bool_]]:
    """(V_hi, tight mask) of ``crossing_bounds`` with the faces of ``compute_grid``."""
    b = config.bounds
    ego = SpeedLimits(b.a_ego_min, b.a_ego_max, compute_grid.lo[3], compute_grid.hi[3])
    sur = SpeedLimits(b.a_sur_min, b.a_sur_max, compute_grid.lo[4], compute_grid.hi[4])
    lower, upper = crossing_bounds(*mesh, horizon_s=config.horizon_s, ego=ego, sur=sur,
                                   length_m=config.vehicle_length_m,
                                   width_m=config.vehicle_width_m)
    return upper, (upper - lower) <= TIGHT_M


CASES: dict[str, Callable[[BrsConfig, Level, SolverConfig, bool], dict[str, float]]] = {
    "aligned": aligned_case,
    "crossing": crossing_case,
}


def run_refinement(
    base: BrsConfig, levels: Sequence[str], schemes: Sequence[str],
    cases: Sequence[str] = tuple(CASES), *, progress: bool = True, compile_step: bool = False,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Every (case, scheme, level): the figures of ``error_figures`` plus solve seconds."""
    rows = []
    for case in cases:
        for scheme in schemes:
            for name in levels:
                name_scheme, _, flux = scheme.partition("+")
                settings = replace(base.solver, scheme=name_scheme, compile=compile_step,
                                   checkpoint_every_steps=0, dtype="float32",
                                   godunov_axis=2 if flux == "gpsi" else None)
                started = time.perf_counter()
                figures = CASES[case](base, LEVELS[name], settings, progress)
                row: dict[str, Any] = {"case": case, "scheme": scheme, "level": name, **figures,
                                       "wall_s": time.perf_counter() - started}
                rows.append(row)
                if on_row is not None:
                    on_row(row)
    return rows
