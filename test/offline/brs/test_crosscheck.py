"""`reach-risk brs crosscheck` (issue 16 item 5): the comparison logic without hj_reachability,
and, when the optional extra is installed, the independent game against the package's
Hamiltonian and the real command on a tiny grid. CI does not install hj_reachability, so the
last two are skipped there (with the reason); `make crosscheck` installs and runs it."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from reach_risk_ros.cli import main
from reach_risk_ros.core import resources
from reach_risk_ros.core.brs.errors import BrsConfigError
from reach_risk_ros.core.brs.grid import Grid
from reach_risk_ros.core.brs.table import ValueTable, default_table_path, load_table
from reach_risk_ros.offline.brs.config import load_config
from reach_risk_ros.offline.brs.crosscheck import (
    coarse_grid,
    compare_with_table,
    grid_nodes,
    missing_solver,
    save_reference,
)

CONFIG = load_config(resources.config_path("brs.yaml"))
NO_HJ = missing_solver()
needs_hj = pytest.mark.skipif(
    NO_HJ is not None,
    reason="hj_reachability not installed (optional extra, not installed in CI: "
    "`pip install -e .[crosscheck] -c constraints.txt` or `make crosscheck`)")
TINY_STEPS = (5.0, 2.0, 27.0, 10.0, 12.0)  # psi -27, 0, 27 deg (the shipped +-27 deg)


def _linear_table() -> ValueTable:
    """V = x - 5 [m] on a small stored grid (x step 2 m): multilinear lookup is exact."""
    grid = Grid.from_steps((-10.0, -4.0, -math.pi / 4, 20.0, 20.0),
                           (40.0, 4.0, math.pi / 4, 40.0, 40.0),
                           (2.0, 2.0, math.pi / 4, 10.0, 10.0))
    x = grid.axis(0)[:, None, None, None, None]
    values = np.broadcast_to(x - 5.0, grid.shape).astype(np.float32)
    return ValueTable(values, grid, {}, "<linear>")


def test_comparison_against_a_table_whose_answer_is_known() -> None:
    table = _linear_table()
    # reference nodes every 5 m in x (x = -5, 5, 15, ... lie between table nodes), v_sur from
    # 10 m/s (the 10 m/s slice is outside the stored domain and must not be compared)
    ref_grid = Grid.from_steps((-10.0, -4.0, -math.pi / 4, 20.0, 10.0),
                               (40.0, 4.0, math.pi / 4, 40.0, 40.0),
                               (5.0, 4.0, math.pi / 4, 10.0, 10.0))
    x = grid_nodes(ref_grid)[:, 0].reshape(ref_grid.shape)
    reference = x - 5.0
    reference[x == 10.0] -= 7.0  # table optimistic by 7 m: table +5, reference -2
    reference[x == 0.0] += 3.0  # table pessimistic by 3 m: table -5, reference -2
    figures = compare_with_table(reference, ref_grid, table, far_m=1.0)
    per_slice = 3 * 3 * 3 * 3  # y, psi, v_ego, stored v_sur nodes per x value
    assert figures["nodes"] == 11 * per_slice
    # only the x = 10 slice disagrees in sign
    assert figures["sign_agreement"] == pytest.approx(1 - 1 / 11)
    # |reference| > 1 everywhere but at x = 5 (reference 0); the disagreeing slice stays
    assert figures["nodes_far"] == 10 * per_slice
    assert figures["sign_agreement_far"] == pytest.approx(0.9)
    assert figures["far_disagreements_table_optimistic"] == per_slice
    assert figures["far_disagreements_table_pessimistic"] == 0
    assert figures["mean_abs_difference_m"] == pytest.approx(10 / 11, abs=1e-5)
    assert figures["mean_difference_m"] == pytest.approx(4 / 11, abs=1e-5)
    assert figures["max_abs_difference_m"] == pytest.approx(7.0, abs=1e-5)
    assert figures["max_optimistic_difference_m"] == pytest.approx(7.0, abs=1e-5)
    assert figures["max_optimistic_at"]["x_rel_m"] == 10.0
    assert figures["max_optimistic_table_value_m"] == pytest.approx(5.0, abs=1e-5)
    assert figures["max_optimistic_reference_value_m"] == pytest.approx(-2.0)
    assert figures["max_pessimistic_difference_m"] == pytest.approx(3.0, abs=1e-5)
    # reference unsafe (V <= 0) at x = -10, -5, 0, 5 and the shifted 10; the table at x <= 5
    assert figures["unsafe_share_reference"] == pytest.approx(5 / 11)
    assert figures["unsafe_share_table"] == pytest.approx(4 / 11)
    # nodes the reference calls unsafe: table -15, -10, -5, 0 and 5 (the shifted slice)
    assert figures["margin_needed_m"] == pytest.approx(5.0, abs=1e-5)
    # |reference| < 3 m at x = 0, 5, 10 (-2, 0, -2): differences -3, 0, +7
    assert figures["nodes_near_boundary"] == 3 * per_slice
    assert figures["max_optimistic_difference_near_boundary_m"] == pytest.approx(7.0, abs=1e-5)
    assert figures["max_optimistic_near_boundary_at"]["x_rel_m"] == 10.0
    assert figures["mean_abs_difference_near_boundary_m"] == pytest.approx(10 / 3, abs=1e-5)
    # the x = 10 slice: reference unsafe, table 5 m: above every margin up to 2.5 m
    for m in ("0", "0.5", "1", "2.25", "2.5"):
        assert figures[f"table_safe_reference_unsafe_margin_{m}m"] == per_slice


def test_identical_values_agree_everywhere() -> None:
    table = _linear_table()
    figures = compare_with_table(table.values.astype(np.float64), table.grid, table)
    assert figures["sign_agreement"] == 1.0
    assert figures["max_abs_difference_m"] < 1e-6
    assert figures["max_optimistic_difference_m"] < 1e-6
    assert figures["unsafe_share_reference"] == figures["unsafe_share_table"]


def test_comparison_refuses_a_wrong_shape_and_a_disjoint_domain() -> None:
    table = _linear_table()
    with pytest.raises(BrsConfigError, match="shape"):
        compare_with_table(np.zeros((2, 2, 2, 2, 2)), table.grid, table)
    far_grid = Grid.from_steps((100.0, -4.0, -0.5, 20.0, 20.0), (120.0, 4.0, 0.5, 40.0, 40.0),
                               (10.0, 4.0, 0.5, 10.0, 10.0))
    with pytest.raises(BrsConfigError, match="stored domain"):
        compare_with_table(np.zeros(far_grid.shape), far_grid, table)


def test_coarse_grid_spans_the_computational_domain_of_the_config() -> None:
    grid = coarse_grid(CONFIG, (1.0, 0.8, 9.0, 2.0, 2.0))
    domain = CONFIG.compute_grid  # stored grid plus the v_sur padding (solved 10..46 m/s)
    assert grid.lo == pytest.approx(domain.lo)
    assert grid.hi == pytest.approx(domain.hi)
    assert grid.shape == (51, 11, 7, 11, 19)  # psi_rel -27..27 deg in 9 deg steps
    with pytest.raises(BrsConfigError, match="do not divide"):
        coarse_grid(CONFIG, (3.0, 0.8, 9.0, 2.0, 2.0))  # 50 m is no multiple of 3 m


def test_missing_solver_exits_2_with_the_install_hint(monkeypatch: pytest.MonkeyPatch,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setitem(sys.modules, "hj_reachability", None)  # importable no more
    assert main(["brs", "crosscheck"]) == 2
    err = capsys.readouterr().err
    assert "pip install -e .[crosscheck]" in err
    assert "make crosscheck" in err


def test_exact_slice_figures_measure_a_known_offset() -> None:
    """A reference equal to the exact aligned-following value + 0.5 m on the slice nodes has
    max optimistic error 0.5 m; the table's figures are those of `brs accuracy` there."""
    from reach_risk_ros.offline.brs.crosscheck import exact_slice_figures
    from reach_risk_ros.offline.brs.longitudinal import aligned_following_value

    grid = coarse_grid(CONFIG, TINY_STEPS)
    nodes = grid_nodes(grid)
    domain = CONFIG.compute_grid
    exact = aligned_following_value(
        nodes[:, 0], nodes[:, 3], nodes[:, 4], horizon_s=CONFIG.horizon_s,
        brake_mps2=-CONFIG.bounds.a_sur_min, v_ego_floor=domain.lo[3],
        v_sur_floor=domain.lo[4], dt_s=2e-3)
    figures = exact_slice_figures((exact + 0.5).reshape(grid.shape), grid,
                                  load_table(default_table_path()), CONFIG)
    ref = figures["reference"]
    # x 5, 10, ..., 40 (x > 4.5 m) x v_ego 20, 30, 40 x v_sur 22, 34 on y = psi = 0
    assert ref["nodes"] == 8 * 3 * 2
    assert ref["max_optimistic_error_m"] == pytest.approx(0.5)
    assert ref["max_pessimistic_error_m"] == pytest.approx(-0.5)
    assert figures["table"]["nodes"] == ref["nodes"]


