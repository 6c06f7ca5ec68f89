"""Intelligent Driver Model, exactly as the paper's eq. (IDM).

s*(t) = s0 + max(0, v T + v dv / (2 sqrt(a_a a_b)))
a(t)  = max(a_a (1 - (v / v0)^4 - (s* / s)^2), a_min)

v: own speed [m/s], dv = v - v_leader (positive when closing) [m/s], s: bumper-to-bumper gap
[m]. Without a leader the interaction term (s*/s)^2 is 0 (the paper sets dv and 1/s to 0).
Parameters of the paper's Table IDM (from Kurtc 2020, fitted to highD): T 0.8 s, s0 6 m,
a_a 1, a_b 1 m/s^2. The paper's eq. has a lower bound a_min it does not quantify; the default
-5 m/s^2 is the lower end of the acceleration range of docs/design.md, "Grids and numbers".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.offline.sim.errors import SimulationError

GAP_FLOOR_M = 0.01
"""Gaps below this (touching or overlapping boxes) are treated as this gap [m]."""


@dataclass(frozen=True)
class IdmParams:
    """IDM parameters; ``desired_speed_mps`` is v0."""

    desired_speed_mps: float
    time_headway_s: float = 0.8
    min_gap_m: float = 6.0
    max_accel_mps2: float = 1.0
    comfort_decel_mps2: float = 1.0
    min_accel_mps2: float = -5.0

    def __post_init__(self) -> None:
        positive = (
            self.desired_speed_mps,
            self.time_headway_s,
            self.max_accel_mps2,
            self.comfort_decel_mps2,
        )
        if min(positive) <= 0 or self.min_gap_m < 0 or self.min_accel_mps2 >= 0:
            raise SimulationError(f"invalid IDM parameters {self}")


def idm_accel(
    speed_mps: NDArray[np.float64] | float,
    gap_m: NDArray[np.float64] | float,
    closing_speed_mps: NDArray[np.float64] | float,
    has_leader: NDArray[np.bool_] | bool,
    *,
    desired_speed_mps: NDArray[np.float64] | float,
    time_headway_s: NDArray[np.float64] | float = 0.8,
    min_gap_m: NDArray[np.float64] | float = 6.0,
    max_accel_mps2: NDArray[np.float64] | float = 1.0,
    comfort_decel_mps2: NDArray[np.float64] | float = 1.0,
    min_accel_mps2: NDArray[np.float64] | float = -5.0,
) -> NDArray[np.float64]:
    """IDM acceleration [m/s^2], elementwise over broadcastable arrays (eq. IDM)."""
    v = np.asarray(speed_mps, dtype=np.float64)
    free = 1.0 - (v / desired_speed_mps) ** 4
    desired_gap = min_gap_m + np.maximum(
        0.0,
        v * time_headway_s
        + v * closing_speed_mps / (2.0 * np.sqrt(np.multiply(max_accel_mps2, comfort_decel_mps2))),
    )
    interaction = np.where(has_leader, (desired_gap / np.maximum(gap_m, GAP_FLOOR_M)) ** 2, 0.0)
    return np.asarray(
        np.maximum(max_accel_mps2 * (free - interaction), min_accel_mps2), dtype=np.float64
    )


def idm_accel_params(
    params: IdmParams, speed_mps: float, gap_m: float, closing_speed_mps: float, has_leader: bool
) -> float:
    """Scalar :func:`idm_accel` with an :class:`IdmParams`."""
    return float(
        idm_accel(
            speed_mps,
            gap_m,
            closing_speed_mps,
            has_leader,
            desired_speed_mps=params.desired_speed_mps,
            time_headway_s=params.time_headway_s,
            min_gap_m=params.min_gap_m,
            max_accel_mps2=params.max_accel_mps2,
            comfort_decel_mps2=params.comfort_decel_mps2,
            min_accel_mps2=params.min_accel_mps2,
        )
    )
