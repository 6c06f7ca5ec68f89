"""Column names of the three highD CSV files, exactly as the real dataset spells them.

highD conventions (https://www.highd-dataset.com, format v1.0):

- image frame: x to the right, y downwards [m]; ``x, y`` are the upper-left corner of the
  bounding box; ``width`` is the box extent along x (the vehicle length), ``height`` along y
  (the vehicle width);
- ``drivingDirection`` 1: upper lanes, driving towards -x; 2: lower lanes, towards +x;
- velocities and accelerations are signed in the image frame;
- neighbour ids (``precedingId`` ... ``rightFollowingId``) are 0 when absent, and left/right
  are relative to the driving direction;
- ``laneId`` counts lanes top to bottom over the concatenated markings
  (upper ``;`` lower): the lane between marking k-2 and k-1 (0-based) has id k, so with three
  lanes per direction the upper lanes are 2, 3, 4 and the lower lanes 6, 7, 8;
- ``frameRate`` 25 Hz, ``speedLimit`` in km/h (-1 for none), lane markings ``;``-separated.
"""

from __future__ import annotations

TRACKS_COLUMNS: tuple[str, ...] = (
    "frame", "id", "x", "y", "width", "height",
    "xVelocity", "yVelocity", "xAcceleration", "yAcceleration",
    "frontSightDistance", "backSightDistance", "dhw", "thw", "ttc", "precedingXVelocity",
    "precedingId", "followingId", "leftPrecedingId", "leftAlongsideId", "leftFollowingId",
    "rightPrecedingId", "rightAlongsideId", "rightFollowingId", "laneId",
)  # fmt: skip
"""``XX_tracks.csv``: one row per vehicle and frame."""

TRACKS_INTEGER_COLUMNS: frozenset[str] = frozenset(
    {
        "frame", "id", "precedingId", "followingId", "leftPrecedingId", "leftAlongsideId",
        "leftFollowingId", "rightPrecedingId", "rightAlongsideId", "rightFollowingId", "laneId",
    }
)  # fmt: skip

NEIGHBOUR_COLUMNS: tuple[str, ...] = (
    "precedingId", "followingId", "leftPrecedingId", "leftAlongsideId", "leftFollowingId",
    "rightPrecedingId", "rightAlongsideId", "rightFollowingId",
)  # fmt: skip

TRACKS_META_COLUMNS: tuple[str, ...] = (
    "id", "width", "height", "initialFrame", "finalFrame", "numFrames", "class",
    "drivingDirection", "traveledDistance", "minXVelocity", "maxXVelocity", "meanXVelocity",
    "minDHW", "minTHW", "minTTC", "numLaneChanges",
)  # fmt: skip
"""``XX_tracksMeta.csv``: one row per vehicle."""

TRACKS_META_STRING_COLUMNS: frozenset[str] = frozenset({"class"})
TRACKS_META_INTEGER_COLUMNS: frozenset[str] = frozenset(
    {"id", "initialFrame", "finalFrame", "numFrames", "drivingDirection", "numLaneChanges"}
)

RECORDING_META_COLUMNS: tuple[str, ...] = (
    "id", "frameRate", "locationId", "speedLimit", "month", "weekDay", "startTime", "duration",
    "totalDrivenDistance", "totalDrivenTime", "numVehicles", "numCars", "numTrucks",
    "upperLaneMarkings", "lowerLaneMarkings",
)  # fmt: skip
"""``XX_recordingMeta.csv``: one row."""

RECORDING_META_STRING_COLUMNS: frozenset[str] = frozenset(
    {"month", "weekDay", "startTime", "upperLaneMarkings", "lowerLaneMarkings"}
)
RECORDING_META_INTEGER_COLUMNS: frozenset[str] = frozenset(
    {"id", "frameRate", "locationId", "numVehicles", "numCars", "numTrucks"}
)

VEHICLE_CLASSES: frozenset[str] = frozenset({"Car", "Truck"})
DRIVING_DIRECTIONS: frozenset[int] = frozenset({1, 2})
