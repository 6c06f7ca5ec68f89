"""The continuous Monte Carlo reference of the SFRS collision model (offline/sfrs/reference.py).

Each expected value is computed independently of the sampler: closed-form trajectories,
scipy's bivariate normal and truncated normal, analytic mixture moments. Statistical checks
use fixed seeds and a tolerance of 4 standard errors.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time

import numpy as np
import numpy.typing as npt
import pytest
import torch
from numpy.typing import NDArray
from scipy import stats

from reach_risk_ros.core.sfrs.config import Axis, ConstraintConfig, GridConfig
from reach_risk_ros.core.sfrs.grid import SfrsGrid
from reach_risk_ros.core.sfrs.inputs import prediction_tensor
from reach_risk_ros.offline.sfrs.reference import (
    ReferenceResult,
    admissible,
    draw_accelerations,
    input_centres,
    reference_collision,
)

from .conftest import make_prediction

GRID = GridConfig()  # the paper grid: dt 0.4 s, 5 steps, x to 80 m, vx 20-40 m/s
CONSTRAINTS = ConstraintConfig()  # all four constraints on, paper values
ONE = ((1.0,), (1.0,))  # betas, belief of a single beta = 1


def params_of(
    modes: list[tuple[float, float, float, float, float, float]], steps: int
) -> NDArray[np.float64]:
    """[6, modes, steps] from (probability, mu_ax, mu_ay, sigma_ax, sigma_ay, rho) per mode,
    constant over the steps."""
    p = np.array(modes, dtype=np.float64).T  # [6, modes]
    return np.repeat(p[:, :, None], steps, axis=2)


def analytic_positions(
    vx0: float, vy0: float, ax: list[float], ay: list[float], dt: float
) -> NDArray[np.float64]:
    """Closed form of eq. propagate: p_k = v0 k dt + dt^2 sum_{j<k} a_j (k - j - 1/2), [k, 2]."""
    out = []
    for k in range(1, len(ax) + 1):
        c = [k - j - 0.5 for j in range(k)]
        out.append((
            vx0 * k * dt + dt * dt * sum(a * w for a, w in zip(ax[:k], c, strict=True)),
            vy0 * k * dt + dt * dt * sum(a * w for a, w in zip(ay[:k], c, strict=True)),
        ))
    return np.array(out)


def run(params: npt.ArrayLike, *, grid: GridConfig = GRID,
        constraints: ConstraintConfig = CONSTRAINTS, vx0: float = 28.0, vy0: float = 0.0,
        ego: list[tuple[float, float]] | None = None, half: tuple[float, float] = (2.5, 1.0),
        betas: tuple[float, ...] = ONE[0], belief: tuple[float, ...] = ONE[1],
        samples: int = 20000, seed: int = 0,
        ) -> ReferenceResult:
    ego = ego if ego is not None else [(1e3, 0.0)] * grid.steps
    return reference_collision(
        params, betas, belief, grid, constraints, vx0, vy0, ego, half[0], half[1],
        samples=samples, seed=seed,
    )


# ------------------------------------------------------------------ 1. deterministic
def test_deterministic_trajectory_and_box_overlap() -> None:
    ax = [1.0, -2.0, 0.5, 0.0, -1.0]
    ay = [0.5, -0.5, 0.25, 0.0, -0.25]
    p = np.zeros((6, 1, 5))
    p[0], p[1], p[2] = 1.0, ax, ay  # one maneuver, sigmas 0
    truth = analytic_positions(28.0, 0.3, ax, ay, GRID.dt_s)
    # offsets ego - vehicle per step: overlap, x apart, y apart, overlap, overlap
    offsets = [(0.5, 0.2), (3.0, 0.0), (-1.0, 1.5), (0.0, -0.9), (-2.4, 0.0)]
    ego = [(float(x + dx), float(y + dy)) for (x, y), (dx, dy) in zip(truth, offsets, strict=True)]
    r = run(p, vx0=28.0, vy0=0.3, ego=ego, samples=64)
    np.testing.assert_allclose(r.mean_xy, truth, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.std_xy, 0.0, atol=1e-12)
    expected = [float(abs(dx) < 2.5 and abs(dy) < 1.0) for dx, dy in offsets]
    assert expected == [1.0, 0.0, 0.0, 1.0, 1.0]
    assert r.step_probabilities == tuple(expected)
    assert r.collision_probability == 1.0
    assert r.step_stderr == (0.0,) * 5
    assert r.collision_probability_stderr == 0.0
    assert r.left_grid == (0.0,) * 5
    assert r.fallbacks == 0
    assert r.samples == 64
    assert r.mean_xy.shape == r.std_xy.shape == (5, 2)


def test_grazing_boxes_do_not_collide() -> None:
    # dt 0.5 s and dyadic velocities/accelerations: every position is exact in binary, so the
    # ego box can be placed exactly |dx| == half_x (or |dy| == half_y) away
    grid = dataclasses.replace(GRID, dt_s=0.5)
    ax = [1.0, -1.0, 2.0, 0.0, 0.5]
    ay = [0.5, 0.0, -0.5, 0.25, 0.0]
    p = np.zeros((6, 1, 5))
    p[0], p[1], p[2] = 1.0, ax, ay
    truth = analytic_positions(30.0, 0.5, ax, ay, 0.5)
    hx, hy = 2.5, 1.0

    def p_col(dx: float, dy: float) -> ReferenceResult:
        ego = [(float(x + dx), float(y + dy)) for x, y in truth]
        return run(p, grid=grid, vx0=30.0, vy0=0.5, ego=ego, half=(hx, hy), samples=16)

    np.testing.assert_array_equal(p_col(0.0, 0.0).mean_xy, truth)  # exact: no rounding at all
    offset = np.array([hx, hy])
    assert ((truth + offset) - truth == offset).all()  # the offsets below are exact
    for dx, dy in ((hx, 0.0), (-hx, 0.0), (0.0, hy), (0.0, -hy), (hx, hy)):
        r = p_col(dx, dy)
        assert r.step_probabilities == (0.0,) * 5, (dx, dy)
        assert r.collision_probability == 0.0
    inside = p_col(hx - 2.0**-10, hy - 2.0**-10)
    assert inside.step_probabilities == (1.0,) * 5


# ------------------------------------------------------------------ 2. one Gaussian step
@pytest.mark.parametrize("rho", [0.0, 0.6])
def test_one_step_matches_bivariate_normal_rectangle(rho: float) -> None:
    grid = dataclasses.replace(GRID, steps=1)
    dt = grid.dt_s
    # sigma 1.2 x beta 0.5: every constraint (power 90/28 = 3.2 m/s^2, input range +-1.75 in
    # ay, friction 5) lies more than 4.5 sd away, so nothing is truncated
    mu_ax, mu_ay, s_ax, s_ay = 0.5, 0.2, 1.2, 0.6
    p = params_of([(1.0, mu_ax, mu_ay, s_ax, s_ay, rho)], 1)
    vx0, vy0 = 28.0, 0.2
    mean = np.array([vx0 * dt + mu_ax * dt * dt / 2, vy0 * dt + mu_ay * dt * dt / 2])
    sx, sy = 0.5 * s_ax * dt * dt / 2, 0.5 * s_ay * dt * dt / 2
    cov = np.array([[sx * sx, rho * sx * sy], [rho * sx * sy, sy * sy]])
    # a box one sd off the mean in x and the other way in y (x in (0, 2 sd), y in (-2 sd, 0)):
    # a positive correlation makes it clearly less likely (0.23 for rho 0, 0.15 for 0.6)
    ego = (float(mean[0] + sx), float(mean[1] - sy))
    half = (sx, sy)
    lower = np.array([ego[0] - half[0], ego[1] - half[1]])
    upper = np.array([ego[0] + half[0], ego[1] + half[1]])
    expected = float(stats.multivariate_normal(mean, cov).cdf(upper, lower_limit=lower))
    assert (0.2 < expected < 0.25) if rho == 0.0 else (0.13 < expected < 0.17)
    r = run(p, grid=grid, vx0=vx0, vy0=vy0, ego=[ego], half=half, betas=(0.5,), belief=(1.0,))
    se = r.step_stderr[0]
    assert se == pytest.approx(math.sqrt(expected * (1 - expected) / r.samples), rel=0.05)
    assert abs(r.step_probabilities[0] - expected) < 4 * se
    assert r.collision_probability == pytest.approx(r.step_probabilities[0], abs=1e-15)
    assert r.fallbacks == 0
    np.testing.assert_allclose(r.mean_xy[0], mean, atol=4 * max(sx, sy) / math.sqrt(r.samples))
    np.testing.assert_allclose(r.std_xy[0], [sx, sy], rtol=0.03)


def test_torch_and_numpy_params_give_the_same_result() -> None:
    pred = make_prediction()
    t = prediction_tensor(pred, GRID.steps, GRID.dt_s, torch.device("cpu"))
    ego = [(11.2 * (k + 1) + 1.0, 0.8) for k in range(5)]
    a = run(t, ego=ego, samples=2000, seed=3)
    b = run(t.numpy(), ego=ego, samples=2000, seed=3)
    assert a.step_probabilities == b.step_probabilities
    np.testing.assert_array_equal(a.mean_xy, b.mean_xy)
    assert sum(a.step_probabilities) > 0


# ------------------------------------------------------------------ 3. truncation
@pytest.mark.parametrize(
    ("vx0", "mu_ax", "upper"),
    [
        (25.0, 4.5, 3.5),  # mean beyond the input range: truncated at ax_max + step/2 = 3.5
        (36.0, 3.0, 2.5),  # power limit ax * vx <= 90 W/kg: truncated at 90 / 36 = 2.5
    ],
)
def test_rejection_gives_the_truncated_normal(vx0: float, mu_ax: float, upper: float) -> None:
    grid = dataclasses.replace(GRID, steps=1)
    dt = grid.dt_s
    p = params_of([(1.0, mu_ax, 0.0, 1.0, 0.0, 0.0)], 1)  # ay a point mass at 0
    rng = np.random.default_rng(5)
    n = 20000
    ax, ay, fb = draw_accelerations(
        rng, p[:, :, 0], np.ones(1), np.ones(1), vx=np.full(n, vx0), vy=np.zeros(n),
        grid_config=grid, constraints=CONSTRAINTS,
    )
    assert not fb.any()
    assert ax.max() <= upper + 1e-9
    assert ax.max() > upper - 0.01  # the density is cut at the bound, not somewhere below
    assert ax.min() >= -5.0 - 1e-9  # friction circle (ay = 0): |ax| <= 5
    np.testing.assert_array_equal(ay, 0.0)
    # the same through the public API: the mean velocity change is the truncated-normal mean
    # (lower bound -5 from the friction circle, 8+ sd away)
    expected = float(stats.truncnorm((-5.0 - mu_ax), (upper - mu_ax), loc=mu_ax).mean())
    assert expected < upper < mu_ax + 0.01
    r = run(p, grid=grid, vx0=vx0)
    mean_a = 2 * (r.mean_xy[0, 0] - vx0 * dt) / (dt * dt)  # x = v0 dt + a dt^2 / 2
    se_a = 2 * r.std_xy[0, 0] / (dt * dt) / math.sqrt(r.samples)
    assert abs(mean_a - expected) < 4 * se_a
    assert abs(float(np.mean(ax)) - expected) < 4 * se_a
    assert r.fallbacks == 0


def test_inadmissible_point_mass_takes_the_nearest_admissible_input() -> None:
    grid = dataclasses.replace(GRID, steps=2)
    p = params_of([(1.0, 6.0, 0.1, 0.0, 0.0, 0.0)], 2)  # always beyond ax_max + 0.5 = 3.5
    for vx0, ax_expected in ((25.0, 3.0), (36.0, 2.0)):  # 3 * 36 > 90 W/kg: next is 2
        r = run(p, grid=grid, vx0=vx0, samples=50)
        assert r.fallbacks == 2 * 50
        truth = analytic_positions(vx0, 0.0, [ax_expected] * 2, [0.0] * 2, grid.dt_s)
        np.testing.assert_allclose(r.mean_xy, truth, atol=1e-12)


NAMED = ("next_velocity_in_grid", "max_acceleration", "forward_motion", "max_steering_angle")


@pytest.mark.parametrize("only", [*NAMED, "all"])
def test_admissible_agrees_with_the_grid_tables_on_the_cell_centres(only: str) -> None:
    # the grid evaluates the same constraints on its own tables; at the grid's velocities and
    # input centres both must agree (a grid that reaches below min speed and a tight heading),
    # each constraint alone and all together
    grid = dataclasses.replace(
        GRID, vx_mps=Axis(0.0, 12.0, 0.4), vy_mps=Axis(-1.1, 1.1, 0.2),
    )
    constraints = dataclasses.replace(
        CONSTRAINTS, min_speed_mps=0.5, max_heading_deg=6.0, power_per_mass_w_per_kg=12.0,
        **{name: only in (name, "all") for name in NAMED},
    )
    table = SfrsGrid(grid, constraints).admissible_np  # [nvx * nvy, nu]
    vx = grid.vx_mps.min + np.arange(grid.vx_mps.size) * grid.vx_mps.step
    vy = grid.vy_mps.min + np.arange(grid.vy_mps.size) * grid.vy_mps.step
    vxx, vyy = np.meshgrid(vx, vy, indexing="ij")
    cx, cy = input_centres(grid)
    mine = admissible(
        cx[None, :], cy[None, :], vxx.reshape(-1, 1), vyy.reshape(-1, 1),
        grid_config=grid, constraints=constraints,
    )
    assert 0.2 < table.mean() < 0.95  # the constraints do bind
    np.testing.assert_array_equal(mine, table)


# ------------------------------------------------------------------ 4. noise
NOISE_CASES = {
    # the paper grid and 5 betas, the conftest prediction; P_col about 0.47 (step 5 only)
    "one step": [(1e3, 0.0)] * 4 + [(58.0, 0.0)],
    # the ego 1 m ahead and 1.8 m to the side: p_k of steps 3-5 correlated within a trajectory
    "three steps": [(11.2 * (k + 1) + 1.0, 1.8) for k in range(5)],
}


@pytest.mark.parametrize("case", sorted(NOISE_CASES))
def test_stderr_matches_the_spread_over_seeds(case: str) -> None:
    t = prediction_tensor(make_prediction(), GRID.steps, GRID.dt_s, torch.device("cpu"))
    betas = (1 / 3, 0.5, 1.0, 2.0, 3.0)
    belief = (0.1, 0.2, 0.4, 0.2, 0.1)
    results = [
        run(t, ego=NOISE_CASES[case], betas=betas, belief=belief, seed=s) for s in range(10)
    ]
    values = np.array([r.collision_probability for r in results])
    reported = float(np.mean([r.collision_probability_stderr for r in results]))
    spread = float(np.std(values, ddof=1))
    assert 0.05 < values.mean() < 0.95
    for r in results:  # the paper's formula, not P(collision at any step)
        assert r.collision_probability == pytest.approx(
            1.0 - math.prod(1.0 - q for q in r.step_probabilities), abs=1e-15)
    assert 0.5 < spread / reported < 2.0
    if case == "one step":
        assert reported == pytest.approx(0.0035, abs=0.0003)  # module docstring
    else:
        assert sum(q > 0.005 for q in results[0].step_probabilities) >= 2
    # the same seed gives the same result, another seed another one
    again = run(t, ego=NOISE_CASES[case], betas=betas, belief=belief, seed=0)
    assert again.step_probabilities == results[0].step_probabilities
    assert again.collision_probability == results[0].collision_probability
    np.testing.assert_array_equal(again.mean_xy, results[0].mean_xy)
    np.testing.assert_array_equal(again.std_xy, results[0].std_xy)
    assert results[1].step_probabilities != results[0].step_probabilities


@pytest.mark.parametrize("same_side", [True, False])
def test_stderr_uses_the_covariance_of_the_steps(same_side: bool) -> None:
    # two maneuvers ay = +-1 (sigma 0), redrawn each step: the sign of y_2 = dt^2 (1.5 a_1 +
    # 0.5 a_2) is that of a_1, so a box on the y > 0 side at both steps is hit by the same
    # samples (h_2 = h_1), one on the y < 0 side at step 2 by the others (h_2 = 1 - h_1)
    grid = dataclasses.replace(GRID, steps=2)
    p = params_of([(0.5, 0.0, 1.0, 0.0, 0.0, 0.0), (0.5, 0.0, -1.0, 0.0, 0.0, 0.0)], 2)
    y2 = 0.25 if same_side else -0.25
    ego = [(28.0 * 0.4, 0.25), (28.0 * 0.8, y2)]
    r = run(p, grid=grid, ego=ego, half=(2.5, 0.25), seed=2)
    p1, p2 = r.step_probabilities
    n = r.samples
    assert abs(p1 - 0.5) < 4 * math.sqrt(0.25 / n)
    assert p2 == pytest.approx(p1 if same_side else 1.0 - p1, abs=1e-15)
    assert r.collision_probability == pytest.approx(1.0 - (1.0 - p1) * (1.0 - p2), abs=1e-15)
    # delta method: score = (1 - p_2) h_1 + (1 - p_1) h_2 per sample
    if same_side:
        expected = 2.0 * (1.0 - p1) * math.sqrt(p1 * (1.0 - p1) / n)  # 0.5 / sqrt(n)
    else:
        expected = abs(p1 - (1.0 - p1)) * math.sqrt(p1 * (1.0 - p1) / n)  # about 0
    assert r.collision_probability_stderr == pytest.approx(expected, rel=1e-9, abs=1e-15)
    # neither is the binomial error of P_col itself
    binomial = math.sqrt(r.collision_probability * (1 - r.collision_probability) / n)
    assert abs(r.collision_probability_stderr - binomial) > 0.1 * binomial


def test_20000_samples_5_steps_well_under_a_second() -> None:
    t = prediction_tensor(make_prediction(), GRID.steps, GRID.dt_s, torch.device("cpu"))
    betas = (1 / 3, 0.5, 1.0, 2.0, 3.0)
    times = []
    for seed in range(3):
        start = time.perf_counter()
        run(t, ego=NOISE_CASES["three steps"], betas=betas, belief=(0.2,) * 5, seed=seed)
        times.append(time.perf_counter() - start)
    assert min(times) < 0.5


# ------------------------------------------------------------------ 5. mixture and belief
@pytest.mark.parametrize("belief", [(0.3, 0.7), (1.0, 0.0)])
def test_mixture_moments_of_two_maneuvers_and_two_betas(belief: tuple[float, float]) -> None:
    steps, dt = GRID.steps, GRID.dt_s
    lam = np.array([0.7, 0.4, 0.5, 0.2, 0.9])
    modes = np.array([  # mu_ax, mu_ay, sigma_ax, sigma_ay, rho
        [0.8, 0.3, 0.3, 0.15, 0.3],
        [-1.0, -0.2, 0.5, 0.2, -0.4],
    ])
    p = np.zeros((6, 2, steps))
    p[0, 0], p[0, 1] = lam, 1.0 - lam
    for m in range(2):
        p[1:, m, :] = modes[m][:, None]
    betas = (0.5, 2.0)
    e_beta2 = belief[0] * 0.25 + belief[1] * 4.0
    w = np.stack([lam, 1.0 - lam])  # [modes, steps]
    mean_a = w.T @ modes[:, :2]  # [steps, 2] mixture mean per step
    var_a = w.T @ (e_beta2 * modes[:, 2:4] ** 2 + modes[:, :2] ** 2) - mean_a**2
    mean_x = np.zeros((steps, 2))
    var_x = np.zeros((steps, 2))
    for k in range(1, steps + 1):
        c = np.array([k - j - 0.5 for j in range(k)]) * dt * dt
        mean_x[k - 1] = np.array([28.0, 0.1]) * k * dt + c @ mean_a[:k]
        var_x[k - 1] = (c**2) @ var_a[:k]  # steps are drawn independently
    r = run(p, vx0=28.0, vy0=0.1, betas=betas, belief=belief, seed=11)
    assert r.fallbacks == 0
    assert r.left_grid == (0.0,) * steps
    se = np.sqrt(var_x / r.samples)
    assert (np.abs(r.mean_xy - mean_x) < 4 * se).all()
    # 3 %: about 4 standard errors of a standard deviation from 20000 samples of this mixture
    np.testing.assert_allclose(r.std_xy, np.sqrt(var_x), rtol=0.03)
    # the mixture is not a single normal: without the maneuver spread the sd would be smaller
    single = np.sqrt(var_x - np.array([
        (np.array([k - j - 0.5 for j in range(k)]) * dt * dt) ** 2
        @ (w.T @ modes[:, :2] ** 2 - mean_a**2)[:k] for k in range(1, steps + 1)
    ]))
    assert (r.std_xy[2:] > 1.1 * single[2:]).all()


# ------------------------------------------------------------------ 6. leaving the grid
def test_samples_that_leave_the_grid_are_dropped() -> None:
    # 40 m/s accelerating at 2 m/s^2 (power limit off, velocity axis to 50 m/s): x_4 about
    # 66.6 m, x_5 about 83.2 m; the grid ends at x = 66 + 1 = 67 m
    short = dataclasses.replace(GRID, x_m=Axis(-4.0, 66.0, 2.0), vx_mps=Axis(20.0, 50.0, 0.4))
    long = dataclasses.replace(short, x_m=Axis(-4.0, 120.0, 2.0))
    constraints = dataclasses.replace(CONSTRAINTS, max_acceleration=False)
    p = params_of([(1.0, 2.0, 0.0, 0.5, 0.0, 0.0)], 5)
    dt = GRID.dt_s
    mean = analytic_positions(40.0, 0.0, [2.0] * 5, [0.0] * 5, dt)[:, 0]
    sd = [0.5 * dt * dt * math.sqrt(sum((k - j - 0.5) ** 2 for j in range(k))) for k in (4, 5)]
    ego = [(1e3, 0.0)] * 3 + [(68.0, 0.0), (float(mean[4]), 0.0)]
    r = run(p, grid=short, constraints=constraints, vx0=40.0, ego=ego)
    free = run(p, grid=long, constraints=constraints, vx0=40.0, ego=ego)
    # leaving at step 4: P(x_4 > 67); the rest leaves at step 5 (x_5 > 80 m everywhere)
    leave4 = float(stats.norm.sf(67.0, mean[3], sd[0]))
    assert 0.05 < leave4 < 0.5
    assert r.left_grid[:3] == (0.0, 0.0, 0.0)
    assert abs(r.left_grid[3] - leave4) < 4 * math.sqrt(leave4 * (1 - leave4) / r.samples)
    assert r.left_grid[4] == pytest.approx(1.0 - r.left_grid[3], abs=1e-12)
    assert free.left_grid == (0.0,) * 5
    # same seed, same draws: up to step 4 the two runs are the same samples
    np.testing.assert_array_equal(r.mean_xy[:3], free.mean_xy[:3])
    # those that left do not collide: step 4 only counts x_4 in (65.5, 67], step 5 nothing
    p4_in = float(stats.norm.cdf(67.0, mean[3], sd[0]) - stats.norm.cdf(65.5, mean[3], sd[0]))
    assert abs(r.step_probabilities[3] - p4_in) < 4 * math.sqrt(p4_in / r.samples)
    assert free.step_probabilities[3] > r.step_probabilities[3] + 0.05
    assert free.step_probabilities[4] > 0.9
    assert r.step_probabilities[4] == 0.0
    # the moments are those of the samples still in the grid: E[x_4 | x_4 <= 67]
    kept_mean = float(stats.truncnorm(-np.inf, (67.0 - mean[3]) / sd[0], mean[3], sd[0]).mean())
    assert abs(r.mean_xy[3, 0] - kept_mean) < 4 * sd[0] / math.sqrt(r.samples)
    assert kept_mean < mean[3] - 0.05  # clearly below the mean of all samples
    assert np.isnan(r.mean_xy[4]).all()


def test_leaving_the_grid_sideways() -> None:
    # lateral extent [-1.5, 1.5] m; at vy = 1 m/s, y_k = 0.4 k m passes 1.5 m at step 4
    grid = dataclasses.replace(GRID, y_m=Axis(-1.0, 1.0, 1.0))
    p = params_of([(1.0, 0.0, 0.0, 0.0, 0.0, 0.0)], 5)
    ego = [(28.0 * 0.4 * k, 0.4 * k) for k in range(1, 6)]
    r = run(p, grid=grid, vx0=28.0, vy0=1.0, ego=ego, samples=10)
    assert r.left_grid == (0.0, 0.0, 0.0, 1.0, 0.0)
    assert r.step_probabilities == (1.0, 1.0, 1.0, 0.0, 0.0)
    assert r.mean_xy[2, 1] == pytest.approx(1.2, abs=1e-12)
    assert np.isnan(r.mean_xy[3:]).all()


def test_velocity_leaving_the_axes_leaves_the_grid() -> None:
    # next_velocity_in_grid off: 39 m/s + 2 m/s^2 * 0.4 s per step passes 40 m/s at step 2;
    # the grid drops that mass (propagate.py velocity_leaving), and so does the reference
    constraints = dataclasses.replace(
        CONSTRAINTS, next_velocity_in_grid=False, max_acceleration=False
    )
    p = params_of([(1.0, 2.0, 0.0, 0.0, 0.0, 0.0)], 5)
    r = run(p, constraints=constraints, vx0=39.0, samples=10)
    assert r.left_grid == (0.0, 1.0, 0.0, 0.0, 0.0)
    assert r.step_probabilities == (0.0,) * 5
    # with the constraint on, 40.6 m/s is inadmissible from step 2 on: the fallback takes the
    # admissible input nearest (2, 0), ax = 0 (ax = 1 would give 40.2 m/s), and nothing leaves
    kept = run(p, constraints=dataclasses.replace(constraints, next_velocity_in_grid=True),
               vx0=39.0, samples=10)
    assert kept.left_grid == (0.0,) * 5
    assert kept.fallbacks == 4 * 10
    truth = analytic_positions(39.0, 0.0, [2.0, 0.0, 0.0, 0.0, 0.0], [0.0] * 5, GRID.dt_s)
    np.testing.assert_allclose(kept.mean_xy, truth, atol=1e-12)


def test_invalid_inputs_are_rejected() -> None:
    p = params_of([(1.0, 0.0, 0.0, 0.5, 0.2, 0.0)], 5)
    with pytest.raises(ValueError, match="params"):
        run(p[:, :, :3])
    bad = p.copy()
    bad[5] = 1.5
    with pytest.raises(ValueError, match="rho"):
        run(bad)
    with pytest.raises(ValueError, match="betas and belief"):
        run(p, betas=(1.0, 2.0), belief=(1.0,))
    with pytest.raises(ValueError, match="ego position"):
        run(p, ego=[(0.0, 0.0)] * 4)


# ------------------------------------------------------------------ 9. correlated steps
@pytest.mark.parametrize("r", [0.0, 0.5, 0.9])
def test_step_correlation_gives_the_ar1_position_variance(r: float) -> None:
    """``step_correlation`` r: each step keeps its normal marginal, neighbouring steps'
    errors correlate with r^|i - j|, so Var(x_k) = sigma^2 sum_ij c_i c_j r^|i - j| (c_j the
    weights of eq. propagate), larger than the independent model's for r > 0."""
    steps, dt, sx, sy = GRID.steps, GRID.dt_s, 0.4, 0.1
    p = params_of([(1.0, 0.0, 0.0, sx, sy, 0.0)], steps)
    result = reference_collision(p, *ONE, GRID, CONSTRAINTS, 28.0, 0.0, [(1e3, 0.0)] * steps,
                                 2.5, 1.0, samples=20000, seed=5, step_correlation=r)
    independent = run(p, seed=5)
    assert result.fallbacks == 0
    for k in range(1, steps + 1):
        c = np.array([k - j - 0.5 for j in range(k)]) * dt * dt
        corr = r ** np.abs(np.subtract.outer(np.arange(k), np.arange(k)))
        want = np.sqrt(c @ corr @ c) * np.array([sx, sy])
        np.testing.assert_allclose(result.std_xy[k - 1], want, rtol=0.03)
        np.testing.assert_allclose(result.mean_xy[k - 1], [28.0 * k * dt, 0.0],
                                   atol=4 * want.max() / math.sqrt(result.samples))
    if r > 0:
        assert (result.std_xy[1:] > 1.1 * independent.std_xy[1:]).all()


