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
    table: ValueTable,
    out: Path,
    v_ego: float,
    v_sur: float,
    psi_deg: Sequence[float],
    *,
    frs: bool = True,
) -> dict[str, float]:
    """Write a PNG with the zero level of V per heading; returns the unsafe area [m^2] each.

    With ``frs`` the FRS unsafe area (``frs_overlay``, surrounding velocity (v_sur cos psi,
    v_sur sin psi) of the first heading) is drawn too, when that lateral speed lies on the SFRS
    grid; its area is returned under ``"frs"``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    fig, ax = plt.subplots(figsize=(10, 4.2))
    areas: dict[str, float] = {}
    colours = plt.get_cmap("autumn")(np.linspace(0, 0.8, max(1, len(psi_deg))))
    for colour, psi in zip(colours, psi_deg, strict=True):
        X, Y, V = slice_xy(table, v_ego, v_sur, math.radians(psi))
        cell = (X[1, 0] - X[0, 0]) * (Y[0, 1] - Y[0, 0])
        unsafe = np.nan_to_num(V, nan=np.inf) <= 0.0
        areas[f"{psi:g}"] = float(unsafe.sum() * cell)
        ax.contourf(X, Y, unsafe.astype(float), levels=[0.5, 1.5], colors=[colour], alpha=0.25)
        ax.contour(X, Y, V, levels=[0.0], colors=[colour], linewidths=1.5)
        ax.plot([], [], color=colour, label=f"BRS unsafe, psi_rel = {psi:g} deg")
    if frs and psi_deg:
        from reach_risk_ros.core.sfrs.errors import SfrsError
        from reach_risk_ros.offline.brs.frs_overlay import frs_unsafe_mask

        psi0 = math.radians(psi_deg[0])
        xs = np.arange(table.grid.lo[0], table.grid.hi[0] + 1e-9, 0.5)
        ys = np.arange(-3.75, 3.75 + 1e-9, 0.25)
        try:
            mask = frs_unsafe_mask(
                xs, ys, v_ego, v_sur * math.cos(psi0), v_sur * math.sin(psi0)
            )
        except SfrsError as err:  # lateral speed off the SFRS grid
            ax.text(0.01, 0.02, f"FRS not drawn: {err}", transform=ax.transAxes, fontsize=6)
        else:
            areas["frs"] = float(mask.sum() * 0.5 * 0.25)
            ax.contour(xs, ys, mask.T.astype(float), levels=[0.5], colors=["tab:blue"],
                       linewidths=2.0, linestyles=["--"])
            ax.plot([], [], color="tab:blue", linestyle="--",
                    label=f"FRS unsafe, psi_rel = {psi_deg[0]:g} deg (x >= 0, |y| <= 3.75)")
    ax.add_patch(Rectangle((-2, -1), 4, 2, color="k", alpha=0.6, label="ego (4 m x 2 m)"))
    horizon = table.metadata.get("horizon_s", float("nan"))
    ax.set_title(f"BRS unsafe area (V <= 0), v_ego = {v_ego:g} m/s, v_sur = {v_sur:g} m/s, "
                 f"horizon {horizon} s")
    ax.set_xlabel("x_rel [m] (ego frame, forward)")
    ax.set_ylabel("y_rel [m] (left)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return areas
