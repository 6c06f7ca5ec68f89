"""Input bounds of the 5D relative model, derived from the paper's Appendix ranges.

The Appendix gives the ranges of the point-mass model used by the SFRS: longitudinal
acceleration ax in (-5, 3) m/s^2, lateral acceleration ay in (-1.5, 1.5) m/s^2, longitudinal
speed vx in (20, 40) m/s and lateral speed vy in (-1.5, 1.5) m/s. The equivalent-transformation
equations printed there are garbled; this module keeps the physics straight (docs/design.md):

* Ego bicycle model (Appendix eq. beta): yaw rate psi_dot = v / l_r * sin(beta). The lateral
  (centripetal) acceleration of a vehicle moving at speed v with yaw rate psi_dot is
  a_lat = v * psi_dot (Appendix eq. add_influence, a_y = psi_dot * x_dot), hence
  a_lat = v^2 / l_r * sin(beta). Requiring |a_lat| <= ay_max at the ego's current speed gives the
  speed-dependent slip-angle bound

      beta_max(v) = asin(min(1, ay_max * l_r / v^2))        [rad]

  (0.00652 rad at 20 m/s, 0.00163 rad at 40 m/s). A constant bound taken at the lowest speed
  (or beta = atan(vy_max / vx_min) = 0.075 rad, which is what the garbled Appendix suggests) would
  allow a_lat = 3.4 m/s^2 at 30 m/s, resp. a yaw rate of 1.3 rad/s: far beyond the lateral range
  the SFRS uses, an unrealistically agile ego and a nearly empty BRS.
* Ego acceleration a_ego = v_dot is the tangential acceleration; with |beta| <= 0.0066 rad it is
  the longitudinal acceleration ax to within 2e-5 relative, so a_ego in [ax_min, ax_max].
* Surrounding unicycle: a_sur in [ax_min, ax_max] ("the same as a_ego", Appendix), and the
  angular velocity from a_lat = v * omega: omega_max(v) = ay_max / v [rad/s]
  (0.075 rad/s at 20 m/s, 0.0375 rad/s at 40 m/s).
* The lateral speed range vy in (-1.5, 1.5) m/s does not bound an input of the relative model:
  the ego's heading is the frame's axis and psi_rel is a state with its own grid range.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from reach_risk_ros.core.brs.errors import BrsConfigError


@dataclass(frozen=True)
class AppendixRanges:
    """The Appendix's point-mass ranges [m/s^2, m/s]."""

    ax_min: float = -5.0
    ax_max: float = 3.0
    ay_max: float = 1.5
    vx_min: float = 20.0
    vx_max: float = 40.0
    vy_max: float = 1.5


@dataclass(frozen=True)
class InputBounds:
    """Control (ego) and disturbance (surrounding) bounds of the relative model.

    ``l_r`` [m] rear axle distance of the bicycle model; ``a_lat_max`` [m/s^2] bounds both
    vehicles' lateral acceleration; accelerations [m/s^2]. Speed-dependent bounds are methods.
    """

    l_r: float
    a_lat_max: float
    a_ego_min: float
    a_ego_max: float
    a_sur_min: float
    a_sur_max: float

    def beta_max(self, v_ego: float) -> float:
        """Slip-angle bound [rad] at ego speed ``v_ego`` [m/s]: asin(a_lat_max l_r / v^2)."""
        return math.asin(min(1.0, self.a_lat_max * self.l_r / (v_ego * v_ego)))

    def omega_max(self, v_sur: float) -> float:
        """Surrounding yaw-rate bound [rad/s] at speed ``v_sur`` [m/s]: a_lat_max / v."""
        return self.a_lat_max / v_sur

    def as_dict(self) -> dict[str, float]:
        """Plain dict for the table metadata."""
        return asdict(self)


def derive_input_bounds(ranges: AppendixRanges, l_r: float) -> InputBounds:
    """Bounds of (beta, a_ego) and (omega_sur, a_sur) from the Appendix ranges (module doc)."""
    if not (ranges.ax_min < 0.0 < ranges.ax_max):
        raise BrsConfigError(f"need ax_min < 0 < ax_max, got {ranges.ax_min}, {ranges.ax_max}")
    if ranges.ay_max <= 0.0 or l_r <= 0.0:
        raise BrsConfigError(f"need ay_max > 0 and l_r > 0, got {ranges.ay_max}, {l_r}")
    if not (0.0 < ranges.vx_min < ranges.vx_max):
        raise BrsConfigError(f"need 0 < vx_min < vx_max, got {ranges.vx_min}, {ranges.vx_max}")
    return InputBounds(
        l_r=l_r,
        a_lat_max=ranges.ay_max,
        a_ego_min=ranges.ax_min,
        a_ego_max=ranges.ax_max,
        a_sur_min=ranges.ax_min,
        a_sur_max=ranges.ax_max,
    )
