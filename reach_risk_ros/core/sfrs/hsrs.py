"""HSRS: the heuristic Markov-chain SFRS baseline (Althoff et al. 2009), also the fallback.

No predictor. The input distribution evolves by a Markov chain with transition matrix Gamma
[nu, nu] (column u -> row u'), built from documented heuristics (config/sfrs.yaml, ``hsrs``):

* the driver keeps the current input with probability ``keep_probability``;
* otherwise the new input u' is drawn with weight
  exp(-|u'|^2 / (2 s_mag^2)) * exp(-|u' - u|^2 / (2 s_change^2)), |.| in the scaled units
  (ax / ax_scale, ay / ay_scale): small accelerations and small changes are preferred;
* speed-dependent limits (engine power ax * vx <= P/m, heading bound, velocity axes) come from
  the per-state admissibility of the grid, applied with the renormalisation of eq. (u).

The initial input is the cell of the vehicle's measured acceleration; the input of step k is
pi_k = Gamma^(k+1) pi_0. Simplification, stated plainly: Gamma acts on the input distribution
shared by all states of a step, not on a joint (state, input) chain as in Althoff et al., so a
state's own input history is not tracked (the joint chain would multiply the work by 63).
"""

from __future__ import annotations

import torch

from reach_risk_ros.core.sfrs.config import HsrsConfig
from reach_risk_ros.core.sfrs.grid import SfrsGrid


def gamma_matrix(grid: SfrsGrid, config: HsrsConfig) -> torch.Tensor:
    """Column-stochastic input transition matrix Gamma[u', u], [nu, nu] float64."""
    ax = grid.input_ax_t / config.ax_scale_mps2
    ay = grid.input_ay_t / config.ay_scale_mps2
    magnitude = torch.exp(-(ax**2 + ay**2) / (2.0 * config.magnitude_scale**2))  # [nu]
    change = torch.exp(
        -((ax[:, None] - ax[None, :]) ** 2 + (ay[:, None] - ay[None, :]) ** 2)
        / (2.0 * config.change_scale**2)
    )  # [u', u]
    weights = magnitude[:, None] * change
    weights.fill_diagonal_(0.0)
    weights = weights / weights.sum(dim=0, keepdim=True)
    eye = torch.eye(grid.nu, dtype=torch.float64, device=grid.device)
    return config.keep_probability * eye + (1.0 - config.keep_probability) * weights


def input_cell(grid: SfrsGrid, ax_mps2: float, ay_mps2: float) -> int:
    """Index u of the input cell containing (ax, ay) (cells [lo, hi), outermost unbounded)."""
    iax = int(torch.searchsorted(grid.edges_ax[1:-1], torch.tensor(ax_mps2, dtype=torch.float64,
                                                                     device=grid.device),
                                 right=True))
    iay = int(torch.searchsorted(grid.edges_ay[1:-1], torch.tensor(ay_mps2, dtype=torch.float64,
                                                                     device=grid.device),
                                 right=True))
    return iax * grid.nay + iay


def hsrs_input_probabilities(
    grid: SfrsGrid, gamma: torch.Tensor, ax_mps2: float, ay_mps2: float, steps: int
) -> torch.Tensor:
    """pi_k = Gamma^(k+1) pi_0 for k = 0..steps-1, [steps, nu]; pi_0 = the measured input."""
    pi = torch.zeros(grid.nu, dtype=torch.float64, device=grid.device)
    pi[input_cell(grid, ax_mps2, ay_mps2)] = 1.0
    out = []
    for _ in range(steps):
        pi = gamma @ pi
        out.append(pi)
    return torch.stack(out)
