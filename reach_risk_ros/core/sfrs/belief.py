"""Confidence belief over beta per vehicle (eqs. PDF-beta, u-betas-assist, beta_update).

b^{k+1}(beta) is proportional to P(u^{(s:k)} | x^{(s:k)}; Theta, beta) b^k(beta), with
P = prod over the last k' steps of ptilde^{u_i}(beta): the probability, under the prediction
with sigmas scaled by beta (mixed over maneuvers), of the input cell that contains the observed
acceleration of that step. "The predictions that were made for those steps" (docs/design.md): the
prediction issued k' steps ago, its steps 0..k'-1, against the accelerations observed over those
k' steps, a_j = (v(t_p + (j+1) dt) - v(t_p + j dt)) / dt from the tracked velocities.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import torch

from reach_risk_ros.core.sfrs.config import BeliefConfig
from reach_risk_ros.core.sfrs.grid import SfrsGrid
from reach_risk_ros.core.sfrs.hsrs import input_cell
from reach_risk_ros.core.sfrs.inputs import maneuver_mixture_per_beta

_NS = 1_000_000_000
_SLACK_NS = 1_000_000  # 1 ms of time-stamp jitter


def observation_likelihood(
    grid: SfrsGrid,
    params: torch.Tensor,
    observed: Sequence[tuple[float, float]],
    betas: Sequence[float],
) -> torch.Tensor:
    """prod_j ptilde^{u_j}(j, beta) for each beta, [nbeta] (eq. beta_update).

    ``params``: [6, modes, steps] (``inputs.prediction_tensor``); ``observed``: (ax, ay) of
    prediction steps 0..len-1 [m/s^2].
    """
    n = len(observed)
    ptilde = maneuver_mixture_per_beta(grid, params[:, :, :n].contiguous(), betas)
    likelihood = torch.ones(len(betas), dtype=torch.float64, device=params.device)
    for j, (ax, ay) in enumerate(observed):
        likelihood = likelihood * ptilde[j, :, input_cell(grid, ax, ay)]
    return likelihood


def bayes_update(belief: torch.Tensor, likelihood: torch.Tensor, floor: float) -> torch.Tensor:
    """Posterior proportional to likelihood * belief, each entry kept >= floor, renormalised.

    When every likelihood is 0 (the observation is impossible under every beta) the belief is
    returned unchanged.
    """
    posterior = likelihood * belief
    total = posterior.sum()
    if not bool(total > 0):
        return belief
    posterior = (posterior / total).clamp(min=floor)
    return posterior / posterior.sum()


class BeliefTracker:
    """Belief of one vehicle; feed it every track sample and every prediction of the vehicle."""

    def __init__(self, grid: SfrsGrid, betas: Sequence[float], config: BeliefConfig) -> None:
        self.grid = grid
        self.betas = tuple(betas)
        self.config = config
        self.belief = torch.full(
            (len(self.betas),), 1.0 / len(self.betas), dtype=torch.float64, device=grid.device
        )
        self.updates = 0
        self._dt_ns = round(grid.dt_s * _NS)
        self._tol_ns = round(config.time_tolerance_s * _NS)
        self._velocities: deque[tuple[int, float, float]] = deque()
        self._predictions: deque[tuple[int, torch.Tensor]] = deque()
        self._last_update_ns: int | None = None

    def add_prediction(self, stamp_ns: int, params: torch.Tensor) -> None:
        """Store a prediction ([6, modes, steps]) issued at ``stamp_ns``."""
        self._predictions.append((stamp_ns, params))

    def _nearest_velocity(self, stamp_ns: int) -> tuple[float, float] | None:
        best = min(self._velocities, key=lambda s: abs(s[0] - stamp_ns), default=None)
        if best is None or abs(best[0] - stamp_ns) > self._tol_ns:
            return None
        return best[1], best[2]

    def observe(self, stamp_ns: int, vx_mps: float, vy_mps: float) -> bool:
        """Add a velocity sample; update the belief when a step has passed. True if updated."""
        self._velocities.append((stamp_ns, vx_mps, vy_mps))
        window = self.config.window_steps
        horizon_ns = (window + 1) * self._dt_ns + 2 * self._tol_ns
        while self._velocities and self._velocities[0][0] < stamp_ns - horizon_ns:
            self._velocities.popleft()
        while self._predictions and self._predictions[0][0] < stamp_ns - horizon_ns:
            self._predictions.popleft()
        if (
            self._last_update_ns is not None
            and stamp_ns - self._last_update_ns < self._dt_ns - _SLACK_NS
        ):
            return False
        issued = stamp_ns - window * self._dt_ns
        # a prediction whose k' steps have all been observed by now (no future samples)
        candidates = [
            p for p in self._predictions
            if abs(p[0] - issued) <= self._tol_ns and p[0] <= issued + _SLACK_NS
        ]
        if not candidates:
            return False
        t_p, params = min(candidates, key=lambda p: abs(p[0] - issued))
        samples = [self._nearest_velocity(t_p + j * self._dt_ns) for j in range(window + 1)]
        if any(s is None for s in samples) or params.shape[2] < window:
            return False
        vel = [s for s in samples if s is not None]
        dt = self.grid.dt_s
        observed = [
            ((vel[j + 1][0] - vel[j][0]) / dt, (vel[j + 1][1] - vel[j][1]) / dt)
            for j in range(window)
        ]
        self.update(params, observed)
        self._last_update_ns = stamp_ns
        return True

    def update(self, params: torch.Tensor, observed: Sequence[tuple[float, float]]) -> None:
        """One Bayesian update from observed accelerations of prediction steps 0..len-1."""
        likelihood = observation_likelihood(self.grid, params, observed, self.betas)
        self.belief = bayes_update(self.belief, likelihood, self.config.floor)
        self.updates += 1
