"""`brs closed-loop --psi-on-nodes`: starts with psi_rel on a grid node, the rest off-node."""

from __future__ import annotations

import numpy as np

from reach_risk_ros.core.brs.table import default_table_path, load_table
from reach_risk_ros.offline.brs.closed_loop import sample_starts


def test_psi_on_nodes_snaps_only_psi_and_keeps_the_band() -> None:
    table = load_table(default_table_path())
    grid = table.grid
    states, values = sample_starts(table, 500, np.random.default_rng(0), 0.0, 3.0,
                                   psi_on_nodes=True)
    k = (states[:, 2] - grid.lo[2]) / grid.step(2)
    assert np.allclose(k, np.round(k), atol=1e-9)
    assert ((values > 0.0) & (values <= 3.0)).all()
    # the start values are the gate's (its lookup, conservative along psi_rel and v_sur):
    # never above the multilinear value
    assert np.allclose(table.gate_values(states)[0], values)
    assert np.all(values <= table.interpolate(states)[0] + 1e-9)
    # the other coordinates stay off-node (continuous samples)
    off = (states[:, 0] - grid.lo[0]) / grid.step(0)
    assert np.mean(np.abs(off - np.round(off)) > 1e-6) > 0.99
    free, _ = sample_starts(table, 500, np.random.default_rng(0), 0.0, 3.0)
    kf = (free[:, 2] - grid.lo[2]) / grid.step(2)
    assert np.mean(np.abs(kf - np.round(kf)) > 1e-6) > 0.99
