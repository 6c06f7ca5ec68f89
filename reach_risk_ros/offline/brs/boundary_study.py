"""The effect of the speed-boundary choice (docs/design.md), measured on a reduced grid.

Variants, each solved with the same solver and stored on the same speed range 20..40 m/s:

* ``saturate``: speeds saturated at the stored faces (both vehicles stopped at 20 and 40 m/s);
* ``extrapolate``: full input sets, linearly extrapolated ghost values at the stored faces;
* ``shipped``: the surrounding's speed solved on 10..46 m/s (what it can reach in 2 s), the
  ego's saturated at 20..40 (config/brs.yaml);
* ``reference``: both speeds solved on 10..46 m/s, i.e. no speed face within reach of either
  vehicle in 2 s (the exact problem without speed bounds, up to discretisation).

Reported per variant against the reference: the fraction of stored nodes called safe
(V > 0) although the reference says unsafe (``false_safe``), the converse (``false_unsafe``)
and the largest value difference.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from reach_risk_ros.core.brs.grid import Grid
from reach_risk_ros.offline.brs.compute import crop_padding
from reach_risk_ros.offline.brs.config import BrsConfig
from reach_risk_ros.offline.brs.dynamics import target_values
from reach_risk_ros.offline.brs.solver import SolverConfig, solve

STUDY_GRID = Grid.from_steps(
    (-10.0, -4.0, -math.radians(9.0), 20.0, 20.0),
    (40.0, 4.0, math.radians(9.0), 40.0, 40.0),
    (2.0, 0.8, math.radians(9.0), 1.0, 1.0),
)
NO_PAD = ((0, 0),) * 5
VARIANTS: dict[str, tuple[str, tuple[tuple[int, int], ...]]] = {
    "saturate": ("saturate", NO_PAD),
    "extrapolate": ("extrapolate", NO_PAD),
    "shipped": ("saturate", ((0, 0), (0, 0), (0, 0), (0, 0), (10, 6))),
    "reference": ("saturate", ((0, 0), (0, 0), (0, 0), (10, 6), (10, 6))),
}


def run_study(
    base: BrsConfig, out_dir: Path, progress: bool = True, compile_step: bool = False
) -> dict[str, Any]:
    """Solve every variant on ``STUDY_GRID``; write speed_boundary.png; return the figures."""
    values: dict[str, np.ndarray] = {}
    for name, (boundary, pads) in VARIANTS.items():
        config = replace(
            base, grid=STUDY_GRID, pad_cells=pads, speed_boundary=boundary,
            solver=SolverConfig(compile=compile_step), storage_dtype="float32",
        )
        problem = config.problem()
        target = target_values(problem.grid, config.vehicle_length_m, config.vehicle_width_m)
        result = solve(problem, target, config.horizon_s, config.solver, progress=progress)
        values[name] = crop_padding(result.values, pads).astype(np.float64)
    reference = values["reference"]
    figures: dict[str, Any] = {"grid": STUDY_GRID.as_dict()}
    for name, v in values.items():
        figures[name] = {
            "unsafe_fraction": float((v <= 0).mean()),
            "false_safe_fraction": float(((v > 0) & (reference <= 0)).mean()),
            "false_unsafe_fraction": float(((v <= 0) & (reference > 0)).mean()),
            "max_abs_difference_m": float(np.abs(v - reference).max()),
        }
    _plot(values, out_dir / "speed_boundary.png")
    return figures


def _plot(values: dict[str, np.ndarray], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = STUDY_GRID
    speeds = list(grid.axis(4))
    psi0 = grid.n[2] // 2
    ve = speeds.index(30.0)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    x, y = grid.axis(0), grid.axis(1)
    styles = {"saturate": "r--", "extrapolate": "b:", "shipped": "g-", "reference": "k-"}
    for ax, vs in zip(axes[:2], (20.0, 28.0), strict=True):
        for name, v in values.items():
            ax.contour(x, y, v[:, :, psi0, ve, speeds.index(vs)].T, levels=[0.0],
                       colors=[styles[name][0]], linestyles=["--" if "--" in styles[name]
                                                             else ":" if ":" in styles[name]
                                                             else "-"])
            ax.plot([], [], styles[name], label=name)
        ax.set_title(f"V = 0, v_ego = 30, v_sur = {vs:g} m/s, psi = 0")
        ax.set_xlabel("x_rel [m]")
        ax.set_ylabel("y_rel [m]")
        ax.legend(fontsize=7)
    cell = grid.step(0) * grid.step(1)
    for name, v in values.items():
        area = [(v[:, :, psi0, ve, k] <= 0).sum() * cell for k in range(grid.n[4])]
        axes[2].plot(speeds, area, styles[name], label=name)
    axes[2].set_title("unsafe area at v_ego = 30 m/s, psi = 0")
    axes[2].set_xlabel("v_sur [m/s]")
    axes[2].set_ylabel("area [m^2]")
    axes[2].legend(fontsize=7)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
