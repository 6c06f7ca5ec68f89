"""Scheme sl_speed (offline/brs/split.py) against exact values, against today's scheme, and its
checkpoint/resume; a small grid of the refinement study's crossing case."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from reach_risk_ros.commands.brs import DEFAULT_CONFIG
from reach_risk_ros.core.brs.errors import BrsConfigError
from reach_risk_ros.core.brs.grid import Grid
from reach_risk_ros.offline.brs.compute import crop_padding
from reach_risk_ros.offline.brs.config import load_config
from reach_risk_ros.offline.brs.dynamics import RelativeProblem, target_values
from reach_risk_ros.offline.brs.refinement import (
    Level,
    aligned_case,
    crossing_exact,
    error_figures,
)
from reach_risk_ros.offline.brs.solver import SolverConfig, solve
from reach_risk_ros.offline.brs.split import _Shift, shift_candidates, speed_step_length

torch.set_num_threads(1)
STORED = Grid.from_steps((-10.0, -4.0, 0.0, 28.0, 24.0), (40.0, 4.0, math.radians(18), 32.0, 32.0),
                         (1.0, 0.8, math.radians(9), 1.0, 1.0))
PADS = ((0, 0), (0, 0), (0, 0), (0, 0), (10, 6))


def test_braking_moves_exactly_one_speed_node() -> None:
    a_lo = np.array([0.0, -5.0, -5.0, -5.0])  # saturated at the lowest node
    a_hi = np.array([3.0, 3.0, 3.0, 0.0])  # and at the highest
    shifts = shift_candidates(a_lo, a_hi, 0.2, 1.0)
    assert np.array_equal(shifts[0], [0.0, -1.0, -1.0, -1.0])
    assert np.allclose(shifts[1], [0.6, 0.6, 0.6, 0.0])
    # whole nodes in between: -1 (a repeat of the braking shift except at the saturated node,
    # where it clips to 0) and 0; each distinct array is kept once
    assert len(shifts) == 3
    assert np.array_equal(shifts[2], [0.0, 0.0, 0.0, 0.0])
    assert all(not np.array_equal(a, b) for i, a in enumerate(shifts) for b in shifts[:i])
    brake = _Shift(shifts[0], 0, 1, torch.float64, torch.device("cpu"))
    assert brake.exact
    values = torch.tensor([1.0, 2.0, 4.0, 8.0], dtype=torch.float64)
    assert brake(values).tolist() == [1.0, 1.0, 2.0, 4.0]
    accel = _Shift(shifts[1], 0, 1, torch.float64, torch.device("cpu"))
    assert accel(values).tolist() == pytest.approx([1.6, 3.2, 6.4, 8.0])


def _crossing_problem() -> tuple[RelativeProblem, np.ndarray]:
    base = load_config(DEFAULT_CONFIG)
    grid = STORED.pad_axes(PADS)
    problem = RelativeProblem(replace(base.bounds, a_lat_max=0.0), grid, "saturate")
    return problem, target_values(grid, base.vehicle_length_m, base.vehicle_width_m)


@pytest.mark.slow
def test_sl_speed_is_accurate_on_the_crossing_case_and_beats_lax_friedrichs() -> None:
    base = load_config(DEFAULT_CONFIG)
    problem, target = _crossing_problem()
    assert speed_step_length(problem.grid, problem.speed_accelerations()) == pytest.approx(0.2)
    coords = [STORED.axis(0), STORED.axis(1), np.array([math.radians(9)]), STORED.axis(3),
              STORED.axis(4)]
    mesh = [m.ravel() for m in np.meshgrid(*coords, indexing="ij")]
    exact, tight = crossing_exact(base, problem.grid, mesh)
    assert tight.mean() > 0.8
    figures = {}
    for scheme in ("lf", "sl_speed"):
        result = solve(problem, target, 2.0, SolverConfig(scheme=scheme), progress=False)
        stored = crop_padding(result.values, PADS)[:, :, 1].reshape(-1).astype(np.float64)
        figures[scheme] = error_figures(stored[tight], exact[tight])
    sl, lf = figures["sl_speed"], figures["lf"]
    assert sl["nodes"] > 5000
    assert sl["max_optimistic_error_m"] < 1.0, sl
    assert sl["mean_abs_error_near_boundary_m"] < 0.15, sl
    assert sl["false_safe_nodes_margin_1m"] == 0.0, sl
    # no speed-axis dissipation: less optimism than Lax-Friedrichs at the same grid (the mean
    # error is the same: it comes from the position axes, see docs/brs/refinement.md)
    assert sl["max_optimistic_error_m"] < lf["max_optimistic_error_m"], (sl, lf)
    assert sl["false_safe_nodes_margin_0.5m"] <= lf["false_safe_nodes_margin_0.5m"], (sl, lf)


def test_sl_speed_resumes_from_its_checkpoint(tmp_path: Path) -> None:
    grid = Grid.from_steps((-10.0, -4.0, -math.radians(9), 28.0, 26.0),
                           (30.0, 4.0, math.radians(9), 32.0, 30.0),
                           (2.0, 1.0, math.radians(9), 1.0, 1.0))
    base = load_config(DEFAULT_CONFIG)
    problem = RelativeProblem(base.bounds, grid, "saturate")
    target = target_values(grid, 4.0, 2.0)
    settings = SolverConfig(scheme="sl_speed", dtype="float64", checkpoint_every_steps=1)
    full = solve(problem, target, 1.0, settings, progress=False)
    ckpt = tmp_path / "t.ckpt"

    def stop(done: int, total: int) -> None:
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        solve(problem, target, 1.0, settings, checkpoint_path=ckpt, fingerprint="f",
              progress=False, on_step=stop)
    resumed = solve(problem, target, 1.0, settings, checkpoint_path=ckpt, fingerprint="f",
                    progress=False)
    assert resumed.resumed_from_step == 2
    assert np.array_equal(resumed.values, full.values)
    assert (full.values <= target + 1e-12).all()
    assert (full.values < 0).sum() > (target < 0).sum()  # the tube grew


def test_sl_speed_refuses_a_problem_without_speed_axes() -> None:
    from reach_risk_ros.offline.brs.validation import IntegratorPursuit, disk_target

    grid = Grid((-2.0, -2.0), (2.0, 2.0), (9, 9))
    with pytest.raises(BrsConfigError, match="sl_speed"):
        solve(IntegratorPursuit(grid, 0.5, 1.0), disk_target(grid, (0.0, 0.0), 1.0), 1.0,
              SolverConfig(scheme="sl_speed"), progress=False)


@pytest.mark.slow
def test_split_with_godunov_psi_is_less_optimistic_on_the_aligned_slice() -> None:
    # a coarse level of the refinement study (x 2 m): the shipped scheme against the new one
    # on the exact aligned slice; docs/brs/refinement.md has the finer levels
    base = load_config(DEFAULT_CONFIG)
    level = Level("test", 2.0, 0.8, 1.0)
    lf = aligned_case(base, level, SolverConfig(), progress=False, compare=level)
    new = aligned_case(base, level, SolverConfig(scheme="sl_speed", godunov_axis=2),
                       progress=False, compare=level)
    assert lf["nodes"] == new["nodes"] > 1500
    assert lf["max_optimistic_error_m"] > 2.5, lf  # the dissipation issue 16 is about
    assert new["max_optimistic_error_m"] < lf["max_optimistic_error_m"] - 0.8, (new, lf)
    assert new["mean_abs_error_near_boundary_m"] < 0.5 * lf["mean_abs_error_near_boundary_m"]
    assert new["false_safe_nodes_margin_0m"] < 0.5 * lf["false_safe_nodes_margin_0m"]
    assert new["false_safe_nodes_margin_2.5m"] == lf["false_safe_nodes_margin_2.5m"] == 0.0


def test_refinement_study_command_refuses_unknown_names() -> None:
    import argparse

    from reach_risk_ros.commands.brs import register

    parser = argparse.ArgumentParser(prog="reach-risk")
    register(parser.add_subparsers(dest="command"))
    for argv in (["--schemes", "lf,weno9"], ["--levels", "x7"], ["--cases", "spiral"]):
        args = parser.parse_args(["brs", "refinement-study", *argv])
        with pytest.raises(BrsConfigError, match="unknown"):
            args.func(args)


def test_error_figures_count_what_decides_the_gate() -> None:
    stored = np.array([1.0, 0.3, -0.5, 2.0, -1.0])
    exact = np.array([0.5, -0.1, -1.0, 3.0, -2.0])
    figures = error_figures(stored, exact)
    assert figures["margin_needed_m"] == 0.3  # the largest solver value where exact <= 0
    assert figures["false_safe_nodes_margin_0m"] == 1.0
    assert figures["false_safe_nodes_margin_0.5m"] == 0.0
    assert figures["max_optimistic_error_m"] == 1.0  # at the deep node exact -2
    assert figures["max_optimistic_error_exact_above_-1m_m"] == 0.5


@pytest.mark.parametrize("compile_step", [False, pytest.param(True, marks=pytest.mark.slow)])
def test_sl_speed_in_blocks_gives_the_same_values_bit_for_bit(compile_step: bool) -> None:
    """The position step in blocks of v_ego nodes and the speed step in blocks of x nodes
    (``position_block_bytes``) change no value: neither sub-step couples the blocked axis."""
    from reach_risk_ros.offline.brs.split import _blocks, solve_split

    grid = Grid.from_steps((-10.0, -4.0, -math.radians(9), 26.0, 24.0),
                           (20.0, 4.0, math.radians(9), 32.0, 30.0),
                           (1.0, 0.8, math.radians(3), 1.0, 1.0))
    base = load_config(DEFAULT_CONFIG)
    problem = RelativeProblem(base.bounds, grid, "saturate")
    target = target_values(grid, 4.0, 2.0)
    settings = SolverConfig(scheme="sl_speed", godunov_axis=2, compile=compile_step)
    whole = solve_split(problem, target, 0.6, settings, progress=False)
    per_node = grid.size // grid.shape[3]
    assert len(_blocks(grid.shape, 3, 2 * per_node)) == 4  # 7 v_ego nodes: 2 + 2 + 2 + 1
    blocked = solve_split(problem, target, 0.6, settings, progress=False,
                          position_block_bytes=2 * per_node * 4)
    assert np.array_equal(whole.values, blocked.values)
    assert whole.steps == blocked.steps


def _padded_v_sur_problem() -> tuple[RelativeProblem, np.ndarray, tuple[tuple[int, int], ...]]:
    """A small grid whose v_sur axis is padded like the shipped one (3 below, 2 above here)."""
    pads = ((0, 0), (0, 0), (0, 0), (0, 0), (3, 2))
    stored = Grid.from_steps((-10.0, -4.0, -math.radians(9), 26.0, 24.0),
                             (20.0, 4.0, math.radians(9), 32.0, 30.0),
                             (1.0, 0.8, math.radians(3), 1.0, 1.0))
    grid = stored.pad_axes(pads)
    base = load_config(DEFAULT_CONFIG)
    return RelativeProblem(base.bounds, grid, "saturate"), target_values(grid, 4.0, 2.0), pads


def test_speed_windows_shrink_by_the_speed_step_stencil() -> None:
    from reach_risk_ros.offline.brs.split import speed_windows

    problem, _, _ = _padded_v_sur_problem()
    accelerations = problem.speed_accelerations()
    shifts = shift_candidates(*accelerations[1], 0.2, 1.0)  # brake -1 node, accelerate +0.6
    # 12 v_sur nodes, the stored ones 3..9: one node more on each side per step back, cut at
    # the faces (the top face, 2 nodes above the stored ones, is needed for 3 of 5 steps)
    assert speed_windows(shifts, (3, 10), 5) == [
        (0, 12), (0, 12), (0, 12), (1, 12), (2, 11), (3, 10)]
    # the shipped grid: 37 v_sur nodes, 10 + 6 padded; 604 of 740 node-layers of position steps
    config = load_config(DEFAULT_CONFIG)
    shipped_problem = config.problem()
    assert shipped_problem.grid.shape[4] == 37
    assert config.pad_cells[4] == (10, 6)
    shipped = speed_windows(
        shift_candidates(*shipped_problem.speed_accelerations()[1], 0.2, 1.0), (10, 31), 10)
    assert shipped[:6] == [(0, 37), (1, 37), (2, 37), (3, 37), (4, 37), (5, 36)]
    assert shipped[-1] == (10, 31)
    assert sum(hi - lo for lo, hi in shipped[:-1]) + sum(hi - lo for lo, hi in shipped[1:]) == 604


@pytest.mark.parametrize("compile_step", [False, pytest.param(True, marks=pytest.mark.slow)])
def test_shrinking_v_sur_gives_the_stored_values_bit_for_bit(
    compile_step: bool, tmp_path: Path
) -> None:
    """Solving only the v_sur nodes the stored ones depend on (``keep_v_sur``, what ``brs
    compute`` does with the padding) changes no stored value or snapshot; a resume from its
    checkpoint neither; a window one node short is refused (it would read unsolved nodes)."""
    from reach_risk_ros.offline.brs import split

    problem, target, pads = _padded_v_sur_problem()
    settings = SolverConfig(scheme="sl_speed", godunov_axis=2, compile=compile_step,
                            checkpoint_every_steps=1)
    taus = [0.0, 0.4, 1.0]
    full = split.solve_split(problem, target, 1.0, settings, progress=False, snapshot_taus=taus)
    shrunk = split.solve_split(problem, target, 1.0, settings, progress=False,
                               snapshot_taus=taus, keep_v_sur=(3, 10))
    assert np.array_equal(crop_padding(full.values, pads), crop_padding(shrunk.values, pads))
    assert full.values.dtype == shrunk.values.dtype
    assert np.isnan(shrunk.values[..., :3]).all()
    assert np.isnan(shrunk.values[..., 10:]).all()
    assert not np.isnan(crop_padding(shrunk.values, pads)).any()
    assert shrunk.snapshot_taus == full.snapshot_taus
    for a, b in zip(full.snapshots, shrunk.snapshots, strict=True):
        assert np.array_equal(crop_padding(a, pads), crop_padding(b, pads))
    assert (full.values < 0).sum() > (target < 0).sum()  # the tube grew: not a trivial solve
    # windows 12, 12, 12, 11, 9, 7 nodes: (56 + 51) of 2 x 5 x 12 node-layers per sub-step
    layers = shrunk.timings["v_sur_node_layers"]
    assert layers * 120 == 107 * shrunk.timings["v_sur_node_layers_unshrunk"]
    assert full.timings["v_sur_node_layers"] == full.timings["v_sur_node_layers_unshrunk"]
    # through the solver's interface (what compute_table calls) the same
    via_solve = solve(problem, target, 1.0, settings, progress=False, cropped=pads)
    assert np.array_equal(via_solve.values, shrunk.values, equal_nan=True)

    ckpt = tmp_path / "t.ckpt"

    def stop(done: int, total: int) -> None:
        if done == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        split.solve_split(problem, target, 1.0, settings, checkpoint_path=ckpt,
                          fingerprint="f", progress=False, on_step=stop, keep_v_sur=(3, 10))
    resumed = split.solve_split(problem, target, 1.0, settings, checkpoint_path=ckpt,
                                fingerprint="f", progress=False, keep_v_sur=(3, 10))
    assert resumed.resumed_from_step == 3
    assert np.array_equal(resumed.values, shrunk.values, equal_nan=True)


def test_a_v_sur_window_too_narrow_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    from reach_risk_ros.offline.brs import split

    problem, target, _ = _padded_v_sur_problem()
    exact = split.speed_windows

    def one_short(*args: object) -> list[tuple[int, int]]:
        windows = exact(*args)  # type: ignore[arg-type]
        return [(lo + 1, hi) if k == 3 else (lo, hi) for k, (lo, hi) in enumerate(windows)]

    monkeypatch.setattr(split, "speed_windows", one_short)
    with pytest.raises(ValueError, match="reads below"):
        split.solve_split(problem, target, 1.0, SolverConfig(scheme="sl_speed", compile=False),
                          progress=False, keep_v_sur=(3, 10))
