"""A test-side rclpy client of the running pipeline: publish frames, collect every output."""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Path as PathMsg
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from reach_risk_msgs.msg import (
    AccelPredictionArray,
    BrsGateArray,
    CollisionRiskArray,
    ObjectTrackArray,
    RoadGeometry,
)

from reach_risk_ros.core.types import EgoPlan, Frame, GateFrame, PlanPose, RiskFrame, Track
from reach_risk_ros.core.types import RoadGeometry as CoreRoad
from reach_risk_ros.ros import conversions as conv
from reach_risk_ros.ros.qos import qos_for

MARKINGS = (-5.625, -1.875, 1.875, 5.625)


class PipelineClient:
    """Publishes /tracks (+ /ego_plan, /road) and records /collision_risk, /brs_gate, ..."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node("test_pipeline_client", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.risks: dict[int, RiskFrame] = {}
        self.risk_arrival: dict[int, float] = {}
        # per output stamp: (frames_skipped, frames_lost) since the previous output
        self.skip_counts: dict[int, tuple[int, int]] = {}
        self.gates: dict[int, GateFrame] = {}
        self.prediction_stamps: set[int] = set()
        self.diagnostics: dict[str, list[Any]] = defaultdict(list)
        # /collision_risk heartbeats (monitor_status != OK: no frame computed), in arrival order
        self.heartbeats: list[tuple[float, CollisionRiskArray]] = []
        n = self.node
        n.create_subscription(CollisionRiskArray, "/collision_risk", self._on_risk,
                              qos_for("/collision_risk"))
        n.create_subscription(BrsGateArray, "/brs_gate",
                              lambda m: self.gates.__setitem__(
                                  conv.stamp_to_ns(m.header.stamp), conv.gate_frame_from_msg(m)),
                              qos_for("/brs_gate"))
        n.create_subscription(AccelPredictionArray, "/predictions",
                              lambda m: self.prediction_stamps.add(
                                  conv.stamp_to_ns(m.header.stamp)),
                              qos_for("/predictions"))
        n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag,
                              qos_for("/diagnostics"))
        self.tracks = n.create_publisher(ObjectTrackArray, "/tracks", qos_for("/tracks"))
        self.plan = n.create_publisher(PathMsg, "/ego_plan", qos_for("/ego_plan"))
        self.road = n.create_publisher(RoadGeometry, "/road", qos_for("/road"))

    def _on_risk(self, msg: CollisionRiskArray) -> None:
        if conv.is_heartbeat(msg):
            self.heartbeats.append((time.monotonic(), msg))
            return
        frame = conv.risk_frame_from_msg(msg)
        self.risks[frame.stamp_ns] = frame
        self.skip_counts[frame.stamp_ns] = (int(msg.frames_skipped), int(msg.frames_lost))
        self.risk_arrival.setdefault(frame.stamp_ns, time.monotonic())

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            self.diagnostics[status.name].append(status)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def wait_for_pipeline(self, timeout_s: float = 120.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if (self.tracks.get_subscription_count() >= 3
                    and all(self.node.count_publishers(t) >= 1
                            for t in ("/collision_risk", "/brs_gate", "/predictions"))):
                self.road.publish(conv.road_to_msg(CoreRoad(0, "road", MARKINGS, -1.0)))
                self.spin_for(1.5)
                return
            self.executor.spin_once(timeout_sec=0.1)
        raise AssertionError("pipeline nodes did not appear")

    def send(self, frame: Frame, plan: EgoPlan | None = None) -> None:
        if plan is not None:
            self.plan.publish(conv.ego_plan_to_msg(plan))
        self.tracks.publish(conv.frame_to_msg(frame))
        self.executor.spin_once(timeout_sec=0)

    def wait_risk(self, stamp_ns: int, timeout_s: float = 10.0) -> RiskFrame:
        deadline = time.monotonic() + timeout_s
        while stamp_ns not in self.risks:
            if time.monotonic() > deadline:
                raise AssertionError(f"no /collision_risk for stamp {stamp_ns} in {timeout_s} s")
            self.executor.spin_once(timeout_sec=0.01)
        return self.risks[stamp_ns]

    def wait_prediction(self, stamp_ns: int, timeout_s: float = 10.0) -> None:
        """Until predictor_node has published /predictions for this /tracks stamp (it answers
        every frame it takes), so that a test's next frame meets a predictor that kept up: a
        loaded machine (cold caches right after start) can otherwise leave a frame without a
        prediction, which the SFRS answers with its documented HSRS fallback."""
        deadline = time.monotonic() + timeout_s
        while stamp_ns not in self.prediction_stamps:
            if time.monotonic() > deadline:
                raise AssertionError(f"no /predictions for stamp {stamp_ns} in {timeout_s} s")
            self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


ClientT = TypeVar("ClientT", bound=PipelineClient)


def connected(factory: Callable[[], ClientT]) -> Iterator[ClientT]:
    """A fixture's client: ``factory()`` connected to the pipeline (``/road`` published),
    yielded, and closed after."""
    client = factory()
    client.wait_for_pipeline()
    yield client
    client.close()


def cv_plan(stamp_ns: int, ego: Track) -> EgoPlan:
    """Constant-velocity plan of the ego over 2.4 s (poses every 0.2 s)."""
    return EgoPlan(stamp_ns, "road", tuple(
        PlanPose(stamp_ns + k * 200_000_000, ego.x + ego.vx * 0.2 * k, ego.y + ego.vy * 0.2 * k)
        for k in range(13)))
