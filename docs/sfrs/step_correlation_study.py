"""How much P_col depends on the SFRS's independent steps: the continuous Monte Carlo reference
(``offline/sfrs/reference.py``) with independent steps (the model the grid propagates) against
``step_correlation`` r = 0.5 / 0.8 (each sample keeps its beta and maneuver quantile, its
acceleration errors follow an AR(1); the predictor's errors correlate at 0.5-0.95 between
neighbouring steps on held-out traffic). Synthetic near miss: a car beside the ego on a
parallel path at the same speed, lateral gap between the two boxes ``gap`` m, zero-mean
acceleration with sigma_ax = sigma_ay = ``sigma``, the shipped grid, constraints and
psrs-5beta betas under a uniform belief. Run:
``.venv/bin/python docs/sfrs/step_correlation_study.py`` (about 10 s; docs/sfrs/step_correlation.md
has the output).
"""

from __future__ import annotations

import numpy as np

from reach_risk_ros.core.sfrs.config import load_sfrs_config
from reach_risk_ros.offline.sfrs.reference import reference_collision

HALF_X, HALF_Y = 4.5, 2.0  # (L_ego + L_sur) / 2, (W_ego + W_sur) / 2 [m], 4.5 m x 2 m cars
SPEED = 30.0  # [m/s], both cars


def main() -> None:
    cfg = load_sfrs_config()
    grid, constraints = cfg.grid, cfg.constraints
    steps, dt = grid.steps, grid.dt_s
    betas = cfg.betas_for("psrs-5beta")
    belief = [1.0 / len(betas)] * len(betas)
    print("| sigma [m/s^2] | gap [m] | P_col, independent steps | r = 0.5 | r = 0.8 |")
    print("|---|---|---|---|---|")
    for sigma in (0.3, 0.6):
        params = np.zeros((6, 1, steps))
        params[0], params[3], params[4] = 1.0, sigma, sigma
        for gap in (0.25, 0.5, 1.0):
            ego = [(SPEED * k * dt, HALF_Y + gap) for k in range(1, steps + 1)]
            cells = [reference_collision(params, betas, belief, grid, constraints, SPEED, 0.0,
                                         ego, HALF_X, HALF_Y, samples=40000, seed=1,
                                         step_correlation=r).collision_probability
                     for r in (None, 0.5, 0.8)]
            print(f"| {sigma} | {gap} | " + " | ".join(f"{p:.3f}" for p in cells) + " |")


if __name__ == "__main__":
    main()
