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


def size_excess_m(table: ValueTable, ego: Track, other: Track) -> float:
    """How much nearer [m] the real boxes' overlap set can be than the table's target: 0 for
    vehicles no larger than the table's boxes, else the length of (dx, dy), the growth of the
    half extents of ``offline/brs/dynamics.box_overlap_distance``'s box,
    hx = L_e/2 + L_o/2 |cos psi| + W_o/2 |sin psi| and hy = W_e/2 + L_o/2 |sin psi| + W_o/2
    |cos psi|, over every |psi| <= the table's psi_max_rad.

    Why it bounds the error: the target l(x) is the Euclidean signed distance to that box, and
    a box grown by (dx, dy) lies within the old one plus a disc of radius hypot(dx, dy), so
    the real l is at least l - hypot(dx, dy) at every state of every trajectory; V, the
    minimum of l along the optimal play, is then at least V_table - hypot(dx, dy). The gate
    verifies a vehicle only when V_table > margin + this excess (before, a 18 m truck whose
    centre was 9 m ahead, overlapping the ego, was "verified safe" by a table of 4 m cars).
    """
    length, width = table.box_size_m
    c_lo, s_hi = math.cos(table.psi_max_rad), math.sin(table.psi_max_rad)

    def growth(base: float, along: float, across: float) -> float:
        # base: the ego's own half extent; along / across: the other's, projected with cos
        # and sin; each term at its largest over |cos| in [c_lo, 1], |sin| in [0, s_hi]
        along_max = along * (1.0 if along >= 0 else c_lo)
        across_max = across * (s_hi if across >= 0 else 0.0)
        return max(0.0, base + along_max + across_max)

    dl_e, dw_e = (ego.length - length) / 2, (ego.width - width) / 2
    dl_o, dw_o = (other.length - length) / 2, (other.width - width) / 2
    dx = growth(dl_e, dl_o, dw_o)
    dy = growth(dw_e, dw_o, dl_o)
    return math.hypot(dx, dy)


def gate_frame(
    table: ValueTable, frame: Frame, margin_m: float = 0.0, relative_frame: str = "ego_body"
) -> GateFrame:
    """BRS gate of every object of ``frame`` (one batched lookup), same order, same stamp.

    A vehicle is verified safe when V > ``margin_m`` + :func:`size_excess_m` (vehicles larger
    than the table's boxes need more distance). A non-physical object (or ego) gets
    INVALID_INPUT, value NaN, never verified safe.
    """
    ego_ok = frame.ego.is_physical()
    states = np.full((len(frame.objects), 5), np.nan)
    margins = np.full(len(frame.objects), float(margin_m))
    for row, other in enumerate(frame.objects):
        if ego_ok and other.is_physical():
            states[row] = relative_state(frame.ego, other, relative_frame)
            margins[row] += size_excess_m(table, frame.ego, other)
    lookup = table.lookup(states, margins) if len(frame.objects) else None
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