def test_command_compares_a_saved_reference_without_hj(tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    """--reference skips the solve: a reference that is the shipped table itself (at the coarse
    nodes; 2 m above it at the x = 30 m nodes) gives full agreement but there."""
    grid = coarse_grid(CONFIG, TINY_STEPS)
    table = load_table(default_table_path())
    nodes = grid_nodes(grid)
    values, _ = table.interpolate(nodes)  # extrapolated outside the stored domain: not compared
    values = values.reshape(grid.shape)
    values[nodes[:, 0].reshape(grid.shape) == 30.0] += 2.0
    ref = tmp_path / "ref.npz"
    save_reference(ref, values, grid, {"solver": "test"})
    steps = [f"{v:g}" for v in TINY_STEPS]
    assert main(["brs", "crosscheck", "--reference", str(ref), "--steps", *steps, "--json"]) == 0
    c = json.loads(capsys.readouterr().out)["comparison"]
    assert c["nodes"] == 11 * 5 * 3 * 3 * 2  # x, y, psi (-27, 0, 27 deg), v_ego, v_sur stored
    assert c["max_optimistic_difference_m"] < 1e-3
    assert c["max_pessimistic_difference_m"] == pytest.approx(2.0, abs=1e-3)
    assert c["mean_abs_difference_m"] == pytest.approx(2.0 / 11, abs=1e-3)
    assert main(["brs", "crosscheck", "--reference", str(ref), "--json"]) == 1  # other grid
    assert "--steps it was solved with" in capsys.readouterr().err


@needs_hj
def test_independent_game_has_the_packages_hamiltonian() -> None:
    """The candidate-input max-min of crosscheck_hj equals RelativeProblem.hamiltonian's
    closed form at every node of a small grid for random gradients (speed faces included)."""
    import importlib

    import torch

    from reach_risk_ros.offline.brs.crosscheck_hj import build_game
    from reach_risk_ros.offline.brs.dynamics import RelativeProblem

    jax = importlib.import_module("jax")
    jnp = importlib.import_module("jax.numpy")
    grid = coarse_grid(CONFIG, TINY_STEPS)
    rng = np.random.default_rng(3)
    p = rng.normal(size=(5, *grid.shape)) * np.array([1.0, 1.0, 30.0, 0.3, 0.3]).reshape(
        5, 1, 1, 1, 1, 1)
    problem = RelativeProblem(CONFIG.bounds, grid, CONFIG.speed_boundary)
    coeffs = problem.coefficients(torch.float64, torch.device("cpu"))
    expected = problem.hamiltonian(coeffs, [torch.as_tensor(q) for q in p]).numpy()
    game, _ = build_game(CONFIG, grid)
    states = jnp.asarray(grid_nodes(grid), dtype=jnp.float32)
    grads = jnp.asarray(p.reshape(5, -1).T, dtype=jnp.float32)
    got = jax.vmap(lambda s, g: game.hamiltonian(s, 0.0, 0.0, g))(states, grads)
    got = np.asarray(got, dtype=np.float64).reshape(grid.shape)
    scale = np.abs(expected).max()
    assert np.abs(got - expected).max() < 1e-4 * scale


@needs_hj
@pytest.mark.slow
def test_crosscheck_command_on_a_tiny_grid() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "reach_risk_ros.cli", "brs", "crosscheck", "--json", "--steps",
         *(f"{s:g}" for s in TINY_STEPS)],
        capture_output=True, text=True, timeout=600, check=False)
    assert result.returncode == 0, result.stderr[-2000:]
    out = json.loads(result.stdout)
    c = out["comparison"]
    assert out["reference"]["finite"]
    assert out["reference"]["horizon_s"] == CONFIG.horizon_s
    assert out["grid"]["nodes"] == 11 * 5 * 3 * 3 * 4  # psi -27, 0, 27 deg
    assert c["nodes"] == 11 * 5 * 3 * 3 * 2  # v_sur 22 and 34 m/s of 10, 22, 34, 46 stored
    # even this coarse (5 m, 27 deg, 10-12 m/s) solve agrees in sign away from the boundary;
    # a swapped max/min, a wrong sign of the Hamiltonian or a missing target would not
    assert c["sign_agreement_far"] > 0.95
    assert 0.03 < c["unsafe_share_reference"] < 0.3
    assert abs(c["unsafe_share_reference"] - c["unsafe_share_table"]) < 0.08
