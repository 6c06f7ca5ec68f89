"""Input staleness and rate, per input topic: "no data" must never read as "no risk".

Ages are measured on the node's **monotonic wall clock at arrival** (when the node takes the
message from its queue), never from header stamps or the ROS clock: under ``use_sim_time`` a
stopped replay freezes the ROS clock, so a stamp- or ROS-clock-based age would stay 0 forever
while nothing arrives, and a replay that runs faster or slower than real time would look stale
or fresh for the wrong reason. "The input stopped" is a statement about the wall clock.

Pure Python (no rclpy): the nodes feed ``note()`` and read ``state()``; ``diagnostics`` turns
that into ``/diagnostics`` statuses.
"""

from __future__ import annotations

import enum
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

#: Shipped thresholds (equal to the parameter defaults of every node and config/*.yaml):
#: /tracks at 25 Hz (highD, the bags) is 0.04 s between frames, at 10 Hz 0.1 s.
WARN_AFTER_S = 0.25    # > 6 frame periods at 25 Hz, 2.5 at 10 Hz: late (WARN)
STALE_AFTER_S = 0.5    # > 12 frame periods at 25 Hz, 5 at 10 Hz: stopped (ERROR / STALE)
#: How often the nodes evaluate the thresholds (independent of the 1 Hz /diagnostics period;
#: a change of state is published at once), so a stop is reported within
#: STALE_AFTER_S + CHECK_PERIOD_S = 0.6 s.
CHECK_PERIOD_S = 0.1
#: The rate is the number of arrivals in the last RATE_WINDOW_S divided by it.
RATE_WINDOW_S = 1.0


class InputState(enum.Enum):
    """What a consumer may conclude about one input."""

    OK = "ok"                # last message younger than warn_after_s
    LATE = "late"            # warn_after_s < age <= stale_after_s
    STALE = "stale"          # no message for more than stale_after_s
    NO_INPUT_YET = "no_input_yet"  # nothing received since the node started


class Role(enum.Enum):
    """How much an input matters to the node's own level."""

    REQUIRED = "required"    # without it the node has nothing to say (/tracks): ERROR when stale
    SECONDARY = "secondary"  # the node falls back without it (/predictions, /brs_gate): WARN
    OPTIONAL = "optional"    # reported, never raises the level (/ego_plan: constant-velocity ego)
    ONCE = "once"            # latched, published once (/road): only "received yet" matters


@dataclass(frozen=True)
class InputLimits:
    """Thresholds of one input [s]; ``warn_after_s <= stale_after_s``."""

    warn_after_s: float = WARN_AFTER_S
    stale_after_s: float = STALE_AFTER_S

    def __post_init__(self) -> None:
        if not (0.0 < self.warn_after_s <= self.stale_after_s) or not math.isfinite(
                self.stale_after_s):
            raise ValueError(f"need 0 < warn_after_s <= stale_after_s < inf, got "
                             f"{self.warn_after_s}, {self.stale_after_s}")


class InputWatch:
    """Arrivals of one input topic: last age, rate over the last second, state.

    Thread-safe: sfrs_node notes /predictions, /brs_gate and /ego_plan on its worker thread
    while the executor's 1 Hz check reads the rate; both trim the same deque, so append, trim
    and count are one locked step (unlocked, the two trims could pop the new sample or raise
    IndexError on the worker, which stops the node).
    """

    def __init__(self, topic: str, limits: InputLimits, role: Role = Role.REQUIRED,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.topic = topic
        self.limits = limits
        self.role = role
        self.messages = 0
        #: extra values for the input's /diagnostics status (set by the node)
        self.details: Callable[[], dict[str, object]] | None = None
        self._clock = clock
        self._last: float | None = None
        self._recent: deque[float] = deque()
        self._lock = threading.Lock()

    def note(self, now: float | None = None) -> None:
        """One (usable) message arrived now."""
        now = self._clock() if now is None else now
        with self._lock:
            self.messages += 1
            self._last = now
            self._recent.append(now)
            self._trim(now)

    def age_s(self, now: float | None = None) -> float:
        """Seconds since the last message; ``inf`` before the first."""
        if self._last is None:
            return math.inf
        now = self._clock() if now is None else now
        return max(0.0, now - self._last)

    def rate_hz(self, now: float | None = None) -> float:
        """Messages per second over the last ``RATE_WINDOW_S``."""
        now = self._clock() if now is None else now
        with self._lock:
            self._trim(now)
            return len(self._recent) / RATE_WINDOW_S

    def state(self, now: float | None = None) -> InputState:
        """OK / LATE / STALE by the thresholds; NO_INPUT_YET before the first message
        (a ``ONCE`` input is OK for ever after its first message)."""
        if self._last is None:
            return InputState.NO_INPUT_YET
        if self.role is Role.ONCE:
            return InputState.OK
        age = self.age_s(now)
        if age > self.limits.stale_after_s:
            return InputState.STALE
        if age > self.limits.warn_after_s:
            return InputState.LATE
        return InputState.OK

    def _trim(self, now: float) -> None:  # under self._lock
        while self._recent and self._recent[0] <= now - RATE_WINDOW_S:
            self._recent.popleft()


def describe(watch: InputWatch, state: InputState, now: float | None = None) -> str:
    """One line for a human: ``/tracks: no message for 0.62 s (rate 0.0 Hz)``."""
    age = watch.age_s(now)
    if state is InputState.NO_INPUT_YET:
        return f"{watch.topic}: no message yet"
    if watch.role is Role.ONCE:
        return f"{watch.topic}: received"
    rate = watch.rate_hz(now)
    if state is InputState.STALE:
        return f"{watch.topic}: no message for {age:.2f} s (stopped?)"
    if state is InputState.LATE:
        return f"{watch.topic}: late, last message {age:.2f} s ago ({rate:.1f} Hz)"
    return f"{watch.topic}: ok ({rate:.1f} Hz, last {age:.3f} s ago)"
