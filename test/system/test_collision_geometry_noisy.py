"""The near-collision geometries of test_collision_geometry with highD-sized tracking noise.

Same cases, thresholds and analytic answer, but the other car's reported positions carry
N(0, 0.05^2) m per axis and frame (its velocity stays exact, as in ``simulate traffic
--noise``), and the predictor runs the default configuration (the shipped T-LSTMa, trained on
noisy tracks with off-centre lane keepers since issue 18; a car steadily 1.5-1.7 m beside
its lane centre must not be read as changing lanes) and the configuration measured before it
for noisy tracks: the shipped S-LSTMa with ``history_smoothing_window`` 7.
"""

from __future__ import annotations

import numpy as np
import pytest

from reach_risk_ros.core.types import Frame, RiskStatus, Track

from .client import PipelineClient, cv_plan
from .test_collision_geometry import (
    CASES,
    EGO_SPEED,
    HISTORY_FRAMES,
    STEP_NS,
    _analytic_steps,
    _lane,
)

NOISE_M = 0.05


@pytest.mark.slow
@pytest.mark.parametrize(("case", "index"), [(c[0], i) for i, c in enumerate(CASES)])
def test_noisy_geometry_against_the_analytic_overlap(smoothed_slstma_client: PipelineClient,
                                                     case: str, index: int) -> None:
    _check_case(smoothed_slstma_client, case, index, oid=40 + index, start_s=3000)


@pytest.mark.slow
@pytest.mark.parametrize(("case", "index"), [(c[0], i) for i, c in enumerate(CASES)])
def test_noisy_geometry_with_the_default_predictor(client: PipelineClient, case: str,
                                                   index: int) -> None:
    # the default pipeline (shared with test_collision_geometry: other ids, later stamps)
    _check_case(client, case, index, oid=60 + index, start_s=5000)


def _check_case(client: PipelineClient, case: str, index: int, oid: int, start_s: int) -> None:
    _, dx, dy, v_other = CASES[index]
    rng = np.random.default_rng(100 + index)
    start_ns = (start_s + 10 * index) * 1_000_000_000
    t_eval = (HISTORY_FRAMES - 1) * STEP_NS / 1e9
    risk = None
    for i in range(HISTORY_FRAMES):
        t = i * STEP_NS / 1e9
        stamp = start_ns + i * STEP_NS
        ego = Track(1, x=500.0 + EGO_SPEED * t, y=0.0, vx=EGO_SPEED, vy=0.0, lane_id=3)
        noise_x, noise_y = rng.normal(0.0, NOISE_M, 2)
        x = ego.x + dx + (v_other - EGO_SPEED) * (t - t_eval) + noise_x
        other = Track(oid, x=x, y=dy + noise_y, vx=v_other, vy=0.0, lane_id=_lane(dy))
        client.send(Frame(stamp, "road", ego, (other,)), cv_plan(stamp, ego))
        client.wait_prediction(stamp)  # the predictor keeps up (client.wait_prediction)
        risk = client.wait_risk(stamp).risks[0]
    assert risk is not None
    margins = _analytic_steps(dx, dy, v_other)
    overlap = [mx > 0.3 and my > 0.3 for mx, my in margins]
    apart = [mx < -1.0 or my < -1.0 for mx, my in margins]
    p = risk.collision_probability
    print(f"{case} (noise {NOISE_M} m): P_col {p:.3f}, "
          f"steps {[round(v, 3) for v in risk.step_probabilities]}")
    if any(overlap):
        assert risk.status == RiskStatus.ESTIMATED, risk
        assert p >= 0.9, (case, p, risk.step_probabilities)
        for k, hit in enumerate(overlap):
            if hit:
                assert risk.step_probabilities[k] >= 0.8, (case, k, risk.step_probabilities)
    else:
        assert all(apart), margins
        assert p <= 0.05, (case, p, risk.status, risk.step_probabilities)
    assert risk.alert == (p >= 0.05)
