"""convert-highd coordinates on hand-computed cases for both driving directions."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from reach_risk_ros.offline.bagio.errors import BagError, ConversionError
from reach_risk_ros.offline.bagio.highd_bag import (
    RECORDING_START_NS,
    ConvertConfig,
    choose_ego,
    convert_recording,
)
from reach_risk_ros.offline.highd.reader import read_recording, write_recording
from reach_risk_ros.offline.highd.road_frame import road_frame_tracks
from reach_risk_ros.offline.sim.recording import SimTrack, build_recording
from reach_risk_ros.offline.sim.road import RoadLayout

N = 60  # frames 1..60, 2.4 s


def _track(
    track_id: int, direction: int, x0: float, y: float, *, v: float, length: float
) -> SimTrack:
    k = np.arange(N, dtype=np.float64)
    return SimTrack(
        track_id=track_id,
        driving_direction=direction,
        vehicle_class="Car",
        length=length,
        width=2.0,
        first_frame=1,
        x=x0 + v * k / 25.0,
        y=np.full(N, y),
        vx=np.full(N, v),
        vy=np.zeros(N),
        ax=np.zeros(N),
        ay=np.zeros(N),
    )


@pytest.fixture
def data_dir(tmp_path: Path) -> Path:
    """Two cars per direction, road-frame input; the test checks the image-frame CSV by hand."""
    layout = RoadLayout()
    tracks = [
        _track(1, 2, 100.0, -29.875, v=30.0, length=4.0),  # lower middle lane (image y 28..31.75)
        _track(2, 2, 130.0, -26.125, v=25.0, length=5.0),  # lower left lane, ahead
        _track(
            3, 1, -300.0, 15.625, v=25.0, length=4.0
        ),  # upper middle lane (image y 13.75..17.5)
        _track(4, 1, -280.0, 11.875, v=20.0, length=4.0),  # upper right lane, ahead
    ]
    recording = build_recording(4, layout, tracks, 25.0, speed_limit_mps=120 / 3.6)
    write_recording(tmp_path, recording)
    return tmp_path


def test_highd_csv_holds_the_image_frame_by_hand(data_dir: Path) -> None:
    rec = read_recording(data_dir, 4)
    t = rec.tracks
    row = rec.track_rows(3).start  # direction 1: image x = -x_road, y = y_road
    assert t["x"][row] == pytest.approx(300.0 - 2.0)  # corner = centre - length/2
    assert t["y"][row] == pytest.approx(15.625 - 1.0)
    assert t["xVelocity"][row] == pytest.approx(-25.0)
    assert t["laneId"][row] == 3
    row = rec.track_rows(1).start  # direction 2: image x = x_road, y = -y_road
    assert t["x"][row] == pytest.approx(98.0)
    assert t["y"][row] == pytest.approx(29.875 - 1.0)
    assert t["xVelocity"][row] == pytest.approx(30.0)
    assert t["laneId"][row] == 7
    assert t["leftPrecedingId"][row] == 2  # lane 6 is left of +x travel
    assert t["rightPrecedingId"][rec.track_rows(3).start] == 4  # lane 2 is right of -x travel
    assert rec.speed_limit_mps == pytest.approx(120 / 3.6, abs=1e-3)


@pytest.mark.parametrize(
    ("ego", "expected_x0", "expected_y", "vx", "other", "markings"),
    [
        (1, 100.0, -29.875, 30.0, 2, (-35.5, -31.75, -28.0, -24.25)),
        (3, -300.0, 15.625, 25.0, 4, (10.0, 13.75, 17.5, 21.25)),
    ],
)
def test_bag_coordinates_both_directions(  # noqa: PLR0917
    data_dir: Path,
    tmp_path: Path,
    ego: int,
    expected_x0: float,
    expected_y: float,
    vx: float,
    other: int,
    markings: tuple[float, ...],
    read_rosbags: Any,
    read_mcap: Any,
) -> None:
    rec = read_recording(data_dir, 4)
    bag = tmp_path / f"bag_{ego}"
    result = convert_recording(rec, ego, bag, ConvertConfig())
    assert result.topic_counts == {"/road": 1, "/ego_plan": N, "/tracks": N}
    connections, messages = read_rosbags(bag)
    tracks = [m for topic, _, m in messages if topic == "/tracks"]
    first = tracks[0]
    assert first.ego.id == ego
    assert first.ego.x == pytest.approx(expected_x0)
    assert first.ego.y == pytest.approx(expected_y)
    assert first.ego.vx == pytest.approx(vx)
    assert first.ego.vy == 0.0
    assert [o.id for o in first.objects] == [other]  # the other carriageway is left out
    assert tracks[25].ego.x == pytest.approx(expected_x0 + vx * 1.0, abs=1e-3)
    (road,) = [m for topic, _, m in messages if topic == "/road"]
    np.testing.assert_allclose(road.lane_markings, markings)
    assert road.speed_limit == pytest.approx(120 / 3.6, abs=1e-3)
    qos = connections["/road"].ext.offered_qos_profiles[0]
    assert (qos.durability.name, qos.depth) == ("TRANSIENT_LOCAL", 1)
    plans = [m for topic, _, m in messages if topic == "/ego_plan"]
    plan = plans[0]
    assert len(plan.poses) == 11  # t, t+0.2, ..., t+2.0
    stamps = [p.header.stamp.sec * 10**9 + p.header.stamp.nanosec for p in plan.poses]
    assert stamps == [RECORDING_START_NS + k * 200_000_000 for k in range(11)]
    assert plan.poses[-1].pose.position.x == pytest.approx(expected_x0 + 2.0 * vx, abs=1e-3)
    assert plan.poses[0].pose.orientation.w == pytest.approx(1.0)
    assert len(plans[-1].poses) == 1  # the last frame has no recorded future
    # the independent decoder agrees
    decoded = read_mcap(bag)
    assert len(decoded) == 2 * N + 1
    mcap_first = next(m for topic, _, _, m in decoded if topic == "/tracks")
    assert mcap_first.ego.x == first.ego.x
    assert mcap_first.objects[0].id == other


def test_stamps_come_from_frame_numbers(data_dir: Path, tmp_path: Path, read_rosbags: Any) -> None:
    rec = read_recording(data_dir, 4)
    bag = tmp_path / "bag"
    convert_recording(rec, 1, bag, ConvertConfig(start_frame=11, duration_s=1.0))
    _, messages = read_rosbags(bag)
    times = [t for topic, t, _ in messages if topic == "/tracks"]
    # frame 1 is the recording start, 2024-05-23T00:00:00Z, never the "unset" stamp 0
    assert RECORDING_START_NS == 1_716_422_400_000_000_000
    assert times == [RECORDING_START_NS + (f - 1) * 40_000_000 for f in range(11, 36)]
    headers = [m.header.stamp for topic, _, m in messages if topic == "/tracks"]
    assert [h.sec * 10**9 + h.nanosec for h in headers] == times
    # another recording start moves every stamp by the same amount
    other = tmp_path / "other"
    convert_recording(rec, 1, other, ConvertConfig(start_frame=11, duration_s=1.0,
                                                    recording_start_ns=5 * 10**9))
    _, shifted = read_rosbags(other)
    assert [t for topic, t, _ in shifted if topic == "/tracks"] == [
        t - RECORDING_START_NS + 5 * 10**9 for t in times
    ]
    with pytest.raises(ConversionError, match="recording_start_ns"):
        convert_recording(rec, 1, tmp_path / "neg", ConvertConfig(recording_start_ns=-1))


def test_ego_choice_and_errors(data_dir: Path, tmp_path: Path) -> None:
    rec = read_recording(data_dir, 4)
    assert choose_ego(road_frame_tracks(rec)) == 1  # all live 60 frames; lowest id wins
    with pytest.raises(ConversionError, match="ego id 9 is not a track"):
        convert_recording(rec, 9, tmp_path / "x")
    with pytest.raises(ConversionError, match="does not overlap"):
        convert_recording(rec, 1, tmp_path / "x", ConvertConfig(start_frame=100))
    convert_recording(rec, 1, tmp_path / "bag")
    with pytest.raises(BagError, match="exists"):
        convert_recording(rec, 1, tmp_path / "bag")
    (tmp_path / "plain").mkdir()
    with pytest.raises(BagError, match="not a bag"):
        convert_recording(rec, 1, tmp_path / "plain", ConvertConfig(overwrite=True))
    assert not math.isnan(rec.speed_limit_mps)
