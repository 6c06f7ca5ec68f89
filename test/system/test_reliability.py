"""Bad input and faults through the real nodes over DDS: nothing crashes, nothing vanishes.

Each case gets its documented status (README "Statuses"): INVALID_INPUT for non-finite or
non-physical tracks (the ego's included), OUT_OF_GRID for speeds outside the SFRS grid, BRS
OUT_OF_DOMAIN never verified safe, DEGRADED (HSRS) while no fresh prediction exists.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest

from reach_risk_ros.core.types import Frame, GateStatus, RiskStatus, Track
from reach_risk_ros.ros.launcher import NodeProcesses, isolated_env

from .client import PipelineClient, cv_plan
from .conftest import wait_until

STEP_NS = 40_000_000  # 25 Hz


def _ego(t_s: float) -> Track:
    return Track(1, x=100.0 + 30.0 * t_s, y=0.0, vx=30.0, vy=0.0, lane_id=3)


def _cut_in(t_s: float, oid: int = 2) -> Track:
    """Close, drifting left into the ego's lane: never verified safe by the BRS."""
    return Track(oid, x=108.0 + 27.0 * t_s, y=-2.6 + 0.3 * t_s, vx=27.0, vy=0.3, lane_id=4)


def _far(t_s: float, oid: int) -> Track:
    """In the next lane, 20-30 m ahead at the ego's speed: verified safe by the BRS."""
    return Track(oid, x=100.0 + 20.0 + oid + 30.0 * t_s, y=3.75, vx=30.0, vy=0.0, lane_id=2)


class Stream:
    """Frames 40 ms apart (25 Hz in stamps); each send waits for its /collision_risk."""

    def __init__(self, client: PipelineClient, start_s: float) -> None:
        self.client = client
        self.index = 0
        self.start_ns = round(start_s * 1e9)

    def t(self) -> float:
        """Scene time [s] since the stream started (the stamps are offset by the start)."""
        return self.index * STEP_NS / 1e9

    def send(self, *objects: Track, ego: Track | None = None, wait: bool = True) -> int:
        t = self.t()
        stamp = self.start_ns + self.index * STEP_NS
        ego = ego if ego is not None else _ego(t)
        self.client.send(Frame(stamp, "road", ego, objects), cv_plan(stamp, _ego(t)))
        self.index += 1
        if wait:
            self.client.wait_risk(stamp)
        else:
            self.client.spin_for(STEP_NS / 1e9)
        return stamp

    def warm_up(self, seconds: float = 2.6) -> None:
        """Give the predictor its 2 s of history for ids 2 and 10..12."""
        for _ in range(round(seconds / 0.04)):
            t = self.t()
            self.send(_cut_in(t), _far(t, 10), _far(t, 11), _far(t, 12))


def _status(frame: object, index: int) -> RiskStatus:
    return frame.risks[index].status  # type: ignore[attr-defined, no-any-return]


@pytest.mark.slow
def test_bad_fields_get_documented_statuses(client: PipelineClient,
                                            live_pipeline: NodeProcesses) -> None:
    stream = Stream(client, start_s=10.0)
    stream.warm_up()
    t = stream.t()
    nan_x = Track(10, x=math.nan, y=3.75, vx=29.0, vy=0.0)
    inf_v = Track(11, x=140.0, y=3.75, vx=math.inf, vy=0.0)
    negative = Track(12, x=140.0, y=3.75, vx=29.0, vy=0.0, length=-4.0)
    fast = Track(13, x=_ego(t).x + 12.0, y=-3.0, vx=55.0, vy=0.0)   # beyond the SFRS vx axis
    far = Track(14, x=_ego(t).x + 70.0, y=0.0, vx=20.0, vy=0.0)    # beyond the BRS x axis
    stamp = stream.send(_cut_in(t), nan_x, inf_v, negative, fast, far)
    risks = client.risks[stamp]
    assert [r.object_id for r in risks.risks] == [2, 10, 11, 12, 13, 14]  # same order, none lost
    assert _status(risks, 0) == RiskStatus.ESTIMATED
    assert [_status(risks, i) for i in (1, 2, 3)] == [RiskStatus.INVALID_INPUT] * 3
    assert _status(risks, 4) == RiskStatus.OUT_OF_GRID
    assert _status(risks, 5) != RiskStatus.SAFE_BY_BRS  # outside the table is never safe
    gates = client.gates[stamp].results
    assert [g.status for g in gates][1:4] == [GateStatus.INVALID_INPUT] * 3
    assert gates[5].status == GateStatus.OUT_OF_DOMAIN
    assert not gates[5].verified_safe
    assert all(r.detail for r in risks.risks[1:5])  # the reason is said

    bad_ego = Track(1, x=math.nan, y=0.0, vx=30.0, vy=0.0)
    stamp = stream.send(_cut_in(stream.t()), _far(stream.t(), 10), ego=bad_ego)
    assert {r.status for r in client.risks[stamp].risks} == {RiskStatus.INVALID_INPUT}

    stamp = stream.send()  # empty object list
    assert client.risks[stamp].risks == ()
    assert not client.risks[stamp].alert

    t = stream.t()
    stamp = stream.send(_cut_in(t), _cut_in(t))  # duplicate ids: both answered, same estimate
    dup = client.risks[stamp].risks
    assert [r.object_id for r in dup] == [2, 2]
    assert dup[0].collision_probability == dup[1].collision_probability

    t = stream.t()
    stamp = stream.send(_cut_in(t), _far(t, 10))  # and the pipeline still works normally
    assert _status(client.risks[stamp], 0) == RiskStatus.ESTIMATED
    live_pipeline.check_alive()


