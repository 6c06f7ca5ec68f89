"""``/predictions`` (``reach_risk_msgs/AccelPredictionArray``) as CDR bytes, read and written
without rclpy's message objects (issue 14, item 3: message costs).

Why: a 30-vehicle /predictions message holds 30 x 6 modes x 6 float64[] sequences. rclpy
builds a Python message object and an ``array('d')`` for each of them when it deserialises and
again when it serialises, and the conversions to and from the core types walk them once more:
``reach-risk bench stages`` timed 1.5 ms (deserialise) + 0.8 ms (convert) in sfrs_node and
0.8 ms (convert) + 0.5 ms (serialise) in predictor_node per 30-vehicle frame. Here each
sequence is one ``struct.unpack_from`` straight into the tuple the core type holds, and one
``struct.pack_into`` from it. The nodes publish the bytes (``Publisher.publish(bytes)``) and
subscribe with ``raw=True``; on the wire nothing changes (the same type, the same bytes as
rclpy's serialisation but for the padding, which is zero here and unspecified there).

The encoding is what the ROS 2 middleware puts on the wire for this type (classic CDR, XCDR1,
little-endian; encapsulation header ``00 01 00 00``): every primitive is aligned to its own
size, counted from the first byte after the 4-byte encapsulation header; a string is a uint32
length that includes its terminating NUL, then the bytes and the NUL; a sequence is a uint32
count, then its elements. Field order as in the .msg files:

    AccelPredictionArray: Header (int32 sec, uint32 nanosec, string frame_id),
                          AccelPrediction[] predictions
    AccelPrediction:      uint32 object_id, float64 dt, ManeuverAccel[] modes
    ManeuverAccel:        uint8 maneuver, float64[] probability, mu_ax, mu_ay, sigma_ax,
                          sigma_ay, rho

Another encapsulation raises :class:`UnsupportedEncodingError` (sfrs_node then lets rclpy read the
bytes: ``conversions.prediction_frame_from_cdr``); anything else wrong (a truncated or
inconsistent buffer, an unknown maneuver) raises :class:`CdrError` (a ValueError: the node
counts and logs the message as bad input);
:func:`decode_predictions` never reads past the buffer and never allocates more than the
buffer could hold. Trailing bytes after the last field are allowed (rclpy's own buffers carry
some). Checked against rclpy's ``serialize_message`` / ``deserialize_message`` in
``test/ros/test_prediction_cdr.py``. This module imports no rclpy and no message package.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from operator import itemgetter
from typing import Any

from reach_risk_ros.core.errors import ReachRiskError
from reach_risk_ros.core.types import AccelPrediction, Maneuver, ManeuverAccel, PredictionFrame

#: Encapsulation header of little-endian classic CDR (what the ROS 2 middleware writes here).
CDR_LE_HEADER = b"\x00\x01\x00\x00"
_NS_PER_S = 1_000_000_000
_FIELDS = ("probability", "mu_ax", "mu_ay", "sigma_ax", "sigma_ay", "rho")
_U32 = struct.Struct("<I")
_HEADER = struct.Struct("<iII")  # sec, nanosec, frame_id length
_MANEUVERS = tuple(Maneuver)
_DOUBLES: dict[int, struct.Struct] = {}


class CdrError(ReachRiskError, ValueError):
    """Bytes that are not a little-endian CDR ``AccelPredictionArray`` of this layout."""


class UnsupportedEncodingError(CdrError):
    """Another encapsulation than little-endian classic CDR (big-endian, XCDR2): not read
    here; ``conversions.prediction_frame_from_cdr`` hands such bytes to rclpy."""


def _doubles(count: int) -> struct.Struct:
    """The (cached) little-endian struct of ``count`` float64."""
    codec = _DOUBLES.get(count)
    if codec is None:
        if len(_DOUBLES) > 256:  # counts come from the wire: never grow unbounded
            _DOUBLES.clear()
        codec = _DOUBLES[count] = struct.Struct(f"<{count}d")
    return codec


def decode_predictions(data: bytes | bytearray | memoryview) -> PredictionFrame:
    """CDR bytes of an ``AccelPredictionArray`` (encapsulation header first) -> the core
    ``PredictionFrame`` that ``conversions.prediction_frame_from_msg`` gives for the same
    message. Raises :class:`CdrError` (module docstring)."""
    view = memoryview(data)
    if view.nbytes < 4 or bytes(view[:2]) != CDR_LE_HEADER[:2]:
        raise UnsupportedEncodingError("not little-endian CDR (encapsulation header is not 00 01)")
    buf = view[4:]
    end = buf.nbytes
    try:
        sec, nanosec, length = _HEADER.unpack_from(buf, 0)
        pos = 12
        if length < 1 or pos + length > end or buf[pos + length - 1] != 0:
            raise CdrError(f"bad header.frame_id string (length {length})")
        frame_id = bytes(buf[pos:pos + length - 1]).decode("utf-8")
        pos = (pos + length + 3) & ~3
        (count,) = _U32.unpack_from(buf, pos)
        pos += 4
        if count * 16 > end - pos:  # each prediction takes at least 16 bytes
            raise CdrError(f"{count} predictions cannot fit in {end} bytes")
        predictions = []
        for _ in range(count):
            pos = (pos + 3) & ~3
            (object_id,) = _U32.unpack_from(buf, pos)
            pos = (pos + 4 + 7) & ~7
            (dt_s,) = _doubles(1).unpack_from(buf, pos)
            (n_modes,) = _U32.unpack_from(buf, pos + 8)
            pos += 12
            if n_modes * 28 > end - pos:  # a mode takes at least 1 + 3 + 6 * 4 bytes
                raise CdrError(f"{n_modes} modes cannot fit in {end} bytes")
            modes = []
            for _ in range(n_modes):
                mode, pos = _decode_mode(buf, pos, end)
                modes.append(mode)
            predictions.append(AccelPrediction(object_id, dt_s, tuple(modes)))
    except (struct.error, IndexError) as err:  # a read past the end
        raise CdrError(f"truncated AccelPredictionArray: {err}") from None
    except UnicodeDecodeError as err:
        raise CdrError(f"header.frame_id is not UTF-8: {err}") from None
    return PredictionFrame(sec * _NS_PER_S + nanosec, frame_id, tuple(predictions))


def _decode_mode(buf: memoryview, pos: int, end: int) -> tuple[ManeuverAccel, int]:
    """One ManeuverAccel at ``pos`` (4-aligned) -> it and the position after it. Six
    sequences of one length (what the predictor publishes) are read by one cached struct;
    anything else field by field."""
    if n_max := (end - pos) // 8:  # (bounds the cache key; a real n is checked below)
        (n,) = _U32.unpack_from(buf, pos + 4)
    else:
        n = 0
    uniform = _uniform_mode(pos % 8, n) if n <= n_max else None
    if uniform is not None and pos + uniform[0].size <= end:
        layout, counts, sequences = uniform
        raw = layout.unpack_from(buf, pos)
        code = raw[0]
        if code < len(_MANEUVERS) and counts(raw) == (n,) * 6:
            return ManeuverAccel(_MANEUVERS[code], *sequences(raw)), pos + layout.size
    code = buf[pos]
    if code >= len(_MANEUVERS):
        raise CdrError(f"unknown maneuver {code}")
    pos += 1
    values = []
    for _ in _FIELDS:
        pos = (pos + 3) & ~3
        (n,) = _U32.unpack_from(buf, pos)
        pos += 4
        if n:
            pos = (pos + 7) & ~7
            if 8 * n > end - pos:
                raise CdrError(f"a sequence of {n} float64 runs past the end")
            values.append(_doubles(n).unpack_from(buf, pos))
            pos += 8 * n
        else:
            values.append(())
    return ManeuverAccel(_MANEUVERS[code], *values), pos


_Uniform = tuple[struct.Struct, Callable[[tuple[Any, ...]], Any], Callable[[tuple[Any, ...]], Any]]
_UNIFORM: dict[tuple[int, int], _Uniform] = {}


def _append_sequences(fmt: list[str], offset: int, lengths: tuple[int, ...]) -> int:
    """Append to the struct format ``fmt`` the float64 sequences of ``lengths`` starting at
    ``offset`` (after the header): per sequence pad to 4, uint32 count, pad to 8 and the values
    (none for an empty one); returns the offset after them."""
    for n in lengths:
        fmt.append(f"{-offset % 4}xI")
        offset += -offset % 4 + 4
        if n:
            fmt.append(f"{-offset % 8}x{n}d")
            offset += -offset % 8 + 8 * n
    return offset


def _uniform_mode(phase: int, n: int) -> _Uniform:
    """For a ManeuverAccel whose six sequences hold ``n`` float64 each, starting at an offset
    = ``phase`` (mod 8): its struct (uint8, then per sequence pad, count, pad, values) and two
    getters of the unpacked tuple, the six counts and the six sequences (as tuples)."""
    key = (phase, n)
    uniform = _UNIFORM.get(key)
    if uniform is None:
        fmt = ["<B"]
        _append_sequences(fmt, phase + 1, (n,) * len(_FIELDS))
        step = n + 1  # a count, then its n values
        counts = itemgetter(*(1 + i * step for i in range(6)))
        sequences = itemgetter(*(slice(2 + i * step, 1 + (i + 1) * step) for i in range(6)))
        if len(_UNIFORM) > 256:  # a predictor publishes one length; hostile input: bounded
            _UNIFORM.clear()
        uniform = _UNIFORM[key] = (struct.Struct("".join(fmt)), counts, sequences)
    return uniform


def _prediction_layout(phase: int, lengths: tuple[tuple[int, ...], ...]) -> struct.Struct:
    """Struct of one AccelPrediction starting at an offset = ``phase`` (mod 8) whose modes'
    sequences have ``lengths`` (per mode, six counts): object_id, dt, the mode count, then
    per mode its maneuver and per sequence pad, count, pad, values (zero pad bytes)."""
    key = (phase, lengths)
    layout = _LAYOUTS.get(key)
    if layout is None:
        fmt, offset = ["<I"], phase + 4
        fmt.append(f"{-offset % 8}xdI")
        offset += -offset % 8 + 12
        for mode in lengths:
            fmt.append("B")
            offset = _append_sequences(fmt, offset + 1, mode)
        if len(_LAYOUTS) > 256:  # shapes a predictor publishes are few; never grow unbounded
            _LAYOUTS.clear()
        layout = _LAYOUTS[key] = struct.Struct("".join(fmt))
    return layout


_LAYOUTS: dict[tuple[int, tuple[tuple[int, ...], ...]], struct.Struct] = {}


def encode_predictions(frame: PredictionFrame) -> bytes:
    """The core ``PredictionFrame`` -> CDR bytes of the ``AccelPredictionArray`` that
    ``conversions.prediction_frame_to_msg`` builds (encapsulation header first, zero padding).
    Raises :class:`CdrError` for a stamp, id, maneuver or frame id the message cannot carry."""
    sec, nanosec = divmod(int(frame.stamp_ns), _NS_PER_S)
    if not -(2**31) <= sec < 2**31:
        raise CdrError(f"stamp {frame.stamp_ns} ns does not fit builtin_interfaces/Time")
    out = bytearray(CDR_LE_HEADER)
    try:
        name = frame.frame_id.encode("utf-8") + b"\x00"
        out += _HEADER.pack(sec, nanosec, len(name))
        out += name
        _pad(out, 4)
        out += _U32.pack(len(frame.predictions))
        for p in frame.predictions:
            _pad(out, 4)  # (a prediction ends 4-aligned: this adds nothing)
            args: list[float | int] = [p.object_id, p.dt_s, len(p.modes)]
            lengths = []
            for m in p.modes:
                fields = (m.probability, m.mu_ax, m.mu_ay, m.sigma_ax, m.sigma_ay, m.rho)
                lengths.append(tuple(map(len, fields)))
                code = int(m.maneuver)
                if not 0 <= code < len(_MANEUVERS):  # what decode_predictions would refuse
                    raise CdrError(f"unknown maneuver {code}")
                args.append(code)
                for values in fields:
                    args.append(len(values))
                    args.extend(values)
            out += _prediction_layout((len(out) - 4) % 8, tuple(lengths)).pack(*args)
    except CdrError:
        raise
    except (struct.error, ValueError, OverflowError) as err:  # UnicodeEncodeError included
        raise CdrError(f"prediction frame does not fit AccelPredictionArray: {err}") from None
    return bytes(out)


def _pad(out: bytearray, alignment: int) -> None:
    """Zero bytes up to the next multiple of ``alignment`` after the encapsulation header."""
    out += bytes(-(len(out) - 4) % alignment)
