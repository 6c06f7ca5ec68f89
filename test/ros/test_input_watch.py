"""Input staleness bookkeeping (reach_risk_ros.ros.input_watch) and how it raises a node's
/diagnostics level (reach_risk_ros.ros.diagnostics.with_inputs), on a fake clock."""

from __future__ import annotations

import math
import threading
from collections import deque
from typing import Any, ClassVar

import pytest

from reach_risk_ros.ros.input_watch import (
    STALE_AFTER_S,
    WARN_AFTER_S,
    InputLimits,
    InputState,
    InputWatch,
    Role,
    describe,
)


class FakeClock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def test_states_follow_the_wall_clock_age() -> None:
    clock = FakeClock()
    watch = InputWatch("/tracks", InputLimits(), Role.REQUIRED, clock=clock)
    assert watch.state() is InputState.NO_INPUT_YET
    assert math.isinf(watch.age_s())
    assert describe(watch, watch.state()) == "/tracks: no message yet"
    for _ in range(25):  # 1 s at 25 Hz
        clock.now += 0.04
        watch.note()
    assert watch.state() is InputState.OK
    assert watch.rate_hz() == pytest.approx(25.0, abs=1.0)
    clock.now += WARN_AFTER_S + 0.01
    assert watch.state() is InputState.LATE
    clock.now += STALE_AFTER_S - WARN_AFTER_S
    assert watch.state() is InputState.STALE
    assert watch.age_s() == pytest.approx(STALE_AFTER_S + 0.01)
    assert "no message for 0.51 s" in describe(watch, watch.state())
    clock.now += 1.0
    assert watch.rate_hz() == 0.0  # nothing in the last second
    watch.note()
    assert watch.state() is InputState.OK
    assert watch.messages == 26


def test_latched_input_is_ok_for_ever_once_received() -> None:
    clock = FakeClock()
    road = InputWatch("/road", InputLimits(), Role.ONCE, clock=clock)
    assert road.state() is InputState.NO_INPUT_YET
    road.note()
    clock.now += 3600.0
    assert road.state() is InputState.OK


def test_limits_are_checked() -> None:
    with pytest.raises(ValueError, match="warn_after_s <= stale_after_s"):
        InputLimits(0.6, 0.5)
    with pytest.raises(ValueError, match="need 0 < warn_after_s"):
        InputLimits(0.0, 0.5)


def test_required_input_stale_is_an_error_secondary_a_warning() -> None:
    pytest.importorskip("rclpy")
    from reach_risk_ros.ros.diagnostics import input_level, with_inputs

    clock = FakeClock()
    tracks = InputWatch("/tracks", InputLimits(), Role.REQUIRED, clock=clock)
    preds = InputWatch("/predictions", InputLimits(), Role.SECONDARY, clock=clock)
    plan = InputWatch("/ego_plan", InputLimits(), Role.OPTIONAL, clock=clock)
    watches = [tracks, preds, plan]

    def now() -> tuple[str, str]:
        return with_inputs("ok", "ok", watches, [w.state() for w in watches])

    level, message = now()  # nothing ever came
    assert level == "error"
    assert message.startswith("input /tracks stale: no message yet; risk unknown, not zero")
    assert "/predictions: no message yet" in message
    assert "/ego_plan" not in message  # optional: never raises the level
    assert input_level(tracks, tracks.state()) == "stale"
    assert input_level(plan, plan.state()) == "ok"
    for w in watches:
        w.note()
    assert now() == ("ok", "ok")
    assert with_inputs("warn", "degraded: x", watches,
                       [w.state() for w in watches]) == ("warn", "degraded: x")
    clock.now += 0.3
    tracks.note()  # /tracks flows, /predictions late: WARN
    level, message = now()
    assert level == "warn"
    assert message.startswith("/predictions: late")
    assert input_level(preds, preds.state()) == "warn"
    clock.now += 0.6  # both stale: ERROR, the node's own reason kept after the input's
    level, message = with_inputs("warn", "degraded: x", watches, [w.state() for w in watches])
    assert level == "error"
    assert message.startswith("input /tracks stale: no message for 0.60 s")
    assert message.endswith("degraded: x")


class _SwitchingDeque(deque[float]):
    """A deque whose front reads call ``hooks[thread name](phase, read number)``: the test's
    way to pin where the GIL switches between two threads."""

    hooks: ClassVar[dict[str, Any]] = {}
    reads: ClassVar[dict[str, int]] = {}

    def __getitem__(self, i: Any) -> Any:
        name = threading.current_thread().name
        n = self.reads[name] = self.reads.get(name, 0) + 1
        hook = self.hooks.get(name)
        if hook:
            hook("before", n)
        value = super().__getitem__(i)
        if hook:
            hook("after", n)
        return value


@pytest.mark.parametrize("worker_switch", ["before", "after"])
def test_rate_check_and_a_note_on_two_threads_do_not_interleave(worker_switch: str) -> None:
    """sfrs_node's executor asks the rate (1 Hz check) while its worker notes a /predictions
    message; both trim the expired 9.0 s sample. The interleaving forced here (executor reads
    the expired front, the worker then trims it and reads the front again) gave, unlocked,
    IndexError on the worker (node exit 1) or the fresh sample popped (rate 0 Hz on
    /diagnostics). Locked, the worker waits; the hooks' waits then time out (0.3 s)."""
    watch = InputWatch("/predictions", InputLimits())
    watch.note(now=9.0)
    watch._recent = _SwitchingDeque(watch._recent)
    _SwitchingDeque.reads = {}
    executor_read, worker_reading, executor_done = (threading.Event() for _ in range(3))

    def on_executor(phase: str, n: int) -> None:
        if n == 1 and phase == "after":  # the expired front was read: switch to the worker
            executor_read.set()
            worker_reading.wait(0.3)

    def on_worker(phase: str, n: int) -> None:
        if n == 2 and phase == worker_switch:  # its second front read: switch back
            worker_reading.set()
            executor_done.wait(0.3)

    _SwitchingDeque.hooks = {"executor": on_executor, "worker": on_worker}
    out: dict[str, object] = {}

    def executor() -> None:
        out["rate"] = watch.rate_hz(now=10.5)
        executor_done.set()

    def worker() -> None:
        executor_read.wait(0.3)
        try:
            watch.note(now=10.6)
            out["worker"] = "ok"
        except Exception as err:  # the failure this test is about
            out["worker"] = repr(err)

    threads = [threading.Thread(target=executor, name="executor"),
               threading.Thread(target=worker, name="worker")]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    _SwitchingDeque.hooks = {}
    assert out["worker"] == "ok"
    assert out["rate"] == 0.0  # at 10.5 s, before the 10.6 s note
    assert watch.rate_hz(now=10.6) == 1.0  # the fresh sample was kept
    assert watch.messages == 2
