"""Simulated road-frame trajectories -> a complete highD :class:`Recording`.

The simulators produce, per vehicle, the box centre, velocity and acceleration in the road frame
of its driving direction (:mod:`reach_risk_ros.offline.highd.road_frame`). This module maps them
back to highD's image frame (upper-left corner, signed image velocities) and derives every
other highD column the way the dataset defines it:

- ``laneId``: 1 + the number of markings (upper then lower, image y) above the box centre;
- neighbours per frame among vehicles of the same direction: ``preceding``/``following`` = the
  nearest vehicle ahead/behind in the same lane; in the lane to the left/right of travel,
  ``alongside`` = the vehicle whose box overlaps longitudinally (nearest centre), ``preceding``
  / ``following`` = the nearest non-overlapping one ahead / behind; 0 when absent;
- ``dhw`` = bumper-to-bumper gap to the preceding vehicle [m], ``thw`` = dhw / speed [s],
  ``ttc`` = dhw / closing speed [s] when closing, else 0; ``precedingXVelocity`` = the
  preceding vehicle's image xVelocity; all 0 without a preceding vehicle;
- ``front``/``backSightDistance``: from the box front / rear to the section's end / start
  along the direction of travel [m], clipped at 0;
- tracksMeta ``min/max/meanXVelocity`` are speeds along travel (|xVelocity|), ``minDHW``,
  ``minTHW``, ``minTTC`` are -1 when never defined, ``numLaneChanges`` counts laneId changes;
- recordingMeta ``locationId`` 0, ``month`` "00.0000", ``weekDay`` "Sim", ``startTime``
  "00:00" mark the recording as simulated (real highD locations are 1..6).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.offline.highd.columns import TRACKS_COLUMNS, VEHICLE_CLASSES
from reach_risk_ros.offline.highd.reader import (
    KMH_PER_MPS,
    MetaValue,
    Recording,
    format_lane_markings,
)
from reach_risk_ros.offline.highd.road_frame import direction_signs
from reach_risk_ros.offline.sim.errors import SimulationError
from reach_risk_ros.offline.sim.road import RoadLayout

NEIGHBOUR_WINDOW = 4
"""Vehicles examined on each side when looking up adjacent-lane neighbours."""


@dataclass(frozen=True, eq=False)
class SimTrack:
    """One simulated vehicle: road-frame box centre, velocity, acceleration per frame.

    Arrays have shape (T,), for frames ``first_frame .. first_frame + T - 1``. ``x, y`` [m],
    ``vx, vy`` [m/s], ``ax, ay`` [m/s^2], ``length`` along x and ``width`` along y [m]: the
    names of :class:`reach_risk_ros.core.types.Track` and
    :class:`reach_risk_ros.offline.highd.road_frame.RoadTrack` (units in docstrings, not in
    the names; docs/design.md "Three track types").
    """

    track_id: int
    driving_direction: int
    vehicle_class: str
    length: float
    width: float
    first_frame: int
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    vx: NDArray[np.float64]
    vy: NDArray[np.float64]
    ax: NDArray[np.float64]
    ay: NDArray[np.float64]

    def __post_init__(self) -> None:
        n = self.x.shape[0]
        if n == 0:
            raise SimulationError(f"track {self.track_id} has no frames")
        for name in ("y", "vx", "vy", "ax", "ay"):
            if getattr(self, name).shape != (n,):
                raise SimulationError(f"track {self.track_id}: {name} must have shape ({n},)")
        if self.vehicle_class not in VEHICLE_CLASSES:
            raise SimulationError(f"track {self.track_id}: class {self.vehicle_class!r}")
        if self.track_id <= 0 or self.first_frame < 0:
            raise SimulationError(f"track {self.track_id}: ids must be > 0, frames >= 0")


def _concat(tracks: Sequence[SimTrack], name: str) -> NDArray[np.float64]:
    return np.concatenate([np.asarray(getattr(t, name), np.float64) for t in tracks])


def build_recording(
    recording_id: int,
    layout: RoadLayout,
    tracks: Sequence[SimTrack],
    frame_rate_hz: float = 25.0,
    speed_limit_mps: float = -1.0,
) -> Recording:
    """A validated highD recording holding ``tracks`` (any order; written sorted by id)."""
    tracks = sorted(tracks, key=lambda t: t.track_id)
    ids_list = [t.track_id for t in tracks]
    if len(set(ids_list)) != len(ids_list):
        raise SimulationError("duplicate track ids")
    lengths = np.array([t.x.shape[0] for t in tracks], dtype=np.int64)
    n = int(lengths.sum())
    track_id = np.repeat(np.array(ids_list, np.int64), lengths)
    frame = np.concatenate(
        [np.arange(t.first_frame, t.first_frame + t.x.shape[0], dtype=np.int64) for t in tracks]
    )
    direction = np.repeat(np.array([t.driving_direction for t in tracks], np.int64), lengths)
    length = np.repeat(np.array([t.length for t in tracks]), lengths)
    width = np.repeat(np.array([t.width for t in tracks]), lengths)
    s_x = np.where(direction == 2, 1.0, -1.0)
    s_y = -s_x
    for t in tracks:
        direction_signs(t.driving_direction)  # validates the direction
    x, y = _concat(tracks, "x"), _concat(tracks, "y")
    vx, vy = _concat(tracks, "vx"), _concat(tracks, "vy")
    ax, ay = _concat(tracks, "ax"), _concat(tracks, "ay")
    x_img_c, y_img_c = s_x * x, s_y * y
    markings = np.array(layout.upper_lane_markings + layout.lower_lane_markings)
    lane = 1 + np.searchsorted(markings, y_img_c, side="left").astype(np.int64)

    cols: dict[str, NDArray[np.float64]] = {c: np.zeros(n) for c in TRACKS_COLUMNS}
    cols["frame"] = frame.astype(np.float64)
    cols["id"] = track_id.astype(np.float64)
    cols["x"] = x_img_c - length / 2.0
    cols["y"] = y_img_c - width / 2.0
    cols["width"] = length
    cols["height"] = width
    cols["xVelocity"] = s_x * vx
    cols["yVelocity"] = s_y * vy
    cols["xAcceleration"] = s_x * ax
    cols["yAcceleration"] = s_y * ay
    cols["laneId"] = lane.astype(np.float64)

    start = np.where(direction == 2, layout.section_start_m, -layout.section_end_m)
    end = np.where(direction == 2, layout.section_end_m, -layout.section_start_m)
    cols["frontSightDistance"] = np.maximum(end - (x + length / 2.0), 0.0)
    cols["backSightDistance"] = np.maximum((x - length / 2.0) - start, 0.0)

    _neighbours(
        cols, frame=frame, direction=direction, lane=lane, x=x, vx=vx, length=length, s_x=s_x
    )

    tracks_meta: dict[int, dict[str, MetaValue]] = {}
    offsets = np.r_[0, np.cumsum(lengths)]
    for k, t in enumerate(tracks):
        rows = slice(int(offsets[k]), int(offsets[k + 1]))
        speed = np.abs(cols["xVelocity"][rows])
        dhw = cols["dhw"][rows]
        has_pre = cols["precedingId"][rows] > 0
        ttc = cols["ttc"][rows]
        tracks_meta[t.track_id] = {
            "id": float(t.track_id),
            "width": float(t.length),
            "height": float(t.width),
            "initialFrame": float(t.first_frame),
            "finalFrame": float(t.first_frame + t.x.shape[0] - 1),
            "numFrames": float(t.x.shape[0]),
            "class": t.vehicle_class,
            "drivingDirection": float(t.driving_direction),
            "traveledDistance": float(abs(t.x[-1] - t.x[0])),
            "minXVelocity": float(speed.min()),
            "maxXVelocity": float(speed.max()),
            "meanXVelocity": float(speed.mean()),
            "minDHW": float(dhw[has_pre].min()) if has_pre.any() else -1.0,
            "minTHW": float(cols["thw"][rows][has_pre].min()) if has_pre.any() else -1.0,
            "minTTC": float(ttc[ttc > 0].min()) if np.any(ttc > 0) else -1.0,
            "numLaneChanges": float(np.count_nonzero(np.diff(lane[rows]))),
        }
    num_frames = int(frame.max() - frame.min() + 1) if n else 0
    num_trucks = sum(t.vehicle_class == "Truck" for t in tracks)
    recording_meta: dict[str, MetaValue] = {
        "id": float(recording_id),
        "frameRate": float(frame_rate_hz),
        "locationId": 0.0,
        "speedLimit": -1.0 if speed_limit_mps < 0 else speed_limit_mps * KMH_PER_MPS,
        "month": "00.0000",
        "weekDay": "Sim",
        "startTime": "00:00",
        "duration": num_frames / frame_rate_hz,
        "totalDrivenDistance": float(
            sum(float(m["traveledDistance"]) for m in tracks_meta.values())
        ),
        "totalDrivenTime": float(lengths.sum() / frame_rate_hz),
        "numVehicles": float(len(tracks)),
        "numCars": float(len(tracks) - num_trucks),
        "numTrucks": float(num_trucks),
        "upperLaneMarkings": format_lane_markings(layout.upper_lane_markings),
        "lowerLaneMarkings": format_lane_markings(layout.lower_lane_markings),
    }
    return Recording(
        recording_id=recording_id,
        frame_rate_hz=float(frame_rate_hz),
        speed_limit_mps=-1.0 if speed_limit_mps < 0 else float(speed_limit_mps),
        upper_lane_markings=tuple(layout.upper_lane_markings),
        lower_lane_markings=tuple(layout.lower_lane_markings),
        tracks_meta=tracks_meta,
        tracks=cols,
        recording_meta=recording_meta,
    )


def _neighbours(
    cols: dict[str, NDArray[np.float64]],
    *,
    frame: NDArray[np.int64],
    direction: NDArray[np.int64],
    lane: NDArray[np.int64],
    x: NDArray[np.float64],
    vx: NDArray[np.float64],
    length: NDArray[np.float64],
    s_x: NDArray[np.float64],
) -> None:
    """Fill the neighbour-id, dhw, thw, ttc and precedingXVelocity columns in place."""
    n = x.shape[0]
    if n == 0:
        return
    ids = cols["id"]
    x_offset = 10_000.0 - float(x.min()) if x.min() < 0 else 10_000.0
    span = float(x.max()) + x_offset + 10_000.0

    def group(lanes: NDArray[np.int64]) -> NDArray[np.int64]:
        return (frame.astype(np.int64) * 3 + direction) * 64 + lanes

    g = group(lane)
    order = np.lexsort((x, g))
    g_sorted = g[order]
    key_sorted = g_sorted.astype(np.float64) * span + (x[order] + x_offset)

    # same lane: the next / previous row in (group, x) order
    rank = np.empty(n, np.int64)
    rank[order] = np.arange(n)
    nxt = rank + 1
    has_next = nxt < n
    has_next[has_next] = g_sorted[nxt[has_next]] == g[has_next]
    prv = rank - 1
    has_prev = prv >= 0
    has_prev[has_prev] = g_sorted[prv[has_prev]] == g[has_prev]
    pre = np.where(has_next, order[np.minimum(nxt, n - 1)], -1)
    fol = np.where(has_prev, order[np.maximum(prv, 0)], -1)
    cols["precedingId"] = np.where(pre >= 0, ids[pre], 0.0)
    cols["followingId"] = np.where(fol >= 0, ids[fol], 0.0)
    gap = np.where(pre >= 0, (x[pre] - length[pre] / 2.0) - (x + length / 2.0), 0.0)
    closing = np.where(pre >= 0, vx - vx[pre], 0.0)
    cols["dhw"] = gap
    cols["thw"] = np.where((pre >= 0) & (vx > 0), gap / np.maximum(vx, 1e-9), 0.0)
    cols["ttc"] = np.where((pre >= 0) & (closing > 0), gap / np.maximum(closing, 1e-9), 0.0)
    cols["precedingXVelocity"] = np.where(pre >= 0, s_x[np.maximum(pre, 0)] * vx[pre], 0.0)

    # adjacent lanes: left of travel is laneId - 1 for direction 2, laneId + 1 for direction 1
    left_step = np.where(direction == 2, -1, 1)
    for side, step in (("left", left_step), ("right", -left_step)):
        target = group(lane + step)
        j = np.searchsorted(key_sorted, target.astype(np.float64) * span + (x + x_offset))
        best_pre = np.full(n, -1, np.int64)
        best_fol = np.full(n, -1, np.int64)
        best_along = np.full(n, -1, np.int64)
        best_pre_dx = np.full(n, np.inf)
        best_fol_dx = np.full(n, np.inf)
        best_along_dx = np.full(n, np.inf)
        for offset in range(-NEIGHBOUR_WINDOW, NEIGHBOUR_WINDOW):
            c = j + offset
            valid = (c >= 0) & (c < n)
            c = np.clip(c, 0, n - 1)
            valid &= g_sorted[c] == target
            other = order[c]
            dx = x[other] - x
            overlap = np.abs(dx) < (length[other] + length) / 2.0
            take = valid & overlap & (np.abs(dx) < best_along_dx)
            best_along = np.where(take, other, best_along)
            best_along_dx = np.where(take, np.abs(dx), best_along_dx)
            take = valid & ~overlap & (dx > 0) & (dx < best_pre_dx)
            best_pre = np.where(take, other, best_pre)
            best_pre_dx = np.where(take, dx, best_pre_dx)
            take = valid & ~overlap & (dx < 0) & (-dx < best_fol_dx)
            best_fol = np.where(take, other, best_fol)
            best_fol_dx = np.where(take, -dx, best_fol_dx)
        cols[f"{side}PrecedingId"] = np.where(best_pre >= 0, ids[best_pre], 0.0)
        cols[f"{side}AlongsideId"] = np.where(best_along >= 0, ids[best_along], 0.0)
        cols[f"{side}FollowingId"] = np.where(best_fol >= 0, ids[best_fol], 0.0)
