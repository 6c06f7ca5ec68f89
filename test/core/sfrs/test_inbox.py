"""The inbox between sfrs_node's executor thread and its worker (core/sfrs/inbox.py)."""

from __future__ import annotations

import threading
import time

import pytest

from reach_risk_ros.core.sfrs.inbox import Inbox, Item, PendingSince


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


def test_pending_since_is_due_once_per_wait_and_a_new_wait_starts_after_it() -> None:
    pending = PendingSince()
    assert not pending.due(now=100.0, wait_s=0.1)  # nothing held
    pending.update(10, now=1.0)  # frame 10 waits
    pending.update(10, now=1.05)  # still frame 10: its wait began at 1.0
    assert not pending.due(now=1.09, wait_s=0.1)
    assert pending.due(now=1.10, wait_s=0.1)
    assert not pending.due(now=5.0, wait_s=0.1)  # once: the flush was queued
    pending.update(20, now=6.0)  # another frame waits: a new wait
    assert not pending.due(now=6.05, wait_s=0.1)
    pending.update(None, now=6.06)  # its inputs came
    assert not pending.due(now=9.0, wait_s=0.1)


def test_a_newer_frame_waits_its_own_time_once_the_older_one_is_computed() -> None:
    """Frame 10 waits from 1.00 s; frame 11 comes at 1.04 s and supersedes it (computed), so
    frame 11 waits from 1.04 s: no flush at 1.10 s (it was flushed then, after 0.06 s)."""
    pending = PendingSince()
    pending.update(10, now=1.00)
    pending.update(11, now=1.04)
    assert not pending.due(now=1.10, wait_s=0.1)
    assert pending.due(now=1.15, wait_s=0.1)


def test_pending_since_between_a_busy_worker_and_a_timer_never_fails() -> None:
    """The interleaving that crashed sfrs_node (CI stop 24: the timer read a time, the worker
    cleared it, the timer subtracted None): a worker toggling the wait as fast as it can and a
    timer asking as fast as it can, 0.5 s, no error and at least one flush asked for."""
    pending = PendingSince()
    stop = time.monotonic() + 0.5
    errors: list[BaseException] = []
    flushes = 0

    def worker() -> None:
        i = 0
        while time.monotonic() < stop:
            pending.update(i if i % 3 else None, time.monotonic())
            i += 1

    def timer() -> None:
        nonlocal flushes
        try:
            while time.monotonic() < stop:
                flushes += pending.due(time.monotonic(), wait_s=0.0)
        except BaseException as err:  # any error is the failure
            errors.append(err)

    threads = [threading.Thread(target=worker), threading.Thread(target=timer)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert flushes > 0
