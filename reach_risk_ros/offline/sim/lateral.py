"""Smooth lateral lane-change profile: the quintic (minimum-jerk) polynomial.

y(t) = y0 + D s(tau), s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5, tau = (t - t0) / T in [0, 1].

It starts and ends with zero lateral speed and acceleration (the smooth polynomial family of
Mullakkal-Babu et al. 2020 that the paper cites). Peak lateral speed 1.875 D / T, peak lateral
acceleration 5.774 D / T^2.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def quintic_lane_change(
    t_s: NDArray[np.float64] | float,
    start_s: NDArray[np.float64] | float,
    duration_s: NDArray[np.float64] | float,
    displacement_m: NDArray[np.float64] | float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Lateral offset [m], speed [m/s] and acceleration [m/s^2] at times ``t_s``.

    All arguments broadcast (one lane change per element when arrays are given); a start of
    -inf means "long finished" (offset = displacement).

    Before ``start_s`` everything is 0; after ``start_s + duration_s`` the offset is
    ``displacement_m`` and speed and acceleration are 0.
    """
    t = np.asarray(t_s, dtype=np.float64)
    tau = np.clip((t - start_s) / duration_s, 0.0, 1.0)
    inside = (t > start_s) & (t < start_s + duration_s)
    offset = displacement_m * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    speed = np.where(
        inside, displacement_m / duration_s * (30 * tau**2 - 60 * tau**3 + 30 * tau**4), 0.0
    )
    accel = np.where(
        inside, displacement_m / duration_s**2 * (60 * tau - 180 * tau**2 + 120 * tau**3), 0.0
    )
    return offset, speed, accel
