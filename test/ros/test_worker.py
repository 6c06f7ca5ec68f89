"""InboxWorker (reach_risk_ros/ros/worker.py): its prepare step and its fatal errors, on a
real rclpy node (no DDS traffic needed)."""

from __future__ import annotations

import threading
import time

import rclpy
from rclpy.context import Context

from reach_risk_ros.core.sfrs.inbox import Batch, Inbox, Item
from reach_risk_ros.ros.worker import InboxWorker


def _node(context: Context) -> rclpy.node.Node:
    rclpy.init(context=context)
    return rclpy.create_node(f"worker_test_{time.monotonic_ns()}", context=context)


def test_prepare_runs_on_the_worker_thread_before_its_first_batch() -> None:
    """sfrs_node's worker builds its per-thread propagators in ``prepare`` (they cost the
    first frame 110 ms when built on first use)."""
    context = Context()
    node = _node(context)
    calls: list[tuple[str, str]] = []
    done = threading.Event()

    def prepare() -> None:
        time.sleep(0.05)  # an item put meanwhile must wait for it
        calls.append(("prepare", threading.current_thread().name))

    def process(batch: Batch) -> None:
        calls.append(("process", threading.current_thread().name))
        done.set()

    try:
        inbox = Inbox(depth=10)
        worker = InboxWorker(node, inbox, process, "test_worker", prepare=prepare)
        inbox.put(Item("tracks", None, 1))
        assert done.wait(5.0)
        worker.stop()
        assert calls == [("prepare", "test_worker"), ("process", "test_worker")]
        assert worker.fatal_error is None
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_a_failing_prepare_stops_the_node_like_a_failing_frame() -> None:
    context = Context()
    node = _node(context)

    def prepare() -> None:
        raise MemoryError("no room for the propagator")

    try:
        worker = InboxWorker(node, Inbox(depth=10), lambda batch: None, "test_worker",
                             prepare=prepare)
        deadline = time.monotonic() + 5.0
        while context.ok() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert isinstance(worker.fatal_error, MemoryError)
        assert not context.ok()  # run_node's spin ends; it exits 1
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
