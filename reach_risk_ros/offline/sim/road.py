"""The simulated highway's layout, in highD's image frame (y downwards).

Three lanes per direction, 3.75 m wide, a 3 m median, a 420 m long section (highD's drone
views cover about 400-420 m). Upper carriageway (drivingDirection 1, towards -x): laneIds 2, 3,
4 top to bottom; lower carriageway (drivingDirection 2, towards +x): laneIds 6, 7, 8.
"""

from __future__ import annotations

from dataclasses import dataclass

from reach_risk_ros.offline.highd.road_frame import direction_signs
from reach_risk_ros.offline.sim.errors import SimulationError


@dataclass(frozen=True)
class RoadLayout:
    """Lane markings (image y [m]) and the recorded section's extent along x [m]."""

    upper_lane_markings: tuple[float, ...] = (10.0, 13.75, 17.5, 21.25)
    lower_lane_markings: tuple[float, ...] = (24.25, 28.0, 31.75, 35.5)
    section_start_m: float = 0.0
    section_end_m: float = 420.0

    @property
    def lanes_per_direction(self) -> int:
        """Lanes of each carriageway."""
        return len(self.lower_lane_markings) - 1

    def markings(self, driving_direction: int) -> tuple[float, ...]:
        """Image-frame markings of a carriageway, top to bottom."""
        if driving_direction == 1:
            return self.upper_lane_markings
        if driving_direction == 2:
            return self.lower_lane_markings
        raise SimulationError(f"drivingDirection must be 1 or 2, got {driving_direction}")

    def lane_ids(self, driving_direction: int) -> tuple[int, ...]:
        """highD laneIds of a carriageway ordered from its rightmost to its leftmost lane."""
        n_upper = len(self.upper_lane_markings)
        if driving_direction == 1:  # image-top lane is the rightmost of -x travel
            return tuple(range(2, 2 + n_upper - 1))
        if driving_direction == 2:  # image-bottom lane is the rightmost of +x travel
            first = n_upper + 2
            return tuple(reversed(range(first, first + len(self.lower_lane_markings) - 1)))
        raise SimulationError(f"drivingDirection must be 1 or 2, got {driving_direction}")

    def lane_centre_road_y(self, driving_direction: int, lane_index: int) -> float:
        """Road-frame y [m] of a lane's centre; lane_index 0 = rightmost lane."""
        markings = self.markings(driving_direction)
        n = len(markings) - 1
        if not 0 <= lane_index < n:
            raise SimulationError(f"lane index {lane_index} outside 0..{n - 1}")
        _, s_y = direction_signs(driving_direction)
        # rightmost lane = image-top for direction 1 (s_y = +1) and image-bottom for 2
        k = lane_index if driving_direction == 1 else n - 1 - lane_index
        return float(s_y * (markings[k] + markings[k + 1]) / 2.0)

    def lane_width_m(self, driving_direction: int, lane_index: int) -> float:
        """Width [m] of a lane (lane_index 0 = rightmost)."""
        markings = self.markings(driving_direction)
        n = len(markings) - 1
        k = lane_index if driving_direction == 1 else n - 1 - lane_index
        return float(markings[k + 1] - markings[k])

    def section_road_x(self, driving_direction: int) -> tuple[float, float]:
        """(start, end) of the section in road-frame x of a direction, start < end."""
        s_x, _ = direction_signs(driving_direction)
        a, b = s_x * self.section_start_m, s_x * self.section_end_m
        return (min(a, b), max(a, b))
