"""The value table shipped in reach_risk_ros/data/brs/: metadata, symmetry, accuracy against
an exact slice, and the paper's BRS-inside-FRS check (Fig. BRSvsFRS)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reach_risk_ros.core.brs.relative import gate_frame
from reach_risk_ros.core.brs.table import ValueTable, default_table_path, load_table
from reach_risk_ros.core.types import Frame, GateStatus, Track
from reach_risk_ros.offline.brs.frs_overlay import frs_unsafe_mask
from reach_risk_ros.offline.brs.longitudinal import slice_accuracy


@pytest.fixture(scope="module")
def table() -> ValueTable:
    return load_table(default_table_path())


def test_shipped_table_is_the_paper_grid(table: ValueTable) -> None:
    # the paper's grid except psi_rel: 3 deg steps on +-27 deg (19 nodes; paper 9 deg on
    # +-45 deg, the table before issue 16's psi step), config/brs.yaml
    assert table.grid.n == (101, 21, 19, 21, 21)
    assert math.degrees(table.grid.lo[2]) == pytest.approx(-27.0)
    assert math.degrees(table.grid.hi[2]) == pytest.approx(27.0)
    meta = table.metadata
    assert meta["horizon_s"] == 2.0
    assert meta["bounds"]["a_lat_max"] == 1.5
    assert meta["dynamics"]["speed_boundary"] == "saturate"
    assert meta["pad_cells"][4] == [10, 6]  # v_sur solved on 10..46 m/s
    assert meta["solve"]["steps"] > 0
    assert default_table_path().stat().st_size < 25e6


def test_unsafe_area_is_symmetric_at_zero_heading(table: ValueTable) -> None:
    v = table.values[:, :, 9]  # psi = 0
    # float16 storage: the spacing of float16 is 0.031 for 32 <= |V| < 64 (largest |V| here)
    assert float(np.abs(v - v[:, ::-1]).max()) <= 0.07
    # float32 rounding differs by up to ~2e-3 between mirrored nodes; beyond that the sign agrees
    clear = (np.abs(v) > 5e-3) & (np.abs(v[:, ::-1]) > 5e-3)
    assert np.array_equal((v <= 0)[clear], (v[:, ::-1] <= 0)[clear])


def test_overlap_is_unsafe_and_far_ahead_is_safe(table: ValueTable) -> None:
    result = table.lookup(np.array([[0.0, 0.0, 0.0, 30.0, 28.0], [35.0, 0.0, 0.0, 30.0, 28.0]]))
    assert list(result.verified_safe) == [False, True]


def test_a_truck_overlapping_the_ego_is_never_verified_safe(table: ValueTable) -> None:
    """The table's target is the overlap of two 4 m x 2 m boxes. An 18 m x 2.5 m truck whose
    centre is 9 m ahead in the ego's lane overlaps the ego (its rear is 0 m ahead of the ego's
    centre) but the table's V there is about 5 m: it was "verified safe". The gate adds the size
    excess (core/brs/relative.size_excess_m) to the margin; the same truck far ahead stays
    verified, a 4 m car at 9 m is as before."""
    ego = Track(id=0, x=0.0, y=0.0, vx=30.0, vy=0.0)
    truck = Track(id=1, x=9.0, y=0.0, vx=30.0, vy=0.0, length=18.0, width=2.5)
    far_truck = Track(id=2, x=30.0, y=0.0, vx=30.0, vy=0.0, length=18.0, width=2.5)
    car = Track(id=3, x=9.0, y=0.0, vx=30.0, vy=0.0)
    gate = gate_frame(table, Frame(0, "road", ego, (truck, far_truck, car)), margin_m=0.5)
    values = [r.value for r in gate.results]
    assert values[0] > 0.5 + 2.0  # the table alone would verify it
    assert [r.verified_safe for r in gate.results] == [False, True, values[2] > 0.5]
    assert all(r.status == GateStatus.IN_DOMAIN for r in gate.results)


@pytest.mark.slow
def test_brs_unsafe_area_lies_inside_the_frs_unsafe_area(table: ValueTable) -> None:
    xs = np.arange(0.0, 40.0 + 1e-9, 0.5)
    ys = np.arange(-3.6, 3.6 + 1e-9, 0.4)
    frs = frs_unsafe_mask(xs, ys, 30.0, 28.0)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    states = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size), np.full(X.size, 30.0),
                       np.full(X.size, 28.0)], axis=1)
    brs = (table.lookup(states).values <= 0).reshape(X.shape)
    assert brs.sum() > 20
    assert not (brs & ~frs).any()
    assert frs.sum() > brs.sum()  # the BRS is the less conservative set


def test_headings_beyond_the_stored_psi_range_are_out_of_domain_never_safe(
        table: ValueTable) -> None:
    """A vehicle 25 m ahead at the ego's speed is verified safe at small relative headings;
    turned beyond the table's psi_rel range (either side, and oncoming) the gate has no value
    for it: OUT_OF_DOMAIN, value NaN, never verified safe (so the SFRS decides)."""
    psi_max_deg = math.degrees(table.grid.hi[2])
    ego = Track(id=0, x=100.0, y=0.0, vx=30.0, vy=0.0)

    def turned(oid: int, heading_deg: float) -> Track:
        h = math.radians(heading_deg)
        return Track(id=oid, x=125.0, y=0.0, vx=30.0 * math.cos(h), vy=30.0 * math.sin(h))

    headings = [0.0, psi_max_deg - 1.0, -(psi_max_deg - 1.0), psi_max_deg + 0.5,
                -(psi_max_deg + 0.5), 60.0, 180.0]
    frame = Frame(stamp_ns=1, frame_id="road", ego=ego,
                  objects=tuple(turned(i + 1, h) for i, h in enumerate(headings)))
    results = gate_frame(table, frame, 0.5).results
    assert [r.status for r in results] == [GateStatus.IN_DOMAIN] * 3 + [
        GateStatus.OUT_OF_DOMAIN] * 4
    assert all(r.verified_safe for r in results[:1])
    assert not any(r.verified_safe for r in results[3:])
    assert all(math.isnan(r.value) for r in results[3:])


def test_accuracy_on_the_exact_aligned_following_slice(table: ValueTable) -> None:
    figures = slice_accuracy(table)
    assert figures["slice_nodes"] > 30_000
    assert figures["mean_abs_error_near_boundary_m"] < MEAN_ERROR_BOUND_M
    # What is left of the numerical smoothing (Strang-split scheme, Godunov along psi_rel;
    # docs/brs/shipped_table.md) rounds the value's kinks upwards (optimistic) near the tube:
    # a few per mille of the slice nodes are called safe at V > 0 although they are not, and
    # none once V exceeds SAFE_MARGIN_M. These bounds document the shipped table's accuracy
    # (measured: mean 0.324 m, 0.40 % false safe at 0, margin needed 0.234 m; with 9 deg psi
    # nodes 0.384 m, 0.54 %, 0.374 m; the lf table before issue 16: 1.05 m, 5.5 %, 2.02 m).
    assert figures["false_safe_fraction"] < FALSE_SAFE_FRACTION_BOUND
    assert figures[f"false_safe_fraction_margin_{SAFE_MARGIN_M:g}m"] == 0.0
    assert figures["margin_needed_m"] < SAFE_MARGIN_M
    # The slice behind the ego (a faster car closing from behind; measured: 4851 nodes, margin
    # needed 0.459 m, 40 false safe at V > 0 and none at 0.5 m, mostly at the x = -10 m face)
    assert figures["behind_nodes"] > 4_000
    assert figures["behind_margin_needed_m"] < SAFE_MARGIN_M
    assert figures["behind_false_safe_nodes_margin_0.5m"] == 0


def test_shipped_table_uses_the_issue_16_scheme(table: ValueTable) -> None:
    solver = table.metadata["solver"]
    assert (solver["scheme"], solver["godunov_axis"]) == ("sl_speed", 2)


MEAN_ERROR_BOUND_M = 0.45
FALSE_SAFE_FRACTION_BOUND = 0.01
SAFE_MARGIN_M = 0.5
