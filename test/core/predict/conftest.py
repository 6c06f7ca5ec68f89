"""Fixtures of the predictor tests: one torch thread and toy highD-format recordings.

The toy traffic: vehicles in the lower carriageway (drivingDirection 2, +x) on three lanes at
20..35 m/s with a smooth acceleration profile; about 60 % change lanes with a 4 s cosine lateral
profile. Two vehicles drive in the upper carriageway (direction 1) so that both directions are
exercised. Position, velocity and acceleration are analytically consistent.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
import torch

from reach_risk_ros.offline.highd.columns import TRACKS_COLUMNS
from reach_risk_ros.offline.highd.reader import Recording, format_lane_markings

UPPER = (8.0, 11.75, 15.5, 19.25)
LOWER = (21.0, 24.75, 28.5, 32.25)
FPS = 25.0


def make_toy_recording(recording_id: int, seed: int, vehicles: int = 24) -> Recording:
    """A recording of ``vehicles`` (plus 2 in direction 1), ~24 s long."""
    rng = np.random.default_rng(seed)
    rows: dict[str, list[float]] = {name: [] for name in TRACKS_COLUMNS}
    metas: dict[int, dict[str, float | str]] = {}
    lane_centres = [0.5 * (LOWER[i] + LOWER[i + 1]) for i in range(3)]  # image y, top first
    for k in range(vehicles + 2):
        tid = k + 1
        direction = 2 if k < vehicles else 1
        first = int(rng.integers(1, 200))
        n = int(rng.integers(250, 400))
        t = np.arange(n) / FPS
        v0 = rng.uniform(20.0, 35.0)
        amp, omega, phase = rng.uniform(0.0, 0.8), rng.uniform(0.3, 1.0), rng.uniform(0, 6.3)
        # longitudinal (road frame): a = amp sin(w t + p)
        ax = amp * np.sin(omega * t + phase)
        vx = v0 - amp / omega * (np.cos(omega * t + phase) - math.cos(phase))
        x = v0 * t - amp / omega * (
            np.sin(omega * t + phase) / omega - math.sin(phase) / omega - t * math.cos(phase)
        )
        lane = int(rng.integers(0, 3))
        y_img = np.full(n, lane_centres[lane] + rng.uniform(-0.3, 0.3))
        vy_img = np.zeros(n)
        ay_img = np.zeros(n)
        change = rng.uniform() < 0.6
        if change and direction == 2:
            to = lane - 1 if lane == 2 or (lane == 1 and rng.uniform() < 0.5) else lane + 1
            dy = lane_centres[to] - lane_centres[lane]
            dur = 4.0
            start = rng.uniform(2.5, max(t[-1] - dur - 0.5, 2.6))
            s = np.clip((t - start) / dur, 0.0, 1.0)
            inside = (t > start) & (t < start + dur)
            y_img = y_img + dy * (1.0 - np.cos(math.pi * s)) / 2.0
            vy_img = np.where(inside, dy * math.pi / (2 * dur) * np.sin(math.pi * s), 0.0)
            ay_img = np.where(inside, dy * (math.pi / dur) ** 2 / 2 * np.cos(math.pi * s), 0.0)
        length, wid = 4.5, 1.9
        x0 = rng.uniform(0.0, 100.0)
        if direction == 2:
            x_img, vx_img, ax_img = x0 + x, vx, ax
            y_c = y_img
        else:  # towards -x in the upper carriageway
            x_img, vx_img, ax_img = 400.0 - x0 - x, -vx, -ax
            y_c = np.full(n, 0.5 * (UPPER[1] + UPPER[2]))
            vy_img, ay_img = np.zeros(n), np.zeros(n)
        cols = {
            "frame": first + np.arange(n), "id": np.full(n, tid),
            "x": x_img - length / 2, "y": y_c - wid / 2, "width": np.full(n, length),
            "height": np.full(n, wid), "xVelocity": vx_img, "yVelocity": vy_img,
            "xAcceleration": ax_img, "yAcceleration": ay_img, "laneId": np.full(n, 6),
        }  # fmt: skip
        for name in TRACKS_COLUMNS:
            rows[name].extend(np.asarray(cols.get(name, np.zeros(n)), float).tolist())
        metas[tid] = {
            "id": float(tid), "width": length, "height": wid, "initialFrame": float(first),
            "finalFrame": float(first + n - 1), "numFrames": float(n), "class": "Car",
            "drivingDirection": float(direction), "traveledDistance": 1.0,
            "minXVelocity": 1.0, "maxXVelocity": 1.0, "meanXVelocity": 1.0, "minDHW": -1.0,
            "minTHW": -1.0, "minTTC": -1.0, "numLaneChanges": float(change),
        }  # fmt: skip
    tracks = {name: np.asarray(v, np.float64) for name, v in rows.items()}
    recording_meta: dict[str, float | str] = {
        "id": float(recording_id), "frameRate": FPS, "locationId": 0.0, "speedLimit": -1.0,
        "month": "00.0000", "weekDay": "Sim", "startTime": "00:00", "duration": 24.0,
        "totalDrivenDistance": 1.0, "totalDrivenTime": 1.0, "numVehicles": float(vehicles + 2),
        "numCars": float(vehicles + 2), "numTrucks": 0.0,
        "upperLaneMarkings": format_lane_markings(UPPER),
        "lowerLaneMarkings": format_lane_markings(LOWER),
    }  # fmt: skip
    return Recording(
        recording_id=recording_id,
        frame_rate_hz=FPS,
        speed_limit_mps=-1.0,
        upper_lane_markings=UPPER,
        lower_lane_markings=LOWER,
        tracks_meta=metas,
        tracks=tracks,
        recording_meta=recording_meta,
    )


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


@pytest.fixture(scope="session")
def toy_recording() -> Recording:
    """One toy recording (id 1, seed 1)."""
    return make_toy_recording(1, seed=1)


@pytest.fixture(scope="session")
def toy_factory() -> Callable[..., Recording]:
    """``make_toy_recording(recording_id, seed, vehicles=24)``."""
    return make_toy_recording
