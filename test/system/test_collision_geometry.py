"""What a planner sees for simple geometries, through the real nodes over DDS (issue 13).

Each case: the ego at 30 m/s in the middle lane and one 4 m x 2 m car at constant velocity,
3 s of consistent history at 10 Hz (so the predictor has its 2 s), then the /collision_risk of
the last frame against the analytic answer: under constant velocity the two bodies overlap at
step k when |dx_k| < 4 m and |dy_k| < 2 m. Cases that overlap within the horizon with a margin
must get P_col >= 0.9, cases that stay at least 1 m apart on an axis P_col <= 0.05.
(Before the fix, with the five-cell cross for H(k): 0.58, 0.09, 0.07, 0.34 for the first four.)
"""

from __future__ import annotations

import pytest

from reach_risk_ros.core.types import Frame, RiskStatus, Track

from .client import PipelineClient, cv_plan

STEP_NS = 100_000_000  # 10 Hz
HISTORY_FRAMES = 31  # 3.0 s
EGO_SPEED = 30.0
HALF_X, HALF_Y = 4.0, 2.0  # Minkowski sum of two 4 m x 2 m cars

#: name, dx, dy at the evaluated frame [m] (other minus ego), other's speed [m/s]
CASES = [
    ("same lane, closing", 12.0, 0.0, 25.0),
    ("diagonal from the left", 9.0, 1.6, 25.0),
    ("diagonal from the right", 7.0, -1.7, 25.0),
    ("side by side, overlapping", 2.0, 1.5, 30.0),
    ("adjacent lane, passing", -6.0, 3.75, 35.0),
    ("same speed, with a gap", 10.0, 0.0, 30.0),
]


def _lane(y: float) -> int:
    return 2 if y > 1.875 else 4 if y < -1.875 else 3


def _analytic_steps(dx: float, dy: float, v_other: float) -> list[tuple[float, float]]:
    """Per step k = 1..5 (0.4 s): the margins by which |dx| < 4 and |dy| < 2 hold (> 0: yes)."""
    return [(HALF_X - abs(dx + (v_other - EGO_SPEED) * 0.4 * k), HALF_Y - abs(dy))
            for k in range(1, 6)]


@pytest.mark.slow
@pytest.mark.parametrize(("case", "index"), [(c[0], i) for i, c in enumerate(CASES)])
def test_geometry_against_the_analytic_overlap(client: PipelineClient, case: str,
                                               index: int) -> None:
    _, dx, dy, v_other = CASES[index]
    oid = 20 + index
    start_ns = (1000 + 10 * index) * 1_000_000_000  # well after the previous case
    t_eval = (HISTORY_FRAMES - 1) * STEP_NS / 1e9
    risk = None
    for i in range(HISTORY_FRAMES):
        t = i * STEP_NS / 1e9
        stamp = start_ns + i * STEP_NS
        ego = Track(1, x=500.0 + EGO_SPEED * t, y=0.0, vx=EGO_SPEED, vy=0.0, lane_id=3)
        x = ego.x + dx + (v_other - EGO_SPEED) * (t - t_eval)
        other = Track(oid, x=x, y=dy, vx=v_other, vy=0.0, lane_id=_lane(dy))
        client.send(Frame(stamp, "road", ego, (other,)), cv_plan(stamp, ego))
        client.wait_prediction(stamp)  # the predictor keeps up (client.wait_prediction)
        risk = client.wait_risk(stamp).risks[0]
    assert risk is not None
    margins = _analytic_steps(dx, dy, v_other)
    overlap = [mx > 0.3 and my > 0.3 for mx, my in margins]
    apart = [mx < -1.0 or my < -1.0 for mx, my in margins]
    p = risk.collision_probability
    print(f"{case}: P_col {p:.3f}, steps {[round(v, 3) for v in risk.step_probabilities]}")
    if any(overlap):
        assert risk.status == RiskStatus.ESTIMATED, risk
        assert p >= 0.9, (case, p, risk.step_probabilities)
        for k, hit in enumerate(overlap):
            if hit:
                assert risk.step_probabilities[k] >= 0.8, (case, k, risk.step_probabilities)
    else:
        assert all(apart), margins  # the case table must be unambiguous
        assert p <= 0.05, (case, p, risk.status, risk.step_probabilities)
    assert risk.alert == (p >= 0.05)
