"""Constant-velocity (CV) and constant-acceleration (CA) kinematic baselines.

Both propagate the current state with eq. (propagate): CV with zero acceleration, CA holding the
current measured acceleration (ax, ay). Their position spread is one standard deviation per
step and axis, the root mean square of their own residuals on the *training* samples
(:func:`fit_position_sigma`), correlation 0. They predict no maneuver: the three modes are the
same Gaussian with weight 1/3 each (so the mixture is that Gaussian) and LC-F1 is undefined.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from reach_risk_ros.core.predict.config import PredictorConfig
from reach_risk_ros.core.predict.errors import PredictError
from reach_risk_ros.core.predict.gaussian import propagate
from reach_risk_ros.core.predict.models import MANEUVERS, PredictorOutput, TensorBatch

KINEMATIC_KINDS = {"cv": "CV", "ca": "CA"}


class KinematicPredictor(nn.Module):
    """CV or CA predictor with a fitted per-step position sigma (K, 2) [m]."""

    sigma_pos: torch.Tensor

    def __init__(self, kind: str, config: PredictorConfig) -> None:
        super().__init__()
        if kind not in KINEMATIC_KINDS:
            known = sorted(KINEMATIC_KINDS)
            raise PredictError(f"unknown kinematic kind {kind!r}; known: {known}")
        self.kind = kind
        self.config = config
        self.register_buffer("sigma_pos", torch.ones(config.horizon_steps, 2))

    def mean_positions(self, batch: TensorBatch) -> torch.Tensor:
        """(B, K, 2) propagated positions [m] relative to the current one."""
        steps = self.config.horizon_steps
        if self.kind == "cv":
            accel = torch.zeros(batch.size, steps, 2, dtype=batch.velocity.dtype)
        elif self.kind == "ca":
            accel = batch.target_acc[:, -1:, :].expand(-1, steps, -1)
        else:
            raise PredictError(f"unknown kinematic kind {self.kind!r}")
        return propagate(accel, batch.velocity, self.config.step_dt_s)

    def forward(self, batch: TensorBatch) -> PredictorOutput:
        """Same-shaped output as the learned models (three identical modes)."""
        b, steps = batch.size, self.config.horizon_steps
        mu = self.mean_positions(batch).unsqueeze(1).expand(-1, MANEUVERS, -1, -1)
        sigma = self.sigma_pos.expand(b, MANEUVERS, -1, -1)
        return PredictorOutput(
            log_maneuver=torch.full((b, MANEUVERS, steps), -math.log(MANEUVERS)),
            mu_pos=mu,
            sigma_pos=sigma,
            rho_pos=torch.zeros(b, MANEUVERS, steps),
        )

    def fit_position_sigma(self, batch: TensorBatch, future: torch.Tensor) -> None:
        """Set sigma_pos to the RMS residual per step and axis on ``future`` (B, K, 2)."""
        with torch.no_grad():
            resid = future - self.mean_positions(batch)
            self.sigma_pos.copy_(torch.sqrt((resid**2).mean(dim=0)).clamp_min(1e-3))
