"""The ``reach_risk_msgs`` definitions as text, and a rosbags typestore built from them.

Bags are read and written with rosbags (pure Python, no rclpy), so the typestore is generated
from the same ``.msg`` text that ``msg_defs/`` compiles for rclpy; the round-trip tests check
that both encodings are byte-compatible.
"""

from __future__ import annotations

from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from reach_risk_ros.core import resources
from reach_risk_ros.core.errors import ReachRiskError

MSG_PACKAGE = "reach_risk_msgs"

#: Message names in dependency order (a message's field types precede it).
MESSAGE_NAMES: tuple[str, ...] = (
    "ObjectTrack",
    "ObjectTrackArray",
    "RoadGeometry",
    "ManeuverAccel",
    "AccelPrediction",
    "AccelPredictionArray",
    "BrsGate",
    "BrsGateArray",
    "CollisionRisk",
    "CollisionRiskArray",
)


class MessageDefinitionError(ReachRiskError):
    """The ``.msg`` files of reach_risk_msgs cannot be found or parsed."""


def msg_dir() -> Path:
    """Directory holding ``ObjectTrack.msg`` etc.: msg_defs/msg of the source tree, else
    share/reach_risk_msgs/msg of an install (``core.resources``: install prefix, ament index,
    sys.prefix)."""
    try:
        return resources.share_file("msg/ObjectTrack.msg", MSG_PACKAGE).parent
    except resources.ResourceNotFoundError as err:
        raise MessageDefinitionError(
            f"reach_risk_msgs .msg files not found: {err}") from err


def message_definitions() -> dict[str, str]:
    """Full type name (``reach_risk_msgs/msg/ObjectTrack``) -> ``.msg`` text."""
    directory = msg_dir()
    return {
        f"{MSG_PACKAGE}/msg/{name}": (directory / f"{name}.msg").read_text(encoding="utf-8")
        for name in MESSAGE_NAMES
    }


def build_typestore() -> Typestore:
    """rosbags typestore: ROS 2 Jazzy's standard types plus every reach_risk_msgs type."""
    store = get_typestore(Stores.ROS2_JAZZY)
    for typename, text in message_definitions().items():
        try:
            store.register(get_types_from_msg(text, typename))
        except Exception as err:  # rosbags raises several parser error types
            raise MessageDefinitionError(f"cannot parse {typename}: {err}") from err
    return store
