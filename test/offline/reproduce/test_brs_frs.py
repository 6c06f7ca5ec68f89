"""Fig. BRSvsFRS with a table narrower in psi_rel than the paper's 9..45 deg headings: the
headings beyond the table are left out and said, not counted as unsafe everywhere."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from reach_risk_ros.core.brs.grid import Grid
from reach_risk_ros.core.brs.table import ValueTable
from reach_risk_ros.offline.reproduce.brs_frs import brs_frs_section


def _table(psi_max_deg: float) -> ValueTable:
    p = math.radians(psi_max_deg)
    grid = Grid.from_steps((-10.0, -4.0, -p, 20.0, 20.0), (40.0, 4.0, p, 40.0, 40.0),
                           (1.0, 0.4, math.radians(9.0), 5.0, 4.0))
    x = grid.axis(0)[:, None, None, None, None]
    values = np.broadcast_to(x - 5.0, grid.shape).astype(np.float32)  # unsafe at x <= 5 m
    return ValueTable(values, grid, {}, "<memory>")


@pytest.mark.slow  # about a minute: the FRS mask of three settings
@pytest.mark.parametrize("psi_max_deg", [27.0, 45.0])
def test_headings_beyond_the_table_are_left_out_and_said(tmp_path: Path,
                                                         psi_max_deg: float) -> None:
    res = SimpleNamespace(table=_table(psi_max_deg), gate_margin_m=0.0, missing={})
    section = brs_frs_section(res, tmp_path, SimpleNamespace(quick=True))  # type: ignore[arg-type]
    numbers = section.claims[0].numbers
    # V = x - 5 whatever psi: every setting's BRS is the same strip x <= 5 m (6 x 16 cells of
    # the 1 m x 0.5 m mesh); an OUT_OF_DOMAIN heading counted as unsafe would make it 40 m long
    for name in "abc":
        assert numbers[f"brs_area_m2_{name}"] == pytest.approx(6 * 16 * 0.5)
    note = section.tables[0].note
    if psi_max_deg < 36.0:
        assert numbers["headings_outside_table_deg_b"] == "36, 45"
        assert numbers["headings_outside_table_deg_c"] == "-36, -45"
        assert "leaves out psi_rel 36, 45 deg" in note
    else:
        assert not any(k.startswith("headings_outside") for k in numbers)
        assert "leaves out" not in note
