"""highD recording -> rosbag2 MCAP bag with ``/tracks``, ``/road`` and ``/ego_plan``.

Works unchanged on real highD files and on the project's simulated recordings.

- ``/tracks`` (``reach_risk_msgs/msg/ObjectTrackArray``), one message per frame of the chosen
  range in which the ego exists: the ego and every other vehicle of the ego's driving direction
  present in that frame (optionally only those within ``max_distance_m`` of the ego along x),
  sorted by id, in the road frame of that direction
  (:mod:`reach_risk_ros.offline.highd.road_frame`: x along travel, y to the left, box centres;
  drivingDirection 1 mirrored). Vehicles of the other carriageway are left out: they live in
  another road frame, behind the median.
- ``/road`` (``reach_risk_msgs/msg/RoadGeometry``), once, at the first frame's stamp, latched
  (TRANSIENT_LOCAL, depth 1 in the recorded offered QoS): the ego direction's lane markings in
  the road frame (ascending) and the speed limit [m/s] (-1 none).
- ``/ego_plan`` (``nav_msgs/msg/Path``), one per frame: highD has no planner, so the "plan" is
  the ego's recorded future, poses at the current frame and every ``plan_step_s`` up to
  ``plan_horizon_s`` (2 s) later, each pose stamped with its own future frame's time,
  orientation = heading atan2(vy, vx) about z. Near the end of the ego's track the plan is
  shorter (only recorded frames are used).

Stamps come from frame numbers only: stamp = recording start + (frame - 1) / frameRate [s]
(highD frames count from 1, so the first frame of a recording is at the recording start; the
simulators' and the paper's time axis is stamp - recording start). highD files carry no
date, so the recording start is a fixed, made-up one, :data:`RECORDING_START_NS`
(2024-05-23 00:00:00 UTC, the day ROS 2 Jazzy was released): a stamp of 0 means "unset" in ROS
(``rclpy.time.Time()``, a ``/clock`` that has not started), and a bag should look like a
recording, whose stamps are wall-clock times. Header stamp = bag log time. At one stamp the
messages are written in the order /road, /ego_plan, /tracks.
``frame_id`` of every header and pose is :data:`ROAD_FRAME_ID`.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from reach_risk_ros.offline.bagio.errors import ConversionError
from reach_risk_ros.offline.bagio.writer import TopicSpec, write_bag
from reach_risk_ros.offline.highd.reader import Recording
from reach_risk_ros.offline.highd.road_frame import (
    NS_PER_S,
    RoadTrack,
    frame_stamp_ns,
    road_frame_tracks,
    road_lane_markings,
)

ROAD_FRAME_ID = "road"
RECORDING_START_NS = 1_716_422_400 * NS_PER_S  # 2024-05-23T00:00:00Z: stamp of highD frame 1
TRACKS_TOPIC = "/tracks"
ROAD_TOPIC = "/road"
PLAN_TOPIC = "/ego_plan"
TOPICS = (
    TopicSpec(ROAD_TOPIC, "reach_risk_msgs/msg/RoadGeometry", latched=True),
    TopicSpec(PLAN_TOPIC, "nav_msgs/msg/Path"),
    TopicSpec(TRACKS_TOPIC, "reach_risk_msgs/msg/ObjectTrackArray"),
)
_NEIGHBOUR_FIELDS = (
    "preceding_id", "following_id", "left_preceding_id", "left_alongside_id",
    "left_following_id", "right_preceding_id", "right_alongside_id", "right_following_id",
)  # fmt: skip


@dataclass(frozen=True)
class ConvertConfig:
    """What to put in the bag; frames are highD frame numbers (inclusive, None = ego's life)."""

    start_frame: int | None = None
    end_frame: int | None = None
    duration_s: float | None = None
    plan_horizon_s: float = 2.0
    plan_step_s: float = 0.2
    max_distance_m: float | None = None
    overwrite: bool = False
    recording_start_ns: int = RECORDING_START_NS


@dataclass(frozen=True)
class ConvertResult:
    """What was written: the ego, the frame range and the message count per topic."""

    ego_id: int
    first_frame: int
    last_frame: int
    topic_counts: dict[str, int]

    @property
    def messages(self) -> int:
        """Total number of messages."""
        return sum(self.topic_counts.values())


def neighbour_fraction(track: RoadTrack) -> float:
    """Fraction of the track's frames with at least one highD neighbour id set."""
    has = np.zeros(track.frame.shape[0], dtype=bool)
    for name in _NEIGHBOUR_FIELDS:
        has |= getattr(track, name) > 0
    return float(has.mean())


def choose_ego(tracks: dict[int, RoadTrack], min_fraction: float = 0.5) -> int:
    """``--ego auto``: the longest-lived car that has a neighbour in at least ``min_fraction``
    of its frames (ties: lower id); trucks only when no car qualifies (the risk model's ego is a
    car); if no track qualifies, the track with the highest fraction."""
    if not tracks:
        raise ConversionError("the recording has no tracks")
    fractions = {i: neighbour_fraction(t) for i, t in tracks.items()}
    eligible = [i for i, f in fractions.items() if f >= min_fraction]
    if eligible:
        return min(
            eligible,
            key=lambda i: (tracks[i].vehicle_class != "Car", -tracks[i].frame.shape[0], i),
        )
    return min(fractions, key=lambda i: (-fractions[i], i))


class _Builder:
    """Builds rosbags message objects from road-frame tracks."""

    def __init__(self, typestore: Any) -> None:
        t = typestore.types
        self.Time = t["builtin_interfaces/msg/Time"]
        self.Header = t["std_msgs/msg/Header"]
        self.ObjectTrack = t["reach_risk_msgs/msg/ObjectTrack"]
        self.ObjectTrackArray = t["reach_risk_msgs/msg/ObjectTrackArray"]
        self.RoadGeometry = t["reach_risk_msgs/msg/RoadGeometry"]
        self.Path = t["nav_msgs/msg/Path"]
        self.PoseStamped = t["geometry_msgs/msg/PoseStamped"]
        self.Pose = t["geometry_msgs/msg/Pose"]
        self.Point = t["geometry_msgs/msg/Point"]
        self.Quaternion = t["geometry_msgs/msg/Quaternion"]

    def header(self, stamp_ns: int) -> Any:
        sec, nanosec = divmod(stamp_ns, NS_PER_S)
        return self.Header(stamp=self.Time(sec=sec, nanosec=nanosec), frame_id=ROAD_FRAME_ID)

    def track(self, track: RoadTrack, row: int) -> Any:
        t = track.track_at(row)
        return self.ObjectTrack(
            id=t.id, x=t.x, y=t.y, vx=t.vx, vy=t.vy, ax=t.ax, ay=t.ay,
            length=t.length, width=t.width, lane_id=t.lane_id,
        )

    def pose(self, track: RoadTrack, row: int, stamp_ns: int) -> Any:
        yaw = math.atan2(float(track.vy[row]), float(track.vx[row]))
        return self.PoseStamped(
            header=self.header(stamp_ns),
            pose=self.Pose(
                position=self.Point(x=float(track.x[row]), y=float(track.y[row]), z=0.0),
                orientation=self.Quaternion(
                    x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0)
                ),
            ),
        )


