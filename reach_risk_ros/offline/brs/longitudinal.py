"""Exact value of the aligned car-following slices, to measure the table's error on them.

For psi_rel = 0, y_rel = 0 and the surrounding ahead (x_rel > 0), neither vehicle gains from
steering within 2 s (equal lateral-acceleration bounds, box overlap needs |y| >= 2 m of escape),
so the game reduces to the longitudinal one: the ego brakes as hard as it can (a_ego_min,
saturated at its lowest speed), the surrounding brakes as hard as it can (a_sur_min, saturated
at ``v_sur_floor``), and V = min over t in [0, T] of l(t), l = max(|x(t)| - L, -W) (the signed
distance to the box overlap at y = 0, L = W = 2 x half size for two equal boxes).

The same argument holds with the surrounding behind (x_rel < 0, ``aligned_behind_value``): the
pursuer mirrors any swerve, so the ego flees at full acceleration (a_ego_max, saturated at its
highest speed) and the surrounding closes at full acceleration (a_sur_max, saturated at
``v_sur_top``, the top of the solved v_sur axis). ``slice_accuracy`` measures both.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.core.brs.grid import Grid
from reach_risk_ros.core.brs.table import ValueTable


def aligned_following_value(
    x0: NDArray[np.float64],
    v_ego: NDArray[np.float64],
    v_sur: NDArray[np.float64],
    *,
    horizon_s: float,
    brake_mps2: float,
    v_ego_floor: float,
    v_sur_floor: float,
    length_m: float = 4.0,
    width_m: float = 2.0,
    dt_s: float = 1e-3,
) -> NDArray[np.float64]:
    """V at (x0, 0, 0, v_ego, v_sur) by exact-in-the-limit integration (dt_s steps, analytic
    position update per step since the accelerations are piecewise constant)."""
    return _closest_approach(
        x0, v_ego, v_sur, horizon_s=horizon_s, accel_mps2=-brake_mps2,
        ego_range=(v_ego_floor, np.inf), sur_range=(v_sur_floor, np.inf),
        length_m=length_m, width_m=width_m, dt_s=dt_s,
    )


def aligned_behind_value(
    x0: NDArray[np.float64],
    v_ego: NDArray[np.float64],
    v_sur: NDArray[np.float64],
    *,
    horizon_s: float,
    accel_mps2: float,
    v_ego_top: float,
    v_sur_top: float,
    length_m: float = 4.0,
    width_m: float = 2.0,
    dt_s: float = 1e-3,
) -> NDArray[np.float64]:
    """V at (x0 < 0, 0, 0, v_ego, v_sur) [m]: both accelerate at ``accel_mps2`` [m/s^2] up to
    their top speeds [m/s] (module doc); the same integration as ``aligned_following_value``."""
    return _closest_approach(
        x0, v_ego, v_sur, horizon_s=horizon_s, accel_mps2=accel_mps2,
        ego_range=(-np.inf, v_ego_top), sur_range=(-np.inf, v_sur_top),
        length_m=length_m, width_m=width_m, dt_s=dt_s,
    )


def _closest_approach(
    x0: NDArray[np.float64], v_ego: NDArray[np.float64], v_sur: NDArray[np.float64], *,
    horizon_s: float, accel_mps2: float, ego_range: tuple[float, float],
    sur_range: tuple[float, float], length_m: float, width_m: float, dt_s: float,
) -> NDArray[np.float64]:
    """min over t in [0, horizon_s] of l = max(|x| - L, -W) [m] with both vehicles at the same
    ``accel_mps2`` [m/s^2], each speed clipped to its range [m/s]."""
    x = np.array(x0, dtype=np.float64)
    ve = np.array(v_ego, dtype=np.float64)
    vs = np.array(v_sur, dtype=np.float64)
    best = np.maximum(np.abs(x) - length_m, -width_m)
    for _ in range(round(horizon_s / dt_s)):
        ve_next = np.clip(ve + accel_mps2 * dt_s, *ego_range)
        vs_next = np.clip(vs + accel_mps2 * dt_s, *sur_range)
        x = x + 0.5 * ((vs + vs_next) - (ve + ve_next)) * dt_s
        ve, vs = ve_next, vs_next
        best = np.minimum(best, np.maximum(np.abs(x) - length_m, -width_m))
    return best


def behind_slice_accuracy(table: ValueTable) -> dict[str, float]:
    """Table vs ``aligned_behind_value`` on every stored node with y = psi = 0, x < -4.5 m
    (the x = -10 m face included): ``refinement.error_figures``, keys prefixed ``behind_``."""
    from reach_risk_ros.offline.brs.refinement import error_figures  # refinement imports us
    grid = table.grid
    xs = grid.axis(0)[grid.axis(0) < -4.5]
    X, VE, VS = np.meshgrid(xs, grid.axis(3), grid.axis(4), indexing="ij")
    states = np.stack(
        [X.ravel(), np.zeros(X.size), np.zeros(X.size), VE.ravel(), VS.ravel()], axis=1
    )
    stored = table.lookup(states).values
    pad = table.metadata.get("pad_cells", [[0, 0]] * 5)[4]
    above = pad[1] if isinstance(pad, list) else int(pad)
    exact = aligned_behind_value(
        X.ravel(), VE.ravel(), VS.ravel(), horizon_s=float(table.metadata["horizon_s"]),
        accel_mps2=float(table.metadata["bounds"]["a_sur_max"]), v_ego_top=grid.hi[3],
        v_sur_top=grid.hi[4] + above * grid.step(4), dt_s=2e-3,
    )
    return {f"behind_{k}": v for k, v in error_figures(stored, exact).items()}


def slice_accuracy(table: ValueTable, out_png: Path | None = None) -> dict[str, float]:
    """Table vs ``aligned_following_value`` on every stored node with y = psi = 0, x > 4.5 m.

    Returns the mean and largest error [m] near the boundary (|V_exact| < 3 m), the fraction
    of slice nodes called safe although they are not, and that fraction for margins 0.5..2.5 m,
    plus the figures of ``refinement.error_figures`` (``margin_needed_m``: the largest table V
    where V_exact <= 0; false-safe node counts at 0 / 0.5 / 1 / 2.5 m), and the same figures of
    the slice behind the ego (``behind_slice_accuracy``, keys ``behind_*``).
    With ``out_png`` also plots V(x) for a few speed pairs.
    """
    from reach_risk_ros.offline.brs.refinement import error_figures  # refinement imports us
    grid = table.grid
    xs = grid.axis(0)[grid.axis(0) > 4.5]
    X, VE, VS = np.meshgrid(xs, grid.axis(3), grid.axis(4), indexing="ij")
    states = np.stack(
        [X.ravel(), np.zeros(X.size), np.zeros(X.size), VE.ravel(), VS.ravel()], axis=1
    )
    stored = table.lookup(states).values
    pad = table.metadata.get("pad_cells", [[0, 0]] * 5)[4]
    below = pad[0] if isinstance(pad, list) else int(pad)  # tables of the first format: int
    floor = grid.lo[4] - below * grid.step(4)
    exact = aligned_following_value(
        X.ravel(), VE.ravel(), VS.ravel(), horizon_s=float(table.metadata["horizon_s"]),
        brake_mps2=-float(table.metadata["bounds"]["a_sur_min"]), v_ego_floor=grid.lo[3],
        v_sur_floor=floor, dt_s=2e-3,
    )
    near = np.abs(exact) < 3.0
    error = stored - exact
    figures = {
        "slice_nodes": float(error.size),
        "mean_abs_error_near_boundary_m": float(np.abs(error[near]).mean()),
        "max_optimistic_error_m": float(error.max()),
        "max_pessimistic_error_m": float(-error.min()),
        "false_safe_fraction": float(((stored > 0) & (exact <= 0)).mean()),
    }
    for margin in (0.5, 1.0, 1.5, 2.0, 2.5):
        figures[f"false_safe_fraction_margin_{margin:g}m"] = float(
            ((stored > margin) & (exact <= 0)).mean()
        )
    for key, value in error_figures(stored, exact).items():
        figures.setdefault(key, value)
    figures.update(behind_slice_accuracy(table))
    if out_png is not None:
        _plot(xs, stored.reshape(X.shape), exact.reshape(X.shape), grid, out_png)
    return figures


def _plot(
    xs: NDArray[np.float64], stored: NDArray[np.float64], exact: NDArray[np.float64],
    grid: Grid, out: Path,
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ve_axis, vs_axis = list(grid.axis(3)), list(grid.axis(4))
    fig, ax = plt.subplots(figsize=(8, 4))
    for (ve, vs), colour in zip(((30.0, 28.0), (30.0, 25.0), (35.0, 25.0), (25.0, 20.0)),
                                ("C0", "C1", "C2", "C3"), strict=True):
        i, j = ve_axis.index(ve), vs_axis.index(vs)
        ax.plot(xs, stored[:, i, j], color=colour, label=f"table, {ve:g}/{vs:g} m/s")
        ax.plot(xs, exact[:, i, j], color=colour, linestyle="--", label="exact")
    ax.axhline(0.0, color="k", linewidth=0.8)
    ax.set_xlabel("x_rel [m] (y_rel = 0, psi_rel = 0)")
    ax.set_ylabel("V [m]")
    ax.set_title("Value table vs exact aligned-following value (2 s)")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
