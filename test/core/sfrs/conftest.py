"""Shared fixtures of the SFRS tests: the paper grid and a coarse grid for dense references."""

from __future__ import annotations

import pytest
import torch

from reach_risk_ros.core.sfrs.config import Axis, GridConfig, SfrsConfig
from reach_risk_ros.core.sfrs.grid import SfrsGrid
from reach_risk_ros.core.types import AccelPrediction, Maneuver, ManeuverAccel

torch.set_num_threads(1)

COARSE = GridConfig(
    x_m=Axis(-4.0, 40.0, 2.0),
    y_m=Axis(-3.0, 3.0, 1.0),
    vx_mps=Axis(20.0, 30.0, 0.4),
    vy_mps=Axis(-1.1, 1.1, 0.2),
    dt_s=0.4,
    steps=3,
)


@pytest.fixture(scope="session")
def paper_grid() -> SfrsGrid:
    """The default grid (docs/design.md) (513162 states, 63 inputs)."""
    return SfrsGrid()


@pytest.fixture(scope="session")
def coarse_grid() -> SfrsGrid:
    """A small grid (50232 states) on which the dense reference is fast."""
    return SfrsGrid(COARSE)


@pytest.fixture(scope="session")
def coarse_settings() -> SfrsConfig:
    """Settings with the coarse grid."""
    return SfrsConfig(grid=COARSE)


def make_prediction(
    object_id: int = 1,
    steps: int = 5,
    modes: tuple[tuple[Maneuver, float, float, float, float, float, float], ...] = (
        (Maneuver.KEEP, 0.7, -0.3, 0.0, 0.8, 0.4, 0.2),
        (Maneuver.LEFT, 0.2, 0.0, 0.6, 0.9, 0.5, -0.3),
        (Maneuver.RIGHT, 0.1, 0.2, -0.6, 0.9, 0.5, 0.1),
    ),
    dt_s: float = 0.4,
) -> AccelPrediction:
    """A synthetic Gaussian prediction, constant over the steps.

    ``modes``: (maneuver, probability, mu_ax, mu_ay, sigma_ax, sigma_ay, rho) per mode.
    """
    return AccelPrediction(
        object_id,
        dt_s,
        tuple(
            ManeuverAccel(m, (p,) * steps, (max_,) * steps, (may,) * steps, (sx,) * steps,
                          (sy,) * steps, (r,) * steps)
            for m, p, max_, may, sx, sy, r in modes
        ),
    )
