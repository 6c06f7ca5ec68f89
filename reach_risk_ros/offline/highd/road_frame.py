"""highD image frame -> road frame, per driving direction.

highD's image frame has x to the right and y **downwards**; ``x, y`` are the bounding box's
upper-left corner, ``width`` its extent along x (vehicle length), ``height`` along y (vehicle
width). Vehicles with ``drivingDirection`` 2 (lower lanes) drive towards +x, those with 1
(upper lanes) towards -x.

The road frame of one driving direction has x along the direction of travel and y to the left
of travel, positions at the bounding-box centre (x_c = x + width/2, y_c = y + height/2):

====================  =============  =============  ================  ================
drivingDirection      x_road         y_road         (vx, vy)_road     (ax, ay)_road
====================  =============  =============  ================  ================
2 (lower, +x image)   x_c            -y_c           (vx, -vy)         (ax, -ay)
1 (upper, -x image)   -x_c           y_c            (-vx, vy)         (-ax, ay)
====================  =============  =============  ================  ================

Why: driving towards +x with y pointing down, the driver's left is up in the image (-y);
driving towards -x, the left is down (+y). Both maps are rigid motions of each other (they
differ by a 180 degree rotation), each mirrors highD's left-handed image frame into a
right-handed road frame, and the origin stays highD's image origin (so for direction 1 the
road x values are negative). Lane markings map the same way: direction 2 uses the lower
markings negated, direction 1 the upper markings, both sorted ascending.

``laneId`` keeps highD's numbering (top to bottom in the image). Hence a lane change to the
*left* of travel lowers ``laneId`` in direction 2 and raises it in direction 1
(:func:`lane_change_maneuver`). Neighbour ids are copied unchanged; highD defines left/right
relative to the driving direction, so they already agree with the road frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.core.types import Maneuver, Track
from reach_risk_ros.offline.highd.errors import HighDConsistencyError
from reach_risk_ros.offline.highd.reader import Recording

NS_PER_S = 1_000_000_000


@dataclass(frozen=True, eq=False)
class RoadTrack:
    """One vehicle over its life in the road frame of its driving direction.

    All arrays have shape (T,), one entry per frame, frames consecutive. ``x, y`` box centre
    [m], ``vx, vy`` [m/s], ``ax, ay`` [m/s^2], ``length`` along x and ``width`` along y [m].
    Neighbour ids are 0 when absent (highD convention).
    """

    track_id: int
    driving_direction: int
    length: float
    width: float
    vehicle_class: str
    frame: NDArray[np.int64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    vx: NDArray[np.float64]
    vy: NDArray[np.float64]
    ax: NDArray[np.float64]
    ay: NDArray[np.float64]
    lane_id: NDArray[np.int64]
    preceding_id: NDArray[np.int64]
    following_id: NDArray[np.int64]
    left_preceding_id: NDArray[np.int64]
    left_alongside_id: NDArray[np.int64]
    left_following_id: NDArray[np.int64]
    right_preceding_id: NDArray[np.int64]
    right_alongside_id: NDArray[np.int64]
    right_following_id: NDArray[np.int64]

    def track_at(self, row: int) -> Track:
        """Core ``Track`` of this vehicle at array row ``row`` (road frame, box centre)."""
        return Track(
            id=self.track_id,
            x=float(self.x[row]),
            y=float(self.y[row]),
            vx=float(self.vx[row]),
            vy=float(self.vy[row]),
            ax=float(self.ax[row]),
            ay=float(self.ay[row]),
            length=float(self.length),
            width=float(self.width),
            lane_id=int(self.lane_id[row]),
        )

    def index_of_frame(self, frame: int) -> int:
        """Row of ``frame`` in this track's arrays (KeyError when the track is not there)."""
        row = int(frame) - int(self.frame[0])
        if not 0 <= row < self.frame.shape[0]:
            raise KeyError(f"track {self.track_id} has no frame {frame}")
        return row


def frame_stamp_ns(frame: int, frame_rate_hz: float) -> int:
    """Stamp [ns] of a highD frame number (frames count from 1): (frame - 1) / frame rate."""
    return round((int(frame) - 1) * NS_PER_S / frame_rate_hz)


