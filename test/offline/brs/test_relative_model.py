"""The 5D relative model: input bounds, the closed-form Hamiltonian, symmetry, closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from reach_risk_ros.core.brs.errors import BrsConfigError
from reach_risk_ros.core.brs.grid import Grid
from reach_risk_ros.offline.brs.bounds import AppendixRanges, derive_input_bounds
from reach_risk_ros.offline.brs.closed_loop import (
    FIXED_STRATEGIES,
    InterpolantSnapshots,
    ValueSnapshots,
    closed_loop_study,
    fixed_disturbance,
    random_disturbance,
    simulate,
    worst_case_disturbance,
)
from reach_risk_ros.offline.brs.dynamics import (
    RelativeProblem,
    argmax_over_beta,
    box_overlap_distance,
    max_over_beta,
    relative_dynamics,
    target_values,
)
from reach_risk_ros.offline.brs.solver import SolverConfig, SolveResult, solve

torch.set_num_threads(1)
BOUNDS = derive_input_bounds(AppendixRanges(), l_r=1.738)
HORIZON = 2.0
# Coarse but resolved in speed: the value varies by ~T = 2 m per m/s of speed, and a 5 m/s
# speed step smears the tube by metres (checked: V at (14, -0.6, 0, 37.7, 29.8) is +1.1 with
# 5 m/s steps, +0.07 with 2.5 and -0.33 with 1 m/s; the exact value is -1.39).
V_LO, V_HI = 26.0, 34.0
# The value is also strongly nonlinear in psi (a 0.044 rad heading is a 1.5 m/s lateral speed):
# with 22.5 degree psi steps, states between psi nodes were interpolated as safe although they
# are not (seen in the closed loop), so psi is resolved in 0.1 rad steps here.
COARSE = Grid.from_steps(
    (-8.0, -4.0, -0.2, V_LO, V_LO),
    (24.0, 4.0, 0.2, V_HI, V_HI),
    (1.0, 0.5, 0.1, 1.0, 1.0),
)


@pytest.fixture(scope="module")
def coarse_solution() -> SolveResult:
    problem = RelativeProblem(BOUNDS, COARSE)
    target = target_values(COARSE, 4.0, 2.0)
    taus = [0.1 * k for k in range(21)]
    return solve(
        problem, target, HORIZON, SolverConfig(dtype="float64"), snapshot_taus=taus,
        progress=False,
    )


def test_bounds_follow_the_lateral_acceleration_physics() -> None:
    # a_lat = v^2 / l_r sin(beta) must equal ay_max = 1.5 m/s^2 at the bound, at every speed
    for v in (20.0, 25.0, 30.0, 40.0):
        beta = BOUNDS.beta_max(v)
        assert v**2 / 1.738 * math.sin(beta) == pytest.approx(1.5, rel=1e-12)
        # the ego's yaw rate v / l_r sin(beta) equals ay_max / v, like the surrounding's omega
        assert v / 1.738 * math.sin(beta) == pytest.approx(BOUNDS.omega_max(v), rel=1e-12)
    assert BOUNDS.beta_max(20.0) == pytest.approx(math.asin(1.5 * 1.738 / 400.0))
    assert BOUNDS.beta_max(30.0) < 0.0029  # far below atan(1.5 / 20) = 0.075 rad
    assert BOUNDS.omega_max(30.0) == pytest.approx(0.05)
    assert (BOUNDS.a_ego_min, BOUNDS.a_ego_max) == (-5.0, 3.0)
    assert (BOUNDS.a_sur_min, BOUNDS.a_sur_max) == (-5.0, 3.0)
    with pytest.raises(BrsConfigError, match="ax_min < 0 < ax_max"):
        derive_input_bounds(AppendixRanges(ax_min=1.0), l_r=1.738)


def test_max_over_beta_is_exact_against_dense_sampling() -> None:
    rng = np.random.default_rng(0)
    a_coef = torch.as_tensor(rng.normal(size=2000), dtype=torch.float64)
    b_coef = torch.as_tensor(rng.normal(size=2000), dtype=torch.float64)
    # include interior optima: B > 0 and A tiny
    a_coef[:1000] *= 1e-3
    b_coef[:1000] = b_coef[:1000].abs()
    half_width = torch.full_like(a_coef, 0.05)
    closed = max_over_beta(a_coef, b_coef, half_width)
    beta = torch.linspace(-0.05, 0.05, 4001, dtype=torch.float64)[:, None]
    sampled = (a_coef * torch.sin(beta) + b_coef * torch.cos(beta)).max(dim=0).values
    assert torch.all(closed >= sampled - 1e-12)
    assert float((closed - sampled).max()) < 1e-8
    arg = argmax_over_beta(a_coef.numpy(), b_coef.numpy(), 0.05)
    at_arg = a_coef.numpy() * np.sin(arg) + b_coef.numpy() * np.cos(arg)
    np.testing.assert_allclose(at_arg, closed.numpy(), atol=1e-12)
    assert np.any(np.abs(arg[:1000]) < 0.05)  # some optima are interior


def test_hamiltonian_equals_brute_force_max_min() -> None:
    grid = Grid.from_steps((-10.0, -4.0, -0.6, 20.0, 20.0), (40.0, 4.0, 0.6, 40.0, 40.0),
                           (25.0, 4.0, 0.6, 10.0, 10.0))
    problem = RelativeProblem(BOUNDS, grid, speed_boundary="extrapolate")
    c = problem.coefficients(torch.float64, torch.device("cpu"))
    rng = np.random.default_rng(1)
    p = [torch.as_tensor(rng.normal(size=grid.shape)) for _ in range(5)]
    ham = problem.hamiltonian(c, p).numpy()
    mesh = np.meshgrid(*[grid.axis(i) for i in range(5)], indexing="ij")
    state = np.stack(mesh, axis=-1)
    grads = np.stack([q.numpy() for q in p], axis=-1)
    best = np.full(grid.shape, -np.inf)
    b_max = np.arcsin(1.5 * 1.738 / state[..., 3] ** 2)
    for frac_b in np.linspace(-1.0, 1.0, 401):
        for a_e in (-5.0, 3.0):
            worst = np.full(grid.shape, np.inf)
            for frac_w in (-1.0, 1.0):
                for a_s in (-5.0, 3.0):
                    f = relative_dynamics(
                        state, frac_b * b_max, a_e, frac_w * 1.5 / state[..., 4], a_s, l_r=1.738
                    )
                    worst = np.minimum(worst, (grads * f).sum(axis=-1))
            best = np.maximum(best, worst)
    assert np.all(ham >= best - 1e-9)  # the closed form is an upper bound of sampled maxima
    assert float(np.max(ham - best)) < 1e-4 * float(np.max(np.abs(ham)))


def test_target_is_the_box_overlap_and_exact_at_zero_heading() -> None:
    assert box_overlap_distance(np.array(4.0), np.array(0.0), np.array(0.0), 4.0, 2.0) == 0.0
    assert box_overlap_distance(np.array(0.0), np.array(2.0), np.array(0.0), 4.0, 2.0) == 0.0
    assert box_overlap_distance(np.array(7.0), np.array(6.0), np.array(0.0), 4.0, 2.0) == 5.0
    # rotated by 90 degrees the surrounding box is 2 long and 4 wide
    assert box_overlap_distance(
        np.array(3.0), np.array(0.0), np.array(math.pi / 2), 4.0, 2.0
    ) == pytest.approx(0.0, abs=1e-12)


def test_unsafe_area_is_symmetric_in_y_at_zero_heading(coarse_solution: SolveResult) -> None:
    values = coarse_solution.values
    mirrored = values[:, ::-1, ::-1, :, :]  # (y, psi) -> (-y, -psi)
    assert float(np.abs(values - mirrored).max()) < 1e-6  # ENO ties and rounding only
    zero_heading = values[:, :, COARSE.n[2] // 2]
    unsafe = zero_heading <= 0
    assert unsafe.any()
    assert np.array_equal(unsafe, unsafe[:, ::-1])


def test_tube_grows_with_closing_speed(coarse_solution: SolveResult) -> None:
    values = coarse_solution.values
    psi0 = COARSE.n[2] // 2
    ve = list(COARSE.axis(3))
    slow_sur = (values[:, :, psi0, ve.index(30.0), ve.index(26.0)] <= 0).sum()
    same = (values[:, :, psi0, ve.index(30.0), ve.index(30.0)] <= 0).sum()
    assert slow_sur > same > 0
    assert np.all(values <= target_values(COARSE, 4.0, 2.0) + 1e-12)  # min with target


def _safe_starts(solution: SolveResult, margin: float, count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    from reach_risk_ros.core.brs.table import ValueTable

    table = ValueTable(solution.values, COARSE, {}, "<memory>")
    starts = []
    while len(starts) < count:
        candidate = np.array(
            [[rng.uniform(-7, 22), rng.uniform(-3.5, 3.5), rng.uniform(-0.15, 0.15),
              rng.uniform(V_LO, V_HI), rng.uniform(V_LO, V_HI)]]
        )
        value, _ = table.interpolate(candidate)
        # only states whose value is small (near the tube) are informative
        if margin < value[0] < margin + 1.5:
            starts.append(candidate[0])
    return np.array(starts)


def test_closed_loop_optimal_control_keeps_safe_states_safe(
    coarse_solution: SolveResult,
) -> None:
    snapshots = ValueSnapshots.build(
        COARSE, coarse_solution.snapshot_taus, coarse_solution.snapshots
    )
    starts = _safe_starts(coarse_solution, margin=0.3, count=60, seed=2)
    common = {"horizon_s": HORIZON, "dt_s": 0.002, "length_m": 4.0, "width_m": 2.0,
              "speed_lo": V_LO, "speed_hi": V_HI}
    # dt = 2 ms is ~8x finer than the solver step and RK4 integrates each zero-order-hold step
    # to far below a millimetre; what needs a margin is the value error: starts need V > 0.3 m.
    worst = simulate(
        snapshots, BOUNDS, starts, disturbance=worst_case_disturbance(BOUNDS, V_LO, V_HI), **common
    )
    rng = np.random.default_rng(3)
    random = simulate(
        snapshots, BOUNDS, starts,
        disturbance=random_disturbance(BOUNDS, rng, len(starts), 0.2, HORIZON), **common,
    )
    assert float(worst.min()) > 0.0, worst.min()
    assert float(random.min()) > 0.0, random.min()


def test_closed_loop_study_finds_no_hit_above_the_margin_and_catches_an_optimistic_table(
    coarse_solution: SolveResult,
) -> None:
    """The issue-16 study on the coarse lf solve: sampled off-node starts (the whole domain,
    faces included) with V > 1 m never reach the target against the table's worst case nor the
    fixed strategies (measured: 4 of 120 starts with 0.3 < V <= 0.72 m do, at the x = -8 m and
    |y| = 4 m faces of this coarse grid, with either gradient and dt 0.01 or 0.002 s); the
    same starts of a table shifted up by 2 m (V_true <= -0.2 m: inside the tube) do reach it
    against the worst case, so the check can fail."""
    from reach_risk_ros.core.brs.table import ValueTable

    tables = tuple(ValueTable(v, COARSE, {}, "<snapshot>") for v in coarse_solution.snapshots)
    source = InterpolantSnapshots(tuple(coarse_solution.snapshot_taus), tables)
    final = ValueTable(coarse_solution.values, COARSE, {}, "<final>")
    common = {"horizon_s": HORIZON, "sur_speed": (V_LO, V_HI), "starts": 120, "seed": 5,
              "band_m": (0.3, 1.8), "dt_s": 0.01, "margins": (0.3, 1.0)}
    honest = closed_loop_study(final, source, BOUNDS, **common)
    assert set(honest["strategies"]) == {"worst_case", "random", *FIXED_STRATEGIES}
    assert honest["all_strategies"]["by_margin"]["0.3"]["starts"] == 120
    assert honest["all_strategies"]["by_margin"]["1"]["hits"] == 0
    assert honest["all_strategies"]["by_margin"]["1"]["starts"] > 30
    assert honest["all_strategies"]["margin_with_no_hit_m"] < 1.0
    shifted = ValueTable(coarse_solution.values + 2.0, COARSE, {}, "<optimistic>")
    lying = closed_loop_study(shifted, source, BOUNDS, **{**common, "band_m": (0.3, 1.8)},
                              strategies=("worst_case",))
    row = lying["strategies"]["worst_case"]
    assert row["by_margin"]["0.3"]["hits"] > 60  # most of 120 starts lie inside the tube
    assert row["by_margin"]["1"]["hits"] > 30
    assert row["margin_with_no_hit_m"] > 1.0
    assert lying["worst_hits"][0]["strategy"] == "worst_case"


def test_fixed_strategies_are_within_the_bounds() -> None:
    rng = np.random.default_rng(6)
    states = np.column_stack([rng.uniform(-8, 24, 50), rng.uniform(-4, 4, 50),
                              rng.uniform(-0.2, 0.2, 50), rng.uniform(26, 34, 50),
                              rng.uniform(26, 34, 50)])
    for name in FIXED_STRATEGIES:
        omega, a_sur = fixed_disturbance(BOUNDS, name)(states, np.zeros_like(states),
                                                       np.zeros(50))
        assert np.all(np.abs(omega) <= BOUNDS.a_lat_max / states[:, 4] + 1e-12), name
        assert np.all((a_sur >= BOUNDS.a_sur_min) & (a_sur <= BOUNDS.a_sur_max)), name
    omega, _ = fixed_disturbance(BOUNDS, "brake_cut_in")(states, states, np.zeros(50))
    assert np.all(np.sign(omega) == -np.sign(states[:, 1]))  # towards the ego's lane
    with pytest.raises(ValueError, match="unknown fixed strategy"):
        fixed_disturbance(BOUNDS, "nope")(states, states, np.zeros(50))


def test_classify_hits_lists_distinct_starts_above_the_threshold_by_nearest_face() -> None:
    from reach_risk_ros.offline.brs.closed_loop import classify_hits

    near_x_lo = [-7.5, 0.0, 0.0, 30.0, 30.0]  # 0.5 m from x = -8
    near_y_hi = [10.0, 3.8, 0.0, 30.0, 30.0]  # 0.2 m from y = 4
    inside = [10.0, 0.0, 0.0, 30.0, 30.0]
    hits = [(1.2, "worst_case", near_x_lo), (1.2, "brake_cut_in", near_x_lo),
            (0.9, "worst_case", near_y_hi), (0.7, "worst_case", inside),
            (0.3, "worst_case", [23.9, 0.0, 0.0, 30.0, 30.0])]  # below the threshold
    out = classify_hits(COARSE, hits, above_m=0.5, face_m=1.0)
    assert out["starts"] == 3
    assert out["by_face"] == {"x_lo": 1, "x_hi": 0, "y_lo": 0, "y_hi": 1, "interior": 1}
    assert out["hits"][0]["strategies"] == ["worst_case", "brake_cut_in"]
    assert out["hits"][0]["faces_m"]["x_lo"] == pytest.approx(0.5)
    assert [r["nearest_face"] for r in out["hits"]] == ["x_lo", "y_hi", "interior"]


def test_fixed_ego_acceleration_changes_the_outcome_against_the_same_pursuer(
    coarse_solution: SolveResult,
) -> None:
    """A car ahead, closing at 4 m/s: braking keeps it off the target against a braking
    pursuer, accelerating runs into it, and V's own control and the look-ahead one (both
    braking) do as well as braking."""
    from reach_risk_ros.core.brs.table import ValueTable

    tables = tuple(ValueTable(v, COARSE, {}, "<snapshot>") for v in coarse_solution.snapshots)
    source = InterpolantSnapshots(tuple(coarse_solution.snapshot_taus), tables)
    start = np.array([[14.0, 0.0, 0.0, 32.0, 28.0]])
    common = {"horizon_s": HORIZON, "dt_s": 0.01, "length_m": 4.0, "width_m": 2.0,
              "speed_lo": V_LO, "speed_hi": V_HI,
              "disturbance": fixed_disturbance(BOUNDS, "brake_straight")}
    by_ego = {e: float(simulate(source, BOUNDS, start, ego_accel=e, **common)[0])
              for e in ("value", "brake", "accelerate", "lookahead")}
    assert by_ego["brake"] > 0.0
    assert by_ego["lookahead"] == pytest.approx(by_ego["brake"], abs=0.05)
    assert by_ego["accelerate"] < 0.0
    assert by_ego["value"] == pytest.approx(by_ego["brake"], abs=0.05)
    with pytest.raises(ValueError, match="unknown ego_accel"):
        simulate(source, BOUNDS, start, ego_accel="coast", **common)
    gradients_only = ValueSnapshots.build(COARSE, coarse_solution.snapshot_taus,
                                          coarse_solution.snapshots)
    with pytest.raises(ValueError, match="needs InterpolantSnapshots"):
        simulate(gradients_only, BOUNDS, start, ego_accel="lookahead", **common)


def test_ego_steering_options() -> None:
    from reach_risk_ros.offline.brs.closed_loop import ego_steering

    states = np.array([[10.0, 1.5, 0.0, 30.0, 28.0], [10.0, -2.0, 0.0, 25.0, 28.0]])
    value_beta = np.array([0.003, -0.001])
    assert np.array_equal(ego_steering(states, value_beta, BOUNDS, "value"), value_beta)
    assert np.array_equal(ego_steering(states, value_beta, BOUNDS, "straight"), np.zeros(2))
    away = ego_steering(states, value_beta, BOUNDS, "away")
    assert away[0] == pytest.approx(-BOUNDS.beta_max(30.0))  # surrounding on the left: right
    assert away[1] == pytest.approx(BOUNDS.beta_max(25.0))
    with pytest.raises(ValueError, match="unknown ego_steer"):
        ego_steering(states, value_beta, BOUNDS, "zigzag")


def test_ego_portfolio_saves_what_another_ego_avoids_and_not_what_none_can(
    coarse_solution: SolveResult,
) -> None:
    """An ego that always accelerates runs into braking cars ahead; the portfolio (V's own
    policy among others) saves every such start with V > 1 m, so what it leaves lost is what
    V's ego loses as well. On a table shifted up by 2 m (starts inside the tube) most starts
    stay lost against the worst case whatever the ego does: the portfolio cannot hide a false
    value."""
    from reach_risk_ros.core.brs.table import ValueTable
    from reach_risk_ros.offline.brs.closed_loop import EGO_PORTFOLIO

    tables = tuple(ValueTable(v, COARSE, {}, "<snapshot>") for v in coarse_solution.snapshots)
    source = InterpolantSnapshots(tuple(coarse_solution.snapshot_taus), tables)
    final = ValueTable(coarse_solution.values, COARSE, {}, "<final>")
    common = {"horizon_s": HORIZON, "sur_speed": (V_LO, V_HI), "starts": 120, "seed": 5,
              "band_m": (0.3, 1.8), "dt_s": 0.01, "margins": (0.3, 1.0),
              "ego_portfolio": EGO_PORTFOLIO}
    reckless = closed_loop_study(final, source, BOUNDS, strategies=("brake_straight",),
                                 ego_accel="accelerate", **common)
    assert reckless["all_strategies"]["by_margin"]["1"]["hits"] > 5
    portfolio = reckless["portfolio"]
    assert portfolio["lost_by_primary"] == reckless["all_strategies"]["by_margin"]["0.3"]["hits"]
    assert portfolio["by_margin"]["1"]["hits"] == 0
    assert sum(portfolio["saved_by"].values()) > 5
    assert "accelerate/value" not in portfolio["saved_by"]  # the primary is not tried again
    shifted = ValueTable(coarse_solution.values + 2.0, COARSE, {}, "<optimistic>")
    lying = closed_loop_study(shifted, source, BOUNDS, strategies=("worst_case",), **common)
    assert lying["portfolio"]["by_margin"]["1"]["hits"] > 20
    assert lying["portfolio"]["margin_with_no_hit_m"] > 1.0


def test_aligned_behind_value_matches_closed_forms() -> None:
    """A car 10 m behind closing at 3 m/s while both accelerate stays at closing speed 3 m/s:
    the boxes touch at 2 s (V = 0). An ego already at its top speed cannot flee: from 40 m/s
    against 38 m/s the gap first opens, then closes to 8 m at 2 s (V = 4 m)."""
    from reach_risk_ros.offline.brs.longitudinal import aligned_behind_value

    got = aligned_behind_value(np.array([-10.0, -10.0]), np.array([30.0, 40.0]),
                               np.array([33.0, 38.0]), horizon_s=2.0, accel_mps2=3.0,
                               v_ego_top=40.0, v_sur_top=46.0)
    np.testing.assert_allclose(got, [0.0, 4.0], atol=1e-9)
