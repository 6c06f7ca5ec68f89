"""Value-table file format, integrity checks and the multilinear lookup."""

from __future__ import annotations

import itertools
import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from reach_risk_ros.core.brs.errors import ValueTableError
from reach_risk_ros.core.brs.grid import Grid
from reach_risk_ros.core.brs.table import LOOKUPS, ValueTable, load_table, save_table
from reach_risk_ros.core.types import GateStatus

GRID = Grid.from_steps((-10.0, -4.0, -0.4, 20.0, 20.0), (40.0, 4.0, 0.4, 40.0, 40.0),
                       (5.0, 2.0, 0.2, 5.0, 5.0))
META = {"grid": GRID.as_dict(), "horizon_s": 2.0, "solver": {"cfl": 0.75}}


def _values(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=GRID.shape).astype(np.float32)


@pytest.fixture
def table_file(tmp_path: Path) -> Path:
    path = tmp_path / "table.npz"
    save_table(path, _values(), META)
    return path


def test_write_then_read_round_trip(table_file: Path) -> None:
    table = load_table(table_file, expect={"horizon_s": 2.0, "grid": GRID.as_dict()})
    np.testing.assert_array_equal(table.values, _values())
    assert table.metadata["format_version"] == 1
    assert table.metadata["package_version"]
    assert table.metadata["solver"] == {"cfl": 0.75}


def test_missing_table_names_file_and_fix(tmp_path: Path) -> None:
    with pytest.raises(ValueTableError, match=r"nothere\.npz not found; compute one"):
        load_table(tmp_path / "nothere.npz")


def test_truncated_table_is_refused(table_file: Path) -> None:
    data = table_file.read_bytes()
    table_file.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueTableError, match=r"table\.npz is corrupt or truncated"):
        load_table(table_file)


def test_bit_flip_is_caught_by_checksum(tmp_path: Path) -> None:
    path = tmp_path / "flip.npz"
    values = _values()
    # a table whose stored checksum does not match its content
    np.savez_compressed(
        path,
        values=values,
        metadata=np.frombuffer(
            json.dumps({"format": "reach_risk_ros.brs_value_table", "format_version": 1,
                        "grid": GRID.as_dict()}).encode(), dtype=np.uint8),
        checksum=np.frombuffer(("0" * 64).encode(), dtype=np.uint8),
    )
    with pytest.raises(ValueTableError, match=r"flip\.npz: checksum mismatch"):
        load_table(path)


def test_corrupted_values_after_save_fail_checksum(tmp_path: Path, table_file: Path) -> None:
    with np.load(table_file) as archive:
        parts = {k: archive[k] for k in archive.files}
    parts["values"] = parts["values"].copy()
    parts["values"][1, 1, 1, 1, 1] += 1.0
    bad = tmp_path / "bad.npz"
    np.savez_compressed(bad, **parts)
    with pytest.raises(ValueTableError, match=r"bad\.npz: checksum mismatch"):
        load_table(bad)


def test_mismatched_metadata_is_refused(table_file: Path) -> None:
    with pytest.raises(ValueTableError, match=r"does not match: horizon_s is 2\.0, expected 3\.0"):
        load_table(table_file, expect={"horizon_s": 3.0})


def test_wrong_format_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "other.npz"
    np.savez(path, values=_values(), metadata=np.frombuffer(b"{}", dtype=np.uint8),
             checksum=np.frombuffer(b"0", dtype=np.uint8))
    with pytest.raises(ValueTableError, match=r"other\.npz: format None"):
        load_table(path)


def test_non_npz_file_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "junk.npz"
    path.write_text("not a table")
    with pytest.raises(ValueTableError, match=r"junk\.npz is corrupt or truncated"):
        load_table(path)


