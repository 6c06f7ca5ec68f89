"""5D relative dynamics of the paper (section 4.2, eq. relative dynamics) and its Hamiltonian.

State x = (x_rel, y_rel, psi_rel, v_ego, v_sur): position [m] and heading [rad] of the
surrounding vehicle in the ego's body frame, and the two speeds [m/s]. Control of the ego
u = (beta, a_ego) (slip angle [rad], acceleration [m/s^2]), disturbance of the surrounding
d = (omega_sur, a_sur) ([rad/s], [m/s^2]):

    x_rel'   =  v_ego / l_r sin(beta) y_rel + v_sur cos(psi_rel) - v_ego cos(beta)
    y_rel'   = -v_ego / l_r sin(beta) x_rel + v_sur sin(psi_rel) - v_ego sin(beta)
    psi_rel' =  omega_sur - v_ego / l_r sin(beta)
    v_ego'   =  a_ego
    v_sur'   =  a_sur

The ego maximises the value (avoids), the surrounding minimises it (pursues):
H(x, p) = max_u min_d p . f(x, u, d).

Closed-form optimum over beta. Collecting the beta terms of p . f gives v_ego * g(beta) with

    g(beta) = A sin(beta) + B cos(beta),  A = (p1 y_rel - p2 x_rel - p3) / l_r - p2,  B = -p1.

g(beta) = R cos(beta - phi) with R = hypot(A, B) and phi = atan2(A, B): on the circle it has a
single maximum (at phi) and a single minimum (at phi + pi). Over the interval [-b, b] with
b < pi/2 the maximum is therefore at phi if phi lies in the interval, else at the end point that is
nearer to phi along the circle, which for phi in (-pi, pi] is exactly clamp(phi, -b, b)
(for phi in (b, pi]: phi - b <= phi + b and phi - b <= 2 pi - phi - b). Written without trig:
phi lies in [-b, b] iff B > 0 and |A| <= B tan(b); then max g = R; else max g =
|A| sin(b) + B cos(b) (both agree on the switching line, where they equal B / cos b). The other
inputs enter linearly: max over a_ego of p4 a_ego = max(p4 a_lo, p4 a_hi), min over omega of
p3 omega = -omega_max |p3|, min over a_sur of p5 a_sur = min(p5 a_lo, p5 a_hi).

Speed boundary (docs/design.md): with ``speed_boundary="saturate"`` the speeds are state
constraints v in [v_lo, v_hi] of the computational grid: at the lowest speed node an agent cannot
decelerate (a_lo -> 0), at the highest it cannot accelerate (a_hi -> 0), so no characteristic
leaves through a speed face and the value there does not depend on ghost values. It restricts
both players (the surrounding cannot brake below v_lo: slightly optimistic for the ego there;
the ego cannot brake below v_lo either: pessimistic); ``brs compute`` can pad the speed axes so
the stored table lies away from these faces. ``"extrapolate"`` keeps the full input sets and takes
linearly extrapolated ghost values, i.e. pretends the value continues linearly beyond the face.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray

from reach_risk_ros.core.brs.errors import BrsConfigError
from reach_risk_ros.core.brs.grid import Grid
from reach_risk_ros.offline.brs.bounds import InputBounds

Tensor = torch.Tensor
FloatArray = NDArray[np.float64]

SPEED_BOUNDARIES: tuple[str, ...] = ("saturate", "extrapolate")


def max_over_beta(a_coef: Tensor, b_coef: Tensor, beta_max: Tensor) -> Tensor:
    """max over |beta| <= beta_max of A sin(beta) + B cos(beta) (closed form, module doc)."""
    inside = (b_coef > 0) & (a_coef.abs() <= b_coef * torch.tan(beta_max))
    at_end = a_coef.abs() * torch.sin(beta_max) + b_coef * torch.cos(beta_max)
    return torch.where(inside, torch.hypot(a_coef, b_coef), at_end)


def argmax_over_beta(
    a_coef: FloatArray | float, b_coef: FloatArray | float, beta_max: FloatArray | float
) -> FloatArray:
    """The maximiser clamp(atan2(A, B), -b, b) of A sin(beta) + B cos(beta) [rad]."""
    phi = np.arctan2(a_coef, b_coef)
    return np.asarray(np.clip(phi, -np.asarray(beta_max), np.asarray(beta_max)), dtype=np.float64)


@dataclass(frozen=True)
class RelativeProblem:
    """HJI problem of the 5D relative model on ``grid`` (axes as in ``grid.AXIS_NAMES``)."""

    bounds: InputBounds
    grid: Grid
    speed_boundary: str = "saturate"

    def __post_init__(self) -> None:
        if self.grid.ndim != 5:
            raise BrsConfigError(f"the relative model needs a 5D grid, got {self.grid.ndim}D")
        if self.speed_boundary not in SPEED_BOUNDARIES:
            raise BrsConfigError(
                f"speed_boundary must be one of {SPEED_BOUNDARIES}, got {self.speed_boundary!r}"
            )
        if self.grid.lo[3] <= 0.0 or self.grid.lo[4] <= 0.0:
            raise BrsConfigError("speed axes must be positive (the bounds divide by speed)")

    def _accel_limits(
        self, axis: int, a_min: float, a_max: float
    ) -> tuple[FloatArray, FloatArray]:
        """Per-node acceleration limits (n,) along a speed axis, saturated at the faces."""
        n = self.grid.n[axis]
        lo = np.full(n, a_min)
        hi = np.full(n, a_max)
        if self.speed_boundary == "saturate":
            lo[0] = 0.0
            hi[-1] = 0.0
        elif self.speed_boundary == "extrapolate":
            pass
        else:
            raise BrsConfigError(f"unknown speed_boundary {self.speed_boundary!r}")
        return lo, hi

    def coefficients(self, dtype: torch.dtype, device: torch.device) -> dict[str, Tensor]:
        """Broadcastable per-axis tensors used by the Hamiltonian (shape 1 except on one axis)."""
        g = self.grid
        b = self.bounds

        def along(axis: int, values: FloatArray) -> Tensor:
            shape = [1] * 5
            shape[axis] = values.shape[0]
            return torch.as_tensor(values, dtype=dtype, device=device).reshape(shape)

        v_ego = g.axis(3)
        v_sur = g.axis(4)
        beta_max = np.array([b.beta_max(v) for v in v_ego])
        omega_max = np.array([b.omega_max(v) for v in v_sur])
        ae_lo, ae_hi = self._accel_limits(3, b.a_ego_min, b.a_ego_max)
        as_lo, as_hi = self._accel_limits(4, b.a_sur_min, b.a_sur_max)
        psi = g.axis(2)
        return {
            "x": along(0, g.axis(0)),
            "y": along(1, g.axis(1)),
            "cos_psi": along(2, np.cos(psi)),
            "sin_psi": along(2, np.sin(psi)),
            "v_ego": along(3, v_ego),
            "v_sur": along(4, v_sur),
            "beta_max": along(3, beta_max),
            "sin_beta_max": along(3, np.sin(beta_max)),
            "cos_beta_max": along(3, np.cos(beta_max)),
            "tan_beta_max": along(3, np.tan(beta_max)),
            "omega_max": along(4, omega_max),
            "ae_lo": along(3, ae_lo),
            "ae_hi": along(3, ae_hi),
            "as_lo": along(4, as_lo),
            "as_hi": along(4, as_hi),
        }

    def hamiltonian(self, c: dict[str, Tensor], p: Sequence[Tensor]) -> Tensor:
        """H(x, p) = max_u min_d p . f(x, u, d), shape of ``p[0]`` (module doc)."""
        p4, p5 = p[3], p[4]
        ham = self.position_hamiltonian(c, p)
        ham = ham + torch.maximum(p4 * c["ae_lo"], p4 * c["ae_hi"])
        return ham + torch.minimum(p5 * c["as_lo"], p5 * c["as_hi"])

    def position_hamiltonian(self, c: dict[str, Tensor], p: Sequence[Tensor]) -> Tensor:
        """The part of H without the speed terms (p4, p5 unused): the (x, y, psi) sub-problem
        of the speed splitting (``solver`` scheme ``sl_speed``), speeds frozen at the node's."""
        p1, p2, p3 = p[0], p[1], p[2]
        inv_lr = 1.0 / self.bounds.l_r
        a_coef = (p1 * c["y"] - p2 * c["x"] - p3) * inv_lr - p2
        b_coef = -p1
        inside = (b_coef > 0) & (a_coef.abs() <= b_coef * c["tan_beta_max"])
        at_end = a_coef.abs() * c["sin_beta_max"] + b_coef * c["cos_beta_max"]
        g_max = torch.where(inside, torch.hypot(a_coef, b_coef), at_end)
        ham = c["v_ego"] * g_max + c["v_sur"] * (p1 * c["cos_psi"] + p2 * c["sin_psi"])
        return ham - c["omega_max"] * p3.abs()

    def flux_kinks(self, c: dict[str, Tensor], p: Sequence[Tensor], axis: int) -> list[Tensor]:
        """Where H is not smooth in p_axis with the other components fixed (for Godunov's
        flux, ``solver.godunov_along_axis``); only psi_rel (axis 2) is supported.

        In p3, H = v_ego g(A(p3), B) - omega_max |p3| + (terms without p3), A linear in p3:
        g is convex in A (a max of linear functions) with its kink or minimum at A = 0, i.e.
        p3 = p1 y - p2 (x + l_r), and -omega_max |p3| has its kink at p3 = 0. Between these
        two points H is convex in p3, so its max over an interval is at an end or a kink; its
        min is too except inside the narrow band |A| <= B tan(beta_max) (beta_max <= 0.0066 rad),
        where g = hypot(A, B) deviates from its end-point value by at most B (1 - cos beta_max).
        """
        if axis != 2:
            raise BrsConfigError(f"Godunov's flux is implemented for psi_rel (axis 2), not {axis}")
        p1, p2 = p[0], p[1]
        return [torch.zeros_like(p1), p1 * c["y"] - p2 * (c["x"] + self.bounds.l_r)]

    def speed_accelerations(self) -> tuple[tuple[FloatArray, FloatArray], ...]:
        """((a_lo, a_hi) per v_ego node, (a_lo, a_hi) per v_sur node) [m/s^2], saturated at
        the faces like the Hamiltonian (``speed_boundary``); used by the speed sub-step."""
        b = self.bounds
        return (
            self._accel_limits(3, b.a_ego_min, b.a_ego_max),
            self._accel_limits(4, b.a_sur_min, b.a_sur_max),
        )

    def dissipation(self, c: dict[str, Tensor]) -> tuple[Tensor, ...]:
        """Per-axis bounds alpha_i >= max_{u,d} |f_i| (broadcastable) for Lax-Friedrichs."""
        inv_lr = 1.0 / self.bounds.l_r
        ve, vs = c["v_ego"], c["v_sur"]
        yaw = ve * c["sin_beta_max"] * inv_lr
        alpha_x = (vs * c["cos_psi"] - ve).abs() + ve * (1.0 - c["cos_beta_max"]) + yaw * c[
            "y"
        ].abs()
        alpha_y = vs * c["sin_psi"].abs() + yaw * c["x"].abs() + ve * c["sin_beta_max"]
        alpha_psi = c["omega_max"] + yaw
        alpha_ve = torch.maximum(c["ae_lo"].abs(), c["ae_hi"].abs())
        alpha_vs = torch.maximum(c["as_lo"].abs(), c["as_hi"].abs())
        return alpha_x, alpha_y, alpha_psi, alpha_ve, alpha_vs


