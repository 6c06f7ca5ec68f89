"""Core value types shared by every part of the pipeline (ROS-free).

All quantities are SI: metres, seconds, m/s, m/s^2, radians. The road frame has x along the
driving direction and y to the left, origin fixed per recording. Time stamps are integer
nanoseconds of the input data (never the wall clock), so replays are deterministic.

Sequences are tuples so that every value is immutable and hashable; numerical code converts
them to arrays where it needs to.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field


class Maneuver(enum.IntEnum):
    """Lane-change maneuver modes (``ManeuverAccel.maneuver``)."""

    KEEP = 0
    LEFT = 1
    RIGHT = 2


class GateStatus(enum.IntEnum):
    """Outcome of a BRS value-table lookup (``BrsGate.status``)."""

    IN_DOMAIN = 0
    OUT_OF_DOMAIN = 1
    INVALID_INPUT = 2


class RiskStatus(enum.IntEnum):
    """How a collision risk was obtained (``CollisionRisk.status``).

    SAFE_BY_BRS: the BRS value function verifies the interaction safe now, up to the table's
    measured error (V > margin_m + the size excess; docs/brs/shipped_table.md); probability 0.
    ESTIMATED: the prediction-based SFRS estimated the probability.
    DEGRADED: no fresh prediction; the heuristic HSRS fallback estimated the probability.
    INVALID_INPUT: the object's (or the ego's) fields were not finite or not physical.
    OUT_OF_GRID: the object's state lies outside the SFRS grid; no estimate was possible.
    """

    SAFE_BY_BRS = 0
    ESTIMATED = 1
    DEGRADED = 2
    INVALID_INPUT = 3
    OUT_OF_GRID = 4


@dataclass(frozen=True)
class Track:
    """One vehicle in the road frame.

    ``x, y``: bounding-box centre [m]; ``vx, vy`` [m/s]; ``ax, ay`` [m/s^2];
    ``length`` along x and ``width`` along y [m]; ``lane_id`` as in highD (-1 unknown).
    """

    id: int
    x: float
    y: float
    vx: float
    vy: float
    ax: float = 0.0
    ay: float = 0.0
    length: float = 4.0
    width: float = 2.0
    lane_id: int = -1

    def is_finite(self) -> bool:
        """True when every kinematic field and the size are finite numbers."""
        values = (self.x, self.y, self.vx, self.vy, self.ax, self.ay, self.length, self.width)
        return all(map(math.isfinite, values))  # map: no generator frame per field (issue 14)

    def is_physical(self) -> bool:
        """True when finite and the box has a positive size."""
        return self.is_finite() and self.length > 0.0 and self.width > 0.0


@dataclass(frozen=True)
class Frame:
    """One perception frame (``ObjectTrackArray``): the ego and the surrounding vehicles."""

    stamp_ns: int
    frame_id: str
    ego: Track
    objects: tuple[Track, ...] = ()


@dataclass(frozen=True)
class RoadGeometry:
    """Lane markings (y [m], ascending) and speed limit [m/s] (-1 for none)."""

    stamp_ns: int
    frame_id: str
    lane_markings: tuple[float, ...]
    speed_limit_mps: float = -1.0


@dataclass(frozen=True)
class PlanPose:
    """One pose of the ego's plan: time [ns] and position [m] in the road frame."""

    stamp_ns: int
    x: float
    y: float


@dataclass(frozen=True)
class EgoPlan:
    """The ego's planned path (``nav_msgs/Path``), poses in time order."""

    stamp_ns: int
    frame_id: str
    poses: tuple[PlanPose, ...]


@dataclass(frozen=True)
class ManeuverAccel:
    """Acceleration distribution of one maneuver, one entry per future step.

    Per step k: maneuver probability ``probability[k]`` (lambda_m^k of eq. u-assist) and the
    bivariate normal of (ax, ay) [m/s^2] with means ``mu_*``, standard deviations ``sigma_*``
    and correlation ``rho`` (eq. PDF).
    """

    maneuver: Maneuver
    probability: tuple[float, ...]
    mu_ax: tuple[float, ...]
    mu_ay: tuple[float, ...]
    sigma_ax: tuple[float, ...]
    sigma_ay: tuple[float, ...]
    rho: tuple[float, ...]

    @property
    def steps(self) -> int:
        """Number of future steps."""
        return len(self.probability)


@dataclass(frozen=True)
class AccelPrediction:
    """Multi-modal acceleration prediction of one vehicle; steps of ``dt_s`` seconds."""

    object_id: int
    dt_s: float
    modes: tuple[ManeuverAccel, ...]


@dataclass(frozen=True)
class PredictionFrame:
    """All predictions made from one /tracks frame (``AccelPredictionArray``)."""

    stamp_ns: int
    frame_id: str
    predictions: tuple[AccelPrediction, ...] = ()


@dataclass(frozen=True)
class GateResult:
    """BRS gate outcome for one vehicle (``BrsGate``).

    ``relative_state`` = (x_rel [m], y_rel [m], psi_rel [rad], v_ego [m/s], v_sur [m/s]).
    """

    object_id: int
    value: float
    verified_safe: bool
    status: GateStatus
    relative_state: tuple[float, ...] = ()


@dataclass(frozen=True)
class GateFrame:
    """BRS gate results for one /tracks frame (``BrsGateArray``)."""

    stamp_ns: int
    frame_id: str
    results: tuple[GateResult, ...] = ()


@dataclass(frozen=True)
class RiskResult:
    """Collision risk for one vehicle (``CollisionRisk``)."""

    object_id: int
    collision_probability: float
    step_probabilities: tuple[float, ...]
    alert: bool
    status: RiskStatus
    method: str
    belief: tuple[float, ...] = ()
    brs_value: float = math.nan
    probability_outside_grid: float = 0.0
    detail: str = ""


@dataclass(frozen=True)
class RiskFrame:
    """Risk for every object of one /tracks frame (``CollisionRiskArray``), same order."""

    stamp_ns: int
    frame_id: str
    risks: tuple[RiskResult, ...] = field(default=())

    @property
    def alert(self) -> bool:
        """True if any risk alerts."""
        return any(r.alert for r in self.risks)

    @property
    def max_collision_probability(self) -> float:
        """Largest collision probability of the frame (0 when there are no objects)."""
        return max((r.collision_probability for r in self.risks), default=0.0)
