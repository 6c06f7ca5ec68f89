"""`reach-risk brs exit-time` and `brs safe-share` (issue 16 items 2, 6): known answers on a
linear table, and the commands on the shipped bag / the bench traffic against the gate's own
per-frame decision."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from reach_risk_ros.cli import main
from reach_risk_ros.core import resources
from reach_risk_ros.core.brs.grid import Grid
from reach_risk_ros.core.brs.relative import gate_frame
from reach_risk_ros.core.brs.table import ValueTable, default_table_path, load_table
from reach_risk_ros.core.types import Frame, Track
from reach_risk_ros.offline.brs.gate_study import exit_times, safe_shares, shipped_margin


def _linear_table() -> ValueTable:
    """V = x_rel - 5 [m] on x -10..40 m, y +-4 m, psi +-45 deg, speeds 20..40 m/s."""
    grid = Grid.from_steps((-10.0, -4.0, -math.pi / 4, 20.0, 20.0),
                           (40.0, 4.0, math.pi / 4, 40.0, 40.0),
                           (1.0, 2.0, math.pi / 4, 10.0, 10.0))
    x = grid.axis(0)[:, None, None, None, None]
    return ValueTable(np.broadcast_to(x - 5.0, grid.shape).astype(np.float32), grid, {}, "<lin>")


def _frame(t_s: float, gaps_m: dict[int, float]) -> Frame:
    """Ego at 30 m/s; object id k at ``gaps_m[k]`` ahead in the ego's lane at 25 m/s."""
    ego = Track(id=1, x=30.0 * t_s, y=0.0, vx=30.0, vy=0.0, length=4.0, width=2.0, lane_id=2)
    objects = tuple(Track(id=k, x=ego.x + gap, y=0.0, vx=25.0, vy=0.0, length=4.0, width=2.0,
                          lane_id=2) for k, gap in sorted(gaps_m.items()))
    return Frame(round(1e9 * (100.0 + t_s)), "road", ego, objects)


def test_exit_times_have_the_known_answer() -> None:
    # object 2 closes at 5 m/s from 20 m (V = 15 - 5 t), object 3 stays at 30 m (V = 25)
    frames = [_frame(0.1 * i, {2: 20.0 - 0.5 * i, 3: 30.0}) for i in range(41)]
    out = exit_times(_linear_table(), frames, [0.0, 2.5, 30.0])
    two, three = out["objects"]["2"], out["objects"]["3"]
    assert out["frames"] == 41
    assert out["duration_s"] == pytest.approx(4.0)
    assert two["first_unverified_s"] == {"0": pytest.approx(3.0), "2.5": pytest.approx(2.5),
                                         "30": 0.0}
    assert two["value_at_first_unverified_m"]["0"] == pytest.approx(0.0, abs=1e-5)
    assert three["first_unverified_s"]["0"] is None
    assert three["first_unverified_s"]["30"] == 0.0
    only = exit_times(_linear_table(), frames, [0.0], object_ids=[3])
    assert list(only["objects"]) == ["3"]


def test_safe_shares_count_out_of_domain_as_not_verified() -> None:
    # V = 5 (safe above margins < 5), V = -4 (unsafe), 100 m ahead: out of the table's domain
    frames = [_frame(0.0, {2: 10.0, 3: 1.0, 4: 100.0})] * 4
    out = safe_shares(_linear_table(), frames, [0.0, 4.9, 5.0])
    assert out["object_frames"] == 12
    assert out["frames"] == 4
    assert out["out_of_domain_share"] == pytest.approx(1 / 3)
    assert out["verified_safe_share"] == {"0": pytest.approx(1 / 3), "4.9": pytest.approx(1 / 3),
                                          "5": 0.0}


def test_exit_time_command_on_the_shipped_cutin_bag(capsys: pytest.CaptureFixture[str]) -> None:
    """The command's exit times equal the first frame whose /brs_gate result (gate_frame with
    the margin, as brs_gate_node publishes it) is not verified safe."""
    from reach_risk_ros.commands.sfrs_reference import read_topics

    margin = shipped_margin(resources.config_path("brs.yaml"))
    assert main(["brs", "exit-time", "--object-id", "2", "--margins", f"0,{margin}",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    frames = read_topics(resources.bag_dir("cutin_30_25"), ("/tracks",))["/tracks"]
    table = load_table(default_table_path())
    for m in (0.0, margin):
        first = next(f for f in frames if not next(
            r for r in gate_frame(table, f, m).results if r.object_id == 2).verified_safe)
        expected = (first.stamp_ns - frames[0].stamp_ns) / 1e9
        assert out["objects"]["2"]["first_unverified_s"][f"{m:g}"] == pytest.approx(expected)
    exits = out["objects"]["2"]["first_unverified_s"]
    assert 0.0 < exits[f"{margin:g}"] <= exits["0"] < 4.84  # before the crash frame


def test_safe_share_command_matches_the_gate_on_the_bench_traffic(
        capsys: pytest.CaptureFixture[str]) -> None:
    from reach_risk_ros.bench.pipeline import synthetic_frame

    assert main(["brs", "safe-share", "--vehicles", "10", "--seconds", "1", "--warmup", "0.5",
                 "--margins", "0,2.25", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    table = load_table(default_table_path())
    frames = [synthetic_frame(i, 10, 25.0, 7)[0] for i in range(12, 38)]
    for m in (0.0, 2.25):
        safe = [r.verified_safe for f in frames for r in gate_frame(table, f, m).results]
        assert out["vehicles"]["10"]["verified_safe_share"][f"{m:g}"] == pytest.approx(
            sum(safe) / len(safe))
    assert out["vehicles"]["10"]["object_frames"] == 10 * len(frames)


@pytest.mark.parametrize(("bag", "changes"), [
    ("cutin_30_25", [(0.0, True), (1.28, False), (1.36, True), (1.72, False)]),
    ("cutin_30_25.2", [(0.0, True), (1.76, False), (5.16, True)]),
    ("cutin_30_28", [(0.0, True)]),
])
def test_what_a_planner_sees_of_the_shipped_gate_on_the_cut_ins(
        bag: str, changes: list[tuple[float, bool]]) -> None:
    """The shipped gate (lookup and margin of config/brs.yaml) on the cut-in car, every change
    of verified_safe: on 30/25 it is released at 1.28 s, verified again at 1.36-1.68 s (the
    flicker a planner sees, docs/brs/shipped_table.md) and released for good at 1.72 s, before
    the paper's 2.0 s and 3.1 s before the crash at 4.84 s; the near miss is verified again
    only once it has passed; the safe cut-in stays verified throughout."""
    from reach_risk_ros.commands.sfrs_reference import read_topics

    margin = shipped_margin(resources.config_path("brs.yaml"))
    frames = read_topics(resources.bag_dir(bag), ("/tracks",))["/tracks"]
    table = load_table(default_table_path())
    t0 = frames[0].stamp_ns
    series = [(round((f.stamp_ns - t0) / 1e9, 6), next(
        r for r in gate_frame(table, f, margin).results if r.object_id == 2).verified_safe)
        for f in frames]
    seen = [(t, safe) for i, (t, safe) in enumerate(series) if i == 0 or safe != series[i - 1][1]]
    assert seen == changes