def relative_dynamics(
    state: FloatArray,
    beta: FloatArray,
    a_ego: FloatArray,
    omega: FloatArray,
    a_sur: FloatArray,
    *,
    l_r: float,
) -> FloatArray:
    """f(x, u, d) of the module doc; ``state`` (..., 5), inputs (...,) -> (..., 5)."""
    x, y, psi, ve, vs = (state[..., i] for i in range(5))
    yaw = ve / l_r * np.sin(beta)
    return np.stack(
        [
            yaw * y + vs * np.cos(psi) - ve * np.cos(beta),
            -yaw * x + vs * np.sin(psi) - ve * np.sin(beta),
            omega - yaw,
            np.asarray(a_ego, dtype=np.float64) * np.ones_like(x),
            np.asarray(a_sur, dtype=np.float64) * np.ones_like(x),
        ],
        axis=-1,
    )


def box_overlap_distance(
    x_rel: FloatArray, y_rel: FloatArray, psi_rel: FloatArray, length_m: float, width_m: float
) -> FloatArray:
    """Target function l(x) [m]: <= 0 where the two ``length x width`` boxes may overlap.

    The ego box is axis-aligned at the origin; the surrounding box is centred at (x_rel, y_rel)
    and rotated by psi_rel, so its half extents along the ego axes are
    hx = L/2 |cos psi| + W/2 |sin psi| and hy = L/2 |sin psi| + W/2 |cos psi|. l is the
    Euclidean signed distance of (x_rel, y_rel) to the box [-(L/2 + hx), L/2 + hx] x
    [-(W/2 + hy), W/2 + hy]. This is the separating-axis test on the ego's axes only, hence a
    superset of the true overlap set (exact at psi = 0): conservative for the BRS.
    """
    c = np.abs(np.cos(psi_rel))
    s = np.abs(np.sin(psi_rel))
    half_x = length_m / 2 + length_m / 2 * c + width_m / 2 * s
    half_y = width_m / 2 + length_m / 2 * s + width_m / 2 * c
    dx = np.abs(x_rel) - half_x
    dy = np.abs(y_rel) - half_y
    outside = np.hypot(np.maximum(dx, 0.0), np.maximum(dy, 0.0))
    inside = np.minimum(np.maximum(dx, dy), 0.0)
    return np.asarray(outside + inside, dtype=np.float64)


