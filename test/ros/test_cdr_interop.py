"""Every reach_risk_msgs type: rclpy CDR <-> rosbags CDR, field for field.

A message is filled with seeded random values in rclpy, serialised by rclpy, decoded by a rosbags
typestore generated from the msg_defs/msg/*.msg text, re-encoded by rosbags and decoded by rclpy
again. This is what makes bags written with rosbags readable by the nodes and vice versa.
"""

from __future__ import annotations

import importlib
import random
import string
from typing import Any

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from reach_risk_ros.offline.bagio.msgdefs import MESSAGE_NAMES, build_typestore

_INT_RANGES = {
    "int8": (-(2**7), 2**7 - 1), "uint8": (0, 2**8 - 1), "octet": (0, 255),
    "int16": (-(2**15), 2**15 - 1), "uint16": (0, 2**16 - 1),
    "int32": (-(2**31), 2**31 - 1), "uint32": (0, 2**32 - 1),
    "int64": (-(2**63), 2**63 - 1), "uint64": (0, 2**64 - 1),
}


def _message_class(type_name: str) -> Any:
    package, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


def _random_value(type_name: str, rng: random.Random, empty_sequences: bool) -> Any:
    if type_name.startswith("sequence<"):
        inner = type_name[len("sequence<"):-1]
        count = 0 if empty_sequences else rng.randint(1, 3)
        return [_random_value(inner, rng, empty_sequences) for _ in range(count)]
    if type_name == "double":
        return rng.uniform(-1e4, 1e4)
    if type_name == "float":
        return float(np.float32(rng.uniform(-1e3, 1e3)))
    if type_name == "boolean":
        return rng.random() < 0.5
    if type_name == "string":
        alphabet = string.ascii_letters + "_-/ "
        return "".join(rng.choice(alphabet) for _ in range(rng.randint(0, 12)))
    if type_name in _INT_RANGES:
        low, high = _INT_RANGES[type_name]
        return rng.randint(low, high)
    return _random_message(type_name, rng, empty_sequences)


def _random_message(type_name: str, rng: random.Random, empty_sequences: bool = False) -> Any:
    cls = _message_class(type_name)
    msg = cls()
    for field, field_type in cls.get_fields_and_field_types().items():
        setattr(msg, field, _random_value(field_type, rng, empty_sequences))
    return msg


def _assert_same(rcl: Any, rbag: Any, path: str) -> int:
    """Compare an rclpy message with a rosbags object recursively; returns leaves compared."""
    if hasattr(rcl, "get_fields_and_field_types"):
        leaves = 0
        for field in rcl.get_fields_and_field_types():
            leaves += _assert_same(getattr(rcl, field), getattr(rbag, field), f"{path}.{field}")
        return leaves
    if isinstance(rcl, list | tuple) or (hasattr(rcl, "__len__") and not isinstance(rcl, str)):
        assert len(rcl) == len(rbag), path
        pairs = enumerate(zip(rcl, rbag, strict=True))
        return sum(_assert_same(a, b, f"{path}[{i}]") for i, (a, b) in pairs)
    if isinstance(rcl, float):
        assert float(rbag) == rcl, path  # exact: CDR stores the same IEEE bits
    else:
        assert rbag == rcl, path
    return 1


@pytest.fixture(scope="module")
def typestore() -> Any:
    return build_typestore()


@pytest.mark.parametrize("name", MESSAGE_NAMES)
def test_rclpy_rosbags_round_trip(name: str, typestore: Any) -> None:
    """rclpy builds and serialises, rosbags decodes and re-encodes, rclpy decodes again."""
    type_name = f"reach_risk_msgs/{name}"
    rosbags_name = f"reach_risk_msgs/msg/{name}"
    original = _random_message(type_name, random.Random(name))

    rclpy_bytes = serialize_message(original)
    decoded = typestore.deserialize_cdr(rclpy_bytes, rosbags_name)
    leaves = _assert_same(original, decoded, name)
    assert leaves >= len(original.get_fields_and_field_types())

    rosbags_bytes = bytes(typestore.serialize_cdr(decoded, rosbags_name))
    # Same layout; rclpy (Fast CDR) leaves alignment padding uninitialised, rosbags zeroes it,
    # so the lengths agree but padding bytes may not. Everything else is compared by decoding.
    assert len(rosbags_bytes) == len(rclpy_bytes)
    again = deserialize_message(rosbags_bytes, _message_class(type_name))
    assert again == original


