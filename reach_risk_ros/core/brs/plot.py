"""PNG slices of the BRS unsafe area {V <= 0} in (x_rel, y_rel), like the paper's Fig. BRSvsFRS."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.core.brs.table import ValueTable


def slice_xy(
    table: ValueTable, v_ego: float, v_sur: float, psi_rad: float, n: int = 201
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(X, Y, V) on an n x n mesh over the table's (x_rel, y_rel) range at fixed psi and speeds."""
    g = table.grid
    xs = np.linspace(g.lo[0], g.hi[0], n)
    ys = np.linspace(g.lo[1], g.hi[1], n)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    states = np.stack(
        [X.ravel(), Y.ravel(), np.full(X.size, psi_rad), np.full(X.size, v_ego),
         np.full(X.size, v_sur)], axis=1,
    )
    result = table.lookup(states)
    return X, Y, result.values.reshape(X.shape)


def plot_unsafe_slices(
    table: ValueTable, out: Path, v_ego: float, v_sur: float, psi_deg: Sequence[float]
) -> dict[str, float]:
    """Write a PNG with the zero level of V per heading; returns the unsafe area [m^2] each."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    fig, ax = plt.subplots(figsize=(8, 3.6))
    areas: dict[str, float] = {}
    colours = plt.get_cmap("viridis")(np.linspace(0, 0.9, max(1, len(psi_deg))))
    for colour, psi in zip(colours, psi_deg, strict=True):
        X, Y, V = slice_xy(table, v_ego, v_sur, math.radians(psi))
        cell = (X[1, 0] - X[0, 0]) * (Y[0, 1] - Y[0, 0])
        unsafe = np.nan_to_num(V, nan=np.inf) <= 0.0
        areas[f"{psi:g}"] = float(unsafe.sum() * cell)
        ax.contourf(X, Y, unsafe.astype(float), levels=[0.5, 1.5], colors=[colour], alpha=0.25)
        ax.contour(X, Y, V, levels=[0.0], colors=[colour], linewidths=1.5)
        ax.plot([], [], color=colour, label=f"BRS unsafe, psi_rel = {psi:g} deg")
    ax.add_patch(Rectangle((-2, -1), 4, 2, color="k", alpha=0.6, label="ego (4 m x 2 m)"))
    horizon = table.metadata.get("horizon_s", float("nan"))
    ax.set_title(f"BRS unsafe area (V <= 0), v_ego = {v_ego:g} m/s, v_sur = {v_sur:g} m/s, "
                 f"horizon {horizon} s")
    ax.set_xlabel("x_rel [m] (ego frame, forward)")
    ax.set_ylabel("y_rel [m] (left)")
    ax.set_aspect("equal")
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return areas
