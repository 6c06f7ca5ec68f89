"""The gate's size excess (core/brs/relative.size_excess_m) bounds how much nearer the real
vehicles' overlap set is than the table's target (offline/brs/dynamics.box_overlap_distance):
l_table - l_real <= excess at every relative position and heading of the table's domain."""

from __future__ import annotations

import math

import numpy as np

from reach_risk_ros.core.brs.grid import Grid
from reach_risk_ros.core.brs.relative import size_excess_m
from reach_risk_ros.core.brs.table import ValueTable
from reach_risk_ros.core.types import Track
from reach_risk_ros.offline.brs.dynamics import box_overlap_distance

PSI_MAX = math.radians(27.0)
GRID = Grid((-10.0, -5.0, -PSI_MAX, 20.0, 20.0), (40.0, 5.0, PSI_MAX, 40.0, 40.0),
            (3, 3, 3, 3, 3))
TABLE = ValueTable(np.zeros(GRID.shape, np.float32), GRID,
                   {"dynamics": {"vehicle_length_m": 4.0, "vehicle_width_m": 2.0}}, "<zero>")


def _real_distance(x: np.ndarray, y: np.ndarray, psi: np.ndarray, ego: Track,
                   other: Track) -> np.ndarray:
    """box_overlap_distance's formula with the two vehicles' own sizes."""
    c, s = np.abs(np.cos(psi)), np.abs(np.sin(psi))
    half_x = ego.length / 2 + other.length / 2 * c + other.width / 2 * s
    half_y = ego.width / 2 + other.length / 2 * s + other.width / 2 * c
    dx, dy = np.abs(x) - half_x, np.abs(y) - half_y
    return np.hypot(np.maximum(dx, 0), np.maximum(dy, 0)) + np.minimum(np.maximum(dx, dy), 0)


def test_the_excess_bounds_the_target_difference_for_random_sizes_and_states() -> None:
    rng = np.random.default_rng(16)
    x = rng.uniform(-40, 60, 4000)
    y = rng.uniform(-8, 8, 4000)
    psi = rng.uniform(-PSI_MAX, PSI_MAX, 4000)
    tight = 0.0
    for _ in range(200):
        ego = Track(0, 0.0, 0.0, 30.0, 0.0, length=float(rng.uniform(2.5, 20.0)),
                    width=float(rng.uniform(1.2, 3.0)))
        other = Track(1, 0.0, 0.0, 30.0, 0.0, length=float(rng.uniform(2.5, 20.0)),
                      width=float(rng.uniform(1.2, 3.0)))
        excess = size_excess_m(TABLE, ego, other)
        table_l = box_overlap_distance(x, y, psi, 4.0, 2.0)
        nearer = float(np.max(table_l - _real_distance(x, y, psi, ego, other)))
        assert nearer <= excess + 1e-9, (ego, other, nearer, excess)
        if excess > 0:
            tight = max(tight, nearer / excess)
    assert tight > 0.9  # the bound is close to what random states reach (not vacuous)


def test_no_excess_for_the_tables_own_boxes_or_smaller_vehicles() -> None:
    car = Track(0, 0.0, 0.0, 30.0, 0.0)  # 4 m x 2 m
    small = Track(1, 0.0, 0.0, 30.0, 0.0, length=3.0, width=1.6)
    assert size_excess_m(TABLE, car, car) == 0.0
    assert size_excess_m(TABLE, car, small) == 0.0
    truck = Track(2, 0.0, 0.0, 30.0, 0.0, length=18.0, width=2.5)
    # aligned: the half length grows by 7 m; the half width by 0.25 m, at 27 deg by more
    assert size_excess_m(TABLE, car, truck) >= math.hypot(7.0, 0.25)
