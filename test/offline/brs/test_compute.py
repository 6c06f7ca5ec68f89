"""Config, checkpoint/resume, padding and the ``reach-risk brs`` commands on a tiny grid."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from reach_risk_ros.commands.brs import DEFAULT_CONFIG, register
from reach_risk_ros.core.brs.errors import BrsConfigError, SolveCheckpointError
from reach_risk_ros.core.brs.grid import Grid
from reach_risk_ros.core.brs.table import load_table
from reach_risk_ros.offline.brs.compute import compute_table, load_snapshots
from reach_risk_ros.offline.brs.config import BrsConfig, load_config
from reach_risk_ros.offline.brs.dynamics import target_values
from reach_risk_ros.offline.brs.solver import SolverConfig, solve

torch.set_num_threads(1)
TINY = Grid.from_steps(
    (-10.0, -4.0, -math.pi / 4, 20.0, 20.0), (40.0, 4.0, math.pi / 4, 40.0, 40.0),
    (2.5, 1.0, math.pi / 4, 5.0, 5.0),
)


def main(argv: list[str]) -> int:
    """``reach-risk`` restricted to the brs command (the full CLI imports every area)."""
    import argparse

    from reach_risk_ros.core.errors import ReachRiskError

    parser = argparse.ArgumentParser(prog="reach-risk")
    register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except ReachRiskError:
        return 1


def _tiny_config() -> BrsConfig:
    base = load_config(DEFAULT_CONFIG)
    return replace(base, grid=TINY, pad_cells=((0, 0),) * 5,
                   solver=SolverConfig(dtype="float64", checkpoint_every_steps=5),
                   storage_dtype="float32")


def test_shipped_config_is_the_paper_grid() -> None:
    config = load_config(DEFAULT_CONFIG)
    assert config.grid.n == (101, 21, 19, 21, 21)  # psi_rel 3 deg on +-27 deg (paper: 9, +-45)
    assert config.grid.size == 17_771_859
    assert config.horizon_s == 2.0
    meta = config.metadata()
    assert meta["bounds"]["beta_max_at_v_min_rad"] == pytest.approx(math.asin(1.5 * 1.738 / 400))
    assert meta["bounds"]["omega_max_at_v_max_radps"] == pytest.approx(1.5 / 40)
    assert meta["dynamics"]["speed_boundary"] == "saturate"


def test_bad_config_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("brs_gate_node:\n  ros__parameters: {}\n")
    with pytest.raises(BrsConfigError, match=r"no brs_compute\.ros__parameters"):
        load_config(path)
    text = DEFAULT_CONFIG.read_text().replace("integrator: rk2", "integrator: euler")
    path.write_text(text)
    with pytest.raises(BrsConfigError, match="integrator must be one of"):
        load_config(path)


def test_interrupted_solve_resumes_to_the_same_result(tmp_path: Path) -> None:
    config = _tiny_config()
    problem = config.problem()
    target = target_values(problem.grid, 4.0, 2.0)
    checkpoint = tmp_path / "solve.ckpt"
    full = solve(problem, target, 2.0, config.solver, progress=False)

    def interrupt(done: int, total: int) -> None:
        if done == 12:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        solve(problem, target, 2.0, config.solver, checkpoint_path=checkpoint,
              fingerprint="abc", progress=False, on_step=interrupt)
    assert checkpoint.exists()
    with pytest.raises(SolveCheckpointError, match=r"solve\.ckpt belongs to a different solve"):
        solve(problem, target, 2.0, config.solver, checkpoint_path=checkpoint,
              fingerprint="other", progress=False)
    resumed = solve(problem, target, 2.0, config.solver, checkpoint_path=checkpoint,
                    fingerprint="abc", progress=False)
    assert resumed.resumed_from_step == 10
    np.testing.assert_array_equal(resumed.values, full.values)


def test_padding_is_cropped_and_changes_values_near_the_speed_faces(tmp_path: Path) -> None:
    config = _tiny_config()
    padded = replace(config, pad_cells=((0, 0), (0, 0), (0, 0), (0, 0), (2, 1)))
    compute_table(config, tmp_path / "a.npz", progress=False)
    compute_table(padded, tmp_path / "b.npz", progress=False)
    a = load_table(tmp_path / "a.npz")
    b = load_table(tmp_path / "b.npz")
    assert a.grid == b.grid == TINY
    assert b.metadata["solve"]["computed_grid"]["n"][4] == TINY.n[4] + 3
    assert b.metadata["solve"]["computed_grid"]["lo"][4] == pytest.approx(10.0)
    assert not np.allclose(a.values, b.values)


@pytest.mark.slow
def test_cli_compute_query_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = DEFAULT_CONFIG.read_text()
    for old, new in (("[-10.0, 40.0, 0.5]", "[-10.0, 40.0, 2.5]"),
                     ("[-4.0, 4.0, 0.4]", "[-4.0, 4.0, 1.0]"),
                     ("[-27.0, 27.0, 3.0]", "[-27.0, 27.0, 27.0]"),
                     ("v_ego_mps: [20.0, 40.0, 1.0]", "v_ego_mps: [20.0, 40.0, 5.0]"),
                     ("v_sur_mps: [20.0, 40.0, 1.0]", "v_sur_mps: [20.0, 40.0, 5.0]"),
                     ("compile: true", "compile: false"),
                     ("pad_cells_below: [0, 0, 0, 0, 10]", "pad_cells_below: [0, 0, 0, 0, 0]"),
                     ("pad_cells_above: [0, 0, 0, 0, 6]", "pad_cells_above: [0, 0, 0, 0, 0]")):
        assert old in text
        text = text.replace(old, new)
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(text)
    out = tmp_path / "tiny.npz"
    snaps = tmp_path / "snaps.npz"
    assert main(["brs", "compute", "--config", str(cfg), "--out", str(out), "--json",
                 "--snapshots", str(snaps)]) == 0
    computed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    taus, snap_values, _ = load_snapshots(snaps)
    assert taus[0] == 0.0
    assert taus[-1] == pytest.approx(2.0)
    np.testing.assert_allclose(snap_values[-1], load_table(out).values, rtol=1e-3, atol=2e-3)
    assert main(["brs", "closed-loop", "--table", str(out), "--snapshots", str(snaps),
                 "--starts", "20", "--dt", "0.05", "--strategies", "worst_case,brake_cut_in",
                 "--ego-portfolio", "--ego-steer", "straight", "--margins", "0,0.4",
                 "--json"]) == 0
    loop = json.loads(capsys.readouterr().out)
    assert loop["all_strategies"]["by_margin"]["0"]["starts"] == 20
    assert set(loop["all_strategies"]["by_margin"]) == {"0", "0.4"}
    assert set(loop["strategies"]) == {"worst_case", "brake_cut_in"}
    assert loop["ego_steer"] == "straight"
    assert loop["portfolio"]["primary"] == "value/straight"
    lost = loop["portfolio"]["by_margin"]["0"]["hits"]
    assert lost <= loop["all_strategies"]["by_margin"]["0"]["hits"]
    saved = sum(loop["portfolio"]["saved_by"].values())
    assert loop["portfolio"]["lost_by_primary"] - lost == saved
    assert main(["brs", "closed-loop", "--table", str(out), "--strategies", "nope"]) == 1
    assert computed["states"] == TINY.size
    assert computed["seconds"] > 0
    assert not out.with_name("tiny.npz.ckpt").exists()
    assert main(["brs", "query", "30", "0", "0", "30", "28", "--table", str(out), "--json"]) == 0
    queried = json.loads(capsys.readouterr().out)
    assert set(queried) == {"value", "verified_safe", "status"}
    assert queried["status"] == "IN_DOMAIN"
    assert queried["verified_safe"] is True  # 30 m ahead, slower by 2 m/s: safe
    assert main(["brs", "query", "0", "0", "0", "30", "28", "--table", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["verified_safe"] is False  # overlapping
    assert main(["brs", "query", "60", "0", "0", "30", "28", "--table", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {
        "value": None, "verified_safe": False, "status": "OUT_OF_DOMAIN"
    }
    png = tmp_path / "slice.png"
    assert main(["brs", "plot", "--table", str(out), "--out", str(png), "--json"]) == 0
    assert png.stat().st_size > 1000
    assert main(["brs", "query", "0", "0", "0", "30", "28", "--table",
                 str(tmp_path / "none.npz")]) == 1
