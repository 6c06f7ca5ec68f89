"""Relative state of a surrounding vehicle w.r.t. the ego, and the per-frame BRS gate.

Frame (paper section 4.2): the relative coordinates are the surrounding vehicle's box centre
in the ego's body frame, x along the ego's heading and y to its left. The ego's heading is taken
from its velocity direction psi_ego = atan2(vy, vx) (the road frame has x along the road and y
to the left, so on a highway psi_ego is a few hundredths of a radian and the result is close to
the plain road-frame difference of the box centres; ``frame="road"`` uses that difference
unrotated). psi_rel = psi_sur - psi_ego with both headings from the velocity directions,
wrapped to (-pi, pi]; speeds are the velocity magnitudes. Below ``MIN_HEADING_SPEED_MPS`` a
velocity direction is meaningless and the heading is taken as 0 (along the road).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.core.brs.errors import BrsConfigError
from reach_risk_ros.core.brs.table import ValueTable
from reach_risk_ros.core.types import Frame, GateFrame, GateResult, GateStatus, Track

MIN_HEADING_SPEED_MPS = 0.5
FRAMES: tuple[str, ...] = ("ego_body", "road")


def _heading(track: Track) -> float:
    if math.hypot(track.vx, track.vy) < MIN_HEADING_SPEED_MPS:
        return 0.0
    return math.atan2(track.vy, track.vx)


def relative_state(ego: Track, other: Track, frame: str = "ego_body") -> NDArray[np.float64]:
    """(x_rel [m], y_rel [m], psi_rel [rad], v_ego [m/s], v_sur [m/s]), shape (5,)."""
    psi_ego = _heading(ego)
    dx = other.x - ego.x
    dy = other.y - ego.y
    if frame == "ego_body":
        c, s = math.cos(psi_ego), math.sin(psi_ego)
        x_rel, y_rel = c * dx + s * dy, -s * dx + c * dy
    elif frame == "road":
        x_rel, y_rel = dx, dy
    else:
        raise BrsConfigError(f"frame must be one of {FRAMES}, got {frame!r}")
    psi_rel = math.remainder(_heading(other) - psi_ego, 2.0 * math.pi)
    return np.array(
        [x_rel, y_rel, psi_rel, math.hypot(ego.vx, ego.vy), math.hypot(other.vx, other.vy)]
    )


def gate_frame(
    table: ValueTable, frame: Frame, margin_m: float = 0.0, relative_frame: str = "ego_body"
) -> GateFrame:
    """BRS gate of every object of ``frame`` (one batched lookup), same order, same stamp.

    A non-physical object (or ego) gets INVALID_INPUT, value NaN, never verified safe.
    """
    ego_ok = frame.ego.is_physical()
    states = np.full((len(frame.objects), 5), np.nan)
    for row, other in enumerate(frame.objects):
        if ego_ok and other.is_physical():
            states[row] = relative_state(frame.ego, other, relative_frame)
    lookup = table.lookup(states, margin_m) if len(frame.objects) else None
    results = []
    for row, other in enumerate(frame.objects):
        assert lookup is not None
        status = GateStatus(int(lookup.status[row]))
        rel = states[row]
        results.append(
            GateResult(
                object_id=other.id,
                value=float(lookup.values[row]),
                verified_safe=bool(lookup.verified_safe[row]),
                status=status,
                relative_state=tuple(float(v) for v in rel) if np.isfinite(rel).all() else (),
            )
        )
    return GateFrame(stamp_ns=frame.stamp_ns, frame_id=frame.frame_id, results=tuple(results))
