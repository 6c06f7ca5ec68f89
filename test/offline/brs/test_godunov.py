"""Godunov's flux along one axis (solver.godunov_along_axis) against exact solutions and
against brute-force extrema of the relative model's Hamiltonian (dynamics.flux_kinks)."""

from __future__ import annotations

import math

import numpy as np
import torch

from reach_risk_ros.commands.brs import DEFAULT_CONFIG
from reach_risk_ros.core.brs.grid import Grid
from reach_risk_ros.offline.brs.config import load_config
from reach_risk_ros.offline.brs.dynamics import RelativeProblem
from reach_risk_ros.offline.brs.solver import SolverConfig, godunov_along_axis, solve
from reach_risk_ros.offline.brs.validation import IntegratorPursuit, disk_target

torch.set_num_threads(1)
F64 = SolverConfig(dtype="float64", cfl=0.5, integrator="rk3")


def test_flux_of_a_pursuit_kink_is_exact() -> None:
    # H = -c |p|: at a V-shaped minimum (D- < 0 < D+) Godunov's flux is 0, at a peak -c max|D|
    c = 0.3
    minus = torch.tensor([-1.0, 1.0, 0.5, -2.0], dtype=torch.float64)
    plus = torch.tensor([1.0, -1.0, 2.0, -0.5], dtype=torch.float64)
    flux = godunov_along_axis(lambda p: -c * p[0].abs(), [torch.zeros(4, dtype=torch.float64)],
                              [0.5 * (minus + plus)], axis=0, d_minus=minus, d_plus=plus)
    assert flux.tolist() == [0.0, -0.3, -0.15, -0.15]


def test_godunov_axis_beats_lax_friedrichs_on_the_pursuit_problem() -> None:
    radius, horizon = 1.0, 1.0
    errors: dict[str, list[float]] = {"lf": [], "godunov": []}
    for n in (21, 41):
        grid = Grid((-4.0, -4.0), (4.0, 4.0), (n, n))
        problem = IntegratorPursuit(grid, a_ego=0.5, a_sur=1.5)
        target = disk_target(grid, (0.0, 0.0), radius)
        exact = problem.exact(radius, horizon)
        x, y = np.meshgrid(grid.axis(0), grid.axis(1), indexing="ij")
        band = np.abs(np.hypot(x, y) - 2.0) < 0.6
        for name, axis in (("lf", None), ("godunov", 0)):
            settings = SolverConfig(dtype="float64", cfl=0.5, integrator="rk3",
                                      godunov_axis=axis)
            values = solve(problem, target, horizon, settings, progress=False).values
            errors[name].append(float(np.abs(values - exact)[band].max()))
    assert errors["godunov"][1] < errors["godunov"][0], errors
    assert errors["godunov"][1] < errors["lf"][1], errors


def test_psi_flux_kinks_give_the_extrema_of_the_relative_hamiltonian() -> None:
    base = load_config(DEFAULT_CONFIG)
    grid = Grid.from_steps((-10.0, -4.0, -math.pi / 4, 20.0, 20.0),
                           (40.0, 4.0, math.pi / 4, 40.0, 40.0),
                           (10.0, 2.0, math.pi / 8, 5.0, 5.0))
    problem = RelativeProblem(base.bounds, grid, "saturate")
    c = problem.coefficients(torch.float64, torch.device("cpu"))
    rng = np.random.default_rng(5)
    shape = grid.shape
    p = [torch.as_tensor(rng.normal(0, s, shape)) for s in (1.0, 1.0, 20.0, 1.0, 1.0)]
    minus = p[2] - torch.as_tensor(rng.uniform(0, 30, shape))
    plus = p[2] + torch.as_tensor(rng.uniform(-30, 30, shape))

    def ham(q: list[torch.Tensor]) -> torch.Tensor:
        return problem.hamiltonian(c, q)

    flux = godunov_along_axis(ham, problem.flux_kinks(c, p, 2), p, axis=2, d_minus=minus,
                              d_plus=plus)
    lo, hi = torch.minimum(minus, plus), torch.maximum(minus, plus)
    dense = torch.stack([ham([p[0], p[1], lo + f * (hi - lo), p[3], p[4]])
                         for f in np.linspace(0, 1, 2001)])
    brute = torch.where(minus <= plus, dense.max(0).values, dense.min(0).values)
    # the candidates are exact extrema up to the dense sampling (and the narrow hypot band)
    scale = 1e-3 * (1.0 + brute.abs())
    assert float(((flux - brute).abs() / scale).max()) < 1.0
