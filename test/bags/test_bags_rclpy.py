"""The regression bags' raw CDR decodes with rclpy into the core types the nodes use."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("reach_risk_msgs")

from nav_msgs.msg import Path as PathMsg
from rclpy.serialization import deserialize_message
from reach_risk_msgs.msg import ObjectTrackArray, RoadGeometry
from rosbags.rosbag2 import Reader

from reach_risk_ros.offline.sim.cutin import CUT_IN_ID, EGO_ID
from reach_risk_ros.ros.conversions import (
    ego_plan_from_msg,
    frame_from_msg,
    road_from_msg,
)

BAGS = Path(__file__).resolve().parents[2] / "bags"
CLASSES = {"/tracks": ObjectTrackArray, "/road": RoadGeometry, "/ego_plan": PathMsg}


@pytest.mark.parametrize("name", ["cutin_30_25", "highway_60s"])
def test_rclpy_decodes_every_message(name: str) -> None:
    frames, plans, roads = [], [], []
    with Reader(BAGS / name) as reader:
        for connection, time_ns, raw in reader.messages():
            msg = deserialize_message(bytes(raw), CLASSES[connection.topic])
            if connection.topic == "/tracks":
                frames.append(frame_from_msg(msg))
                assert frames[-1].stamp_ns == time_ns
            elif connection.topic == "/ego_plan":
                plans.append(ego_plan_from_msg(msg))
            else:
                roads.append(road_from_msg(msg))
    (road,) = roads
    assert len(road.lane_markings) == 4
    assert list(road.lane_markings) == sorted(road.lane_markings)
    assert all(f.ego.is_physical() for f in frames)
    assert all(o.is_physical() for f in frames for o in f.objects)
    # the ego stays between the outer markings of its carriageway
    assert all(road.lane_markings[0] < f.ego.y < road.lane_markings[-1] for f in frames)
    assert plans[0].poses[-1].stamp_ns - plans[0].poses[0].stamp_ns == 2_000_000_000
    if name == "cutin_30_25":
        assert {f.ego.id for f in frames} == {EGO_ID}
        assert {o.id for f in frames for o in f.objects} == {CUT_IN_ID}


def test_channel_type_hashes_are_the_ones_rclpy_reports(monkeypatch: pytest.MonkeyPatch) -> None:
    """rosbag2 Jazzy's recorder stores the topic_type_hash of the publishers it sees; the hashes
    in the bags (computed by rosbags) are the ones rclpy reports for these types."""
    import rclpy
    from mcap.reader import make_reader
    from rclpy.context import Context
    from rclpy.node import Node

    from reach_risk_ros.ros.launcher import isolated_env

    env = isolated_env(189)
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, env[key])
    with (BAGS / "highway_60s" / "highway_60s.mcap").open("rb") as handle:
        summary = make_reader(handle).get_summary()
    assert summary is not None
    in_bag = {c.topic: c.metadata["topic_type_hash"] for c in summary.channels.values()}
    context = Context()
    rclpy.init(context=context)
    try:
        node = Node("type_hash_probe", context=context)
        for topic, cls in CLASSES.items():
            node.create_publisher(cls, topic, 1)
        reported = {topic: str(node.get_publishers_info_by_topic(topic)[0].topic_type_hash)
                    for topic in CLASSES}
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert reported == in_bag
