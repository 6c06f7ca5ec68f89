"""Hand-over of a node's inputs from the thread that receives them to the thread that computes.

sfrs_node receives in its executor's callbacks and computes on one worker thread (issue 17,
item 3): a callback converts its message and :meth:`Inbox.put` s it; the worker
:meth:`Inbox.take` s everything that came since its last take, in arrival order, and feeds it to
the :class:`~reach_risk_ros.core.sfrs.monitor.RiskMonitor`. So frame policy ``latest`` sees at
once every frame that arrived while the previous one was computed, without reading the
subscription queues behind rclpy's back, and the receiving thread is never blocked by a
computation (input ages stay exact).

The inbox holds at most ``depth`` items of each kind; beyond, the oldest of that kind is dropped
and counted (:meth:`Inbox.take` returns the counts). ``depth`` plays the role the depth of each
subscription's DDS queue played: only a worker that stays behind for that many inputs of one
topic (policy ``all``) drops any.
"""

from __future__ import annotations

import threading
import time
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Item:
    """One input: ``kind`` (e.g. ``tracks``), its converted ``payload``, its arrival time
    [ns] for ordering. Every item of one inbox must use the same clock: sfrs_node's messages
    carry the DDS ``received_timestamp`` (system clock), so its own items (the flush) are
    stamped with ``time.time_ns()`` too; a flush stamped on another clock sorted before every
    message of its batch and computed a frame without the inputs it already had."""

    kind: str
    payload: Any
    received_ns: int = 0


def own_item(kind: str, payload: Any = None) -> Item:
    """An item the node makes itself (e.g. the ``flush``), stamped now on the clock of the
    DDS ``received_timestamp`` its messages carry: the system clock (``time.time_ns``)."""
    return Item(kind, payload, time.time_ns())


@dataclass
class Batch:
    """What :meth:`Inbox.take` returns: the items in arrival order and the drops per kind
    since the previous take."""

    items: list[Item]
    dropped: Counter[str] = field(default_factory=Counter)


class Inbox:
    """Thread-safe FIFO of :class:`Item` with a bound per kind; any number of producers, one
    consumer."""

    def __init__(self, depth: int) -> None:
        if depth < 1:
            raise ValueError(f"inbox depth must be >= 1, got {depth}")
        self.depth = depth
        self._items: deque[Item] = deque()
        self._held: Counter[str] = Counter()  # items of each kind in _items
        self._dropped: Counter[str] = Counter()
        self._ready = threading.Condition()
        self._closed = False

    def put(self, item: Item) -> None:
        """Append ``item``, dropping and counting the oldest item of its kind beyond ``depth``;
        ignored once closed."""
        with self._ready:
            if self._closed:
                return
            self._items.append(item)
            self._held[item.kind] += 1
            if self._held[item.kind] > self.depth:
                oldest = next(i for i in self._items if i.kind == item.kind)
                self._items.remove(oldest)
                self._held[item.kind] -= 1
                self._dropped[item.kind] += 1
            self._ready.notify()

    def take(self, timeout_s: float | None = None) -> Batch | None:
        """Everything waiting, sorted by arrival (stable), and the drops since the last take.

        Blocks until something is there or ``timeout_s`` passed (then an empty batch); None
        once closed and empty.
        """
        with self._ready:
            self._ready.wait_for(lambda: bool(self._items) or self._closed, timeout_s)
            if self._closed and not self._items:
                return None
            items = sorted(self._items, key=lambda i: i.received_ns)
            self._items.clear()
            self._held.clear()
            dropped, self._dropped = self._dropped, Counter()
        return Batch(items, dropped)

    def close(self) -> None:
        """No more items: a waiting :meth:`take` returns what is left, then None."""
        with self._ready:
            self._closed = True
            self._ready.notify_all()


class PendingSince:
    """Since when the oldest frame the monitor holds back for missing inputs has waited,
    shared by the worker (which knows after each batch which frame that is) and the executor's
    timer (which asks for a flush once it waited ``wait_s``).

    The wait is that frame's own: when it is computed (its inputs came, or a newer frame
    superseded it) and another frame waits, that one's wait starts afresh. (It once ran on
    from the first frame of a run of waiting frames, so a newer frame was flushed without
    its inputs after less than ``wait_s``.)

    Both threads read and write it, so every read-and-write is one locked step: the timer once
    read the time, the worker cleared it, and the timer's next read of it was None (the
    sfrs_node crash of CI stop 24).
    """

    def __init__(self) -> None:
        self._since: float | None = None
        self._stamp: int | None = None
        self._lock = threading.Lock()

    def update(self, oldest_stamp: int | None, now: float) -> None:
        """After a batch: ``oldest_stamp`` [ns] is the oldest waiting frame (None: none waits);
        a frame other than the one waited for starts a new wait at ``now`` [s, monotonic]."""
        with self._lock:
            if oldest_stamp is None:
                self._since = self._stamp = None
            elif oldest_stamp != self._stamp or self._since is None:
                self._since, self._stamp = now, oldest_stamp

    def due(self, now: float, wait_s: float) -> bool:
        """True once per wait, when frames have been held at least ``wait_s`` [s] at ``now``;
        the wait then ends (the caller queues the flush)."""
        with self._lock:
            if self._since is None or now - self._since < wait_s:
                return False
            self._since = None
            return True
