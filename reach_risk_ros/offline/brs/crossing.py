"""A second exactly solvable case, with lateral motion: the constant-heading crossing (issue 16).

The relative model of paper section 4.2 with the lateral inputs switched off (a_lat_max = 0, so
beta = 0 and omega_sur = 0): psi_rel stays at its initial value and the surrounding drifts
across the ego's lane at v_sur sin(psi_rel), the rate it controls with its acceleration:

    x_rel(t) = x0 + cos(psi) S_sur(t) - S_ego(t),   y_rel(t) = y0 + sin(psi) S_sur(t),

S the distance driven (S' = v, v' = a in [a_min, a_max], v saturated at the solve's speed faces).
Both players control only their speed, and the position of the surrounding along its line is
any s in [S_brake(t), S_accel(t)] at time t (continuity of S in the control). The target l is
the signed distance to the box of ``dynamics.box_overlap_distance``: convex in (x, y).

Bounds on the game value V = max_ego min_sur min_{t <= T} l (either information pattern):

* lower: fix the ego to full braking (its displacement is then pointwise the smallest, S_b);
  the surrounding's best reply is open-loop, so
  V >= V_lo = min_t min_{s in [S_sur,b(t), S_sur,a(t)]} l(x0 - S_ego,b(t) + s cos psi,
  y0 + s sin psi),
  the inner min of a convex function on a segment (exact, from its candidate points);
* upper: fix the surrounding to an open-loop control reaching the minimiser (t*, s*); whatever
  the ego does, V <= l at t*, and the ego's displacement then lies in [S_ego,b(t*), S_ego,a(t*)],
  so by convexity in x  V <= V_hi = max(l(x_b*, y*), l(x_a*, y*)). The surrounding's path is
  the convex combination of its braking and accelerating profiles through s* (admissible). If
  x_b* and x_a* lie on both sides of 0, an ego path that ends on the other side of the
  surrounding than it started crossed x_rel = 0 at some t' <= t*, where l <= max(l(0, y0),
  l(0, y*)) (l convex in y, y monotone along the path); the others end between x_b* (x_a*) and
  0; so V_hi = min of the above and max(l(x_b*, y*), l(0, y0), l(0, y*)) there.

Where V_hi - V_lo <= ``tight_m`` the value is known to that accuracy: this happens whenever
braking is the ego's best answer at the decisive moment (the surrounding ahead at contact), the
bulk of the nodes. ``crossing_value`` returns V_hi and a mask of the tight nodes. The time
minimum is taken on a 0.01 s grid and refined around its argmin to 2.5e-4 s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.offline.brs.dynamics import box_overlap_distance

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SpeedLimits:
    """Acceleration bounds [m/s^2] and the speed faces [m/s] of one player."""

    a_min: float
    a_max: float
    v_floor: float
    v_ceiling: float


def distance_driven(v0: FloatArray, t: FloatArray, accel: float, face: float) -> FloatArray:
    """S(t) [m] from speed ``v0`` [m/s] under constant ``accel`` [m/s^2] saturated at ``face``
    (a floor for accel < 0, a ceiling for accel > 0); broadcasting."""
    v0 = np.asarray(v0, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    if accel == 0.0:
        return np.asarray(v0 * t)
    t_face = np.maximum((face - v0) / accel, 0.0)
    ts = np.minimum(t, t_face)
    return np.asarray(v0 * ts + 0.5 * accel * ts**2 + (v0 + accel * ts) * (t - ts))


def _segment_min(
    x_start: FloatArray, y_start: FloatArray, s_lo: FloatArray, s_hi: FloatArray, *,
    cos_psi: FloatArray, sin_psi: FloatArray, psi: FloatArray, length_m: float, width_m: float,
) -> tuple[FloatArray, FloatArray]:
    """min over s in [s_lo, s_hi] of l(x_start + s cos, y_start + s sin): (min, s*).

    l is convex along the segment, smooth outside the box with its stationary points at the
    projections of the four box corners, and piecewise linear inside with kinks on x = 0,
    y = 0 and the four diagonals |x| - HX = |y| - HY. Its minimum over the segment is therefore
    at one of: the two ends, those kinks, those projections (all clipped to the segment).
    """
    c = np.abs(np.cos(psi))
    si = np.abs(np.sin(psi))
    half_x = length_m / 2 + length_m / 2 * c + width_m / 2 * si
    half_y = width_m / 2 + length_m / 2 * si + width_m / 2 * c
    with np.errstate(divide="ignore", invalid="ignore"):
        candidates = [s_lo, s_hi, -x_start / cos_psi, -y_start / sin_psi]
        for sx in (-1.0, 1.0):
            for sy in (-1.0, 1.0):
                candidates.append(
                    (half_x - half_y - sx * x_start + sy * y_start) / (sx * cos_psi - sy * sin_psi)
                )
                candidates.append(
                    (sx * half_x - x_start) * cos_psi + (sy * half_y - y_start) * sin_psi
                )
    s_all = np.stack([np.asarray(np.broadcast_to(k, np.shape(s_lo)), dtype=np.float64)
                      for k in candidates])
    s_all = np.where(np.isfinite(s_all), s_all, s_lo)
    s_all = np.clip(s_all, s_lo, s_hi)
    values = box_overlap_distance(x_start + s_all * cos_psi, y_start + s_all * sin_psi, psi,
                                  length_m, width_m)
    k = np.argmin(values, axis=0)[None]
    return np.take_along_axis(values, k, 0)[0], np.take_along_axis(s_all, k, 0)[0]


def crossing_bounds(
    x0: FloatArray, y0: FloatArray, psi: FloatArray, v_ego: FloatArray, v_sur: FloatArray, *,
    horizon_s: float, ego: SpeedLimits, sur: SpeedLimits, length_m: float = 4.0,
    width_m: float = 2.0, coarse_dt_s: float = 0.01, fine_dt_s: float = 2.5e-4,
) -> tuple[FloatArray, FloatArray]:
    """(V_lo, V_hi) [m] of the module doc at the given states (1D arrays of equal length)."""
    x0, y0, psi, ve, vs = (np.asarray(a, dtype=np.float64) for a in (x0, y0, psi, v_ego, v_sur))
    cos_psi, sin_psi = np.cos(psi), np.sin(psi)

    def at(t: FloatArray) -> tuple[FloatArray, FloatArray]:
        se_b = distance_driven(ve, t, ego.a_min, ego.v_floor)
        lo = distance_driven(vs, t, sur.a_min, sur.v_floor)
        hi = distance_driven(vs, t, sur.a_max, sur.v_ceiling)
        return _segment_min(x0 - se_b, y0, lo, hi, cos_psi=cos_psi, sin_psi=sin_psi, psi=psi,
                            length_m=length_m, width_m=width_m)

    times = np.arange(0.0, horizon_s + 0.5 * coarse_dt_s, coarse_dt_s)
    coarse = np.stack([at(np.full_like(x0, t))[0] for t in times])
    k = np.argmin(coarse, axis=0)
    t_lo = np.maximum(times[k] - coarse_dt_s, 0.0)
    best = coarse[k, np.arange(x0.size)]
    best_t = times[k]
    best_s = at(best_t)[1]
    for f in np.arange(0.0, 2.0 * coarse_dt_s + 0.5 * fine_dt_s, fine_dt_s):
        t = np.minimum(t_lo + f, horizon_s)
        value, s = at(t)
        better = value < best
        best = np.where(better, value, best)
        best_t = np.where(better, t, best_t)
        best_s = np.where(better, s, best_s)
    # upper bound at (t*, s*): the ego's displacement at t* lies between braking and accelerating
    x_b = x0 - distance_driven(ve, best_t, ego.a_min, ego.v_floor) + best_s * cos_psi
    x_a = x0 - distance_driven(ve, best_t, ego.a_max, ego.v_ceiling) + best_s * cos_psi
    y_star = y0 + best_s * sin_psi
    l_b = box_overlap_distance(x_b, y_star, psi, length_m, width_m)
    l_a = box_overlap_distance(x_a, y_star, psi, length_m, width_m)
    upper = np.maximum(l_b, l_a)
    # an ego that ends on the other side of the surrounding (x_rel changes sign) passed
    # x_rel = 0 at some t' <= t*, where y_rel lies between y0 and y* (module doc)
    passing = np.maximum(box_overlap_distance(0.0 * x0, y0, psi, length_m, width_m),
                         box_overlap_distance(0.0 * x0, y_star, psi, length_m, width_m))
    ahead = (x0 >= 0.0) & (x_b >= 0.0) & (x_a < 0.0)
    behind = (x0 < 0.0) & (x_a <= 0.0) & (x_b > 0.0)
    upper = np.where(ahead, np.minimum(upper, np.maximum(l_b, passing)), upper)
    upper = np.where(behind, np.minimum(upper, np.maximum(l_a, passing)), upper)
    return best, upper
