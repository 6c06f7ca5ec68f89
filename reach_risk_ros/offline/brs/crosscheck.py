"""Cross-check of a value table against an independent solve of the same model (issue 16 item 5).

This module is the solver-free half: the coarse grid of the check, and the comparison of the
independent solution (values on the coarse grid, any solver) with a value table interpolated at
the coarse nodes. The independent solve with ``hj_reachability`` is in ``crosscheck_hj`` (an
optional extra, never a runtime dependency; ``pip install -e .[crosscheck]``); neither module
imports jax at the top level.

Sign convention: V [m] > 0 outside the backward reachable tube (verified safe with margin m
where V > m), V <= 0 inside (unsafe). "Optimistic" means the table says safer than the
reference: table V - reference V > 0.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.core.brs.errors import BrsConfigError
from reach_risk_ros.core.brs.grid import AXIS_NAMES, Grid
from reach_risk_ros.core.brs.table import ValueTable
from reach_risk_ros.offline.brs.config import BrsConfig

FloatArray = NDArray[np.float64]

#: What to run when the optional solver is missing (printed by ``brs crosscheck``, exit 2).
INSTALL_HINT = (
    "hj_reachability is not installed: the cross-check is an optional extra. Install it into "
    "this environment with `pip install -e .[crosscheck] -c constraints.txt` (or `make "
    "crosscheck`, which installs it and runs the check); it brings jax's CPU wheels, flax and "
    "hj-reachability at the versions pinned in setup.py / constraints.txt"
)
#: The coarse steps of the default check: x [m], y [m], psi_rel [deg], v_ego, v_sur [m/s].
DEFAULT_STEPS: tuple[float, float, float, float, float] = (1.0, 0.8, 9.0, 2.0, 2.0)


def missing_solver() -> str | None:
    """None when ``hj_reachability`` and jax can be imported here, else ``INSTALL_HINT``."""
    for name in ("jax", "hj_reachability"):
        try:
            found = importlib.util.find_spec(name) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            return INSTALL_HINT
    return None


def coarse_grid(config: BrsConfig, steps: tuple[float, ...]) -> Grid:
    """The cross-check grid: the config's computational domain (stored grid plus padding, so
    the same faces) with coarser ``steps`` (x, y [m], psi_rel [deg], v_ego, v_sur [m/s]).

    Every step must divide its axis of the computational domain, so that the coarse nodes of
    the stored region fall on lines of the same faces as the table's.
    """
    if len(steps) != 5:
        raise BrsConfigError(f"the cross-check needs 5 steps (x, y, psi, v_ego, v_sur): {steps}")
    scale = (1.0, 1.0, np.pi / 180.0, 1.0, 1.0)
    domain = config.compute_grid
    rad_steps = tuple(float(s) * k for s, k in zip(steps, scale, strict=True))
    try:
        return Grid.from_steps(domain.lo, domain.hi, rad_steps)
    except BrsConfigError as err:
        raise BrsConfigError(
            f"cross-check steps {steps} do not divide the computational domain "
            f"{list(zip(domain.lo, domain.hi, strict=True))} (psi in rad): {err}"
        ) from err


def grid_nodes(grid: Grid) -> FloatArray:
    """Every node of ``grid`` as rows (N, 5), in C order of ``grid.shape``."""
    axes = np.meshgrid(*(grid.axis(i) for i in range(grid.ndim)), indexing="ij")
    return np.stack([a.reshape(-1) for a in axes], axis=1)


def compare_with_table(
    reference: FloatArray,
    reference_grid: Grid,
    table: ValueTable,
    *,
    far_m: float = 1.0,
    near_m: float = 3.0,
    margins_m: tuple[float, ...] = (0.0, 0.5, 1.0, 2.25, 2.5),
) -> dict[str, Any]:
    """Compare ``reference`` (V [m] on ``reference_grid``, shape grid.shape) with ``table``
    interpolated (multilinearly, as the gate does) at the reference nodes inside the table's
    stored domain.

    Returns (all shares in [0, 1], lengths in m; d = table - reference):
    ``nodes`` compared; ``sign_agreement`` share of nodes where both say unsafe (V <= 0) or
    both safe; ``sign_agreement_far`` the same where |reference| > ``far_m`` (``nodes_far``),
    its disagreements split into ``far_disagreements_table_optimistic`` (reference < -far_m,
    table > 0) and ``..._pessimistic`` (reference > far_m, table <= 0);
    ``mean_abs_difference_m``, ``max_abs_difference_m``, ``mean_difference_m`` (mean of d);
    ``unsafe_share_reference`` / ``unsafe_share_table`` (V <= 0);
    ``max_optimistic_difference_m`` = max d (the table says safer by this much; 0 if nowhere)
    with its node ``max_optimistic_at`` (coordinates, psi in deg) and both values there;
    ``table_safe_reference_unsafe_margin_<m>m``: nodes with reference V <= 0 whose table V >
    m (what the gate with margin m would call verified safe although the reference does not);
    ``margin_needed_m``: the largest table V where the reference V <= 0 (with a larger margin no
    such node is verified safe; None if the reference has no unsafe node);
    ``max_optimistic_difference_near_boundary_m``: max d where |reference| < ``near_m`` (the
    region the gate's decisions depend on; far from it a difference changes no decision), with
    its node ``..._near_boundary_at``.
    """
    values = np.asarray(reference, dtype=np.float64)
    if values.shape != reference_grid.shape:
        raise BrsConfigError(
            f"reference values have shape {values.shape}, the grid {reference_grid.shape}"
        )
    nodes = grid_nodes(reference_grid)
    lo = np.asarray(table.grid.lo)
    hi = np.asarray(table.grid.hi)
    tol = 1e-9 * np.asarray(table.grid.steps)
    stored = ((nodes >= lo - tol) & (nodes <= hi + tol)).all(axis=1)
    if not stored.any():
        raise BrsConfigError("no node of the cross-check grid lies in the table's stored domain")
    ref = values.reshape(-1)[stored]
    tab, inside = table.interpolate(nodes[stored])
    if not inside.all():  # cannot happen after the mask above; a wrong grid would show here
        raise BrsConfigError("cross-check nodes outside the table's domain after masking")
    diff = tab - ref
    far = np.abs(ref) > far_m
    k = int(np.argmax(diff))
    at = nodes[stored][k].copy()
    at[2] = np.degrees(at[2])
    figures: dict[str, Any] = {
        "nodes": int(ref.size),
        "nodes_far": int(far.sum()),
        "far_m": float(far_m),
        "sign_agreement": float(np.mean((ref <= 0.0) == (tab <= 0.0))),
        "sign_agreement_far": (float(np.mean((ref[far] <= 0.0) == (tab[far] <= 0.0)))
                               if far.any() else float("nan")),
        "far_disagreements_table_optimistic": int(np.sum((ref < -far_m) & (tab > 0.0))),
        "far_disagreements_table_pessimistic": int(np.sum((ref > far_m) & (tab <= 0.0))),
        "mean_abs_difference_m": float(np.mean(np.abs(diff))),
        "max_abs_difference_m": float(np.max(np.abs(diff))),
        "mean_difference_m": float(np.mean(diff)),
        "unsafe_share_reference": float(np.mean(ref <= 0.0)),
        "unsafe_share_table": float(np.mean(tab <= 0.0)),
        "max_optimistic_difference_m": max(0.0, float(diff[k])),
        "max_optimistic_at": {name: float(v) for name, v in zip(
            ("x_rel_m", "y_rel_m", "psi_rel_deg", "v_ego_mps", "v_sur_mps"), at, strict=True)},
        "max_optimistic_table_value_m": float(tab[k]),
        "max_optimistic_reference_value_m": float(ref[k]),
        "max_pessimistic_difference_m": max(0.0, float(-np.min(diff))),
    }
    unsafe = ref <= 0.0
    figures["margin_needed_m"] = float(tab[unsafe].max()) if unsafe.any() else None
    near = np.abs(ref) < near_m
    figures["near_m"] = float(near_m)
    figures["nodes_near_boundary"] = int(near.sum())
    if near.any():
        j = int(np.flatnonzero(near)[np.argmax(diff[near])])
        at_near = nodes[stored][j].copy()
        at_near[2] = np.degrees(at_near[2])
        figures["max_optimistic_difference_near_boundary_m"] = max(0.0, float(diff[j]))
        figures["max_optimistic_near_boundary_at"] = {name: float(v) for name, v in zip(
            ("x_rel_m", "y_rel_m", "psi_rel_deg", "v_ego_mps", "v_sur_mps"), at_near,
            strict=True)}
        figures["mean_abs_difference_near_boundary_m"] = float(np.mean(np.abs(diff[near])))
    for m in margins_m:
        figures[f"table_safe_reference_unsafe_margin_{m:g}m"] = int(
            np.sum((ref <= 0.0) & (tab > m)))
    return figures


def describe_grid(grid: Grid) -> dict[str, Any]:
    """lo / hi / step / n per axis (psi in deg) for the report."""
    out: dict[str, Any] = {}
    for i, name in enumerate(AXIS_NAMES):
        k = 180.0 / np.pi if i == 2 else 1.0
        out[name] = {"lo": grid.lo[i] * k, "hi": grid.hi[i] * k, "step": grid.step(i) * k,
                     "n": grid.n[i]}
    out["nodes"] = grid.size
    return out


def save_reference(path: Path, values: FloatArray, grid: Grid, info: dict[str, Any]) -> None:
    """Write a reference solve (values float32, grid, facts as JSON) to ``path`` (.npz)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, values=np.asarray(values, dtype=np.float32),
                        lo=np.asarray(grid.lo), hi=np.asarray(grid.hi), n=np.asarray(grid.n),
                        info=np.frombuffer(json.dumps(info).encode(), dtype=np.uint8))


