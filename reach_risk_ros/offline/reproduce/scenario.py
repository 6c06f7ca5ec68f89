"""highD-format recording -> core ``Frame``/``RoadGeometry``/``EgoPlan`` for the experiments.

The same conversion the bag converter does (:mod:`reach_risk_ros.offline.bagio.highd_bag`), into
core types instead of messages: road frame of the ego's driving direction, box centres; every
other vehicle of that direction in the frame; the ego plan is the ego's recorded future (poses
every ``plan_step_s`` up to ``plan_horizon_s`` later; shorter near the end of the track).
Frames are taken every ``step_s`` (a whole number of recording frames).
"""

from __future__ import annotations

from dataclasses import dataclass

from reach_risk_ros.core.types import EgoPlan, Frame, PlanPose, RoadGeometry
from reach_risk_ros.offline.highd.reader import Recording
from reach_risk_ros.offline.highd.road_frame import (
    RoadTrack,
    frame_stamp_ns,
    road_frame_tracks,
    road_lane_markings,
)
from reach_risk_ros.offline.reproduce.errors import ReproduceError

FRAME_ID = "road"


@dataclass(frozen=True)
class Scenario:
    """Frames of one ego (oldest first), their plans (same order) and the road."""

    frames: tuple[Frame, ...]
    plans: tuple[EgoPlan, ...]
    road: RoadGeometry
    tracks: dict[int, RoadTrack]


def scenario_from_recording(
    recording: Recording,
    ego_id: int,
    *,
    step_s: float = 0.2,
    plan_step_s: float = 0.2,
    plan_horizon_s: float = 2.0,
    max_distance_m: float | None = None,
) -> Scenario:
    """Frames every ``step_s`` over the ego's life (ReproduceError for an unknown ego)."""
    tracks = road_frame_tracks(recording)
    if ego_id not in tracks:
        raise ReproduceError(
            f"ego id {ego_id} is not a track of recording {recording.recording_id}")
    rate = recording.frame_rate_hz
    every = max(1, round(step_s * rate))
    plan_every = max(1, round(plan_step_s * rate))
    horizon = round(plan_horizon_s * rate)
    ego = tracks[ego_id]
    others = [t for i, t in sorted(tracks.items())
              if i != ego_id and t.driving_direction == ego.driving_direction]
    frames: list[Frame] = []
    plans: list[EgoPlan] = []
    for row in range(0, ego.frame.shape[0], every):
        frame_no = int(ego.frame[row])
        stamp = frame_stamp_ns(frame_no, rate)
        objects = []
        for other in others:
            k = frame_no - int(other.frame[0])
            if not 0 <= k < other.frame.shape[0]:
                continue
            if max_distance_m is not None and abs(other.x[k] - ego.x[row]) > max_distance_m:
                continue
            objects.append(other.track_at(k))
        frames.append(Frame(stamp, FRAME_ID, ego.track_at(row), tuple(objects)))
        future = range(row, min(row + horizon, ego.frame.shape[0] - 1) + 1, plan_every)
        plans.append(EgoPlan(stamp, FRAME_ID, tuple(
            PlanPose(frame_stamp_ns(int(ego.frame[r]), rate), float(ego.x[r]), float(ego.y[r]))
            for r in future)))
    road = RoadGeometry(frames[0].stamp_ns, FRAME_ID,
                        road_lane_markings(recording, ego.driving_direction),
                        float(recording.speed_limit_mps))
    return Scenario(tuple(frames), tuple(plans), road, tracks)