@pytest.mark.parametrize("name", MESSAGE_NAMES)
def test_empty_sequences_rosbags_to_rclpy(name: str, typestore: Any) -> None:
    """Empty arrays (e.g. the belief of a SAFE_BY_BRS risk): what rosbags writes, rclpy reads."""
    type_name = f"reach_risk_msgs/{name}"
    rosbags_name = f"reach_risk_msgs/msg/{name}"
    original = _random_message(type_name, random.Random(name), empty_sequences=True)
    as_rosbags = typestore.deserialize_cdr(
        bytes(typestore.serialize_cdr(_to_rosbags(original, typestore), rosbags_name)),
        rosbags_name,
    )
    _assert_same(original, as_rosbags, name)
    rosbags_bytes = bytes(typestore.serialize_cdr(as_rosbags, rosbags_name))
    assert deserialize_message(rosbags_bytes, _message_class(type_name)) == original


@pytest.mark.xfail(
    strict=True,
    reason="known platform limitation: rclpy's serialize_message (Fast CDR 2.2.5 type support) "
    "sizes its buffer with alignment after empty sequences and returns the padded length; "
    "rosbags' strict size check then rejects it. Bags must therefore be written from "
    "rosbags-encoded data, never from rclpy's raw bytes of messages with empty arrays.",
)
def test_empty_sequence_rclpy_bytes_rejected_by_rosbags(typestore: Any) -> None:
    original = _random_message("reach_risk_msgs/ManeuverAccel", random.Random(0), True)
    typestore.deserialize_cdr(serialize_message(original), "reach_risk_msgs/msg/ManeuverAccel")


def _to_rosbags(msg: Any, typestore: Any) -> Any:
    """Recursively build the rosbags object of an rclpy message (arrays as numpy)."""
    type_name = _rosbags_type_name(msg)
    cls = typestore.types[type_name]
    kwargs = {}
    for field, field_type in msg.get_fields_and_field_types().items():
        value = getattr(msg, field)
        if field_type.startswith("sequence<") and "/" in field_type:
            kwargs[field] = [_to_rosbags(v, typestore) for v in value]
        elif field_type.startswith("sequence<"):
            dtypes = {"double": np.float64, "float": np.float32, "uint8": np.uint8}
            dtype = dtypes[field_type[len("sequence<"):-1]]
            kwargs[field] = np.asarray(value, dtype=dtype)
        elif "/" in field_type:
            kwargs[field] = _to_rosbags(value, typestore)
        else:
            kwargs[field] = value
    return cls(**kwargs)


def _rosbags_type_name(msg: Any) -> str:
    module = type(msg).__module__.split(".")[0]
    return f"{module}/msg/{type(msg).__name__}"


def test_every_message_file_is_covered(typestore: Any) -> None:
    """MESSAGE_NAMES lists exactly the .msg files of msg_defs (none forgotten)."""
    from reach_risk_ros.offline.bagio.msgdefs import msg_dir

    on_disk = sorted(p.stem for p in msg_dir().glob("*.msg"))
    assert on_disk == sorted(MESSAGE_NAMES)


def test_constants_match(typestore: Any) -> None:
    """Status constants agree between rclpy, rosbags and the core enums."""
    from reach_risk_msgs.msg import BrsGate, CollisionRisk, ManeuverAccel

    from reach_risk_ros.core.types import GateStatus, Maneuver, RiskStatus

    pairs = [(CollisionRisk, RiskStatus), (BrsGate, GateStatus), (ManeuverAccel, Maneuver)]
    for cls, enum in pairs:
        rbag = typestore.types[f"reach_risk_msgs/msg/{cls.__name__}"]
        for member in enum:
            assert getattr(cls, member.name) == member.value
            assert getattr(rbag, member.name) == member.value