def recording_messages(
    recording: Recording,
    ego_id: int,
    options: ConvertConfig,
    typestore: Any,
) -> tuple[int, int, Iterator[tuple[str, int, Any]]]:
    """(first frame, last frame, messages in write order) for one ego."""
    tracks = road_frame_tracks(recording)
    if ego_id not in tracks:
        raise ConversionError(
            f"ego id {ego_id} is not a track of recording {recording.recording_id}"
        )
    ego = tracks[ego_id]
    first = (
        int(ego.frame[0])
        if options.start_frame is None
        else max(options.start_frame, int(ego.frame[0]))
    )
    last = (
        int(ego.frame[-1])
        if options.end_frame is None
        else min(options.end_frame, int(ego.frame[-1]))
    )
    if options.duration_s is not None:
        last = min(last, first + round(options.duration_s * recording.frame_rate_hz) - 1)
    if first > last:
        raise ConversionError(
            f"ego {ego_id} exists in frames {ego.frame[0]}..{ego.frame[-1]}; the requested range "
            f"{options.start_frame}..{options.end_frame} does not overlap it"
        )
    if options.recording_start_ns < 0:
        raise ConversionError("recording_start_ns must be >= 0")
    if options.plan_step_s <= 0 or options.plan_horizon_s < 0:
        raise ConversionError("plan_step_s must be > 0 and plan_horizon_s >= 0")
    rate = recording.frame_rate_hz
    step_frames = max(1, round(options.plan_step_s * rate))
    horizon_frames = round(options.plan_horizon_s * rate)
    same_direction = [
        t
        for i, t in sorted(tracks.items())
        if i != ego_id and t.driving_direction == ego.driving_direction
    ]
    markings = np.asarray(road_lane_markings(recording, ego.driving_direction), dtype=np.float64)
    build = _Builder(typestore)
    start_ns = options.recording_start_ns

    def stamp_of(frame: int) -> int:
        return start_ns + frame_stamp_ns(frame, rate)

    def generate() -> Iterator[tuple[str, int, Any]]:
        first_stamp = stamp_of(first)
        yield (
            ROAD_TOPIC,
            first_stamp,
            build.RoadGeometry(
                header=build.header(first_stamp),
                lane_markings=markings,
                speed_limit=float(recording.speed_limit_mps),
            ),
        )
        for frame in range(first, last + 1):
            stamp = stamp_of(frame)
            row = ego.index_of_frame(frame)
            future = range(row, min(row + horizon_frames, ego.frame.shape[0] - 1) + 1, step_frames)
            poses = [build.pose(ego, r, stamp_of(int(ego.frame[r]))) for r in future]
            yield PLAN_TOPIC, stamp, build.Path(header=build.header(stamp), poses=poses)
            objects = []
            for other in same_direction:
                k = frame - int(other.frame[0])
                if not 0 <= k < other.frame.shape[0]:
                    continue
                if (
                    options.max_distance_m is not None
                    and abs(float(other.x[k]) - float(ego.x[row])) > options.max_distance_m
                ):
                    continue
                objects.append(build.track(other, k))
            yield (
                TRACKS_TOPIC,
                stamp,
                build.ObjectTrackArray(
                    header=build.header(stamp), ego=build.track(ego, row), objects=objects
                ),
            )

    return first, last, generate()


def convert_recording(
    recording: Recording,
    ego_id: int,
    out: Path,
    options: ConvertConfig | None = None,
) -> ConvertResult:
    """Write the bag of ``recording`` seen from ``ego_id`` to the directory ``out``."""
    from reach_risk_ros.offline.bagio.msgdefs import build_typestore

    options = options or ConvertConfig()
    typestore = build_typestore()
    first, last, messages = recording_messages(recording, ego_id, options, typestore)
    counts = write_bag(Path(out), TOPICS, messages, typestore, overwrite=options.overwrite)
    return ConvertResult(ego_id=ego_id, first_frame=first, last_frame=last, topic_counts=counts)
