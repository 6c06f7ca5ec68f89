"""The FRS unsafe area of the paper's Fig. BRSvsFRS, from the SFRS engine (core/sfrs).

Following the paper (section 5.4): enumerate initial relative positions (x0, y0) of the
surrounding vehicle w.r.t. the ego, propagate the surrounding's forward reachable set with every
admissible input (uniform input probabilities, so the support is the reachable set), move the
ego at constant velocity, and call (x0, y0) FRS-unsafe when the reachable set has positive mass
in the collision region H(k) (the Minkowski sum of the two 4 m x 2 m bodies at the ego's
position, ``core/sfrs/collision.py``) at any step. As in the paper the area is limited to
|y0| <= 3.75 m and x0 >= 0 (no check behind the ego).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
from numpy.typing import NDArray

from reach_risk_ros.core.sfrs.config import load_sfrs_config
from reach_risk_ros.core.sfrs.estimator import SfrsEstimator
from reach_risk_ros.core.sfrs.inputs import input_tables

LATERAL_LIMIT_M = 3.75


def frs_unsafe_mask(
    xs: NDArray[np.float64],
    ys: NDArray[np.float64],
    v_ego: float,
    v_sur: float,
    vy_sur: float = 0.0,
) -> NDArray[np.bool_]:
    """Bool [len(xs), len(ys)]: FRS-unsafe initial relative positions (module doc)."""
    estimator = SfrsEstimator(load_sfrs_config())
    grid = estimator.grid
    steps = estimator.steps
    dt = estimator.settings.grid.dt_s
    with torch.inference_mode():
        uniform = torch.full((steps, grid.nu), 1.0 / grid.nu, dtype=torch.float64)
        zero = torch.zeros(steps, dtype=torch.float64)
        tables = input_tables(grid, uniform, zero, zero)
        if grid.mean_offset:
            # every input uniform over its cell (mean the centre, variance width^2 / 12), so
            # the support covers the continuous reachable set, not only the cell centres' paths
            c = grid.config
            tables = dataclasses.replace(
                tables,
                abar_x=torch.as_tensor(grid.input_ax).expand(steps, -1).clone(),
                abar_y=torch.as_tensor(grid.input_ay).expand(steps, -1).clone(),
                avar_x=torch.full((steps, grid.nu), c.ax_mps2.step**2 / 12, dtype=torch.float64),
                avar_y=torch.full((steps, grid.nu), c.ay_mps2.step**2 / 12, dtype=torch.float64))
        unsafe = np.zeros((len(xs), len(ys)), dtype=bool)
        for i, x0 in enumerate(xs):
            for j, y0 in enumerate(ys):
                if x0 < 0.0 or abs(y0) > LATERAL_LIMIT_M:
                    continue
                ego = [(-x0 + v_ego * dt * k, -y0) for k in range(1, steps + 1)]
                estimate = estimator.estimate(v_sur, vy_sur, tables, ego)
                unsafe[i, j] = any(p > 0 for p in estimate.step_probabilities)
    return unsafe
