"""Two independent bag decoders for the tests (fixtures): rosbags, and mcap + mcap-ros2-support."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader

from reach_risk_ros.offline.bagio.msgdefs import build_typestore


def _read_rosbags(bag: Path) -> tuple[dict[str, Any], list[tuple[str, int, Any]]]:
    """(topic -> connection, [(topic, log time ns, message)]) decoded by rosbags."""
    store = build_typestore()
    with Reader(bag) as reader:
        connections = {c.topic: c for c in reader.connections}
        messages = [
            (c.topic, t, store.deserialize_cdr(raw, c.msgtype)) for c, t, raw in reader.messages()
        ]
    return connections, messages


def _read_mcap(bag: Path) -> list[tuple[str, str, int, Any]]:
    """[(topic, schema name, log time ns, message)] decoded by mcap + mcap-ros2-support only."""
    (mcap_file,) = sorted(bag.glob("*.mcap"))
    out = []
    with mcap_file.open("rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            out.append((channel.topic, schema.name, message.log_time, decoded))
    return out


@pytest.fixture
def read_rosbags() -> Any:
    """Decoder fixture: bag directory -> (connections by topic, [(topic, time, msg)])."""
    return _read_rosbags


@pytest.fixture
def read_mcap() -> Any:
    """Decoder fixture: bag directory -> [(topic, schema, time, msg)] via mcap only."""
    return _read_mcap