def test_step_correlation_keeps_a_sample_s_beta() -> None:
    """Two betas (0.5, 2) with r = 0: the steps' z stay independent, but a sample keeps its
    beta, so the 2 s position is the scale mixture 0.5 N(m, (0.5 s |c|)^2) + 0.5 N(m, (2 s
    |c|)^2), whose far tail is much heavier than that of independent per-step betas (a sum of
    five scale mixtures, nearly normal). Step 5's collision box covers x in m + [1.5, 2.5] m."""
    steps, dt, s = GRID.steps, GRID.dt_s, 0.3
    p = params_of([(1.0, 0.0, 0.0, s, s, 0.0)], steps)
    c = np.array([steps - j - 0.5 for j in range(steps)]) * dt * dt
    m = 28.0 * steps * dt
    ego = [(1e3, 0.0)] * (steps - 1) + [(m + 2.0, 0.0)]
    kwargs = {"samples": 100000, "seed": 3}
    kept = reference_collision(p, (0.5, 2.0), (0.5, 0.5), GRID, CONSTRAINTS, 28.0, 0.0, ego,
                               0.5, 50.0, step_correlation=0.0, **kwargs)
    fresh = reference_collision(p, (0.5, 2.0), (0.5, 0.5), GRID, CONSTRAINTS, 28.0, 0.0, ego,
                                0.5, 50.0, **kwargs)
    want = sum(0.5 * (stats.norm.cdf(2.5 / (b * s * math.sqrt(c @ c)))
                      - stats.norm.cdf(1.5 / (b * s * math.sqrt(c @ c)))) for b in (0.5, 2.0))
    # independent betas: a mixture over the 2^5 beta sequences, sd s sqrt(sum c_j^2 b_j^2)
    sds = [s * math.sqrt(sum((cj * bj) ** 2 for cj, bj in zip(c, seq, strict=True)))
           for seq in itertools.product((0.5, 2.0), repeat=steps)]
    want_fresh = float(np.mean([stats.norm.cdf(2.5 / sd) - stats.norm.cdf(1.5 / sd)
                                for sd in sds]))
    assert want > 2.0 * want_fresh  # the model difference the option exists to study
    for result, expected in ((kept, want), (fresh, want_fresh)):
        se = math.sqrt(expected * (1 - expected) / 100000)
        assert result.step_probabilities[-1] == pytest.approx(expected, abs=4 * se)
    # the same variance either way (E beta^2), only the shape differs
    np.testing.assert_allclose(kept.std_xy[-1, 0], fresh.std_xy[-1, 0], rtol=0.03)


def test_step_correlation_must_lie_inside_minus_one_one() -> None:
    p = params_of([(1.0, 0.0, 0.0, 0.3, 0.1, 0.0)], GRID.steps)
    with pytest.raises(ValueError, match="step_correlation"):
        reference_collision(p, *ONE, GRID, CONSTRAINTS, 28.0, 0.0, [(1e3, 0.0)] * GRID.steps,
                            2.5, 1.0, step_correlation=1.0)
