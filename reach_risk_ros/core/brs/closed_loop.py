"""Closed-loop simulation of the relative model under the value function's optimal control.

Used to test the safety claim of the BRS: from a state with V(x, T) > 0 the ego, applying the
control that maximises grad V . f (``dynamics.optimal_inputs``) with grad V of the value at the
current time-to-go, keeps the target function l > 0 for the whole horizon, whatever the
surrounding does within its bounds. Integration: classical RK4 with a fixed step much finer than
the solver's, inputs held constant over a step (zero-order hold).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.core.brs.bounds import InputBounds
from reach_risk_ros.core.brs.dynamics import (
    box_overlap_distance,
    optimal_inputs,
    relative_dynamics,
)
from reach_risk_ros.core.brs.grid import Grid
from reach_risk_ros.core.brs.table import ValueTable

FloatArray = NDArray[np.float64]
Disturbance = Callable[[FloatArray, FloatArray, FloatArray], tuple[FloatArray, FloatArray]]


@dataclass(frozen=True)
class ValueSnapshots:
    """V at increasing times-to-go ``taus`` [s] on ``grid`` with its gradient tables."""

    grid: Grid
    taus: tuple[float, ...]
    gradient_tables: tuple[tuple[ValueTable, ...], ...]  # [snapshot][axis]

    @staticmethod
    def build(grid: Grid, taus: Sequence[float], values: Sequence[FloatArray]) -> ValueSnapshots:
        """Precompute grad V per snapshot (second-order finite differences on the grid)."""
        tables = []
        for v in values:
            grads = np.gradient(np.asarray(v, dtype=np.float64), *grid.steps, edge_order=2)
            tables.append(tuple(ValueTable(np.asarray(g), grid, {}, "<gradient>") for g in grads))
        return ValueSnapshots(grid, tuple(taus), tuple(tables))

    def gradient(self, states: FloatArray, tau: float) -> FloatArray:
        """grad V (N, 5) at ``states`` (N, 5), from the first snapshot with time-to-go >= tau."""
        index = int(np.searchsorted(np.asarray(self.taus), tau - 1e-9))
        index = min(index, len(self.taus) - 1)
        return np.stack(
            [t.interpolate(states)[0] for t in self.gradient_tables[index]], axis=1
        )


def worst_case_disturbance(bounds: InputBounds, speed_lo: float, speed_hi: float) -> Disturbance:
    """The surrounding's inputs that minimise grad V . f (from ``optimal_inputs``)."""

    def policy(
        states: FloatArray, grad: FloatArray, t: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        _, _, omega, a_sur = optimal_inputs(states, grad, bounds, speed_lo, speed_hi)
        return omega, a_sur

    return policy


def random_disturbance(
    bounds: InputBounds, rng: np.random.Generator, n: int, hold_s: float, horizon_s: float
) -> Disturbance:
    """Piecewise-constant uniform random (omega, a_sur) per trajectory, new every ``hold_s``."""
    segments = int(np.ceil(horizon_s / hold_s)) + 1
    u_omega = rng.uniform(-1.0, 1.0, size=(segments, n))
    a_sur = rng.uniform(bounds.a_sur_min, bounds.a_sur_max, size=(segments, n))

    def policy(
        states: FloatArray, grad: FloatArray, t: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        k = min(int(float(t[0]) / hold_s), segments - 1)
        return u_omega[k] * bounds.a_lat_max / states[:, 4], a_sur[k]

    return policy


def simulate(
    snapshots: ValueSnapshots,
    bounds: InputBounds,
    initial: FloatArray,
    *,
    horizon_s: float,
    dt_s: float,
    disturbance: Disturbance,
    length_m: float,
    width_m: float,
    speed_lo: float,
    speed_hi: float,
) -> FloatArray:
    """Smallest target function l along each trajectory from ``initial`` (N, 5); (N,) [m]."""
    state = np.array(initial, dtype=np.float64)
    steps = round(horizon_s / dt_s)
    smallest = box_overlap_distance(state[:, 0], state[:, 1], state[:, 2], length_m, width_m)
    for k in range(steps):
        t = k * dt_s
        grad = snapshots.gradient(state, horizon_s - t)
        beta, a_ego, _, _ = optimal_inputs(state, grad, bounds, speed_lo, speed_hi)
        omega, a_sur = disturbance(state, grad, np.full(state.shape[0], t))
        inputs = (beta, a_ego, omega, a_sur)
        k1 = relative_dynamics(state, *inputs, l_r=bounds.l_r)
        k2 = relative_dynamics(state + 0.5 * dt_s * k1, *inputs, l_r=bounds.l_r)
        k3 = relative_dynamics(state + 0.5 * dt_s * k2, *inputs, l_r=bounds.l_r)
        k4 = relative_dynamics(state + dt_s * k3, *inputs, l_r=bounds.l_r)
        state = state + dt_s / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        state[:, 3:] = np.clip(state[:, 3:], speed_lo, speed_hi)
        distance = box_overlap_distance(state[:, 0], state[:, 1], state[:, 2], length_m, width_m)
        smallest = np.minimum(smallest, distance)
    return smallest
