"""QoS profiles of every topic, in one place so that publishers and subscribers match.

Streams are RELIABLE / VOLATILE / KEEP_LAST: a risk monitor must not lose a frame silently
between its own nodes, and replays must be deterministic. A consumer that prefers best effort
can still subscribe (best-effort readers match reliable writers). `/road` is latched
(TRANSIENT_LOCAL, depth 1): it is published once and late joiners still get it.

Inputs can be overridden per node at start (issue 15, item 7): every input subscription is
created with ``QoSOverridingOptions.with_default_policies()``, so rclpy declares the read-only
parameters ``qos_overrides.<topic>.subscription.{reliability,history,depth}`` (``<topic>`` the
fully resolved name, e.g. ``/tracks`` or ``/ns/tracks`` under a namespace). A tracker that
publishes best effort cannot reach a reliable reader (DDS: the reader asks for more than the
writer offers); ``-p qos_overrides./tracks.subscription.reliability:=best_effort`` makes the
reader best effort, which matches reliable and best-effort writers alike. An incompatible
publisher is counted (``incompatible_publishers`` on the input's ``/diagnostics`` status) and
logged with the parameter to set.

QoS event handlers (issue 14, item 3): rclpy gives every publisher and subscription two
handlers by default (incompatible QoS, incompatible type, each logging a warning), and each is
a waitable that its executor adds to the wait set it rebuilds on every wake-up. sfrs_node had
18 of them. Measured with ``reach-risk bench executor``: one wake-up of sfrs_node's executor
costs about twice the CPU with the defaults. So the package's publishers and subscriptions
keep one handler each where it tells a user something (an input's incompatible publishers,
counted and logged; an output's incompatible subscribers, logged by
:class:`IncompatibleSubscribers`) and none on /risk_markers and /diagnostics. A publisher or
subscriber of the wrong *type* is not logged by our side (DDS does not match it; the stale
input's /diagnostics status and the other side's own warning show it).
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rclpy.event_handler import (
    PublisherEventCallbacks,
    QoSOfferedIncompatibleQoSInfo,
    QoSRequestedIncompatibleQoSInfo,
    SubscriptionEventCallbacks,
)
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_policy_name_from_kind,
)
from rclpy.qos_overriding_options import QoSOverridingOptions
from rclpy.subscription import Subscription

from reach_risk_ros.ros.input_watch import InputWatch

STREAM_DEPTH = 50

#: /tracks, /ego_plan, /predictions, /brs_gate, /collision_risk, /collision_alert, /risk_markers
STREAM_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: /road (RoadGeometry): published once, kept for late joiners
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

#: /clock during replays
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: /diagnostics
DIAGNOSTICS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

LATCHED_TOPICS = frozenset({"/road"})


def qos_for(topic: str) -> QoSProfile:
    """The profile of a topic of this package (streams unless listed as latched)."""
    if topic in LATCHED_TOPICS:
        return LATCHED_QOS
    if topic == "/clock":
        return CLOCK_QOS
    if topic == "/diagnostics":
        return DIAGNOSTICS_QOS
    return STREAM_QOS


#: True: publishers and input subscriptions get rclpy's default event handlers (two each) as
#: before issue 14; only ``reach-risk bench executor`` sets it, for its same-run baseline.
RCLPY_DEFAULT_EVENT_HANDLERS = False


def override_parameter(topic: str, policy: str = "reliability") -> str:
    """Name of the QoS override parameter of an input subscription (resolved topic name)."""
    return f"qos_overrides.{topic}.subscription.{policy}"


class IncompatiblePublishers:
    """Counts publishers whose QoS cannot match an input subscription, logs the fix."""

    def __init__(self, node: Node, topic: str, warn: Callable[[str, str], bool]) -> None:
        self.count = 0
        self.last_policy = ""
        self._node = node
        self._topic = topic
        self._warn = warn  # WarnThrottle.warn: throttled by the current warn_throttle_s

    def __call__(self, event: QoSRequestedIncompatibleQoSInfo) -> None:
        self.count = int(event.total_count)
        self.last_policy = qos_policy_name_from_kind(event.last_policy_kind)
        topic = self._node.resolve_topic_name(self._topic)
        hint = (f" (a best-effort publisher? start the node with -p "
                f"{override_parameter(topic)}:=best_effort)"
                if self.last_policy == "RELIABILITY" else "")
        self._warn(f"incompatible_qos {topic}",
                   f"{self.count} publisher(s) on {topic} offer an incompatible QoS "
                   f"({self.last_policy}): nothing from them is received{hint}")


def create_input_subscription(node: Node, msg_type: Any, topic: str,
                              callback: Callable[..., None], qos_topic: str, *,
                              incompatible: IncompatiblePublishers | None = None,
                              depth: int | None = None, raw: bool = False) -> Subscription:
    """An input subscription with the package's QoS for ``qos_topic``, overridable by the
    ``qos_overrides.<topic>.subscription.*`` parameters; ``incompatible`` counts mismatches;
    ``depth`` replaces the profile's KEEP_LAST depth (the default of the override parameter);
    ``raw``: the callback gets the message's CDR bytes, not a message object.

    The profile is copied: rclpy writes the overrides into the profile it is given, which
    would otherwise change the shared module-level profiles for every later publisher.
    """
    events = (SubscriptionEventCallbacks(incompatible_qos=incompatible,
                                         use_default_callbacks=RCLPY_DEFAULT_EVENT_HANDLERS)
              if incompatible else None)
    profile = copy.copy(qos_for(qos_topic))
    if depth is not None:
        profile.depth = depth
    return node.create_subscription(
        msg_type, topic, callback, profile,
        event_callbacks=events, raw=raw,
        qos_overriding_options=QoSOverridingOptions.with_default_policies())


class IncompatibleSubscribers:
    """Logs a subscriber of an output whose requested QoS this publisher cannot offer (it gets
    nothing), with the policy; ``count`` is the total so far (DDS's count)."""

    def __init__(self, node: Node, topic: str) -> None:
        self.count = 0
        self._node = node
        self._topic = topic

    def __call__(self, event: QoSOfferedIncompatibleQoSInfo) -> None:
        self.count = int(event.total_count)
        policy = qos_policy_name_from_kind(event.last_policy_kind)
        self._node.get_logger().warning(
            f"{self.count} subscriber(s) of {self._node.resolve_topic_name(self._topic)} request "
            f"a QoS this publisher does not offer ({policy}): they receive nothing (profiles: "
            f"reach_risk_ros/ros/qos.py)")


def create_output_publisher(node: Node, msg_type: Any, topic: str, qos_topic: str, *,
                            watch_subscribers: bool = True,
                            on_incompatible: Callable[[QoSOfferedIncompatibleQoSInfo], None]
                            | None = None) -> Publisher:
    """A publisher with the package's QoS for ``qos_topic`` and one QoS event handler: an
    incompatible subscriber is logged (:class:`IncompatibleSubscribers`, or ``on_incompatible``)
    when ``watch_subscribers``, else none (rclpy's two default handlers are never added)."""
    if RCLPY_DEFAULT_EVENT_HANDLERS:
        return node.create_publisher(msg_type, topic, qos_for(qos_topic))
    handler = (on_incompatible or IncompatibleSubscribers(node, topic)) if watch_subscribers \
        else None
    events = PublisherEventCallbacks(incompatible_qos=handler, use_default_callbacks=False)
    return node.create_publisher(msg_type, topic, qos_for(qos_topic), event_callbacks=events)


@dataclass
class WatchedInput:
    """One input of a node: its staleness watch (with the incompatible-publisher count in its
    /diagnostics details), the counter and the subscription."""

    watch: InputWatch
    incompatible: IncompatiblePublishers
    subscription: Subscription


def watched_input(node: Node, msg_type: Any, topic: str, callback: Callable[..., None],
                  qos_topic: str, *, watch: InputWatch, warn: Callable[[str, str], bool],
                  depth: int | None = None, raw: bool = False) -> WatchedInput:
    """The subscription of :func:`create_input_subscription` plus what every node keeps per
    input: QoS mismatches counted (and warned about through ``warn``) and shown in ``watch``'s
    /diagnostics status as ``incompatible_publishers``."""
    incompatible = IncompatiblePublishers(node, topic, warn)
    watch.details = lambda: {"incompatible_publishers": incompatible.count}
    subscription = create_input_subscription(node, msg_type, topic, callback, qos_topic,
                                             incompatible=incompatible, depth=depth,
                                             raw=raw)
    return WatchedInput(watch, incompatible, subscription)
