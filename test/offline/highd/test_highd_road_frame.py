"""Road-frame convention on hand-computed cases for both driving directions."""

from __future__ import annotations

import numpy as np
import pytest

from reach_risk_ros.core.types import Maneuver
from reach_risk_ros.offline.highd.errors import HighDConsistencyError
from reach_risk_ros.offline.highd.reader import Recording
from reach_risk_ros.offline.highd.road_frame import (
    image_to_road,
    lane_change_maneuver,
    road_frame_tracks,
    road_lane_markings,
    road_to_image,
)


def test_direction_2_lower_lanes_hand_computed(recording: Recording) -> None:
    car = road_frame_tracks(recording)[1]
    assert car.driving_direction == 2
    assert (car.length, car.width, car.vehicle_class) == (4.5, 1.8, "Car")
    # upper-left corner (100, 21), box 4.5 x 1.8 -> centre (102.25, 21.9); road y = -21.9
    assert car.x[0] == pytest.approx(102.25)
    assert car.y[0] == pytest.approx(-21.9)
    assert car.vx[0] == pytest.approx(30.0)
    assert car.vy[0] == pytest.approx(0.5)  # moving up the image = to the left of +x travel
    assert car.ax[0] == pytest.approx(0.25)
    assert car.ay[0] == pytest.approx(0.1)
    np.testing.assert_array_equal(car.frame, [1, 2, 3])
    np.testing.assert_array_equal(car.lane_id, [6, 6, 6])
    assert road_lane_markings(recording, 2) == pytest.approx((-27.5, -23.75, -20.0))
    markings = road_lane_markings(recording, 2)
    assert markings[1] < car.y[0] < markings[2]  # lane 6 = image y 20..23.75, the leftmost


def test_direction_1_upper_lanes_hand_computed(recording: Recording) -> None:
    truck = road_frame_tracks(recording)[2]
    assert truck.driving_direction == 1
    assert (truck.length, truck.width, truck.vehicle_class) == (12.0, 2.5, "Truck")
    # corner (300, 13), box 12 x 2.5 -> centre (306, 14.25); road x = -306, y = +14.25
    assert truck.x[0] == pytest.approx(-306.0)
    assert truck.y[0] == pytest.approx(14.25)
    assert truck.vx[0] == pytest.approx(25.0)  # image xVelocity -25 is forward travel
    assert truck.vy[0] == pytest.approx(0.4)  # down the image = to the left of -x travel
    assert truck.ax[0] == pytest.approx(0.5)
    assert truck.ay[0] == pytest.approx(0.2)
    assert road_lane_markings(recording, 1) == pytest.approx((8.5, 12.25, 16.0))
    assert truck.index_of_frame(3) == 1
    with pytest.raises(KeyError, match="has no frame 1"):
        truck.index_of_frame(1)


def test_x_increases_along_travel_in_both_directions(recording: Recording) -> None:
    for track in road_frame_tracks(recording).values():
        dx_dt = np.diff(track.x) * recording.frame_rate_hz
        np.testing.assert_allclose(dx_dt, track.vx[1:], rtol=0, atol=1e-9)
        assert np.all(track.vx > 0)


def test_transform_is_an_involution_and_right_handed() -> None:
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=5), rng.normal(size=5)
    for direction in (1, 2):
        xr, yr = image_to_road(x, y, direction)
        np.testing.assert_array_equal(road_to_image(xr, yr, direction), (x, y))
        # image frame (y down) is left-handed; the map flips exactly one axis
        s = image_to_road(np.array([1.0]), np.array([1.0]), direction)
        assert s[0][0] * s[1][0] == -1.0
    with pytest.raises(HighDConsistencyError, match="drivingDirection must be 1 or 2, got 3"):
        image_to_road(x, y, 3)


@pytest.mark.parametrize(
    ("direction", "lane_from", "lane_to", "maneuver"),
    [
        (2, 7, 6, Maneuver.LEFT),  # lower lanes 6,7,8 top to bottom; 6 is next to the median
        (2, 7, 8, Maneuver.RIGHT),
        (1, 3, 4, Maneuver.LEFT),  # upper lanes 2,3,4; 4 is next to the median
        (1, 3, 2, Maneuver.RIGHT),
        (1, 3, 3, Maneuver.KEEP),
    ],
)
def test_lane_change_maneuver(
    direction: int, lane_from: int, lane_to: int, maneuver: Maneuver
) -> None:
    assert lane_change_maneuver(direction, lane_from, lane_to) is maneuver


def test_road_lane_markings_rejects_bad_direction(recording: Recording) -> None:
    with pytest.raises(HighDConsistencyError, match="got 0"):
        road_lane_markings(recording, 0)