def target_values(grid: Grid, length_m: float, width_m: float) -> FloatArray:
    """l(x) of ``box_overlap_distance`` on every node of the 5D ``grid``, shape grid.shape."""
    x = grid.axis(0)[:, None, None]
    y = grid.axis(1)[None, :, None]
    psi = grid.axis(2)[None, None, :]
    l3 = box_overlap_distance(x, y, psi, length_m, width_m)
    return np.ascontiguousarray(np.broadcast_to(l3[:, :, :, None, None], grid.shape))


def slip_angle_bound(bounds: InputBounds, v_ego: FloatArray) -> FloatArray:
    """``bounds.beta_max`` for an array of ego speeds (N,) [m/s]: asin(a_lat_max l_r / v^2)
    [rad]."""
    return np.asarray(np.arcsin(np.minimum(1.0, bounds.a_lat_max * bounds.l_r / v_ego**2)),
                      dtype=np.float64)


def optimal_inputs(
    state: FloatArray, grad: FloatArray, bounds: InputBounds, speed_lo: float, speed_hi: float,
    *, sur_speed: tuple[float, float] | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Optimal (beta, a_ego) and worst-case (omega, a_sur) at ``state`` (N, 5), ``grad`` (N, 5).

    Same closed form as ``RelativeProblem.hamiltonian``; accelerations are saturated at the
    speed bounds [m/s] like the "saturate" boundary: ``speed_lo``..``speed_hi`` for the ego,
    ``sur_speed`` (default the same) for the surrounding.
    """
    sur_lo, sur_hi = sur_speed if sur_speed is not None else (speed_lo, speed_hi)
    x, y, ve, vs = state[:, 0], state[:, 1], state[:, 3], state[:, 4]
    p1, p2, p3, p4, p5 = (grad[:, i] for i in range(5))
    a_coef = (p1 * y - p2 * x - p3) / bounds.l_r - p2
    beta = argmax_over_beta(a_coef, -p1, slip_angle_bound(bounds, ve))
    a_ego = np.where(p4 >= 0, bounds.a_ego_max, bounds.a_ego_min)
    a_ego = np.where((ve >= speed_hi) & (a_ego > 0), 0.0, a_ego)
    a_ego = np.where((ve <= speed_lo) & (a_ego < 0), 0.0, a_ego)
    omega = -np.sign(p3) * bounds.a_lat_max / vs
    a_sur = np.where(p5 >= 0, bounds.a_sur_min, bounds.a_sur_max)
    a_sur = np.where((vs >= sur_hi) & (a_sur > 0), 0.0, a_sur)
    a_sur = np.where((vs <= sur_lo) & (a_sur < 0), 0.0, a_sur)
    return beta, a_ego, omega, a_sur

