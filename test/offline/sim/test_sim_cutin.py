"""The paper's cut-in outcomes and the highD recording the scenario writes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from reach_risk_ros.core.types import Maneuver
from reach_risk_ros.offline.highd.reader import read_recording, write_recording
from reach_risk_ros.offline.highd.road_frame import lane_change_frames, road_frame_tracks
from reach_risk_ros.offline.sim.cutin import (
    CUT_IN_ID,
    EGO_ID,
    CutInConfig,
    simulate_cutin,
    sweep_cutin,
)
from reach_risk_ros.offline.sim.errors import SimulationError


def test_30_25_crashes_near_5_s() -> None:
    result = simulate_cutin(CutInConfig(ego_speed_mps=30, cut_in_speed_mps=25))
    assert result.crash
    assert result.crash_time_s is not None
    assert 4.5 <= result.crash_time_s <= 5.5
    # the recording stops at the crash frame, where the boxes overlap
    tracks = road_frame_tracks(result.recording)
    ego, cut = tracks[EGO_ID], tracks[CUT_IN_ID]
    assert ego.frame[-1] == round(result.crash_time_s * 25) + 1
    assert abs(cut.x[-1] - ego.x[-1]) < 4.0
    assert abs(cut.y[-1] - ego.y[-1]) < 2.0
    assert abs(cut.x[-2] - ego.x[-2]) >= 4.0 or abs(cut.y[-2] - ego.y[-2]) >= 2.0


@pytest.mark.parametrize("cut_in_speed", [27.0, 28.0])
def test_30_27_and_30_28_do_not_crash(cut_in_speed: float) -> None:
    result = simulate_cutin(CutInConfig(ego_speed_mps=30, cut_in_speed_mps=cut_in_speed))
    assert not result.crash
    assert result.crash_time_s is None
    assert result.min_centre_distance_m > 4.0
    tracks = road_frame_tracks(result.recording)
    assert tracks[EGO_ID].frame.shape[0] == 251  # the full 10 s at 25 Hz


def test_scenario_geometry_at_lane_change_start(tmp_path: Path) -> None:
    result = simulate_cutin(CutInConfig(ego_speed_mps=30, cut_in_speed_mps=27))
    write_recording(tmp_path, result.recording)
    tracks = road_frame_tracks(read_recording(tmp_path, 1))
    ego, cut = tracks[EGO_ID], tracks[CUT_IN_ID]
    k = ego.index_of_frame(26)  # t = 1.0 s (frame 1 is t = 0)
    assert cut.x[k] - ego.x[k] == pytest.approx(15.0, abs=1e-3)  # written with 3 decimals
    assert ego.vx[0] == pytest.approx(30.0)
    assert cut.vx[0] == pytest.approx(27.0)
    assert (ego.length, ego.width, cut.length, cut.width) == (4.0, 2.0, 4.0, 2.0)
    assert set(ego.lane_id.tolist()) == {7}  # middle lane of the lower carriageway
    assert cut.lane_id[0] == 8
    assert cut.lane_id[-1] == 7
    ((frame, lane_from, lane_to, maneuver),) = lane_change_frames(cut)
    assert (lane_from, lane_to, maneuver) == (8, 7, Maneuver.LEFT)
    assert 26 < frame < 26 + 7.5 * 25
    np.testing.assert_allclose(cut.vy[:26], 0.0)
    assert cut.vy.max() == pytest.approx(1.875 * 3.75 / 7.5, rel=1e-2)
    # neighbours: before the change the cut-in car is ahead-right of the ego; after, ahead
    assert ego.right_preceding_id[k] == CUT_IN_ID
    assert cut.left_following_id[k] == EGO_ID
    last = -1
    assert ego.preceding_id[last] == CUT_IN_ID
    assert cut.following_id[last] == EGO_ID


def test_sweep_crashes_lie_in_a_speed_difference_band() -> None:
    results = sweep_cutin(range(20, 36))
    assert len(results) == 256
    crashes = {(int(ve), int(vs)) for ve, vs, crash, _ in results if crash}
    differences = {ve - vs for ve, vs in crashes}
    # the paper reports 4 <= ve - vs <= 6; this model's band is 5..7 (see bags/README.md)
    assert differences == {5, 6, 7}
    assert len(crashes) == 21
    assert (30, 25) in crashes
    assert (30, 27) not in crashes
    assert (30, 28) not in crashes
    times = [t for *_, crash, t in results if crash]
    assert all(t is not None and 3.0 < t < 6.0 for t in times)


def test_config_validation() -> None:
    with pytest.raises(SimulationError, match="whole number of frames"):
        CutInConfig(lane_change_start_s=1.01)
    with pytest.raises(SimulationError, match="initial speeds"):
        CutInConfig(ego_speed_mps=0.0)
