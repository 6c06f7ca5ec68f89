"""Deterministic rosbag2 MCAP writing with rosbags (pure Python, no rclpy).

Byte-for-byte determinism was checked in rosbags 0.11.9's writer and is tested: its MCAP
header names only the library (``rosbags-<version>``), message log and publish times are the
timestamps we pass, chunk CRCs are 0, and ``metadata.yaml`` holds only the message time range,
counts, topics and QoS, no wall-clock time. So two runs with the same messages and the same
pinned rosbags / zstd versions give identical files.

Chunks are zstd-compressed inside the MCAP file (rosbags' ``CompressionMode.STORAGE``; the
metadata's ``compression_mode`` stays empty, as for rosbag2's own MCAP storage presets), which
``rosbags``, ``mcap`` (+ ``zstandard``) and rosbag2 all read.

Topics are written with the offered QoS a ROS 2 recorder would store: RELIABLE, KEEP_LAST,
VOLATILE for streams; TRANSIENT_LOCAL depth 1 for latched topics (``/road``); deadline,
lifespan and liveliness lease infinite (RMW_DURATION_INFINITE).

What rosbag2 Jazzy's MCAP storage writes and rosbags 0.11.9 leaves out or names differently,
:class:`JazzyWriter` adds (everything else is rosbags' writer unchanged):

- ``ros_distro: jazzy`` in ``metadata.yaml`` and in the serialized metadata of the MCAP file's
  ``rosbag2`` metadata record (rosbags writes ``rosbags`` in both);
- ``topic_type_hash`` (the RIHS01 type hash, the same string as ``type_description_hash`` in
  ``metadata.yaml``) in every channel's metadata, beside ``offered_qos_profiles``: rosbag2's
  ``MCAPStorage::create_topic`` writes both keys and its reader takes
  ``type_description_hash`` from ``topic_type_hash`` when there is no ``metadata.yaml``.

Not imitated: rosbag2 puts a ``ROS_DISTRO`` key into the ``rosbag2`` metadata record of the MCAP
file; rosbags' record holds only ``serialized_metadata`` and cannot take a second key without
rewriting its summary code. rosbag2 reads ``metadata.yaml`` first, so only a bare ``.mcap``
without its ``metadata.yaml`` lacks the distro (rosbag2 then logs that the key is missing).
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path
from typing import Any, Literal, cast

from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag2,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import Channel, McapWriter, write_channel, write_string
from rosbags.typesys.store import Typestore

from reach_risk_ros.offline.bagio.errors import BagError

ROSBAG2_VERSION: Literal[9] = 9
INFINITE = QosTime(sec=9223372036, nsec=854775807)
STREAM_DEPTH = 50  # matches reach_risk_ros.ros.qos.STREAM_QOS
ROS_DISTRO = "jazzy"
_ROSBAGS_DISTRO_LINE = "ros_distro: rosbags"


def _with_distro(metadata_yaml: str) -> str:
    """``metadata_yaml`` (rosbags' dump) with ``ros_distro: jazzy``; exactly one line changes."""
    if metadata_yaml.count(_ROSBAGS_DISTRO_LINE) != 1:
        raise BagError(
            f"rosbags wrote {metadata_yaml.count(_ROSBAGS_DISTRO_LINE)} '{_ROSBAGS_DISTRO_LINE}' "
            "lines (expected 1): the pinned rosbags version changed, check JazzyWriter"
        )
    return metadata_yaml.replace(_ROSBAGS_DISTRO_LINE, f"ros_distro: {ROS_DISTRO}")


class _JazzyMcapWriter(McapWriter):
    """rosbags' MCAP storage writer with rosbag2 Jazzy's channel metadata and distro."""

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        metadata = BytesIO()
        for key, value in (
            ("offered_qos_profiles", offered_qos_profiles),
            ("topic_type_hash", connection.digest),
        ):
            write_string(metadata, key)
            write_string(metadata, value)
        ext = cast(ConnectionExtRosbag2, connection.ext)
        self.channels.append(
            Channel(
                connection.id,
                connection.msgtype,
                connection.topic,
                ext.serialization_format,
                metadata.getvalue(),
            )
        )
        self.channel_stats[connection.id] = 0
        write_channel(self.chunk.bio, self.channels[-1], self.schemas)

    def close(self, version: int, metadata: str) -> None:
        super().close(version, _with_distro(metadata))


class JazzyWriter(Writer):
    """rosbags' rosbag2 writer, writing what rosbag2 Jazzy writes (module docstring)."""

    STORAGE_PLUGINS: Mapping[StoragePlugin, Any] = {
        **Writer.STORAGE_PLUGINS,
        StoragePlugin.MCAP: _JazzyMcapWriter,
    }

    def close(self) -> None:
        super().close()
        self.metapath.write_text(_with_distro(self.metapath.read_text("utf8")), "utf8")


@dataclass(frozen=True)
class TopicSpec:
    """One bag topic: name, rosbag2 type name (``pkg/msg/Name``) and whether it is latched."""

    name: str
    msgtype: str
    latched: bool = False


def offered_qos(latched: bool) -> Qos:
    """The offered QoS profile recorded for a topic."""
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=1 if latched else STREAM_DEPTH,
        reliability=QosReliability.RELIABLE,
        durability=QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
        deadline=INFINITE,
        lifespan=INFINITE,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=INFINITE,
        avoid_ros_namespace_conventions=False,
    )


def _is_bag_dir(path: Path) -> bool:
    return path.is_dir() and (path / "metadata.yaml").is_file()


def write_bag(
    path: Path,
    topics: Sequence[TopicSpec],
    messages: Iterable[tuple[str, int, Any]],
    typestore: Typestore,
    *,
    overwrite: bool = False,
    compress: bool = True,
) -> dict[str, int]:
    """Write ``messages`` ((topic, log time [ns], rosbags message object), in write order).

    The bag directory ``path`` (``metadata.yaml`` + ``<name>.mcap``) is built in a temporary
    sibling directory and renamed into place, so a failure leaves no half-written bag.
    ``overwrite`` replaces an existing *bag* directory; anything else at ``path`` is an error.
    Returns the message count per topic.
    """
    path = Path(path)
    if path.exists() and not (overwrite and _is_bag_dir(path)):
        hint = "" if overwrite else " (pass overwrite / --force to replace a bag)"
        raise BagError(f"{path} exists and is not a bag that may be replaced{hint}")
    tmp_parent = path.parent / f".{path.name}.tmp-{os.getpid()}"
    if tmp_parent.exists():
        shutil.rmtree(tmp_parent)
    tmp_parent.mkdir(parents=True)
    tmp = tmp_parent / path.name  # same name: the .mcap file inside is named after it
    counts = {t.name: 0 for t in topics}
    try:
        writer = JazzyWriter(tmp, version=ROSBAG2_VERSION, storage_plugin=StoragePlugin.MCAP)
        if compress:
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        writer.open()
        connections = {
            t.name: writer.add_connection(
                t.name,
                t.msgtype,
                typestore=typestore,
                offered_qos_profiles=[offered_qos(t.latched)],
            )
            for t in topics
        }
        types = {t.name: t.msgtype for t in topics}
        try:
            for topic, stamp_ns, message in messages:
                if topic not in connections:
                    raise BagError(f"message on undeclared topic {topic!r}")
                data = typestore.serialize_cdr(message, types[topic])
                writer.write(connections[topic], int(stamp_ns), data)
                counts[topic] += 1
        finally:
            writer.close()
        if path.exists():
            shutil.rmtree(path)
        tmp.rename(path)
    finally:
        shutil.rmtree(tmp_parent, ignore_errors=True)
    return counts