@pytest.mark.slow
def test_time_going_backwards_and_a_100_hz_burst(client: PipelineClient,
                                                 live_pipeline: NodeProcesses) -> None:
    stream = Stream(client, start_s=100.0)
    stream.warm_up()
    back = Stream(client, start_s=50.0)  # a replay restarting
    t = back.t()
    stamp = back.send(_cut_in(t), _far(t, 10))
    assert _status(client.risks[stamp], 0) == RiskStatus.DEGRADED  # predictor history reset
    assert "HSRS fallback" in client.risks[stamp].risks[0].detail
    back.warm_up()
    t = back.t()
    stamp = back.send(_cut_in(t), _far(t, 10))
    assert _status(client.risks[stamp], 0) == RiskStatus.ESTIMATED, client.risks[stamp].risks[0]

    burst = Stream(client, start_s=200.0)
    stamps = []
    for i in range(100):  # 1 s of /tracks at 100 Hz (stamps 10 ms apart)
        stamp = burst.start_ns + i * 10_000_000
        t = stamp / 1e9
        client.send(Frame(stamp, "road", _ego(t), (_far(t, 10), _far(t, 11), _far(t, 12))),
                    cv_plan(stamp, _ego(t)))
        stamps.append(stamp)
        client.spin_for(0.01)
    burst_end = time.monotonic()
    # frame_policy latest: a frame is answered, or counted (skipped / lost) in the next answer
    assert wait_until(lambda: (client.spin_for(0.05), stamps[-1] in client.risks)[1], 30.0)
    caught_up = client.risk_arrival[stamps[-1]] - burst_end
    answered = [s for s in stamps if s in client.risks]
    assert all(len(client.risks[s].risks) == 3 for s in answered)
    previous = -1
    for s in answered:
        skipped, lost = client.skip_counts[s]
        assert stamps.index(s) - previous - 1 == skipped + lost, (s, skipped, lost)
        previous = stamps.index(s)
    assert len(answered) + sum(sum(client.skip_counts[s]) for s in answered) == len(stamps)
    print(f"\n100 Hz burst: {len(answered)} of {len(stamps)} frames answered, "
          f"{sum(client.skip_counts[s][0] for s in answered)} skipped, "
          f"{sum(client.skip_counts[s][1] for s in answered)} lost (counted); the last one "
          f"answered {max(caught_up, 0.0):.2f} s after the burst")
    live_pipeline.check_alive()


@pytest.mark.slow
def test_predictor_killed_then_restarted(client: PipelineClient,
                                         live_pipeline: NodeProcesses) -> None:
    stream = Stream(client, start_s=300.0)
    stream.warm_up()
    t = stream.t()
    assert _status(client.risks[stream.send(_cut_in(t))], 0) == RiskStatus.ESTIMATED
    live_pipeline.kill("predictor_node")
    killed_stamp = stream.start_ns + stream.index * STEP_NS
    degraded_after_s = None
    for _ in range(75):  # 3 s of frames
        t = stream.t()
        stamp = stream.send(_cut_in(t))
        if _status(client.risks[stamp], 0) == RiskStatus.DEGRADED:
            degraded_after_s = (stamp - killed_stamp) / 1e9
            break
    # Measured in frame time: the stream is sent in lockstep (slower than real time on this
    # machine); the last prediction stays usable for prediction_max_age_s = 0.6 s.
    assert degraded_after_s is not None
    assert degraded_after_s < 1.0
    live_pipeline.start("predictor_node")
    recovered = False
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline and not recovered:
        t = stream.t()
        stamp = stream.send(_cut_in(t))
        recovered = _status(client.risks[stamp], 0) == RiskStatus.ESTIMATED
    assert recovered, "no ESTIMATED within 60 s of the predictor's restart"
    live_pipeline.check_alive()


@pytest.mark.slow
def test_diagnostics_name_each_node_state(client: PipelineClient) -> None:
    stream = Stream(client, start_s=400.0)
    stream.warm_up(1.2)
    client.spin_for(2.5)
    names = set(client.diagnostics)
    assert any(n.startswith("brs_gate_node") for n in names), names
    assert any(n.startswith("sfrs_node") for n in names), names
    assert any(n.startswith("predictor_node") for n in names), names
    for statuses in client.diagnostics.values():
        assert statuses[-1].message  # a reason, "ok" included
        assert {kv.key for kv in statuses[-1].values}


@pytest.mark.parametrize("table", ["missing", "corrupt"])
def test_bad_value_table_stops_the_gate_node(table: str, tmp_path: Path) -> None:
    path = tmp_path / "table.npz"
    if table == "corrupt":
        path.write_bytes(b"PK\x03\x04 definitely not a value table")
    nodes = NodeProcesses(nodes=("brs_gate_node",), env=isolated_env(99), log_dir=tmp_path,
                          extra_args={"brs_gate_node": ["-p", f"table_path:={path}"]})
    nodes.start()
    proc = nodes.processes["brs_gate_node"]
    proc.wait(timeout=60)
    log = (tmp_path / "brs_gate_node.log").read_text()
    assert proc.returncode != 0
    assert str(path) in log
