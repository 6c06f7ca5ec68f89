"""Between rclpy messages and rosbags: type lookup and re-encoding for bag recording.

rclpy's own CDR bytes are not safe to store for rosbags readers (messages with empty arrays are
rejected, see README "Known platform limitations"), so recorded messages are converted field by
field into rosbags objects and encoded by rosbags.
"""

from __future__ import annotations

import importlib
from typing import Any

import numpy as np
from rosbags.typesys.store import Typestore

_ARRAY_DTYPES: dict[str, Any] = {
    "double": np.float64, "float": np.float32, "int8": np.int8, "uint8": np.uint8,
    "octet": np.uint8, "int16": np.int16, "uint16": np.uint16, "int32": np.int32,
    "uint32": np.uint32, "int64": np.int64, "uint64": np.uint64, "boolean": np.bool_,
}


def message_class(msgtype: str) -> Any:
    """``pkg/msg/Name`` (rosbag2 style) or ``pkg/Name`` (rclpy style) -> the rclpy class."""
    parts = msgtype.split("/")
    package, name = parts[0], parts[-1]
    return getattr(importlib.import_module(f"{package}.msg"), name)


def rosbags_type_name(msg: Any) -> str:
    """rosbag2 type name (``pkg/msg/Name``) of an rclpy message."""
    return f"{type(msg).__module__.split('.')[0]}/msg/{type(msg).__name__}"


def to_rosbags(msg: Any, typestore: Typestore) -> Any:
    """Recursively build the rosbags object equal to an rclpy message."""
    cls = typestore.types[rosbags_type_name(msg)]
    kwargs: dict[str, Any] = {}
    for field, field_type in msg.get_fields_and_field_types().items():
        value = getattr(msg, field)
        if field_type.startswith("sequence<") or "[" in field_type:
            inner = field_type[len("sequence<"):-1] if field_type.startswith("sequence<") else (
                field_type.split("[")[0])
            if "/" in inner:
                kwargs[field] = [to_rosbags(v, typestore) for v in value]
            elif inner == "string":
                kwargs[field] = list(value)
            else:
                kwargs[field] = np.asarray(value, dtype=_ARRAY_DTYPES[inner])
        elif "/" in field_type:
            kwargs[field] = to_rosbags(value, typestore)
        else:
            kwargs[field] = value
    return cls(**kwargs)


def encode_for_bag(msg: Any, typestore: Typestore) -> tuple[str, bytes]:
    """(rosbag2 type name, rosbags CDR bytes) of an rclpy message."""
    typename = rosbags_type_name(msg)
    return typename, bytes(typestore.serialize_cdr(to_rosbags(msg, typestore), typename))
