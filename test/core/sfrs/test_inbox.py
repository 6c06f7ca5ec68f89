"""The inbox between sfrs_node's executor thread and its worker (core/sfrs/inbox.py)."""

from __future__ import annotations

import threading
import time

import pytest

from reach_risk_ros.core.sfrs.inbox import Inbox, Item


def test_take_returns_everything_in_arrival_order_then_waits() -> None:
    inbox = Inbox(depth=10)
    inbox.put(Item("predictions", "p1", received_ns=20))
    inbox.put(Item("tracks", "t1", received_ns=10))  # put later, arrived earlier
    inbox.put(Item("brs_gate", "g1", received_ns=20))
    batch = inbox.take(timeout_s=0.0)
    assert batch is not None
    assert [i.payload for i in batch.items] == ["t1", "p1", "g1"]  # stable for equal times
    assert not batch.dropped
    empty = inbox.take(timeout_s=0.01)
    assert empty is not None
    assert empty.items == []


def test_beyond_its_depth_the_oldest_of_that_kind_is_dropped_and_counted() -> None:
    """Like one DDS queue per topic: a flood of /tracks never pushes out a /brs_gate."""
    inbox = Inbox(depth=2)
    inbox.put(Item("brs_gate", "g", received_ns=0))
    for n in range(1, 6):
        inbox.put(Item("tracks", n, received_ns=n))
    inbox.put(Item("predictions", "p", received_ns=9))
    batch = inbox.take(timeout_s=0.0)
    assert batch is not None
    assert [i.payload for i in batch.items] == ["g", 4, 5, "p"]
    assert dict(batch.dropped) == {"tracks": 3}
    inbox.put(Item("tracks", 9))
    again = inbox.take(timeout_s=0.0)
    assert again is not None
    assert not again.dropped


def test_close_lets_the_consumer_finish_then_returns_none() -> None:
    inbox = Inbox(depth=4)
    inbox.put(Item("tracks", 1))
    inbox.close()
    inbox.put(Item("tracks", 2))  # ignored once closed
    batch = inbox.take()
    assert batch is not None
    assert [i.payload for i in batch.items] == [1]
    assert inbox.take() is None


def test_a_blocked_take_wakes_on_put_and_on_close() -> None:
    inbox = Inbox(depth=4)
    got: list[object] = []

    def consume() -> None:
        while (batch := inbox.take()) is not None:
            got.extend(i.payload for i in batch.items)

    worker = threading.Thread(target=consume)
    worker.start()
    time.sleep(0.05)
    inbox.put(Item("tracks", "late"))
    deadline = time.monotonic() + 5.0
    while not got and time.monotonic() < deadline:
        time.sleep(0.005)
    assert got == ["late"]
    inbox.close()
    worker.join(timeout=5.0)
    assert not worker.is_alive()


def test_two_producers_and_one_consumer_lose_nothing_below_the_depth() -> None:
    inbox = Inbox(depth=100_000)
    per_producer = 20_000
    taken: list[int] = []

    def produce(offset: int) -> None:
        for n in range(per_producer):
            inbox.put(Item("tracks", offset + n, received_ns=n))

    def consume() -> None:
        while (batch := inbox.take()) is not None:
            taken.extend(i.payload for i in batch.items)

    consumer = threading.Thread(target=consume)
    consumer.start()
    producers = [threading.Thread(target=produce, args=(k * per_producer,)) for k in (0, 1)]
    for p in producers:
        p.start()
    for p in producers:
        p.join()
    inbox.close()
    consumer.join(timeout=30.0)
    assert sorted(taken) == list(range(2 * per_producer))


def test_depth_must_be_positive() -> None:
    with pytest.raises(ValueError, match="depth must be >= 1"):
        Inbox(depth=0)
