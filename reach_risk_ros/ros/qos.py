"""QoS profiles of every topic, in one place so that publishers and subscribers match.

Streams are RELIABLE / VOLATILE / KEEP_LAST: a risk monitor must not lose a frame silently
between its own nodes, and replays must be deterministic. A consumer that prefers best effort
can still subscribe (best-effort readers match reliable writers). `/road` is latched
(TRANSIENT_LOCAL, depth 1): it is published once and late joiners still get it.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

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
