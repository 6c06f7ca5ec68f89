"""QoS event handlers of the package's publishers and input subscriptions (issue 14, item 3).

Each handler is a waitable that rclpy's executor adds to the wait set it rebuilds on every
wake-up, so the package keeps one per output that a user can subscribe to (an incompatible
subscriber is reported) and one per input (incompatible publishers are counted), instead of
rclpy's two defaults on every publisher and subscription. Real DDS in one process: a reader
that requests TRANSIENT_LOCAL from a VOLATILE writer is incompatible.
"""

from __future__ import annotations

import time
from typing import Any

import pytest

rclpy = pytest.importorskip("rclpy")
reach_risk_msgs = pytest.importorskip("reach_risk_msgs")

from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from reach_risk_msgs.msg import CollisionRiskArray  # noqa: E402

from reach_risk_ros.ros import qos  # noqa: E402


@pytest.fixture
def context() -> Any:
    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.shutdown(context=ctx)


def test_an_output_reports_an_incompatible_subscriber_with_one_handler(context: Any) -> None:
    node = rclpy.create_node("qos_events_pub", context=context)
    peer = rclpy.create_node("qos_events_sub", context=context)
    seen: list[Any] = []
    pub = qos.create_output_publisher(node, CollisionRiskArray, "/qos_events_risk",
                                      "/collision_risk", on_incompatible=seen.append)
    quiet = qos.create_output_publisher(node, CollisionRiskArray, "/qos_events_markers",
                                        "/risk_markers", watch_subscribers=False)
    assert len(pub.event_handlers) == 1  # rclpy's defaults would be 2
    assert len(quiet.event_handlers) == 0
    latched_reader = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL)
    peer.create_subscription(CollisionRiskArray, "/qos_events_risk", lambda _m: None,
                             latched_reader)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(peer)
    deadline = time.monotonic() + 20.0
    while not seen and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    executor.shutdown(timeout_sec=0.0)
    assert seen, "the incompatible subscriber was not reported"
    assert seen[-1].total_count >= 1
    assert qos.qos_policy_name_from_kind(seen[-1].last_policy_kind) == "DURABILITY"


def test_rclpy_defaults_switch_restores_two_handlers(context: Any) -> None:
    node = rclpy.create_node("qos_events_defaults", context=context)
    qos.RCLPY_DEFAULT_EVENT_HANDLERS = True
    try:
        pub = qos.create_output_publisher(node, CollisionRiskArray, "/qos_events_d",
                                          "/collision_risk")
    finally:
        qos.RCLPY_DEFAULT_EVENT_HANDLERS = False
    assert len(pub.event_handlers) == 2
