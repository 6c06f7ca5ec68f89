"""The replay tool against a real peer process over DDS: lockstep, /clock, rate, recording."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader, StoragePlugin, Writer

from reach_risk_ros.core.types import Frame, Track
from reach_risk_ros.offline.bagio.msgdefs import build_typestore
from reach_risk_ros.ros import conversions as conv
from reach_risk_ros.ros.bag_bridge import encode_for_bag
from reach_risk_ros.ros.replay import ReplayConfig, ReplayError, replay_bag

ECHO = Path(__file__).with_name("risk_echo.py")
FRAMES = 25  # 1 s at 25 Hz
STEP_NS = 40_000_000


def _write_bag(path: Path) -> None:
    typestore = build_typestore()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/tracks", "reach_risk_msgs/msg/ObjectTrackArray",
                                     typestore=typestore)
        for i in range(FRAMES):
            stamp = 10_000_000_000 + i * STEP_NS
            frame = Frame(stamp, "road", Track(1, 30.0 * i * 0.04, 0, 30, 0),
                          tuple(Track(10 + k, 10.0 + 3 * k + i, 3.5, 25, 0) for k in range(3)))
            _, data = encode_for_bag(conv.frame_to_msg(frame), typestore)
            writer.write(conn, stamp, data)


@pytest.fixture
def echo(ros_env: dict[str, str]) -> Iterator[dict[str, str]]:
    proc = subprocess.Popen([sys.executable, str(ECHO)], env=ros_env)
    try:
        yield ros_env
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            pytest.fail("risk_echo did not stop on SIGINT within 10 s")


def _in_env(env: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> None:
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, env[key])


def test_lockstep_answers_every_frame_and_records_deterministically(
        tmp_path: Path, echo: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> None:
    _in_env(echo, monkeypatch)
    bag = tmp_path / "in"
    _write_bag(bag)
    results = []
    for run in range(2):
        out = tmp_path / f"rec{run}"
        result = replay_bag(bag, ReplayConfig(lockstep=True, record=out))
        assert (result.frames, result.answered, result.dropped) == (FRAMES, FRAMES, 0)
        assert 0.0 < result.longest_wait_s < 5.0  # measured per frame, below frame_timeout_s
        stamps = [f.stamp_ns for f in result.risk_frames]
        assert stamps == [f.stamp_ns for f in result.input_frames]
        # /clock reached the peer before each frame's /tracks (it checks and says so).
        assert all(r.detail == "clock_ok=True" for f in result.risk_frames for r in f.risks)
        # Expected probabilities computed from the inputs: nothing lost, nothing reordered.
        for frame, risk in zip(result.input_frames, result.risk_frames, strict=True):
            expected = [min(1.0, abs(o.x - frame.ego.x) / 100) for o in frame.objects]
            assert [r.collision_probability for r in risk.risks] == pytest.approx(expected)
        with Reader(out) as reader:
            rows = [(c.topic, t, bytes(d)) for c, t, d in reader.messages()]
        assert [t for _, t, _ in rows] == stamps
        results.append(rows)
    assert results[0] == results[1]  # bit-identical /collision_risk across replays


def test_rate_follows_bag_time(tmp_path: Path, echo: dict[str, str],
                               monkeypatch: pytest.MonkeyPatch) -> None:
    _in_env(echo, monkeypatch)
    bag = tmp_path / "in"
    _write_bag(bag)
    start = time.monotonic()
    result = replay_bag(bag, ReplayConfig(rate=2.0, drain_s=3.0))
    elapsed = time.monotonic() - start
    bag_span_s = (FRAMES - 1) * STEP_NS / 1e9
    assert result.frames == result.answered == FRAMES
    assert result.dropped == 0
    assert elapsed >= bag_span_s / 2.0  # never faster than the rate


def test_every_frame_is_answered_skipped_lost_or_dropped(
        tmp_path: Path, ros_env: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> None:
    """A peer that skips, loses and drops frames as the plan says (a busy sfrs_node, one that
    restarted): the replay's counts say which is which and add up to the frames sent."""
    plan = "aassalaaddddaaaaaslaaaadd"  # 25 frames
    assert len(plan) == FRAMES
    env = dict(ros_env, RISK_ECHO_PLAN=plan)
    proc = subprocess.Popen([sys.executable, str(ECHO)], env=env)
    try:
        _in_env(ros_env, monkeypatch)
        bag = tmp_path / "in"
        _write_bag(bag)
        result = replay_bag(bag, ReplayConfig(rate=2.0, drain_s=2.0))
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=10)
    assert result.frames == FRAMES
    # answered: a; skipped: s; lost: l; dropped: d (4 in the middle, 2 after the last answer)
    assert (result.answered, result.skipped, result.lost, result.dropped) == (
        plan.count("a"), plan.count("s"), plan.count("l"), plan.count("d"))
    assert [f.stamp_ns for f in result.risk_frames] == [
        f.stamp_ns for f, a in zip(result.input_frames, plan, strict=True) if a == "a"]


def test_lockstep_stops_waiting_once_no_node_answers(
        tmp_path: Path, ros_env: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> None:
    """The peer leaves after 5 answers, as sfrs_node did in CI stop 24: the remaining 20
    frames are dropped within a few seconds, not after 20 x frame_timeout_s (that replay
    waited 1593 s)."""
    env = dict(ros_env, RISK_ECHO_EXIT_AFTER="5")
    proc = subprocess.Popen([sys.executable, str(ECHO)], env=env)
    try:
        _in_env(ros_env, monkeypatch)
        bag = tmp_path / "in"
        _write_bag(bag)
        start = time.monotonic()
        result = replay_bag(bag, ReplayConfig(lockstep=True, frame_timeout_s=20.0))
        elapsed = time.monotonic() - start
        assert proc.wait(timeout=10) == 1
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert (result.frames, result.answered, result.dropped) == (FRAMES, 5, FRAMES - 5)
    assert elapsed < 20.0, f"the replay waited {elapsed:.1f} s for a peer that had left"


def test_missing_nodes_and_bad_bag_are_reported(tmp_path: Path, ros_env: dict[str, str],
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    _in_env(ros_env, monkeypatch)
    with pytest.raises(ReplayError, match=r"no metadata\.yaml"):
        replay_bag(tmp_path)
    bag = tmp_path / "in"
    _write_bag(bag)
    with pytest.raises(ReplayError, match="nodes not found within 1 s"):
        replay_bag(bag, ReplayConfig(connect_timeout_s=1.0))
