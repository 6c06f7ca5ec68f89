"""Tracking noise on highD-format recordings (simulator and converter option).

highD's authors give a typical positioning error below 10 cm (Krajewski et al., "The highD
Dataset", ITSC 2018); the default sigma 0.05 m puts 95 % of the errors below that. The noise
is i.i.d. N(0, sigma^2) on the bounding-box positions ``x`` and ``y`` of every row (the
velocities and accelerations are left as they are: in a simulated recording they are the
truth; laneId, neighbours and headways stay as derived from the true positions).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from reach_risk_ros.offline.highd.reader import Recording

HIGHD_POSITION_SIGMA_M = 0.05  # [m]


def add_position_noise(recording: Recording, sigma_m: float,
                       rng: np.random.Generator) -> Recording:
    """A copy of ``recording`` with N(0, ``sigma_m``^2) [m] added to ``x``, then ``y`` (drawn
    from ``rng`` in that order, one value per row)."""
    if not (np.isfinite(sigma_m) and sigma_m >= 0.0):
        raise ValueError(f"position noise sigma must be finite and >= 0 (got {sigma_m})")
    noisy = dict(recording.tracks)
    for column in ("x", "y"):
        noisy[column] = noisy[column] + rng.normal(0.0, sigma_m, noisy[column].shape)
    return dataclasses.replace(recording, tracks=noisy)
