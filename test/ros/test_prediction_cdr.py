"""ros/prediction_cdr.py against rclpy's own CDR (de)serialisation of AccelPredictionArray.

Seeded random frames (0..40 predictions, 0..6 modes, uneven sequence lengths 0..8, NaN, inf,
-0.0, subnormals, ids up to 2**32 - 1, multi-byte and empty frame ids): bytes written here are
read by rclpy as the same message and rclpy's bytes are read here as the same frame, bit for
bit. Bad bytes (every truncation, random corruption, absurd counts, another encapsulation)
raise CdrError and nothing else.
"""

from __future__ import annotations

import math
import random
import struct

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from reach_risk_msgs.msg import AccelPredictionArray

from reach_risk_ros.core.types import AccelPrediction, Maneuver, ManeuverAccel, PredictionFrame
from reach_risk_ros.offline.bagio.msgdefs import build_typestore
from reach_risk_ros.ros.conversions import (
    prediction_frame_from_cdr,
    prediction_frame_from_msg,
    prediction_frame_to_msg,
)
from reach_risk_ros.ros.prediction_cdr import (
    CdrError,
    UnsupportedEncodingError,
    decode_predictions,
    encode_predictions,
)

_SPECIAL = (math.nan, math.inf, -math.inf, -0.0, 5e-324, 1.7976931348623157e308)
_NAMES = ("road", "", "map", "r\u00f6ad/\u8def", "x" * 37)


def _float(rng: random.Random) -> float:
    return rng.choice(_SPECIAL) if rng.random() < 0.05 else rng.uniform(-50.0, 50.0)


def _frame(rng: random.Random) -> PredictionFrame:
    predictions = []
    for _ in range(rng.choice((0, 1, 3, 12, 40))):
        modes = []
        for _ in range(rng.randint(0, 6)):
            steps = rng.choice((0, 1, 5, 5, 5, 8))
            fields = [tuple(_float(rng) for _ in range(rng.choice((steps, steps, 0, 3))))
                      for _ in range(6)]
            modes.append(ManeuverAccel(rng.choice(tuple(Maneuver)), *fields))
        object_id = rng.choice((0, 1, 2**31, 2**32 - 1, rng.randint(0, 99)))
        predictions.append(AccelPrediction(object_id, _float(rng), tuple(modes)))
    stamp = rng.choice((0, 1, 1_999_999_999, rng.randint(0, 2**40) * 1000, (2**31 - 1) * 10**9))
    return PredictionFrame(stamp, rng.choice(_NAMES), tuple(predictions))


def _bits(frame: PredictionFrame) -> tuple[object, ...]:
    """``frame`` with every float as its 8 bytes (NaN == NaN, -0.0 != 0.0)."""
    def b(x: float) -> bytes:
        return struct.pack("<d", x)
    return (frame.stamp_ns, frame.frame_id, tuple(
        (p.object_id, b(p.dt_s), tuple(
            (int(m.maneuver), *(tuple(b(v) for v in getattr(m, f)) for f in
                                ("probability", "mu_ax", "mu_ay", "sigma_ax", "sigma_ay", "rho")))
            for m in p.modes))
        for p in frame.predictions))


@pytest.mark.parametrize("seed", range(12))
def test_bytes_written_here_and_by_rclpy_read_back_as_the_same_frame(seed: int) -> None:
    rng = random.Random(seed)
    for _ in range(10):
        frame = _frame(rng)
        ours = encode_predictions(frame)
        by_rclpy = prediction_frame_from_msg(deserialize_message(ours, AccelPredictionArray))
        assert _bits(by_rclpy) == _bits(frame)
        theirs = serialize_message(prediction_frame_to_msg(frame))
        assert _bits(decode_predictions(theirs)) == _bits(frame)
        assert _bits(decode_predictions(ours)) == _bits(frame)
        assert len(ours) <= len(theirs)  # rclpy's buffer carries trailing bytes


def test_every_truncation_and_bad_header_raise_cdr_error() -> None:
    rng = random.Random(7)
    frame = _frame(rng)
    while len(frame.predictions) < 3:
        frame = _frame(rng)
    data = encode_predictions(frame)
    for cut in range(len(data)):
        with pytest.raises(CdrError):
            decode_predictions(data[:cut])
    with pytest.raises(UnsupportedEncodingError, match="little-endian"):
        decode_predictions(b"\x00\x00\x00\x00" + data[4:])  # big-endian CDR
    # absurd counts are refused before anything is allocated for them
    count_at = 4 + 12 + ((len(frame.frame_id.encode()) + 1 + 3) & ~3)
    huge = bytearray(data)
    huge[count_at:count_at + 4] = struct.pack("<I", 2**32 - 1)
    with pytest.raises(CdrError, match="cannot fit"):
        decode_predictions(bytes(huge))


def test_corrupted_bytes_give_a_frame_or_cdr_error_never_another_exception() -> None:
    rng = random.Random(11)
    outcomes = {"frame": 0, "refused": 0}
    for _ in range(300):
        data = bytearray(encode_predictions(_frame(rng)))
        for _ in range(rng.randint(1, 6)):
            if len(data) > 4:
                data[rng.randrange(4, len(data))] = rng.randrange(256)
        try:
            decode_predictions(bytes(data))
            outcomes["frame"] += 1
        except CdrError:
            outcomes["refused"] += 1
    assert outcomes["frame"] > 0
    assert outcomes["refused"] > 0


def test_values_outside_the_message_types_are_refused_when_writing() -> None:
    mode = ManeuverAccel(Maneuver.KEEP, (1.0,), (0.0,), (0.0,), (1.0,), (1.0,), (0.0,))
    with pytest.raises(CdrError):
        encode_predictions(PredictionFrame(0, "road", (AccelPrediction(2**32, 0.4, (mode,)),)))
    with pytest.raises(CdrError):
        encode_predictions(PredictionFrame(2**31 * 10**9, "road"))
    with pytest.raises(CdrError):
        encode_predictions(PredictionFrame(0, "\udc80"))  # a lone surrogate: not UTF-8
    odd = ManeuverAccel(7, (1.0,), (0.0,), (0.0,), (1.0,), (1.0,), (0.0,))  # type: ignore[arg-type]
    with pytest.raises(CdrError, match="maneuver 7"):
        encode_predictions(PredictionFrame(0, "road", (AccelPrediction(1, 0.4, (odd,)),)))


def test_another_encapsulation_is_read_by_rclpy() -> None:
    """Big-endian CDR (written by rosbags, an independent implementation) is not read here but
    handed to rclpy by the function sfrs_node uses. (A truncated big-endian message is
    rclpy's to judge: it printed "sequence size exceeds remaining buffer" and returned part of
    the message, here and in the node alike; DDS delivers whole samples.)"""
    typestore = build_typestore()
    name = "reach_risk_msgs/msg/AccelPredictionArray"
    frame = _frame(random.Random(3))
    while not frame.predictions:
        frame = _frame(random.Random(len(frame.frame_id) + 4))
    little = encode_predictions(frame)
    message = typestore.deserialize_cdr(little, name)
    big = bytes(typestore.serialize_cdr(message, name, little_endian=False))
    assert big[:2] == b"\x00\x00"
    with pytest.raises(UnsupportedEncodingError):
        decode_predictions(big)
    assert _bits(prediction_frame_from_cdr(big)) == _bits(frame)
    assert _bits(prediction_frame_from_cdr(little)) == _bits(frame)
