"""Closed-loop simulation of the relative model under the value function's optimal control.

Used to test the safety claim of the BRS: from a state with V(x, T) > margin the ego, applying
the control that maximises grad V . f (``dynamics.optimal_inputs``) with grad V of the value at
the current time-to-go, keeps the target function l > 0 for the whole horizon, whatever the
surrounding does within its bounds. Integration: classical RK4 with a fixed step much finer than
the solver's, inputs held constant over a step (zero-order hold).

``closed_loop_study`` (``reach-risk brs closed-loop``, issue 16 item 4) runs this from sampled
off-node starts of a stored table against the table's own worst-case surrounding and fixed
aggressive strategies, and reports the starts that reach the target per start value V.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.core.brs.grid import Grid
from reach_risk_ros.core.brs.table import ValueTable
from reach_risk_ros.offline.brs.bounds import InputBounds
from reach_risk_ros.offline.brs.dynamics import (
    box_overlap_distance,
    optimal_inputs,
    relative_dynamics,
    slip_angle_bound,
)

FloatArray = NDArray[np.float64]
Disturbance = Callable[[FloatArray, FloatArray, FloatArray], tuple[FloatArray, FloatArray]]


class GradientSource(Protocol):
    """grad V (N, 5) at ``states`` (N, 5) for time-to-go ``tau`` [s]."""

    def gradient(self, states: FloatArray, tau: float) -> FloatArray: ...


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


@dataclass(frozen=True)
class InterpolantSnapshots:
    """V tables at increasing times-to-go ``taus`` [s]; grad V = the gradient of the multilinear
    interpolant of the first snapshot with time-to-go >= tau (``ValueTable.gradient``: one
    gather per state, no gradient tables, so it fits the paper grid)."""

    taus: tuple[float, ...]
    tables: tuple[ValueTable, ...]

    def gradient(self, states: FloatArray, tau: float) -> FloatArray:
        """grad V (N, 5) at ``states`` (N, 5) for time-to-go ``tau`` [s]."""
        index = int(np.searchsorted(np.asarray(self.taus), tau - 1e-9))
        return self.tables[min(index, len(self.taus) - 1)].gradient(states)

    def value(self, states: FloatArray, tau: float) -> FloatArray:
        """V (N,) [m] at ``states`` (N, 5), from the same snapshot as ``gradient``."""
        index = int(np.searchsorted(np.asarray(self.taus), tau - 1e-9))
        return self.tables[min(index, len(self.taus) - 1)].interpolate(states)[0]


def _saturated(accel: FloatArray, speed: FloatArray, lo: float, hi: float) -> FloatArray:
    """``accel`` [m/s^2] with 0 where it would push ``speed`` [m/s] past ``hi`` or ``lo``."""
    held = np.where((speed >= hi) & (accel > 0), 0.0, accel)
    return np.where((speed <= lo) & (held < 0), 0.0, held)


def _rk4_step(
    state: FloatArray, inputs: tuple[Any, ...], h: float, l_r: float, *,
    ego_speed: tuple[float, float], sur_speed: tuple[float, float],
) -> FloatArray:
    """One RK4 step of ``relative_dynamics`` over ``h`` [s] with ``inputs`` (beta, a_ego,
    omega, a_sur) held, then both speeds clipped to their ranges [m/s]."""
    k1 = relative_dynamics(state, *inputs, l_r=l_r)
    k2 = relative_dynamics(state + 0.5 * h * k1, *inputs, l_r=l_r)
    k3 = relative_dynamics(state + 0.5 * h * k2, *inputs, l_r=l_r)
    k4 = relative_dynamics(state + h * k3, *inputs, l_r=l_r)
    state = state + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    state[:, 3] = np.clip(state[:, 3], *ego_speed)
    state[:, 4] = np.clip(state[:, 4], *sur_speed)
    return state


def lookahead_accel(
    source: InterpolantSnapshots, bounds: InputBounds, state: FloatArray, beta: FloatArray,
    tau: float, *, lookahead_s: float, ego_speed: tuple[float, float],
    sur_speed: tuple[float, float],
) -> FloatArray:
    """The ego's acceleration (N,) [m/s^2] from {braking, 0, full acceleration} that maximises
    the worst V after ``lookahead_s`` [s] over the surrounding's extreme inputs (yaw rate
    -max / 0 / +max, full braking / acceleration), all held, with the ego's steering ``beta``
    (one-step max-min on V at time-to-go tau - lookahead_s: no gradient, so no chattering on
    an interpolated gradient's sign)."""
    n = state.shape[0]
    ego_lo, ego_hi = ego_speed
    sur_lo, sur_hi = sur_speed
    candidates = (bounds.a_ego_min, 0.0, bounds.a_ego_max)
    omega_max = bounds.a_lat_max / state[:, 4]
    pursuer = [(k * omega_max, a) for k in (-1.0, 0.0, 1.0)
               for a in (bounds.a_sur_min, bounds.a_sur_max)]
    sub = 2
    h = lookahead_s / sub
    best = np.full(n, -np.inf)
    choice = np.zeros(n)
    for a_ego in candidates:
        worst = np.full(n, np.inf)
        for omega, a_sur in pursuer:
            x = state.copy()
            for _ in range(sub):
                a_e = _saturated(np.asarray(a_ego), x[:, 3], ego_lo, ego_hi)
                a_s = _saturated(np.asarray(a_sur), x[:, 4], sur_lo, sur_hi)
                x = _rk4_step(x, (beta, a_e, omega, a_s), h, bounds.l_r,
                              ego_speed=ego_speed, sur_speed=sur_speed)
            worst = np.minimum(worst, source.value(x, max(tau - lookahead_s, 0.0)))
        better = worst > best
        best = np.where(better, worst, best)
        choice = np.where(better, a_ego, choice)
    return choice


def worst_case_disturbance(
    bounds: InputBounds, speed_lo: float, speed_hi: float,
    sur_speed: tuple[float, float] | None = None,
) -> Disturbance:
    """The surrounding's inputs that minimise grad V . f (from ``optimal_inputs``)."""

    def policy(
        states: FloatArray, grad: FloatArray, t: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        _, _, omega, a_sur = optimal_inputs(
            states, grad, bounds, speed_lo, speed_hi, sur_speed=sur_speed
        )
        return omega, a_sur

    return policy


def random_disturbance(
    bounds: InputBounds, rng: np.random.Generator, n: int, hold_s: float, horizon_s: float,
    *, columns: NDArray[np.intp] | None = None,
) -> Disturbance:
    """Piecewise-constant uniform random (omega, a_sur) per trajectory, new every ``hold_s``.
    ``columns``: only these of the ``n`` trajectories (the same draws as for all ``n``)."""
    segments = int(np.ceil(horizon_s / hold_s)) + 1
    u_omega = rng.uniform(-1.0, 1.0, size=(segments, n))
    a_sur = rng.uniform(bounds.a_sur_min, bounds.a_sur_max, size=(segments, n))
    if columns is not None:
        u_omega, a_sur = u_omega[:, columns], a_sur[:, columns]

    def policy(
        states: FloatArray, grad: FloatArray, t: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        k = min(int(float(t[0]) / hold_s), segments - 1)
        return u_omega[k] * bounds.a_lat_max / states[:, 4], a_sur[k]

    return policy


def fixed_disturbance(bounds: InputBounds, name: str) -> Disturbance:
    """A fixed aggressive surrounding (state feedback, no use of V), by ``name``:

    * ``brake_straight``: full braking, no steering (the aligned case's pursuer);
    * ``brake_cut_in``: full braking, full yaw rate towards the ego's lane (y_rel -> 0);
    * ``close_gap_cut_in``: brakes when ahead (x_rel > 0), accelerates when behind, and
      steers towards the ego's lane;
    * ``cut_in_hold``: steers towards the ego's lane until its heading points at the lane
      (psi_rel towards -sign(y_rel) at the lateral speed bound 1.5 m/s), then holds; brakes.
    """
    a_lat = bounds.a_lat_max

    def toward(states: FloatArray) -> FloatArray:
        return -np.sign(states[:, 1]) * a_lat / states[:, 4]

    def policy(
        states: FloatArray, grad: FloatArray, t: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        n = states.shape[0]
        brake = np.full(n, bounds.a_sur_min)
        if name == "brake_straight":
            return np.zeros(n), brake
        if name == "brake_cut_in":
            return toward(states), brake
        if name == "close_gap_cut_in":
            return toward(states), np.where(states[:, 0] > 0, bounds.a_sur_min,
                                            bounds.a_sur_max)
        if name == "cut_in_hold":
            lateral = states[:, 4] * np.sin(states[:, 2])  # the surrounding's y speed [m/s]
            wanted = -np.sign(states[:, 1]) * 1.5
            omega = np.where(np.abs(lateral - wanted) > 0.05,
                             np.sign(wanted - lateral) * a_lat / states[:, 4], 0.0)
            return omega, brake
        raise ValueError(f"unknown fixed strategy {name!r} (known: {FIXED_STRATEGIES})")

    return policy


FIXED_STRATEGIES: tuple[str, ...] = (
    "brake_straight", "brake_cut_in", "close_gap_cut_in", "cut_in_hold"
)
EGO_ACCELS: tuple[str, ...] = ("value", "brake", "accelerate", "lookahead")
EGO_STEERS: tuple[str, ...] = ("value", "straight", "away")
EGO_PORTFOLIO: tuple[tuple[str, str], ...] = tuple(
    (accel, steer) for steer in EGO_STEERS for accel in EGO_ACCELS
)


def ego_steering(state: FloatArray, beta_value: FloatArray, bounds: InputBounds,
                 ego_steer: str) -> FloatArray:
    """The ego's slip angle (N,) [rad] by ``ego_steer``: V's optimal one ("value"), none
    ("straight"), or the largest one away from the surrounding's side ("away": -sign(y_rel)
    beta_max(v_ego), a swerve that is one fixed feedback, no use of V)."""
    if ego_steer == "value":
        return beta_value
    if ego_steer == "straight":
        return np.zeros_like(beta_value)
    if ego_steer == "away":
        return -np.sign(state[:, 1]) * slip_angle_bound(bounds, state[:, 3])
    raise ValueError(f"unknown ego_steer {ego_steer!r} (known: {EGO_STEERS})")


def simulate(
    snapshots: GradientSource,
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
    sur_speed: tuple[float, float] | None = None,
    ego_accel: str = "value",
    ego_steer: str = "value",
    lookahead_s: float = 0.2,
    decision_hold_s: float = 0.05,
) -> FloatArray:
    """Smallest target function l along each trajectory from ``initial`` (N, 5); (N,) [m].

    The ego's speed is saturated at ``speed_lo``..``speed_hi`` [m/s], the surrounding's at
    ``sur_speed`` (default the same; the table's compute grid, e.g. 10..46 m/s).
    ``ego_accel``: the ego's acceleration from V ("value", the optimal control), fixed
    ("brake": a_ego_min, "accelerate": a_ego_max) or "lookahead" (``lookahead_accel`` over
    ``lookahead_s`` [s], decided every ``decision_hold_s`` [s] and held; needs
    ``InterpolantSnapshots``); ``ego_steer``: its steering (``ego_steering``: V's optimal one
    by default).
    """
    if ego_accel not in EGO_ACCELS:
        raise ValueError(f"unknown ego_accel {ego_accel!r} (known: {EGO_ACCELS})")
    if ego_steer not in EGO_STEERS:
        raise ValueError(f"unknown ego_steer {ego_steer!r} (known: {EGO_STEERS})")
    if ego_accel == "lookahead" and not isinstance(snapshots, InterpolantSnapshots):
        raise ValueError("ego_accel 'lookahead' needs InterpolantSnapshots (values, not grads)")
    hold_steps = max(1, round(decision_hold_s / dt_s))
    held = np.zeros(initial.shape[0])
    sur_lo, sur_hi = sur_speed if sur_speed is not None else (speed_lo, speed_hi)
    state = np.array(initial, dtype=np.float64)
    steps = round(horizon_s / dt_s)
    smallest = box_overlap_distance(state[:, 0], state[:, 1], state[:, 2], length_m, width_m)
    for k in range(steps):
        t = k * dt_s
        grad = snapshots.gradient(state, horizon_s - t)
        beta, a_ego, _, _ = optimal_inputs(
            state, grad, bounds, speed_lo, speed_hi, sur_speed=(sur_lo, sur_hi)
        )
        beta = ego_steering(state, beta, bounds, ego_steer)
        if ego_accel == "lookahead":
            if k % hold_steps == 0:
                assert isinstance(snapshots, InterpolantSnapshots)
                held = lookahead_accel(
                    snapshots, bounds, state, beta, horizon_s - t, lookahead_s=lookahead_s,
                    ego_speed=(speed_lo, speed_hi), sur_speed=(sur_lo, sur_hi),
                )
            a_ego = _saturated(held, state[:, 3], speed_lo, speed_hi)
        elif ego_accel != "value":
            fixed = bounds.a_ego_min if ego_accel == "brake" else bounds.a_ego_max
            a_ego = np.full(state.shape[0], fixed)
            a_ego = _saturated(a_ego, state[:, 3], speed_lo, speed_hi)
        omega, a_sur = disturbance(state, grad, np.full(state.shape[0], t))
        a_sur = _saturated(a_sur, state[:, 4], sur_lo, sur_hi)
        state = _rk4_step(state, (beta, a_ego, omega, a_sur), dt_s, bounds.l_r,
                          ego_speed=(speed_lo, speed_hi), sur_speed=(sur_lo, sur_hi))
        distance = box_overlap_distance(state[:, 0], state[:, 1], state[:, 2], length_m, width_m)
        smallest = np.minimum(smallest, distance)
    return smallest


def sample_starts(
    table: ValueTable, count: int, rng: np.random.Generator, v_min: float, v_max: float,
    *, psi_on_nodes: bool = False,
) -> tuple[FloatArray, FloatArray]:
    """``count`` uniform random states of the table's domain with v_min < V <= v_max [m], V the
    gate's value (``ValueTable.gate_values``: the table's ``lookup_mode``)
    (rejection sampling; continuous coordinates, so off-node): (states (count, 5), V (count,)).
    ``psi_on_nodes``: psi_rel of each candidate is moved to its nearest grid node (the other four
    coordinates stay off-node), which separates the lookup error between psi nodes."""
    grid = table.grid
    lo, hi = np.asarray(grid.lo), np.asarray(grid.hi)
    kept: list[FloatArray] = []
    values: list[FloatArray] = []
    have = 0
    while have < count:
        candidate = rng.uniform(lo, hi, size=(200_000, 5))
        if psi_on_nodes:
            step = grid.step(2)
            candidate[:, 2] = grid.lo[2] + np.round((candidate[:, 2] - grid.lo[2]) / step) * step
        value, _ = table.gate_values(candidate)
        keep = (value > v_min) & (value <= v_max)
        kept.append(candidate[keep])
        values.append(value[keep])
        have += int(keep.sum())
    return np.concatenate(kept)[:count], np.concatenate(values)[:count]


def hits_by_margin(
    start_values: FloatArray, smallest: FloatArray, margins: Sequence[float]
) -> dict[str, Any]:
    """Per margin m [m]: starts with V > m and how many of them reach the target (l <= 0)."""
    hit = smallest <= 0.0
    rows = {}
    for m in margins:
        above = start_values > m
        rows[f"{m:g}"] = {"starts": int(above.sum()), "hits": int((above & hit).sum())}
    return rows


def face_distances(grid: Grid, state: Sequence[float]) -> dict[str, float]:
    """Distance [m] of ``state`` to the stored domain's x and y faces (x_lo, x_hi, y_lo, y_hi)."""
    return {
        "x_lo": float(state[0] - grid.lo[0]), "x_hi": float(grid.hi[0] - state[0]),
        "y_lo": float(state[1] - grid.lo[1]), "y_hi": float(grid.hi[1] - state[1]),
    }


def classify_hits(
    grid: Grid, hits: Sequence[tuple[float, str, list[float]]], above_m: float, face_m: float
) -> dict[str, Any]:
    """The distinct hit starts with V > ``above_m`` [m], each with its strategies and face
    distances, and their count per nearest x/y face within ``face_m`` [m] ("interior": none)."""
    starts: dict[tuple[float, ...], dict[str, Any]] = {}
    for value, name, state in hits:
        if value <= above_m:
            continue
        row = starts.setdefault(tuple(state), {
            "start_value_m": value, "state": state, "psi_deg": float(np.degrees(state[2])),
            "faces_m": face_distances(grid, state), "strategies": [],
        })
        row["strategies"].append(name)
    rows = sorted(starts.values(), key=lambda r: -r["start_value_m"])
    by_face: dict[str, int] = {"x_lo": 0, "x_hi": 0, "y_lo": 0, "y_hi": 0, "interior": 0}
    for row in rows:
        face, distance = min(row["faces_m"].items(), key=lambda kv: kv[1])
        row["nearest_face"] = face if distance <= face_m else "interior"
        by_face[row["nearest_face"]] += 1
    return {"above_m": above_m, "face_m": face_m, "starts": len(rows), "by_face": by_face,
            "hits": rows}


def closed_loop_study(
    table: ValueTable,
    snapshots: GradientSource,
    bounds: InputBounds,
    *,
    horizon_s: float,
    sur_speed: tuple[float, float],
    starts: int = 10_000,
    seed: int = 0,
    band_m: tuple[float, float] = (0.0, 3.0),
    dt_s: float = 0.005,
    strategies: Sequence[str] = ("worst_case", *FIXED_STRATEGIES, "random"),
    margins: Sequence[float] = (0.0, 0.25, 0.5, 0.75, 1.0, 1.5, 2.5),
    length_m: float = 4.0,
    width_m: float = 2.0,
    psi_on_nodes: bool = False,
    list_hits_above_m: float | None = None,
    face_m: float = 2.0,
    ego_accel: str = "value",
    ego_steer: str = "value",
    lookahead_s: float = 0.2,
    ego_portfolio: Sequence[tuple[str, str]] = (),
) -> dict[str, Any]:
    """Closed loop from ``starts`` sampled states with V in ``band_m`` (fixed ``seed``) against
    each strategy (the same starts for every one). Returns per strategy and in total the hits
    (min l <= 0 within ``horizon_s``) by margin, the smallest margin with no hit (the largest
    start V of a hit; 0 if none), and the worst hits' start states. ``psi_on_nodes``: starts
    with psi_rel on a grid node (``sample_starts``). ``list_hits_above_m``: also every distinct
    hit start with V above it [m] and where it lies (``classify_hits``, faces within
    ``face_m`` [m]). ``ego_accel``, ``ego_steer``, ``lookahead_s``: the ego's policy
    (``simulate``). ``ego_portfolio``: (accel, steer) policies tried on the starts that this
    ego loses (``_portfolio``)."""
    rng = np.random.default_rng(seed)
    started = time.perf_counter()
    initial, start_values = sample_starts(table, starts, rng, *band_m, psi_on_nodes=psi_on_nodes)
    grid = table.grid
    ego_lo, ego_hi = grid.lo[3], grid.hi[3]
    result: dict[str, Any] = {
        "starts": int(starts), "seed": int(seed), "band_m": list(band_m), "dt_s": dt_s,
        "horizon_s": horizon_s, "sur_speed_mps": list(sur_speed), "psi_on_nodes": psi_on_nodes,
        "ego_speed_mps": [ego_lo, ego_hi], "ego_accel": ego_accel, "ego_steer": ego_steer,
        "strategies": {},
        "lookahead_s": lookahead_s if ego_accel == "lookahead" else None,
        "lookup": table.lookup_mode,
    }
    all_hits: list[tuple[float, str, list[float]]] = []
    min_l_all = np.full(starts, np.inf)

    def policy_for(name: str, columns: NDArray[np.intp] | None = None) -> Disturbance:
        if name == "worst_case":
            return worst_case_disturbance(bounds, ego_lo, ego_hi, sur_speed=sur_speed)
        if name == "random":
            return random_disturbance(bounds, np.random.default_rng(seed + 1), starts, 0.2,
                                      horizon_s, columns=columns)
        return fixed_disturbance(bounds, name)

    def run(name: str, rows: NDArray[np.intp] | None, accel: str, steer: str) -> FloatArray:
        states = initial if rows is None else initial[rows]
        return simulate(
            snapshots, bounds, states, horizon_s=horizon_s, dt_s=dt_s,
            disturbance=policy_for(name, rows), length_m=length_m, width_m=width_m,
            speed_lo=ego_lo, speed_hi=ego_hi, sur_speed=sur_speed, ego_accel=accel,
            ego_steer=steer, lookahead_s=lookahead_s,
        )

    for name in strategies:
        t0 = time.perf_counter()
        smallest = run(name, None, ego_accel, ego_steer)
        min_l_all = np.minimum(min_l_all, smallest)
        hit = smallest <= 0.0
        for i in np.flatnonzero(hit):
            all_hits.append((float(start_values[i]), name, [float(v) for v in initial[i]]))
        result["strategies"][name] = {
            "by_margin": hits_by_margin(start_values, smallest, margins),
            "margin_with_no_hit_m": float(start_values[hit].max()) if hit.any() else 0.0,
            "smallest_min_l_m": float(smallest.min()),
            "seconds": time.perf_counter() - t0,
        }
    any_hit = min_l_all <= 0.0
    result["all_strategies"] = {
        "by_margin": hits_by_margin(start_values, min_l_all, margins),
        "margin_with_no_hit_m": float(start_values[any_hit].max()) if any_hit.any() else 0.0,
    }
    if ego_portfolio:
        result["portfolio"] = _portfolio(
            np.flatnonzero(any_hit), start_values, initial, policies=ego_portfolio,
            strategies=strategies, run=run, margins=margins, primary=(ego_accel, ego_steer),
        )
    all_hits.sort(reverse=True)
    if list_hits_above_m is not None:
        result["hits_above"] = classify_hits(grid, all_hits, list_hits_above_m, face_m)
    result["worst_hits"] = [
        {"start_value_m": v, "strategy": s, "state": st} for v, s, st in all_hits[:10]
    ]
    result["seconds"] = time.perf_counter() - started
    return result


def _portfolio(
    lost: NDArray[np.intp], start_values: FloatArray, initial: FloatArray,
    *, policies: Sequence[tuple[str, str]], strategies: Sequence[str],
    run: Callable[[str, NDArray[np.intp], str, str], FloatArray], margins: Sequence[float],
    primary: tuple[str, str],
) -> dict[str, Any]:
    """The starts ``lost`` by the primary ego policy, tried with each (accel, steer) policy in
    turn against every strategy. A start is saved when one policy keeps l > 0 against all
    strategies (one policy per start, fixed before the surrounding is known: the claim
    "V > margin: an ego strategy exists" tested over this finite set). Returns the starts
    still lost by margin, the smallest margin with none lost, and which policy saved how many
    (the first one in ``policies`` that did)."""
    started = time.perf_counter()
    remaining = np.asarray(lost, dtype=np.intp)
    saved: dict[str, int] = {}
    for accel, steer in policies:
        if (accel, steer) == primary or remaining.size == 0:
            continue
        worst = np.full(remaining.size, np.inf)
        for name in strategies:
            worst = np.minimum(worst, run(name, remaining, accel, steer))
        ok = worst > 0.0
        saved[f"{accel}/{steer}"] = int(ok.sum())
        remaining = remaining[~ok]
    still = np.full(start_values.shape[0], np.inf)
    still[remaining] = 0.0
    order = remaining[np.argsort(-start_values[remaining])]
    return {
        "policies": [f"{a}/{s}" for a, s in policies], "primary": "/".join(primary),
        "lost_by_primary": int(np.asarray(lost).size), "saved_by": saved,
        "by_margin": hits_by_margin(start_values, still, margins),
        "margin_with_no_hit_m": float(start_values[remaining].max()) if remaining.size else 0.0,
        "worst_lost": [{"start_value_m": float(start_values[i]),
                        "state": [float(v) for v in initial[i]]} for i in order[:10]],
        "seconds": time.perf_counter() - started,
    }