def load_reference(path: Path, grid: Grid) -> tuple[FloatArray, dict[str, Any]]:
    """Values and facts of ``save_reference``; refuses a file solved on another grid."""
    try:
        with np.load(path, allow_pickle=False) as archive:
            values = archive["values"].astype(np.float64)
            saved = Grid(tuple(float(v) for v in archive["lo"]),
                         tuple(float(v) for v in archive["hi"]),
                         tuple(int(v) for v in archive["n"]))
            info = json.loads(archive["info"].tobytes())
    except (OSError, KeyError, ValueError) as err:
        raise BrsConfigError(f"cannot read the cross-check reference {path}: {err}") from err
    same = saved.n == grid.n and np.allclose(saved.lo, grid.lo) and np.allclose(saved.hi, grid.hi)
    if not same:
        raise BrsConfigError(
            f"reference {path} was solved on {saved.as_dict()}, not on the grid of these steps "
            f"{grid.as_dict()}; pass the --steps it was solved with"
        )
    return values, dict(info)


def exact_slice_figures(
    reference: FloatArray, reference_grid: Grid, table: ValueTable, config: BrsConfig
) -> dict[str, dict[str, float]]:
    """Both solutions against the exact aligned-following value (``longitudinal``: y = psi = 0,
    surrounding ahead, x > 4.5 m) at the coarse nodes of that slice in the stored domain.

    Returns ``{"reference": figures, "table": figures}`` with the figures of
    ``refinement.error_figures`` (``max_optimistic_error_m``, ``margin_needed_m``, mean |error|
    near the boundary, false-safe node counts per margin; error = solution - exact [m]).
    The exact value uses the config's horizon, braking bound (a_sur_min = a_ego_min) and the
    computational grid's lowest speeds as the speed floors (the saturated faces).
    """
    from reach_risk_ros.offline.brs.longitudinal import aligned_following_value
    from reach_risk_ros.offline.brs.refinement import error_figures

    nodes = grid_nodes(reference_grid)
    lo = np.asarray(table.grid.lo)
    hi = np.asarray(table.grid.hi)
    tol = 1e-9 * np.asarray(table.grid.steps)
    stored = ((nodes >= lo - tol) & (nodes <= hi + tol)).all(axis=1)
    on_slice = (stored & (np.abs(nodes[:, 1]) < 1e-9) & (np.abs(nodes[:, 2]) < 1e-9)
                & (nodes[:, 0] > 4.5))
    if not on_slice.any():
        raise BrsConfigError("the cross-check grid has no node on the aligned slice y = psi = 0")
    pts = nodes[on_slice]
    domain = config.compute_grid
    exact = aligned_following_value(
        pts[:, 0], pts[:, 3], pts[:, 4], horizon_s=config.horizon_s,
        brake_mps2=-config.bounds.a_sur_min, v_ego_floor=domain.lo[3],
        v_sur_floor=domain.lo[4], length_m=config.vehicle_length_m,
        width_m=config.vehicle_width_m, dt_s=2e-3)
    tab, _ = table.interpolate(pts)
    ref = np.asarray(reference, dtype=np.float64).reshape(-1)[on_slice]
    return {"reference": error_figures(ref, exact), "table": error_figures(tab, exact)}
