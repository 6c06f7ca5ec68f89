"""A small hand-made highD recording: one car per driving direction, three frames each."""

from __future__ import annotations

import numpy as np
import pytest

from reach_risk_ros.offline.highd.columns import TRACKS_COLUMNS
from reach_risk_ros.offline.highd.reader import Recording, format_lane_markings

UPPER = (8.5, 12.25, 16.0)
LOWER = (20.0, 23.75, 27.5)


def make_recording() -> Recording:
    """Track 1: drivingDirection 2 (lower lanes, +x), lane 6; track 2: direction 1, lane 3."""
    rows = []
    for k in range(3):  # frame 1..3
        rows.append(
            {
                "frame": 1 + k, "id": 1, "x": 100.0 + 1.2 * k, "y": 21.0,
                "width": 4.5, "height": 1.8, "xVelocity": 30.0, "yVelocity": -0.5,
                "xAcceleration": 0.25, "yAcceleration": -0.1, "laneId": 6,
                "leftAlongsideId": 0, "precedingId": 0,
            }
        )  # fmt: skip
    for k in range(3):  # frame 2..4
        rows.append(
            {
                "frame": 2 + k, "id": 2, "x": 300.0 - 1.0 * k, "y": 13.0,
                "width": 12.0, "height": 2.5, "xVelocity": -25.0, "yVelocity": 0.4,
                "xAcceleration": -0.5, "yAcceleration": 0.2, "laneId": 3,
                "leftAlongsideId": 0, "precedingId": 0,
            }
        )  # fmt: skip
    tracks = {
        name: np.array([float(r.get(name, 0.0)) for r in rows], dtype=np.float64)
        for name in TRACKS_COLUMNS
    }
    meta_common = {
        "traveledDistance": 2.0, "minXVelocity": 25.0, "maxXVelocity": 30.0,
        "meanXVelocity": 27.5, "minDHW": -1.0, "minTHW": -1.0, "minTTC": -1.0,
        "numLaneChanges": 0.0,
    }  # fmt: skip
    tracks_meta: dict[int, dict[str, float | str]] = {
        1: {"id": 1.0, "width": 4.5, "height": 1.8, "initialFrame": 1.0, "finalFrame": 3.0,
            "numFrames": 3.0, "class": "Car", "drivingDirection": 2.0, **meta_common},
        2: {"id": 2.0, "width": 12.0, "height": 2.5, "initialFrame": 2.0, "finalFrame": 4.0,
            "numFrames": 3.0, "class": "Truck", "drivingDirection": 1.0, **meta_common},
    }  # fmt: skip
    recording_meta: dict[str, float | str] = {
        "id": 7.0, "frameRate": 25.0, "locationId": 0.0, "speedLimit": 120.0,
        "month": "00.0000", "weekDay": "Sim", "startTime": "00:00", "duration": 0.16,
        "totalDrivenDistance": 4.0, "totalDrivenTime": 0.24, "numVehicles": 2.0,
        "numCars": 1.0, "numTrucks": 1.0, "upperLaneMarkings": format_lane_markings(UPPER),
        "lowerLaneMarkings": format_lane_markings(LOWER),
    }  # fmt: skip
    return Recording(
        recording_id=7,
        frame_rate_hz=25.0,
        speed_limit_mps=120.0 / 3.6,
        upper_lane_markings=UPPER,
        lower_lane_markings=LOWER,
        tracks_meta=tracks_meta,
        tracks=tracks,
        recording_meta=recording_meta,
    )


@pytest.fixture
def recording() -> Recording:
    return make_recording()
