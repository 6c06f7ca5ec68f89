"""Traffic simulator: determinism, no collisions, plausible kinematics, lane-change labels."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from reach_risk_ros.offline.highd.reader import read_recording, write_recording
from reach_risk_ros.offline.highd.road_frame import lane_change_frames, road_frame_tracks
from reach_risk_ros.offline.sim.errors import SimulationError
from reach_risk_ros.offline.sim.traffic import (
    TrafficConfig,
    TrafficResult,
    simulate_traffic,
    traffic_recording,
)

CONFIG = TrafficConfig(duration_s=40.0, seed=3, warmup_s=20.0)


@pytest.fixture(scope="module")
def result() -> TrafficResult:
    return simulate_traffic(CONFIG)


def test_same_seed_same_bytes_other_seed_differs(result: TrafficResult, tmp_path: Path) -> None:
    write_recording(tmp_path / "a", result.recording)
    write_recording(tmp_path / "b", simulate_traffic(CONFIG).recording)
    write_recording(
        tmp_path / "c", simulate_traffic(dataclasses.replace(CONFIG, seed=4)).recording
    )
    names = ["01_tracks.csv", "01_tracksMeta.csv", "01_recordingMeta.csv"]
    for name in names:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    assert (tmp_path / "a" / names[0]).read_bytes() != (tmp_path / "c" / names[0]).read_bytes()
    back = read_recording(tmp_path / "a", 1)  # the reader accepts what the simulator wrote
    assert back.track_ids == result.recording.track_ids


def test_traffic_is_collision_free_and_kinematics_plausible(result: TrafficResult) -> None:
    assert result.collisions == 0
    tracks = road_frame_tracks(result.recording)
    assert len(tracks) > 60  # about 6600 vehicles/h over 6 lanes, 40 s + the filled section
    assert {t.driving_direction for t in tracks.values()} == {1, 2}
    assert {t.vehicle_class for t in tracks.values()} == {"Car", "Truck"}
    vx = np.concatenate([t.vx for t in tracks.values()])
    vy = np.concatenate([t.vy for t in tracks.values()])
    ax = np.concatenate([t.ax for t in tracks.values()])
    ay = np.concatenate([t.ay for t in tracks.values()])
    assert vx.min() > 15.0
    assert vx.max() < 47.0  # highD-like free-flow speeds
    assert np.abs(vy).max() < 1.5  # docs/design.md lateral speed range
    assert ax.min() > -5.0
    assert ax.max() < 3.0  # docs/design.md acceleration range
    assert np.abs(ay).max() < 1.5
    # boxes of one lane never overlap: every recorded headway is positive
    t = result.recording.tracks
    assert np.all(t["dhw"][t["precedingId"] > 0] > 0)


def test_lane_changes_are_labelled_by_lane_id(result: TrafficResult) -> None:
    tracks = road_frame_tracks(result.recording)
    changes = [c for t in tracks.values() for c in lane_change_frames(t)]
    assert len(changes) == result.lane_changes
    assert result.lane_changes >= 10
    assert {m.name for *_, m in changes} == {"LEFT", "RIGHT"}
    for track in tracks.values():
        for frame, lane_from, lane_to, _ in lane_change_frames(track):
            assert abs(lane_to - lane_from) == 1
            k = track.index_of_frame(frame)
            assert abs(track.vy[k]) > 0.3  # the centre crosses a marking mid-change
        # trucks keep out of the leftmost lane (laneId 6 below, 4 above)
        if track.vehicle_class == "Truck":
            assert not set(track.lane_id.tolist()) & {4, 6}


def test_measurement_noise_moves_positions_only(result: TrafficResult) -> None:
    noisy = simulate_traffic(dataclasses.replace(CONFIG, measurement_noise=True)).recording
    clean = result.recording
    dx = noisy.tracks["x"] - clean.tracks["x"]
    assert 0.03 < float(np.std(dx)) < 0.07
    np.testing.assert_array_equal(noisy.tracks["xVelocity"], clean.tracks["xVelocity"])
    # lane ids come from the true positions: noise adds no spurious lane changes
    np.testing.assert_array_equal(noisy.tracks["laneId"], clean.tracks["laneId"])


def test_traffic_recording_with_noise_is_the_noisy_simulation() -> None:
    """The held-out / calibration recordings with noise (predict calibrate | calibration
    --noise-sigma) are the ones `simulate traffic --noise --noise-sigma` writes."""
    config = TrafficConfig(duration_s=6.0, seed=5, recording_id=7, measurement_noise=True,
                           position_noise_m=0.08)
    expected = simulate_traffic(config).recording
    noisy = traffic_recording(6.0, 5, 7, 0.08)
    clean = traffic_recording(6.0, 5, 7)
    for column in ("x", "y", "xVelocity"):
        np.testing.assert_array_equal(noisy.tracks[column], expected.tracks[column])
    assert 0.05 < float(np.std(noisy.tracks["y"] - clean.tracks["y"])) < 0.11
    np.testing.assert_array_equal(noisy.tracks["xVelocity"], clean.tracks["xVelocity"])


def test_bad_config_is_rejected() -> None:
    with pytest.raises(SimulationError, match="truck_share"):
        TrafficConfig(truck_share=1.5)
