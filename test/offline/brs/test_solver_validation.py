"""The solver against problems with known solutions (reach_risk_ros.offline.brs.validation)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from reach_risk_ros.core.brs.grid import Grid
from reach_risk_ros.offline.brs.solver import SolverConfig, eno2_derivatives, solve
from reach_risk_ros.offline.brs.validation import (
    IntegratorPursuit,
    RigidRotation,
    disk_target,
    rotation_reference,
)

torch.set_num_threads(1)
F64 = SolverConfig(dtype="float64", cfl=0.5, integrator="rk3")


def test_eno2_is_second_order_on_a_smooth_function() -> None:
    errors = []
    for n in (41, 81, 161):
        grid = Grid((0.0,), (1.0,), (n,))
        x = torch.as_tensor(grid.axis(0), dtype=torch.float64)
        d_minus, d_plus = eno2_derivatives(torch.sin(3 * x), 0, grid.step(0))
        exact = 3 * torch.cos(3 * x)
        inner = slice(2, n - 2)  # the faces use linear extrapolation (first order)
        errors.append(
            max(
                float((d_minus - exact)[inner].abs().max()),
                float((d_plus - exact)[inner].abs().max()),
            )
        )
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    assert min(orders) > 1.8, (errors, orders)


def test_integrator_pursuit_error_shrinks_under_refinement() -> None:
    radius, horizon = 1.0, 1.0
    errors = []
    for n in (21, 41, 81):
        grid = Grid((-4.0, -4.0), (4.0, 4.0), (n, n))
        problem = IntegratorPursuit(grid, a_ego=0.5, a_sur=1.5)
        target = disk_target(grid, (0.0, 0.0), radius)
        result = solve(problem, target, horizon, F64, progress=False)
        exact = problem.exact(radius, horizon)
        x, y = np.meshgrid(grid.axis(0), grid.axis(1), indexing="ij")
        band = np.abs(np.hypot(x, y) - 2.0) < 0.6  # around the tube's boundary |z| = 2
        errors.append(float(np.abs(result.values - exact)[band].max()))
    assert errors[0] > errors[1] > errors[2], errors
    assert errors[2] < 0.05, errors
    # the BRT {V <= 0} is the disk of radius r + (a_sur - a_ego) T = 2
    area_cell = (8.0 / 80) ** 2
    area = float((result.values <= 0).sum()) * area_cell
    assert area == pytest.approx(math.pi * 4.0, rel=0.03)


def test_rigid_rotation_tube_matches_swept_disk() -> None:
    grid = Grid((-3.0, -3.0), (3.0, 3.0), (81, 81))
    centre, radius, omega, horizon = (1.5, 0.0), 0.6, 1.0, 1.5
    problem = RigidRotation(grid, omega)
    result = solve(problem, disk_target(grid, centre, radius), horizon, F64, progress=False)
    reference = rotation_reference(grid, omega, centre, radius, horizon)
    near = np.abs(reference) < 0.5
    error = np.abs(result.values - reference)[near]
    assert float(error.max()) < 0.1, float(error.max())
    # sign agreement of the tube membership away from its boundary
    clear = np.abs(reference) > 0.1
    assert np.array_equal((result.values <= 0)[clear], (reference <= 0)[clear])


def test_float32_and_rk2_agree_with_float64_rk3() -> None:
    grid = Grid((-4.0, -4.0), (4.0, 4.0), (41, 41))
    problem = IntegratorPursuit(grid, a_ego=0.5, a_sur=1.5)
    target = disk_target(grid, (0.0, 0.0), 1.0)
    fast = solve(problem, target, 1.0, SolverConfig(), progress=False)
    ref = solve(problem, target, 1.0, F64, progress=False)
    assert fast.values.dtype == np.float32
    x, y = np.meshgrid(grid.axis(0), grid.axis(1), indexing="ij")
    band = np.abs(np.hypot(x, y) - 2.0) < 0.6  # the kink at the origin differs by scheme
    assert float(np.abs(fast.values - ref.values)[band].max()) < 0.03
