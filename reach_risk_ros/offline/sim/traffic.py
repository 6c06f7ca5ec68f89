"""Seeded naturalistic highway traffic in the highD format.

A straight highway section (:class:`~reach_risk_ros.offline.sim.road.RoadLayout`, 3 lanes per
direction, both directions) with cars and trucks. Every vehicle follows the IDM
(:mod:`.idm`, vectorised, per-vehicle parameters) and decides lane changes with MOBIL
(Kesting, Treiber, Helbing 2007: incentive a~_i - a_i + p (a~_n - a_n + a~_o - a_o) > Delta_a_th
+- a_bias with a keep-right bias, safety a~_n >= -b_safe); the lateral motion of a lane change is
the quintic polynomial of :mod:`.lateral` over a random duration; between lane changes vehicles
wander slowly inside their lane (a sinusoid of a few cm). Trucks never use the leftmost lane.

Off-centre lane keepers (``offcentre_share`` > 0, default 0: off, and then nothing below is
drawn, so a seed's recording is byte for byte the one without the option): that share of the
vehicles drives with a persistent lateral offset o from its lane centre, |o| drawn uniformly
from ``offcentre_m``, side at random, plus an optional slow drift d sin(2 pi t / P + phi)
(``offcentre_drift_m``, ``offcentre_drift_period_s``) and the usual wander around it; the sum
never exceeds ``offcentre_m[1]``, which must stay inside the half lane width, so the box
centre never crosses a marking. Such a vehicle never changes lanes (MOBIL skips it): it is
the "hugs a marking but keeps its lane" case a noisy-track predictor must not read as a lane
change. The offsets come from a second generator seeded with (seed, 1), drawn per vehicle at
its spawn; MOBIL skipping the keepers changes the rest of the traffic, deterministically.

From the start of a lane change a vehicle occupies its target lane for car following, and also
its origin lane until its centre crosses the lane marking (half-way); while in both, followers
in both lanes see it and it follows the closer of its two leaders. This keeps the simulation
collision-free without harsh braking at the end of a change. Vehicles enter at the section's
upstream end as Poisson arrivals per lane (queued until the entry gap is safe) and leave at the
downstream end; the section is filled by a warm-up run before recording starts. Integration
at the frame rate (25 Hz): x += v dt + a dt^2/2, v += a dt (clamped at 0).

Everything is drawn from one ``numpy.random.Generator(PCG64(seed))`` in a fixed order, so a
seed gives the same recording byte for byte. Optional measurement noise adds N(0, sigma^2)
to the written box positions only; laneId, neighbours and headways are derived from the true
positions first, so noise does not create spurious lane-change labels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.offline.highd.noise import HIGHD_POSITION_SIGMA_M, add_position_noise
from reach_risk_ros.offline.highd.reader import Recording
from reach_risk_ros.offline.sim.errors import SimulationError
from reach_risk_ros.offline.sim.idm import idm_accel
from reach_risk_ros.offline.sim.lateral import quintic_lane_change
from reach_risk_ros.offline.sim.recording import SimTrack, build_recording
from reach_risk_ros.offline.sim.road import RoadLayout


@dataclass(frozen=True)
class TrafficConfig:
    """Traffic settings (SI units; flows in vehicles per hour and lane)."""

    duration_s: float = 60.0
    seed: int = 0
    recording_id: int = 1
    frame_rate_hz: float = 25.0
    section_length_m: float = 420.0
    flow_per_lane_vph: float = 1100.0
    truck_share: float = 0.15
    warmup_s: float | None = None  # None: long enough for a car to cross the section
    speed_limit_mps: float = -1.0
    car_desired_speed_mps: tuple[float, float, float, float] = (34.0, 5.0, 24.0, 46.0)
    truck_desired_speed_mps: tuple[float, float, float, float] = (24.5, 1.0, 22.0, 27.0)
    car_length_m: tuple[float, float] = (3.9, 5.1)
    car_width_m: tuple[float, float] = (1.7, 2.05)
    truck_length_m: tuple[float, float] = (9.0, 18.5)
    truck_width_m: tuple[float, float] = (2.4, 2.6)
    car_time_headway_s: tuple[float, float] = (0.7, 1.6)
    truck_time_headway_s: tuple[float, float] = (1.2, 2.0)
    min_gap_m: tuple[float, float] = (1.5, 3.0)
    car_max_accel_mps2: tuple[float, float] = (0.9, 1.6)
    truck_max_accel_mps2: tuple[float, float] = (0.4, 0.7)
    comfort_decel_mps2: tuple[float, float] = (1.5, 2.5)
    min_accel_mps2: float = -8.0
    politeness: tuple[float, float] = (0.0, 0.4)
    lane_change_threshold_mps2: float = 0.1
    keep_right_bias_mps2: float = 0.2
    safe_decel_mps2: float = 3.0
    lane_change_duration_s: tuple[float, float] = (5.0, 8.0)
    lane_change_cooldown_s: float = 4.0
    decision_interval_s: float = 0.4
    lateral_wander_m: tuple[float, float] = (0.0, 0.12)
    lateral_wander_period_s: tuple[float, float] = (8.0, 25.0)
    offcentre_share: float = 0.0
    offcentre_m: tuple[float, float] = (0.3, 1.75)
    offcentre_drift_m: tuple[float, float] = (0.0, 0.3)
    offcentre_drift_period_s: tuple[float, float] = (30.0, 90.0)
    measurement_noise: bool = False
    position_noise_m: float = HIGHD_POSITION_SIGMA_M
    layout: RoadLayout | None = None
    max_vehicles: int = 100_000

    def road(self) -> RoadLayout:
        """The layout, with the section length applied."""
        base = self.layout or RoadLayout()
        return RoadLayout(
            upper_lane_markings=base.upper_lane_markings,
            lower_lane_markings=base.lower_lane_markings,
            section_start_m=0.0,
            section_end_m=self.section_length_m,
        )

    def __post_init__(self) -> None:
        if self.duration_s <= 0 or self.section_length_m <= 50 or self.frame_rate_hz <= 0:
            raise SimulationError("duration, frame rate must be > 0 and the section > 50 m")
        if not 0 <= self.truck_share <= 1 or self.flow_per_lane_vph <= 0:
            raise SimulationError("truck_share must be in [0, 1] and the flow > 0")
        if not 0 <= self.offcentre_share <= 1:
            raise SimulationError("offcentre_share must be in [0, 1]")
        lo, hi = self.offcentre_m
        half = min(w for d in (1, 2) for w in _lane_widths(self.road(), d)) / 2
        if self.offcentre_share > 0 and not 0 <= lo <= hi < half:
            raise SimulationError(f"offcentre_m must satisfy 0 <= lo <= hi < {half:.3f} m "
                                  "(half the narrowest lane width)")


def _lane_widths(layout: RoadLayout, direction: int) -> list[float]:
    return [layout.lane_width_m(direction, k) for k in range(layout.lanes_per_direction)]


@dataclass(frozen=True, eq=False)
class TrafficResult:
    """The recording plus counts: lane changes = laneId changes in the recording."""

    config: TrafficConfig
    recording: Recording
    lane_changes: int
    collisions: int
    lane_change_decisions: int
    #: off-centre lane keepers: track id -> mean lateral offset from the lane centre [m]
    offcentre_tracks: dict[int, float] = field(default_factory=dict)


@dataclass
class _Fleet:
    """Growing per-vehicle state (struct of arrays)."""

    capacity: int
    direction: NDArray[np.int64] = field(init=False)

    def __post_init__(self) -> None:
        c = self.capacity
        self.direction = np.zeros(c, np.int64)
        self.truck = np.zeros(c, bool)
        self.length = np.zeros(c)
        self.width = np.zeros(c)
        self.v0 = np.ones(c)
        self.T = np.ones(c)
        self.s0 = np.ones(c)
        self.a_max = np.ones(c)
        self.b = np.ones(c)
        self.p = np.zeros(c)
        self.x = np.zeros(c)
        self.v = np.zeros(c)
        self.a = np.zeros(c)
        self.lane = np.zeros(c, np.int64)  # logical (target) lane index, 0 = rightmost
        self.origin = np.zeros(c, np.int64)  # origin lane while changing
        self.lc_start = np.full(c, -np.inf)
        self.lc_duration = np.ones(c)
        self.lc_end = np.full(c, -np.inf)
        self.wander_amp = np.zeros(c)
        self.wander_period = np.ones(c)
        self.wander_phase = np.zeros(c)
        self.keeper = np.zeros(c, bool)  # off-centre lane keeper: never changes lanes
        self.offset = np.zeros(c)  # its mean lateral offset from the lane centre [m]
        self.drift_amp = np.zeros(c)
        self.drift_period = np.ones(c)
        self.drift_phase = np.zeros(c)
        self.active = np.zeros(c, bool)
        self.first_frame = np.full(c, -1, np.int64)


class _TrafficSim:
    def __init__(self, config: TrafficConfig) -> None:
        self.c = config
        self.layout = config.road()
        self.rng = np.random.Generator(np.random.PCG64(config.seed))
        # off-centre keepers: own stream, so the option draws nothing from self.rng
        self.offset_rng = np.random.Generator(np.random.PCG64([config.seed, 1]))
        self.dt = 1.0 / config.frame_rate_hz
        self.n_lanes = self.layout.lanes_per_direction
        self.fleet = _Fleet(4096)
        self.count = 0
        self.queue = {(d, k): 0 for d in (1, 2) for k in range(self.n_lanes)}
        self.lane_change_decisions = 0
        self.collisions = 0
        self.offcentre_tracks: dict[int, float] = {}  # track id -> offset [m], by _tracks

    # ------------------------------------------------------------------ vehicle creation
    def _grow(self) -> None:
        old = self.fleet
        new = _Fleet(old.capacity * 2)
        for name, value in vars(old).items():
            if isinstance(value, np.ndarray):
                getattr(new, name)[: old.capacity] = value
        self.fleet = new

    def _truncnorm(self, spec: tuple[float, float, float, float]) -> float:
        mean, sd, lo, hi = spec
        return float(np.clip(self.rng.normal(mean, sd), lo, hi))

    def _spawn(self, direction: int, lane: int, x: float, v_cap: float | None, t: float) -> None:
        if self.count >= self.c.max_vehicles:
            raise SimulationError(f"more than {self.c.max_vehicles} vehicles")
        if self.count == self.fleet.capacity:
            self._grow()
        f, c, i = self.fleet, self.c, self.count
        rng = self.rng
        truck = bool(rng.uniform() < c.truck_share) and lane < self.n_lanes - 1
        f.direction[i] = direction
        f.truck[i] = truck
        f.length[i] = rng.uniform(*(c.truck_length_m if truck else c.car_length_m))
        f.width[i] = rng.uniform(*(c.truck_width_m if truck else c.car_width_m))
        f.v0[i] = self._truncnorm(c.truck_desired_speed_mps if truck else c.car_desired_speed_mps)
        f.T[i] = rng.uniform(*(c.truck_time_headway_s if truck else c.car_time_headway_s))
        f.s0[i] = rng.uniform(*c.min_gap_m)
        f.a_max[i] = rng.uniform(*(c.truck_max_accel_mps2 if truck else c.car_max_accel_mps2))
        f.b[i] = rng.uniform(*c.comfort_decel_mps2)
        f.p[i] = rng.uniform(*c.politeness)
        f.wander_amp[i] = rng.uniform(*c.lateral_wander_m)
        f.wander_period[i] = rng.uniform(*c.lateral_wander_period_s)
        f.wander_phase[i] = rng.uniform(0, 2 * math.pi)
        f.x[i] = x
        f.v[i] = f.v0[i] if v_cap is None else min(f.v0[i], v_cap)
        f.a[i] = 0.0
        f.lane[i] = lane
        f.origin[i] = lane
        f.lc_start[i] = -np.inf
        f.lc_end[i] = t - c.lane_change_cooldown_s * rng.uniform()
        f.active[i] = True
        f.first_frame[i] = -1
        f.keeper[i] = False
        f.offset[i] = f.drift_amp[i] = 0.0
        if c.offcentre_share > 0:
            self._draw_offset(i)
        self.count += 1

    def _draw_offset(self, i: int) -> None:
        """Off-centre keeper or not; offset o, drift d [m]: |o| + d + wander <= offcentre_m[1]."""
        f, c, rng = self.fleet, self.c, self.offset_rng
        draws = rng.uniform(size=6)  # always six, so vehicle i's draws do not depend on others
        if draws[0] >= c.offcentre_share:
            return
        lo, hi = c.offcentre_m
        room = max(hi - f.wander_amp[i], 0.0)
        drift = min(c.offcentre_drift_m[0] + draws[3] * (c.offcentre_drift_m[1]
                                                        - c.offcentre_drift_m[0]), room)
        size = min(lo + draws[1] * (hi - lo), room - drift)
        f.keeper[i] = True
        f.offset[i] = size if draws[2] < 0.5 else -size
        f.drift_amp[i] = drift
        p_lo, p_hi = c.offcentre_drift_period_s
        f.drift_period[i] = p_lo + draws[4] * (p_hi - p_lo)
        f.drift_phase[i] = 2 * math.pi * draws[5]

    # ------------------------------------------------------------------ neighbours
    def _changing(self, t: float) -> NDArray[np.bool_]:
        f = self.fleet
        n = self.count
        return (t < f.lc_start[:n] + f.lc_duration[:n]) & f.active[:n]

    def _lane_orders(self, t: float) -> dict[tuple[int, int], NDArray[np.int64]]:
        """Vehicle indices occupying each (direction, lane), sorted by x."""
        f, n = self.fleet, self.count
        f_ = self.fleet
        # a lane changer still occupies its origin lane until its centre crosses the marking
        changing = (t < f_.lc_start[:n] + 0.5 * f_.lc_duration[:n]) & f_.active[:n]
        out = {}
        for d in (1, 2):
            in_dir = f.active[:n] & (f.direction[:n] == d)
            for k in range(self.n_lanes):
                members = np.flatnonzero(
                    in_dir & ((f.lane[:n] == k) | (changing & (f.origin[:n] == k)))
                )
                out[(d, k)] = members[np.argsort(f.x[members], kind="stable")]
        return out

    def _leaders(
        self, orders: dict[tuple[int, int], NDArray[np.int64]]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """Per vehicle: gap [m] and closing speed to its nearest leader over its lanes."""
        f, n = self.fleet, self.count
        gap = np.full(n, np.inf)
        closing = np.zeros(n)
        for members in orders.values():
            if members.shape[0] < 2:
                continue
            me, lead = members[:-1], members[1:]
            g = (f.x[lead] - f.length[lead] / 2) - (f.x[me] + f.length[me] / 2)
            better = g < gap[me]
            gap[me[better]] = g[better]
            closing[me[better]] = f.v[me[better]] - f.v[lead[better]]
        return gap, closing, np.isfinite(gap)

    def _accel(
        self,
        idx: NDArray[np.int64] | int,
        gap: NDArray[np.float64] | float,
        closing: NDArray[np.float64] | float,
        has: NDArray[np.bool_] | bool,
    ) -> NDArray[np.float64]:
        f = self.fleet
        return idm_accel(
            f.v[idx], np.where(has, gap, 1e9), closing, has,
            desired_speed_mps=f.v0[idx], time_headway_s=f.T[idx], min_gap_m=f.s0[idx],
            max_accel_mps2=f.a_max[idx], comfort_decel_mps2=f.b[idx],
            min_accel_mps2=self.c.min_accel_mps2,
        )  # fmt: skip

    # ------------------------------------------------------------------ MOBIL
    def _neighbours_in(self, order: NDArray[np.int64], x: float, exclude: int) -> tuple[int, int]:
        """(leader, follower) indices around position x in a lane order (-1 when none)."""
        f = self.fleet
        xs = f.x[order]
        j = int(np.searchsorted(xs, x))
        lead = -1
        for m in order[j:]:
            if m != exclude:
                lead = int(m)
                break
        follow = -1
        for m in order[:j][::-1]:
            if m != exclude:
                follow = int(m)
                break
        return lead, follow

    def _pair_accel(self, me: int, leader: int) -> float:
        f = self.fleet
        if leader < 0:
            return float(self._accel(me, np.inf, 0.0, False))
        gap = (f.x[leader] - f.length[leader] / 2) - (f.x[me] + f.length[me] / 2)
        return float(self._accel(me, gap, f.v[me] - f.v[leader], True))

    def _gap(self, back: int, front: int) -> float:
        f = self.fleet
        return float((f.x[front] - f.length[front] / 2) - (f.x[back] + f.length[back] / 2))

    def _decide(self, t: float, orders: dict[tuple[int, int], NDArray[np.int64]]) -> None:
        f, c, n = self.fleet, self.c, self.count
        step = round(t * c.frame_rate_hz)
        interval = max(1, round(c.decision_interval_s * c.frame_rate_hz))
        changing = self._changing(t)
        candidates = np.flatnonzero(
            f.active[:n]
            & ~changing
            & ~f.keeper[:n]
            & (t >= f.lc_end[:n] + c.lane_change_cooldown_s)
            & ((np.arange(n) + step) % interval == 0)
        )
        for i in candidates.tolist():
            d, k = int(f.direction[i]), int(f.lane[i])
            own = orders[(d, k)]
            old_lead, old_follow = self._neighbours_in(own, float(f.x[i]), i)
            a_i = self._pair_accel(i, old_lead)
            a_old_follow = self._pair_accel(old_follow, i) if old_follow >= 0 else 0.0
            a_old_follow_new = self._pair_accel(old_follow, old_lead) if old_follow >= 0 else 0.0
            best, best_gain = -1, -np.inf
            for target in (k - 1, k + 1):
                if not 0 <= target < self.n_lanes:
                    continue
                if f.truck[i] and target == self.n_lanes - 1:
                    continue
                lead, follow = self._neighbours_in(orders[(d, target)], float(f.x[i]), i)
                if lead >= 0 and self._gap(i, lead) < f.s0[i]:
                    continue
                if follow >= 0 and self._gap(follow, i) < f.s0[follow]:
                    continue
                a_new_follow = self._pair_accel(follow, i) if follow >= 0 else 0.0
                if follow >= 0 and a_new_follow < -c.safe_decel_mps2:
                    continue
                a_new_follow_old = self._pair_accel(follow, lead) if follow >= 0 else 0.0
                a_i_new = self._pair_accel(i, lead)
                gain = (a_i_new - a_i) + f.p[i] * (
                    (a_new_follow - a_new_follow_old) + (a_old_follow_new - a_old_follow)
                )
                bias = c.keep_right_bias_mps2 if target > k else -c.keep_right_bias_mps2
                if gain - bias > c.lane_change_threshold_mps2 and gain - bias > best_gain:
                    best, best_gain = target, gain - bias
            if best >= 0:
                f.origin[i] = k
                f.lane[i] = best
                f.lc_start[i] = t
                f.lc_duration[i] = self.rng.uniform(*c.lane_change_duration_s)
                f.lc_end[i] = t + f.lc_duration[i]
                self.lane_change_decisions += 1
                # the next decision must see this vehicle in its target lane already
                orders.update(self._lane_orders(t))

    # ------------------------------------------------------------------ lateral
    def _lateral(
        self, idx: NDArray[np.int64], t: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        f, lay = self.fleet, self.layout
        centres = {
            d: np.array([lay.lane_centre_road_y(d, k) for k in range(self.n_lanes)])
            for d in (1, 2)
        }
        d = f.direction[idx]
        y_origin = np.where(d == 1, centres[1][f.origin[idx]], centres[2][f.origin[idx]])
        y_target = np.where(d == 1, centres[1][f.lane[idx]], centres[2][f.lane[idx]])
        y, vy, ay = quintic_lane_change(
            np.full(idx.shape[0], t), f.lc_start[idx], f.lc_duration[idx], y_target - y_origin
        )
        y = y + y_origin
        omega = 2 * math.pi / f.wander_period[idx]
        phase = omega * t + f.wander_phase[idx]
        amp = f.wander_amp[idx]
        y = y + amp * np.sin(phase)
        vy = vy + amp * omega * np.cos(phase)
        ay = ay - amp * omega**2 * np.sin(phase)
        if self.c.offcentre_share > 0:  # keepers: offset + slow drift (0 for the others)
            omega = 2 * math.pi / f.drift_period[idx]
            phase = omega * t + f.drift_phase[idx]
            amp = f.drift_amp[idx]
            y = y + f.offset[idx] + amp * np.sin(phase)
            vy = vy + amp * omega * np.cos(phase)
            ay = ay - amp * omega**2 * np.sin(phase)
        return y, vy, ay

    # ------------------------------------------------------------------ main loop
    def _arrivals(self, t: float, orders: dict[tuple[int, int], NDArray[np.int64]]) -> None:
        c, f = self.c, self.fleet
        rate = c.flow_per_lane_vph / 3600.0 * self.dt
        for d in (1, 2):
            start, _ = self.layout.section_road_x(d)
            for k in range(self.n_lanes):
                self.queue[(d, k)] += int(self.rng.poisson(rate))
                if self.queue[(d, k)] == 0:
                    continue
                order = orders[(d, k)]
                entry_x = start - 10.0
                if order.shape[0]:
                    last = int(order[0])
                    gap = (f.x[last] - f.length[last] / 2) - (entry_x + 10.0)
                    v_last = float(f.v[last])
                    safe_gap = 3.0 + 1.2 * v_last
                    if gap < safe_gap:
                        continue
                    v_cap = min(v_last + 0.05 * (gap - safe_gap), 45.0)
                else:
                    v_cap = None
                self._spawn(d, k, entry_x, v_cap, t)
                self.queue[(d, k)] -= 1

    def run(self, progress: bool) -> tuple[list[SimTrack], int]:
        from tqdm import tqdm

        c = self.c
        warmup = c.warmup_s if c.warmup_s is not None else c.section_length_m / 22.0 + 5.0
        warm_steps = round(warmup * c.frame_rate_hz)
        rec_steps = round(c.duration_s * c.frame_rate_hz)
        chunks: list[tuple[NDArray[np.int64], int, NDArray[np.float64]]] = []
        for step in tqdm(
            range(-warm_steps, rec_steps),
            desc="traffic",
            unit="frame",
            disable=not progress,
            mininterval=0.5,
        ):
            t = step * self.dt
            orders = self._lane_orders(t)
            self._arrivals(t, orders)
            orders = self._lane_orders(t)
            self._decide(t, orders)
            orders = self._lane_orders(t)
            gap, closing, has = self._leaders(orders)
            f, n = self.fleet, self.count
            idx = np.flatnonzero(f.active[:n])
            acc = self._accel(idx, gap[idx], closing[idx], has[idx])
            f.a[idx] = acc
            self.collisions += int(np.count_nonzero(has[idx] & (gap[idx] < 0)))
            if step >= 0:
                frame = step + 1
                inside = np.zeros(n, bool)
                for d in (1, 2):
                    lo, hi = self.layout.section_road_x(d)
                    inside |= (f.direction[:n] == d) & (f.x[:n] >= lo) & (f.x[:n] <= hi)
                rec = np.flatnonzero(inside & f.active[:n])
                if rec.size:
                    y, vy, ay = self._lateral(rec, t)
                    chunks.append(
                        (
                            rec,
                            frame,
                            np.stack([f.x[rec], y, f.v[rec], vy, f.a[rec], ay], axis=1),
                        )
                    )
            # integrate
            v_next = f.v[idx] + acc * self.dt
            stop = v_next < 0
            dx = np.where(
                stop,
                f.v[idx] ** 2 / np.maximum(-2 * acc, 1e-9),
                f.v[idx] * self.dt + 0.5 * acc * self.dt**2,
            )
            f.x[idx] += dx
            f.v[idx] = np.maximum(v_next, 0.0)
            for d in (1, 2):
                _, hi = self.layout.section_road_x(d)
                gone = f.active[:n] & (f.direction[:n] == d) & (f.x[:n] > hi + 20.0)
                f.active[:n][gone] = False
        return self._tracks(chunks), self.collisions

    def _tracks(
        self, chunks: list[tuple[NDArray[np.int64], int, NDArray[np.float64]]]
    ) -> list[SimTrack]:
        if not chunks:
            return []
        veh = np.concatenate([ch[0] for ch in chunks])
        frames = np.concatenate([np.full(ch[0].shape[0], ch[1], np.int64) for ch in chunks])
        data = np.concatenate([ch[2] for ch in chunks])
        order = np.lexsort((frames, veh))
        veh, frames, data = veh[order], frames[order], data[order]
        starts = np.flatnonzero(np.r_[True, veh[1:] != veh[:-1]])
        ends = np.r_[starts[1:], veh.shape[0]]
        f = self.fleet
        tracks = []
        for new_id, (s, e) in enumerate(zip(starts, ends, strict=True), start=1):
            i = int(veh[s])
            fr = frames[s:e]
            if np.any(np.diff(fr) != 1):  # left and re-entered: impossible on a straight road
                raise SimulationError(f"vehicle {i} has a gap in its frames")
            block = data[s:e]
            if f.keeper[i]:
                self.offcentre_tracks[new_id] = float(f.offset[i])
            x, y = block[:, 0].copy(), block[:, 1].copy()
            tracks.append(
                SimTrack(
                    track_id=new_id,
                    driving_direction=int(f.direction[i]),
                    vehicle_class="Truck" if f.truck[i] else "Car",
                    length=round(float(f.length[i]), 2),
                    width=round(float(f.width[i]), 2),
                    first_frame=int(fr[0]),
                    x=x,
                    y=y,
                    vx=block[:, 2].copy(),
                    vy=block[:, 3].copy(),
                    ax=block[:, 4].copy(),
                    ay=block[:, 5].copy(),
                )
            )
        return tracks


def simulate_traffic(config: TrafficConfig, progress: bool = False) -> TrafficResult:
    """Run the traffic simulation and build its highD recording."""
    sim = _TrafficSim(config)
    tracks, collisions = sim.run(progress)
    if not tracks:
        raise SimulationError("no vehicle was recorded; increase the duration or the flow")
    recording = build_recording(
        config.recording_id, sim.layout, tracks, config.frame_rate_hz, config.speed_limit_mps
    )
    if config.measurement_noise:  # after laneId and neighbours were derived from the truth
        recording = add_position_noise(recording, config.position_noise_m, sim.rng)
    lane_changes = int(sum(float(m["numLaneChanges"]) for m in recording.tracks_meta.values()))
    return TrafficResult(
        config=config,
        recording=recording,
        lane_changes=lane_changes,
        collisions=collisions,
        lane_change_decisions=sim.lane_change_decisions,
        offcentre_tracks=dict(sim.offcentre_tracks),
    )


def plot_kinematics(recording: Recording, path: Path) -> None:
    """PNG of speed, acceleration, lateral speed/acceleration, headway and lane-change counts."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from reach_risk_ros.offline.highd.road_frame import road_frame_tracks

    tracks = road_frame_tracks(recording)
    cat = {
        k: np.concatenate([getattr(t, k) for t in tracks.values()])
        for k in ("vx", "vy", "ax", "ay")
    }
    thw = recording.tracks["thw"][recording.tracks["precedingId"] > 0]
    changes = [int(m["numLaneChanges"]) for m in recording.tracks_meta.values()]
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5))
    panels = [
        (cat["vx"], "speed along travel vx [m/s]", np.linspace(0, 50, 51)),
        (cat["ax"], "longitudinal acceleration ax [m/s^2]", np.linspace(-5, 3, 65)),
        (cat["vy"], "lateral speed vy [m/s]", np.linspace(-1.5, 1.5, 61)),
        (cat["ay"], "lateral acceleration ay [m/s^2]", np.linspace(-1.0, 1.0, 41)),
        (thw, "time headway thw [s] (with a leader)", np.linspace(0, 6, 61)),
        (np.array(changes), "lane changes per vehicle", np.arange(-0.5, 5.5, 1.0)),
    ]
    for ax, (values, label, bins) in zip(axes.flat, panels, strict=True):
        ax.hist(np.clip(values, bins[0], bins[-1]), bins=bins, color="tab:blue", alpha=0.85)
        ax.set_xlabel(label)
        ax.set_yscale("log")
        ax.set_ylabel("rows" if "per vehicle" not in label else "vehicles")
    fig.suptitle(
        f"Simulated highD-format traffic (recording {recording.recording_id:02d}): "
        f"{len(tracks)} vehicles, {sum(changes)} lane changes, "
        f"{recording.num_rows / recording.frame_rate_hz / 3600:.2f} vehicle-hours"
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90, metadata={"Software": None})
    plt.close(fig)


def traffic_recording(duration_s: float, seed: int, recording_id: int,
                      noise_sigma_m: float = 0.0) -> Recording:
    """The recording of :func:`simulate_traffic` with the default configuration, ``duration_s``
    [s], ``seed`` and ``recording_id`` (the held-out and calibration recordings); with
    ``noise_sigma_m`` > 0 [m] the tracking noise of ``simulate traffic --noise --noise-sigma``
    (the same recording as that command writes)."""
    config = TrafficConfig(duration_s=duration_s, seed=seed, recording_id=recording_id,
                           measurement_noise=noise_sigma_m > 0.0,
                           position_noise_m=noise_sigma_m if noise_sigma_m > 0.0
                           else HIGHD_POSITION_SIGMA_M)
    return simulate_traffic(config).recording