def test_multilinear_lookup_matches_scipy_reference() -> None:
    values = _values(1)
    table = ValueTable(values, GRID, {}, "<memory>", lookup="linear")
    rng = np.random.default_rng(2)
    lo, hi = np.array(GRID.lo), np.array(GRID.hi)
    states = lo + rng.uniform(size=(500, 5)) * (hi - lo)
    states[:5] = lo  # corners and faces are inside
    states[5:10] = hi
    reference = RegularGridInterpolator(
        [GRID.axis(i) for i in range(5)], values.astype(np.float64), method="linear"
    )(states)
    result = table.lookup(states)
    assert np.all(result.status == GateStatus.IN_DOMAIN)
    np.testing.assert_allclose(result.values, reference, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(result.verified_safe, reference > 0)
    # at nodes the lookup returns the stored value exactly
    node = np.array([[GRID.axis(i)[2] for i in range(5)]])
    assert table.lookup(node).values[0] == pytest.approx(float(values[2, 2, 2, 2, 2]), abs=1e-6)


@pytest.mark.parametrize("lookup", ["min_psi_vsur", "min_psi"])
def test_conservative_lookup_is_the_smallest_touched_face_of_a_scipy_reference(
    lookup: str,
) -> None:
    """The gate's lookups: along each conservative axis (psi_rel; v_sur too for the default)
    a state between two nodes takes the smaller face, the other axes multilinear; on a node
    that node's value (not its neighbour's); never above the multilinear value; the
    single-query path agrees."""
    values = _values(5)
    table = ValueTable(values, GRID, {}, "<memory>", lookup=lookup)
    axes = LOOKUPS[lookup].smallest_face
    reference = RegularGridInterpolator(
        [GRID.axis(i) for i in range(5)], values.astype(np.float64), method="linear"
    )
    rng = np.random.default_rng(6)
    lo, hi = np.array(GRID.lo), np.array(GRID.hi)
    states = lo + rng.uniform(size=(400, 5)) * (hi - lo)
    for axis in axes:  # some states on a node of each conservative axis, the rest off-node
        rows = rng.choice(400, size=60, replace=False)
        states[rows, axis] = rng.choice(GRID.axis(axis), size=60)
    expected = []
    for state in states:
        choices = []
        for axis in axes:
            nodes = GRID.axis(axis)
            k = min(int((state[axis] - GRID.lo[axis]) // GRID.step(axis)), len(nodes) - 2)
            f = (state[axis] - nodes[k]) / GRID.step(axis)
            choices.append([nodes[k]] if f < 1e-6 else [nodes[k + 1]] if f > 1 - 1e-6
                           else [nodes[k], nodes[k + 1]])
        faces = []
        for combo in itertools.product(*choices):
            point = state.copy()
            point[list(axes)] = combo
            faces.append(float(reference([point])[0]))
        expected.append(min(faces))
    result = table.lookup(states)
    np.testing.assert_allclose(result.values, expected, rtol=1e-6, atol=1e-6)
    linear, _ = table.interpolate(states)
    assert np.all(result.values <= linear + 1e-9)
    assert np.mean(result.values < linear - 1e-6) > 0.5  # off-node it is usually lower
    for row in range(0, 400, 7):
        value, _, _ = table.lookup_one(list(states[row]))
        assert value == pytest.approx(result.values[row], abs=1e-9)
    on_nodes = np.array([[GRID.axis(i)[1] + (0.3 * GRID.step(i) if i not in axes else 0.0)
                          for i in range(5)]])
    np.testing.assert_allclose(table.lookup(on_nodes).values, table.interpolate(on_nodes)[0],
                               atol=1e-9)  # on the conservative axes' nodes: multilinear
    with pytest.raises(ValueTableError, match="lookup"):
        ValueTable(values, GRID, {}, "<memory>", lookup="max")


def _curvature_reference(values: np.ndarray, states: np.ndarray,
                         ahead_only: bool) -> list[float]:
    """min_psi_curv_vsur (``ahead_only``: min_psi_curv_ahead) written out with scipy: per
    touched psi face, the multilinear values at the v_sur nodes k-1..k+2 (the other
    coordinates the state's), then LookupRule's bound."""
    reference = RegularGridInterpolator(
        [GRID.axis(i) for i in range(5)], values.astype(np.float64), method="linear")
    psi_nodes, v_nodes = GRID.axis(2), GRID.axis(4)
    expected = []
    for state in states:
        def cell(axis: int, nodes: np.ndarray, coordinate: float) -> tuple[int, float]:
            k = min(int((coordinate - GRID.lo[axis]) // GRID.step(axis)), len(nodes) - 2)
            return k, (coordinate - nodes[k]) / GRID.step(axis)
        kp, fp = cell(2, psi_nodes, state[2])
        faces = ([psi_nodes[kp]] if fp < 1e-6 else [psi_nodes[kp + 1]] if fp > 1 - 1e-6
                 else [psi_nodes[kp], psi_nodes[kp + 1]])
        k, t = cell(4, v_nodes, state[4])
        values_at = []
        for psi in faces:
            line = []
            for j in (k - 1, k, k + 1, k + 2):
                point = state.copy()
                point[2], point[4] = psi, v_nodes[min(max(j, 0), len(v_nodes) - 1)]
                line.append(float(reference([point])[0]))
            below, lower, upper, above = line
            if t < 1e-6:
                values_at.append(lower)
            elif t > 1 - 1e-6:
                values_at.append(upper)
            elif k == 0 or k == len(v_nodes) - 2 or (ahead_only and state[0] < 0):
                values_at.append(min(lower, upper))
            else:
                values_at.append((1 - t) * lower + t * upper - t * (1 - t) * (
                    max(below - 2 * lower + upper, 0) + max(lower - 2 * upper + above, 0)))
        expected.append(min(values_at))
    return expected


@pytest.mark.parametrize("lookup", ["min_psi_curv_ahead", "min_psi_curv_vsur"])
def test_curvature_bounded_lookup_matches_a_scipy_reference(lookup: str) -> None:
    """Smallest psi face, along v_sur the linear value less the second-difference bound (the
    smaller face in the first and last v_sur cell, and for min_psi_curv_ahead behind the
    ego's centre; the node's value on a node); batch and single-query paths; never above the
    multilinear value."""
    values = _values(8)
    table = ValueTable(values, GRID, {}, "<memory>", lookup=lookup)
    rng = np.random.default_rng(9)
    lo, hi = np.array(GRID.lo), np.array(GRID.hi)
    states = lo + rng.uniform(size=(400, 5)) * (hi - lo)
    for axis in (2, 4):  # some states on a node of psi and of v_sur
        rows = rng.choice(400, size=60, replace=False)
        states[rows, axis] = rng.choice(GRID.axis(axis), size=60)
    ahead_only = LOOKUPS[lookup].curvature_ahead_only
    expected = _curvature_reference(values, states, ahead_only)
    result = table.lookup(states)
    np.testing.assert_allclose(result.values, expected, rtol=1e-6, atol=1e-6)
    for row in range(0, 400, 3):
        value, _, _ = table.lookup_one(list(states[row]))
        assert value == pytest.approx(result.values[row], abs=1e-9)
    linear, _ = table.interpolate(states)
    assert np.all(result.values <= linear + 1e-9)
    interior = (states[:, 4] > 25.0 + 1e-3) & (states[:, 4] < 35.0 - 1e-3)
    interior &= np.abs((states[:, 4] - 20.0) / 5.0 % 1.0 - 0.5) < 0.49  # off v_sur nodes
    ahead = interior & (states[:, 0] >= 0.0)
    assert ahead.sum() > 50
    smallest = ValueTable(values, GRID, {}, "<memory>", lookup="min_psi_vsur").lookup(states)
    # on random values the bound is often below even the smaller face: both are tested
    assert np.any(result.values[ahead] < smallest.values[ahead] - 1e-6)
    assert np.any(result.values[ahead] > smallest.values[ahead] + 1e-6)
    behind = states[:, 0] < 0.0
    assert behind.sum() > 20
    if ahead_only:
        np.testing.assert_allclose(result.values[behind], smallest.values[behind], atol=1e-9)
    else:
        assert np.any(np.abs(result.values[behind] - smallest.values[behind]) > 1e-6)


def _field_along_v_sur(profile: np.ndarray) -> np.ndarray:
    """A table whose V depends on v_sur only (one value per v_sur node)."""
    return np.broadcast_to(profile.astype(np.float32), GRID.shape).copy()


def test_curvature_bound_is_exact_on_a_line_and_never_above_a_kink_or_a_parabola() -> None:
    """What the rule is for (LookupRule): along v_sur a linear V costs nothing (the smaller
    face loses up to a whole node difference), and a convex kink or parabola between nodes,
    where the multilinear value is optimistic, is never overestimated."""
    v = GRID.axis(4)  # 20, 25, ..., 40
    probe = np.linspace(25.0, 35.0, 201)  # the interior cells (25..30, 30..35)
    states = np.zeros((probe.size, 5))
    states[:, 3], states[:, 4] = 30.0, probe

    def gate(profile: np.ndarray, lookup: str = "min_psi_curv_vsur") -> np.ndarray:
        table = ValueTable(_field_along_v_sur(profile), GRID, {}, "<memory>", lookup=lookup)
        return table.lookup(states).values

    slope = 0.4  # m per m/s: 2 m per node
    line = gate(slope * (v - 20.0))
    np.testing.assert_allclose(line, slope * (probe - 20.0), atol=1e-5)
    smaller = gate(slope * (v - 20.0), "min_psi_vsur")
    assert (slope * (probe - 20.0) - smaller).max() == pytest.approx(2.0, abs=0.03)
    for kink in (26.0, 27.5, 29.0, 31.0, 33.3):
        true = 1.0 + 0.4 * np.abs(probe - kink)
        value = gate(1.0 + 0.4 * np.abs(v - kink))
        assert np.all(value <= true + 1e-5), kink
        linear = ValueTable(_field_along_v_sur(1.0 + 0.4 * np.abs(v - kink)), GRID, {},
                            "<memory>", lookup="linear").lookup(states).values
        assert np.any(linear > true + 0.1)  # the multilinear value is optimistic there
    true = 0.02 * (probe - 29.0) ** 2
    assert np.all(gate(0.02 * (v - 29.0) ** 2) <= true + 1e-5)


def test_outside_domain_and_non_finite_states() -> None:
    table = ValueTable(np.ones(GRID.shape, dtype=np.float32), GRID, {}, "<memory>")
    states = np.array(
        [
            [0.0, 0.0, 0.0, 30.0, 30.0],  # inside: V = 1 > 0, safe
            [41.0, 0.0, 0.0, 30.0, 30.0],  # beyond x
            [0.0, 0.0, 0.0, 19.9, 30.0],  # below v_ego
            [0.0, 0.0, math.radians(30.0), 30.0, 30.0],  # beyond psi
            [math.nan, 0.0, 0.0, 30.0, 30.0],
            [0.0, math.inf, 0.0, 30.0, 30.0],
        ]
    )
    result = table.lookup(states)
    assert list(result.status) == [
        GateStatus.IN_DOMAIN,
        GateStatus.OUT_OF_DOMAIN,
        GateStatus.OUT_OF_DOMAIN,
        GateStatus.OUT_OF_DOMAIN,
        GateStatus.INVALID_INPUT,
        GateStatus.INVALID_INPUT,
    ]
    assert list(result.verified_safe) == [True, False, False, False, False, False]
    assert result.values[0] == pytest.approx(1.0)
    assert np.isnan(result.values[1:]).all()
    # a margin makes the gate stricter
    assert not table.lookup(states[:1], margin_m=1.5).verified_safe[0]


def test_huge_finite_coordinates_are_out_of_domain_without_a_numpy_warning() -> None:
    """1e300 m once overflowed the int64 cell index: numpy's RuntimeWarning in the node's
    stderr, outside its logger (the status was right)."""
    table = ValueTable(np.ones(GRID.shape, dtype=np.float32), GRID, {}, "<memory>")
    states = np.array([[1e300, 0.0, 0.0, 30.0, 30.0], [0.0, -1e300, 0.0, 1e300, 30.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = table.lookup(states)
    assert list(result.status) == [GateStatus.OUT_OF_DOMAIN] * 2
    assert not result.verified_safe.any()


@pytest.mark.parametrize("lookup", ["min_psi_curv_ahead", "min_psi_curv_vsur", "min_psi_vsur",
                                    "min_psi", "linear"])
def test_single_query_fast_path_agrees_with_batch(lookup: str) -> None:
    table = ValueTable(_values(3), GRID, {}, "<memory>", lookup=lookup)
    rng = np.random.default_rng(4)
    lo, hi = np.array(GRID.lo), np.array(GRID.hi)
    states = lo - 0.1 * (hi - lo) + rng.uniform(size=(300, 5)) * 1.2 * (hi - lo)
    states[::17, 2] = math.nan
    batch = table.lookup(states, margin_m=0.1)
    assert (batch.status == GateStatus.OUT_OF_DOMAIN).any()
    for row, state in enumerate(states):
        value, status, safe = table.lookup_one(list(state), margin_m=0.1)
        assert status == batch.status[row]
        assert safe == batch.verified_safe[row]
        if status == GateStatus.IN_DOMAIN:
            assert value == pytest.approx(batch.values[row], abs=1e-9)
        else:
            assert math.isnan(value)


@pytest.mark.parametrize("lookup", sorted(LOOKUPS))
def test_compiled_lookup_equals_the_numpy_reference(lookup: str) -> None:
    """core/brs/lookup_kernel.py against ValueTable._values_numpy: gate and multilinear
    values, inside masks, states on nodes, outside the domain (extrapolated) and non-finite."""
    values = _values(11)
    table = ValueTable(values, GRID, {}, "<memory>", lookup=lookup)
    rng = np.random.default_rng(12)
    lo, hi = np.array(GRID.lo), np.array(GRID.hi)
    states = lo - 0.2 * (hi - lo) + rng.uniform(size=(3000, 5)) * 1.4 * (hi - lo)
    for axis in range(5):  # a tenth of the states on a node of each axis
        rows = rng.choice(3000, size=300, replace=False)
        states[rows, axis] = rng.choice(GRID.axis(axis), size=300)
    states[::101, 3] = math.nan
    states[::211, 0] = -math.inf
    for conservative in (True, False):
        fast, inside = table._values_at(states, conservative=conservative)
        slow, inside_slow = table._values_numpy(states, conservative=conservative)
        np.testing.assert_array_equal(inside, inside_slow)
        finite = np.isfinite(states).all(axis=1)
        assert inside.sum() > 500
        assert (~inside & finite).sum() > 500
        np.testing.assert_allclose(fast[finite], slow[finite], rtol=0, atol=1e-9)


def test_interpolant_gradient_matches_finite_differences_and_linear_fields() -> None:
    table = ValueTable(_values(3), GRID, {}, "<memory>")
    rng = np.random.default_rng(4)
    lo, hi = np.asarray(GRID.lo), np.asarray(GRID.hi)
    states = rng.uniform(lo, hi, size=(500, 5))
    grad = table.gradient(states)
    # central differences of the interpolant inside the cell (h far below a cell)
    steps = np.asarray(GRID.steps)
    u = (states - lo) / steps
    frac = u - np.floor(u)
    inner = ((frac > 0.01) & (frac < 0.99)).all(axis=1)
    for axis in range(5):
        h = 1e-4 * steps[axis]
        plus, minus = states.copy(), states.copy()
        plus[:, axis] += h
        minus[:, axis] -= h
        numeric = (table.interpolate(plus)[0] - table.interpolate(minus)[0]) / (2 * h)
        np.testing.assert_allclose(grad[inner, axis], numeric[inner], rtol=1e-3, atol=1e-3)
    # a linear field is reproduced exactly, everywhere (also at nodes)
    coef = np.array([0.5, -2.0, 3.0, 0.25, -0.75])
    mesh = np.stack(np.meshgrid(*[GRID.axis(i) for i in range(5)], indexing="ij"), axis=-1)
    linear = ValueTable((mesh @ coef).astype(np.float32), GRID, {}, "<linear>")
    np.testing.assert_allclose(linear.gradient(states), np.broadcast_to(coef, states.shape),
                               rtol=1e-4, atol=1e-4)
    nodes = mesh.reshape(-1, 5)[::997]
    np.testing.assert_allclose(linear.gradient(nodes), np.broadcast_to(coef, nodes.shape),
                               rtol=1e-4, atol=1e-4)
