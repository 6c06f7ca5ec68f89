"""Table-4 position accuracy of an SFRS against the recorded future of the vehicle."""

from __future__ import annotations

from reach_risk_ros.core.sfrs.collision import position_accuracy
from reach_risk_ros.core.sfrs.estimator import SfrsEstimate
from reach_risk_ros.core.sfrs.grid import SfrsGrid
from reach_risk_ros.offline.highd.road_frame import RoadTrack


def true_offsets(track: RoadTrack, row: int, steps: int, dt_s: float,
                 frame_rate_hz: float) -> list[tuple[float, float]] | None:
    """(x, y) [m] of the vehicle at t + k dt minus at t, k = 1..steps (None past the track)."""
    every = round(dt_s * frame_rate_hz)
    last = row + steps * every
    if last >= track.frame.shape[0]:
        return None
    return [(float(track.x[row + k * every] - track.x[row]),
             float(track.y[row + k * every] - track.y[row])) for k in range(1, steps + 1)]


def accuracy_per_step(grid: SfrsGrid, estimate: SfrsEstimate,
                      offsets: list[tuple[float, float]]) -> list[float]:
    """SFRS mass on the five cells the vehicle really occupies, per step (fractions)."""
    return [float(v) for v in position_accuracy(grid, estimate.positions, offsets)]
