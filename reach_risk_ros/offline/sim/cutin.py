"""The paper's simulated cut-in (section "Simulated safety-critical cut-in trajectories").

Scenario (docs/design.md): lower carriageway (highD drivingDirection 2, +x). The ego
(track id :data:`EGO_ID`) drives in the middle lane (laneId 7), the cut-in vehicle (track id
:data:`CUT_IN_ID`) in the right lane (laneId 8). Both are 4 m x 2 m. At
``lane_change_start_s`` = 1.0 s the cut-in vehicle's centre is ``distance_at_start_m`` = 15 m
ahead of the ego's centre and it starts a ``lane_change_duration_s`` = 7.5 s lane change to the
left, lateral offset given by the quintic polynomial (:mod:`.lateral`). Longitudinally both
follow the IDM of the paper (:mod:`.idm`, T 0.8 s, s0 6 m, a 1, b 1 m/s^2; v0 = the ego's
initial speed for the ego, 36.1 m/s for the cut-in vehicle; a_min -5 m/s^2).

Ego reaction rule (the paper does not give one; this is the documented choice): the ego takes
the cut-in vehicle as its IDM leader once any part of the cut-in vehicle's box is inside the
ego's lane (its left edge has crossed the lane marking) while its centre is ahead of the ego's
centre, after a perception-reaction time ``reaction_time_s`` = 1.0 s. Symmetrically the
lane-changing vehicle takes the ego as its leader, without delay, once it intrudes into the
ego's lane behind the ego. Before that neither reacts to the other.

Integration: explicit, at the recording's frame rate (25 Hz, dt 0.04 s), x += v dt + a dt^2/2,
v += a dt (never below 0). Time t = frame index / frame rate, highD frame number = index + 1.
A crash is the first frame at which the two axis-aligned boxes overlap (|dx| < 4 m and
|dy| < 2 m); the recording then ends at that frame (``stop_at_crash``).

With these rules 30/25 crashes at t = 4.80 s and 30/27, 30/28 do not crash (tests); the sweep's
crash pairs are compared with the paper's 4 <= v_e - v_s <= 6 in bags/README.md.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from reach_risk_ros.offline.highd.reader import Recording
from reach_risk_ros.offline.sim.errors import SimulationError
from reach_risk_ros.offline.sim.idm import IdmParams, idm_accel_params
from reach_risk_ros.offline.sim.lateral import quintic_lane_change
from reach_risk_ros.offline.sim.recording import SimTrack, build_recording
from reach_risk_ros.offline.sim.road import RoadLayout

EGO_ID = 1
"""Track id of the ego in cut-in recordings."""
CUT_IN_ID = 2
"""Track id of the cut-in (surrounding) vehicle in cut-in recordings."""
DRIVING_DIRECTION = 2
EGO_LANE_INDEX = 1  # middle lane (0 = rightmost)
CUT_IN_LANE_INDEX = 0  # right lane


@dataclass(frozen=True)
class CutInConfig:
    """Cut-in scenario settings; defaults are the paper's 30/25 crash case."""

    ego_speed_mps: float = 30.0
    cut_in_speed_mps: float = 25.0
    distance_at_start_m: float = 15.0
    lane_change_start_s: float = 1.0
    lane_change_duration_s: float = 7.5
    duration_s: float = 10.0
    frame_rate_hz: float = 25.0
    vehicle_length_m: float = 4.0
    vehicle_width_m: float = 2.0
    cut_in_desired_speed_mps: float = 36.1
    reaction_time_s: float = 1.0
    time_headway_s: float = 0.8
    min_gap_m: float = 6.0
    max_accel_mps2: float = 1.0
    comfort_decel_mps2: float = 1.0
    min_accel_mps2: float = -5.0
    ego_start_x_m: float = 40.0
    stop_at_crash: bool = True
    recording_id: int = 1
    layout: RoadLayout = field(default_factory=RoadLayout)

    def __post_init__(self) -> None:
        if self.ego_speed_mps <= 0 or self.cut_in_speed_mps <= 0:
            raise SimulationError("initial speeds must be > 0")
        if self.frame_rate_hz <= 0 or self.duration_s <= 0 or self.lane_change_duration_s <= 0:
            raise SimulationError("frame rate and durations must be > 0")
        start_frames = self.lane_change_start_s * self.frame_rate_hz
        if self.lane_change_start_s < 0 or abs(start_frames - round(start_frames)) > 1e-9:
            raise SimulationError("lane_change_start_s must be >= 0 and a whole number of frames")
        if self.reaction_time_s < 0:
            raise SimulationError("reaction_time_s must be >= 0")

    def idm(self, desired_speed_mps: float) -> IdmParams:
        """The shared IDM parameters with a vehicle's desired speed."""
        return IdmParams(
            desired_speed_mps=desired_speed_mps,
            time_headway_s=self.time_headway_s,
            min_gap_m=self.min_gap_m,
            max_accel_mps2=self.max_accel_mps2,
            comfort_decel_mps2=self.comfort_decel_mps2,
            min_accel_mps2=self.min_accel_mps2,
        )


@dataclass(frozen=True, eq=False)
class CutInResult:
    """Outcome and highD-format recording of one cut-in run."""

    config: CutInConfig
    crash: bool
    crash_time_s: float | None
    reaction_start_s: float | None
    min_centre_distance_m: float
    recording: Recording


def _step(x: float, v: float, a: float, dt: float) -> tuple[float, float]:
    """One explicit step; a vehicle that would reverse stops where its speed reaches 0."""
    v_next = v + a * dt
    if v_next >= 0.0:
        return x + v * dt + 0.5 * a * dt * dt, v_next
    return x + (v * v / (-2.0 * a) if a < 0 else 0.0), 0.0


