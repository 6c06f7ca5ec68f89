"""Off-centre lane keepers of the traffic simulator (issue 18): the offset holds, no lane change
is labelled for them, determinism, and the option off leaves recordings byte for byte as before."""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import numpy as np
import pytest

from reach_risk_ros.offline.highd.reader import write_recording
from reach_risk_ros.offline.highd.road_frame import lane_change_frames, road_frame_tracks
from reach_risk_ros.offline.sim.errors import SimulationError
from reach_risk_ros.offline.sim.traffic import TrafficConfig, TrafficResult, simulate_traffic

CONFIG = TrafficConfig(duration_s=40.0, seed=3, warmup_s=20.0, offcentre_share=0.3)

#: sha256 over the file names and bytes of the recording of TrafficConfig(duration_s=20,
#: seed=5, recording_id=7) without / with measurement noise, computed with the simulator as it
#: was before the off-centre option (commit fba8295)
BEFORE = {False: "ef2c8ed53a9a044dbda56e2e448ca1c4bc4269ea724f396545c9291deb688c1e",
          True: "16893d0fb6cebf210532b6826040f92946547dc80e00dc7968a6ace6d17cc1e6"}


@pytest.fixture(scope="module")
def result() -> TrafficResult:
    return simulate_traffic(CONFIG)


def _digest(directory: Path) -> str:
    h = hashlib.sha256()
    for f in sorted(directory.iterdir()):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


@pytest.mark.parametrize("noise", [False, True])
def test_option_off_writes_the_recordings_of_before(noise: bool, tmp_path: Path) -> None:
    config = TrafficConfig(duration_s=20.0, seed=5, recording_id=7, measurement_noise=noise)
    write_recording(tmp_path, simulate_traffic(config).recording)
    assert _digest(tmp_path) == BEFORE[noise]


def test_keepers_hold_their_offset_and_never_change_lanes(result: TrafficResult) -> None:
    layout = CONFIG.road()
    tracks = road_frame_tracks(result.recording)
    keepers = result.offcentre_tracks
    share = len(keepers) / len(tracks)
    assert 0.15 < share < 0.45  # 30 % drawn per vehicle
    lo, hi = CONFIG.offcentre_m
    offsets = np.array(list(keepers.values()))
    assert np.abs(offsets).min() >= lo - 1e-9
    assert np.abs(offsets).max() > 1.4  # the geometry test's 1.5-1.7 m are in the range
    assert (offsets > 0).any()
    assert (offsets < 0).any()
    slack = CONFIG.offcentre_drift_m[1] + CONFIG.lateral_wander_m[1]
    for tid, offset in keepers.items():
        track = tracks[tid]
        centres = np.array([layout.lane_centre_road_y(track.driving_direction, k)
                            for k in range(layout.lanes_per_direction)])
        lane = int(np.argmin(np.abs(centres - track.y[0])))
        deviation = track.y - centres[lane]
        assert np.all(np.abs(deviation - offset) <= slack + 0.01), tid
        assert np.abs(deviation).max() <= hi + 0.01  # the box centre stays inside the lane
        assert lane_change_frames(track) == []
        assert len(set(track.lane_id.tolist())) == 1
        assert float(result.recording.tracks_meta[tid]["numLaneChanges"]) == 0.0
    # the others still change lanes
    assert result.lane_changes >= 5


def test_offcentre_traffic_is_deterministic_and_collision_free(result: TrafficResult,
                                                               tmp_path: Path) -> None:
    assert result.collisions == 0
    again = simulate_traffic(CONFIG)
    assert again.offcentre_tracks == result.offcentre_tracks
    write_recording(tmp_path / "a", result.recording)
    write_recording(tmp_path / "b", again.recording)
    assert _digest(tmp_path / "a") == _digest(tmp_path / "b")
    other = simulate_traffic(dataclasses.replace(CONFIG, seed=4))
    assert other.offcentre_tracks != result.offcentre_tracks


def test_bad_offcentre_config_is_rejected() -> None:
    with pytest.raises(SimulationError, match="offcentre_share"):
        TrafficConfig(offcentre_share=1.2)
    with pytest.raises(SimulationError, match="half the narrowest lane width"):
        TrafficConfig(offcentre_share=0.1, offcentre_m=(0.5, 1.9))