def direction_signs(driving_direction: int) -> tuple[float, float]:
    """(s_x, s_y) with x_road = s_x * x_image and y_road = s_y * y_image (also for v, a)."""
    if driving_direction == 2:
        return 1.0, -1.0
    if driving_direction == 1:
        return -1.0, 1.0
    raise HighDConsistencyError(f"drivingDirection must be 1 or 2, got {driving_direction}")


def image_to_road(
    x_image: NDArray[np.float64],
    y_image: NDArray[np.float64],
    driving_direction: int,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Map image-frame points (or vectors) to the road frame of ``driving_direction``."""
    s_x, s_y = direction_signs(driving_direction)
    return s_x * np.asarray(x_image, np.float64) + 0.0, s_y * np.asarray(y_image, np.float64) + 0.0


def road_to_image(
    x_road: NDArray[np.float64],
    y_road: NDArray[np.float64],
    driving_direction: int,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Inverse of :func:`image_to_road` (each map is its own inverse)."""
    return image_to_road(x_road, y_road, driving_direction)


def road_frame_tracks(recording: Recording) -> dict[int, RoadTrack]:
    """Every track of ``recording`` in the road frame of its driving direction, by id."""
    t = recording.tracks
    out: dict[int, RoadTrack] = {}
    for track_id in recording.track_ids:
        rows = recording.track_rows(track_id)
        meta = recording.tracks_meta[track_id]
        direction = int(meta["drivingDirection"])
        length = t["width"][rows]
        width = t["height"][rows]
        x, y = image_to_road(t["x"][rows] + length / 2.0, t["y"][rows] + width / 2.0, direction)
        vx, vy = image_to_road(t["xVelocity"][rows], t["yVelocity"][rows], direction)
        ax, ay = image_to_road(t["xAcceleration"][rows], t["yAcceleration"][rows], direction)

        def ids(name: str, rows: slice = rows) -> NDArray[np.int64]:
            return t[name][rows].astype(np.int64)

        out[track_id] = RoadTrack(
            track_id=track_id,
            driving_direction=direction,
            length=float(meta["width"]),
            width=float(meta["height"]),
            vehicle_class=str(meta["class"]),
            frame=ids("frame"),
            x=x,
            y=y,
            vx=vx,
            vy=vy,
            ax=ax,
            ay=ay,
            lane_id=ids("laneId"),
            preceding_id=ids("precedingId"),
            following_id=ids("followingId"),
            left_preceding_id=ids("leftPrecedingId"),
            left_alongside_id=ids("leftAlongsideId"),
            left_following_id=ids("leftFollowingId"),
            right_preceding_id=ids("rightPrecedingId"),
            right_alongside_id=ids("rightAlongsideId"),
            right_following_id=ids("rightFollowingId"),
        )
    return out


def road_lane_markings(recording: Recording, driving_direction: int) -> tuple[float, ...]:
    """Lane markings of ``driving_direction``'s carriageway as road-frame y [m], ascending."""
    if driving_direction == 2:
        markings = recording.lower_lane_markings
    elif driving_direction == 1:
        markings = recording.upper_lane_markings
    else:
        raise HighDConsistencyError(f"drivingDirection must be 1 or 2, got {driving_direction}")
    _, s_y = direction_signs(driving_direction)
    return tuple(sorted(float(s_y * m + 0.0) for m in markings))


def lane_change_maneuver(driving_direction: int, lane_from: int, lane_to: int) -> Maneuver:
    """Maneuver of a ``laneId`` change: LEFT/RIGHT of travel, KEEP when the id is unchanged."""
    if lane_to == lane_from:
        return Maneuver.KEEP
    _, s_y = direction_signs(driving_direction)
    # laneId grows with image y; road y = s_y * image y grows to the left.
    towards_left = (lane_to > lane_from) == (s_y > 0)
    return Maneuver.LEFT if towards_left else Maneuver.RIGHT


def lane_change_frames(track: RoadTrack) -> list[tuple[int, int, int, Maneuver]]:
    """Every ``laneId`` change of ``track``: (first frame in the new lane, from, to, maneuver)."""
    changes = np.flatnonzero(track.lane_id[1:] != track.lane_id[:-1]) + 1
    return [
        (
            int(track.frame[i]),
            int(track.lane_id[i - 1]),
            int(track.lane_id[i]),
            lane_change_maneuver(
                track.driving_direction, int(track.lane_id[i - 1]), int(track.lane_id[i])
            ),
        )
        for i in changes
    ]