def simulate_cutin(config: CutInConfig) -> CutInResult:
    """Run the cut-in scenario; see the module docstring for the rules."""
    c = config
    dt = 1.0 / c.frame_rate_hz
    n_frames = round(c.duration_s * c.frame_rate_hz) + 1
    start_index = round(c.lane_change_start_s * c.frame_rate_hz)
    layout = c.layout
    y_ego = layout.lane_centre_road_y(DRIVING_DIRECTION, EGO_LANE_INDEX)
    y_right = layout.lane_centre_road_y(DRIVING_DIRECTION, CUT_IN_LANE_INDEX)
    marking_y = y_right + layout.lane_width_m(DRIVING_DIRECTION, CUT_IN_LANE_INDEX) / 2.0
    ego_idm = c.idm(c.ego_speed_mps)
    cut_idm = c.idm(c.cut_in_desired_speed_mps)
    length, width = c.vehicle_length_m, c.vehicle_width_m

    # Before the lane change neither vehicle has a leader, so each moves freely and
    # independently: place the cut-in vehicle so that the distance at the start is exact.
    def free_displacement(v: float, params: IdmParams) -> float:
        x = 0.0
        for _ in range(start_index):
            x, v = _step(x, v, idm_accel_params(params, v, math.inf, 0.0, False), dt)
        return x

    x_e, v_e = c.ego_start_x_m, c.ego_speed_mps
    x_s = (
        x_e
        + c.distance_at_start_m
        + free_displacement(c.ego_speed_mps, ego_idm)
        - free_displacement(c.cut_in_speed_mps, cut_idm)
    )
    v_s = c.cut_in_speed_mps
    t_all = np.arange(n_frames, dtype=np.float64) * dt
    y_off, vy_off, ay_off = quintic_lane_change(
        t_all, c.lane_change_start_s, c.lane_change_duration_s, y_ego - y_right
    )
    rows_e: list[tuple[float, float, float]] = []  # x, v, a
    rows_s: list[tuple[float, float, float]] = []
    intrusion_s: float | None = None
    crash_time: float | None = None
    min_distance = math.inf
    for k in range(n_frames):
        t = k * dt
        y_s = y_right + float(y_off[k])
        intrudes = y_s + width / 2.0 > marking_y
        if intrudes and intrusion_s is None and x_s > x_e:
            intrusion_s = t
        ego_follows = intrusion_s is not None and t >= intrusion_s + c.reaction_time_s - 1e-9
        ego_follows = ego_follows and x_s > x_e
        cut_follows = intrudes and x_e > x_s
        a_e = idm_accel_params(ego_idm, v_e, x_s - x_e - length, v_e - v_s, ego_follows)
        a_s = idm_accel_params(cut_idm, v_s, x_e - x_s - length, v_s - v_e, cut_follows)
        rows_e.append((x_e, v_e, a_e))
        rows_s.append((x_s, v_s, a_s))
        min_distance = min(min_distance, math.hypot(x_s - x_e, y_s - y_ego))
        if abs(x_s - x_e) < length and abs(y_s - y_ego) < width:
            crash_time = t
            if c.stop_at_crash:
                break
        x_e, v_e = _step(x_e, v_e, a_e, dt)
        x_s, v_s = _step(x_s, v_s, a_s, dt)

    n = len(rows_e)
    ego = np.array(rows_e)
    sur = np.array(rows_s)
    tracks = [
        SimTrack(
            track_id=EGO_ID,
            driving_direction=DRIVING_DIRECTION,
            vehicle_class="Car",
            length=length,
            width=width,
            first_frame=1,
            x=ego[:, 0].copy(),
            y=np.full(n, y_ego),
            vx=ego[:, 1].copy(),
            vy=np.zeros(n),
            ax=ego[:, 2].copy(),
            ay=np.zeros(n),
        ),
        SimTrack(
            track_id=CUT_IN_ID,
            driving_direction=DRIVING_DIRECTION,
            vehicle_class="Car",
            length=length,
            width=width,
            first_frame=1,
            x=sur[:, 0].copy(),
            y=y_right + y_off[:n],
            vx=sur[:, 1].copy(),
            vy=vy_off[:n].copy(),
            ax=sur[:, 2].copy(),
            ay=ay_off[:n].copy(),
        ),
    ]
    recording = build_recording(c.recording_id, layout, tracks, c.frame_rate_hz)
    return CutInResult(
        config=c,
        crash=crash_time is not None,
        crash_time_s=crash_time,
        reaction_start_s=None if intrusion_s is None else intrusion_s + c.reaction_time_s,
        min_centre_distance_m=min_distance,
        recording=recording,
    )


def sweep_cutin(
    speeds_mps: Iterable[float] = range(20, 36),
    base: CutInConfig | None = None,
    progress: bool = False,
) -> list[tuple[float, float, bool, float | None]]:
    """Every (v_e, v_s) pair of ``speeds_mps`` x ``speeds_mps``: (v_e, v_s, crash, time)."""
    from dataclasses import replace

    from tqdm import tqdm

    base = base or CutInConfig()
    speeds = [float(s) for s in speeds_mps]
    pairs = [(ve, vs) for ve in speeds for vs in speeds]
    out: list[tuple[float, float, bool, float | None]] = []
    for ve, vs in tqdm(pairs, desc="cut-in sweep", disable=not progress, unit="run"):
        result = simulate_cutin(replace(base, ego_speed_mps=ve, cut_in_speed_mps=vs))
        out.append((ve, vs, result.crash, result.crash_time_s))
    return out
