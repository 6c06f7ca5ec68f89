"""Two separate processes exchange ObjectTrackArray and CollisionRiskArray over real DDS."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

PEER = Path(__file__).with_name("dds_peer.py")
WAIT_S = 30.0  # discovery takes ~0.3 s here; the bound only guards against a hang


def _load_peer():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("dds_peer", PEER)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("kind", ["tracks", "risk"])
def test_two_processes_exchange(kind: str, ros_env: dict[str, str]) -> None:
    count = 3
    sub = subprocess.Popen([sys.executable, str(PEER), "sub", kind, str(count)], env=ros_env,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    pub = subprocess.Popen([sys.executable, str(PEER), "pub", kind], env=ros_env,
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    start = time.monotonic()
    try:
        out, err = sub.communicate(timeout=WAIT_S)
    except subprocess.TimeoutExpired:
        sub.kill()
        out, err = sub.communicate()
        pytest.fail(f"no {count} {kind} messages within {WAIT_S} s; subscriber stderr: {err}")
    finally:
        pub.terminate()
        pub.wait(timeout=10)
    elapsed = time.monotonic() - start
    assert sub.returncode == 0, err
    lines = [json.loads(line) for line in out.splitlines() if line.strip()]
    assert len(lines) == count
    peer = _load_peer()
    # The subscriber may join after the first frames; what arrives must be consecutive frames,
    # each exactly equal (all fields, every object) to what the publisher built.
    first = lines[0]["stamp_ns"] // 40_000_000
    for offset, received in enumerate(lines):
        expected = json.loads(peer.as_json(peer.sample(kind, first + offset)))
        assert received == expected
    assert elapsed < WAIT_S


def test_an_own_inbox_item_sorts_after_the_dds_messages_received_before_it(
        ros_env: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> None:
    """sfrs_node orders its inbox by arrival: messages by their DDS ``received_timestamp``,
    its own flush by ``own_item``. Both must be on one clock, or the flush sorts before
    inputs that came earlier (it did: time.monotonic_ns, ns since boot, against the system
    clock's ns since 1970) and a frame is computed without a prediction already received."""
    import rclpy
    from rclpy.context import Context
    from std_msgs.msg import Bool

    from reach_risk_ros.core.sfrs.inbox import Inbox, Item, own_item

    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, ros_env[key])
    context = Context()
    rclpy.init(context=context)
    received: list[int] = []
    try:
        node = rclpy.create_node("own_item_clock", context=context)
        node.create_subscription(
            Bool, "/own_item_clock", lambda msg, info: received.append(
                int(info["received_timestamp"])), 10)
        publisher = node.create_publisher(Bool, "/own_item_clock", 10)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + WAIT_S
        while not received and time.monotonic() < deadline:
            publisher.publish(Bool(data=True))
            executor.spin_once(timeout_sec=0.1)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert received, "no message came back over DDS"
    inbox = Inbox(depth=10)
    flush = own_item("flush")
    inbox.put(flush)  # put first, made after the message arrived
    inbox.put(Item("predictions", None, received[0]))
    batch = inbox.take(timeout_s=0.0)
    assert batch is not None
    assert [i.kind for i in batch.items] == ["predictions", "flush"]
    assert 0 < flush.received_ns - received[0] < 10 * 10**9  # the same clock, seconds apart
