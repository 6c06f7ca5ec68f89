"""Continuous-space Monte Carlo reference of the SFRS collision model (no grid).

The independent check of the grid SFRS (``grid``, ``inputs``, ``propagate``, ``collision``):
the same stochastic model, sampled in continuous (x, y, vx, vy) instead of propagated over
cells. numpy only (no torch, no rclpy); the grid settings are read from ``config`` types.

Model, per step k = 0..steps-1 and per sample, independently of the previous steps:

* input draw (eqs. PDF-beta, u-betas-assist): maneuver m ~ lambda_m^k = ``params[0, :, k]``,
  confidence beta ~ b(beta) (``belief``), acceleration a = (ax, ay) [m/s^2] ~ bivariate normal
  with mean (mu_ax, mu_ay), standard deviations (sigma_ax beta, sigma_ay beta) and correlation
  rho (a sigma of 0 is a point mass at the mean);
* admissibility (eq. u: the mixture renormalised over the admissible inputs, i.e. conditioned
  on them): the whole (m, beta, a) triple is redrawn until ``admissible`` holds: a inside the
  bounded input range [ax_min - dax/2, ax_max + dax/2] x [ay_min - day/2, ay_max + day/2] and
  the enabled constraints of ``ConstraintConfig`` on the continuous values (see
  ``admissible``). A sample still without an admissible draw after ``max_redraws`` rounds takes
  the admissible input-cell centre nearest the mixture mean (distance in input steps), the
  grid's nearest-input fallback (``inputs.normalised_input_table``); these are counted;
* propagation (eq. propagate): v' = v + a dt, p' = p + (v + v') dt / 2, from p = (0, 0) and
  v = (vx0, vy0);
* leaving the grid: a sample whose position leaves [x_min - dx/2, x_max + dx/2] x
  [y_min - dy/2, y_max + dy/2], or whose velocity leaves [vx_min, vx_max] x [vy_min, vy_max]
  (possible only with ``next_velocity_in_grid`` disabled; the grid drops that mass too), has
  left the grid at that step: it neither collides nor counts in the moments from that step on;
* collision at step k = 1..steps: |x - ex_k| < half_x and |y - ey_k| < half_y (strict: boxes
  that only touch do not collide); p_k = share of all samples colliding at step k, and
  P_col = 1 - prod_k (1 - p_k) (the paper's formula, not P(collision at any step)).

Differences from the grid that are part of the grid's discretisation, not of this model: the
grid applies each input cell's mass at the cell centre (or its conditional mean) and evaluates
the constraints at the cell centre, its initial velocity is split over the neighbouring velocity
cells, and its positions are kept on cells (``position_rounding``). With ``input_cells: open``
the grid's outermost input cells also extend to +-inf, so mass beyond the input range saturates
at the extreme input, whereas here (as with ``bounded``) it is conditioned away.

Monte Carlo noise and cost (measured on the development machine, 2 cores, numpy 2.4, the paper
grid and constraints, the 3-maneuver test prediction with the 5 betas): with 20000 samples and
5 steps the delta-method standard error of P_col is 0.0035 at P_col = 0.47 and 0.0025 at 0.15
and at 0.86 (about sqrt(P (1 - P) / n) when one step dominates); the spread of P_col over 40
seeds agreed with it within 15 % (test_reference.py checks it over 10 seeds). One call takes
about 27 ms (about 40 ms for a wide prediction, sigma_ax = 2 m/s^2, that the input range and
the power limit truncate, so that some samples need several redraw rounds); the cost is linear
in the samples, so halving the standard error costs 4x the time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from reach_risk_ros.core.sfrs.config import Axis, ConstraintConfig, GridConfig

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Slack of the inclusive constraint bounds (as in ``grid.SfrsGrid.constraint_masks``), so a
#: point mass exactly on a bound (e.g. ax * vx == P/m) is admissible despite float rounding.
_BOUND_EPS = 1e-9


@dataclass(frozen=True)
class ReferenceResult:
    """Monte Carlo estimate of the SFRS collision model.

    ``step_probabilities``: p_k, k = 1..steps, share of all samples (alive or not) whose box
    overlaps the ego's at step k; ``step_stderr``: binomial standard error sqrt(p_k (1-p_k)/n);
    ``collision_probability``: P_col = 1 - prod_k (1 - p_k); ``collision_probability_stderr``:
    delta-method standard error of P_col, with the covariance of the p_k over the samples
    (the steps of one trajectory are correlated); ``mean_xy``, ``std_xy``: [steps, 2] mean and
    standard deviation (ddof 0) of the x and y positions [m] of the samples still in the grid
    after each step (NaN once none is); ``left_grid``: share of all samples that left the grid
    during each step; ``fallbacks``: number of (sample, step) input draws that took the
    nearest-input fallback; ``samples``: n.
    """

    step_probabilities: tuple[float, ...]
    collision_probability: float
    collision_probability_stderr: float
    step_stderr: tuple[float, ...]
    mean_xy: FloatArray
    std_xy: FloatArray
    left_grid: tuple[float, ...]
    fallbacks: int
    samples: int


def _extent(axis: Axis) -> tuple[float, float]:
    """Outer edges of an axis's cells: [min - step/2, max + step/2]."""
    return axis.min - axis.step / 2.0, axis.max + axis.step / 2.0


def input_centres(grid_config: GridConfig) -> tuple[FloatArray, FloatArray]:
    """The discrete inputs (cell centres) per input u = iax * nay + iay, each [nu] [m/s^2]
    (the values of ``SfrsGrid.input_ax`` / ``input_ay``)."""
    ax = grid_config.ax_mps2
    ay = grid_config.ay_mps2
    ax_values = ax.min + np.arange(ax.size, dtype=np.float64) * ax.step
    ay_values = ay.min + np.arange(ay.size, dtype=np.float64) * ay.step
    return np.repeat(ax_values, ay.size), np.tile(ay_values, ax.size)


def admissible(
    ax: FloatArray,
    ay: FloatArray,
    vx: FloatArray,
    vy: FloatArray,
    *,
    grid_config: GridConfig,
    constraints: ConstraintConfig,
) -> BoolArray:
    """True where acceleration (ax, ay) [m/s^2] is admissible at velocity (vx, vy) [m/s].

    Arrays broadcast together. With v' = v + a dt:

    * always: ax in [ax_min - dax/2, ax_max + dax/2], ay in [ay_min - day/2, ay_max + day/2]
      (the bounded input range of the grid's input cells);
    * ``next_velocity_in_grid``: vx' in [vx_min, vx_max], vy' in [vy_min, vy_max];
    * ``max_acceleration``: hypot(ax, ay) <= friction_circle_mps2, and ax <= 0 or
      ax vx <= power_per_mass_w_per_kg (power at the current speed);
    * ``forward_motion``: vx' >= min_speed_mps;
    * ``max_steering_angle``: |atan2(vy', vx')| <= max_heading_deg, or |vy'| < |vy| (turning
      back towards the road direction).

    Inclusive bounds carry a slack of 1e-9 (1e-12 for the heading), as in the grid.
    """
    g = grid_config
    k = constraints
    ax_lo, ax_hi = _extent(g.ax_mps2)
    ay_lo, ay_hi = _extent(g.ay_mps2)
    ok: BoolArray = (
        (ax >= ax_lo - _BOUND_EPS)
        & (ax <= ax_hi + _BOUND_EPS)
        & (ay >= ay_lo - _BOUND_EPS)
        & (ay <= ay_hi + _BOUND_EPS)
    )
    vxn = vx + ax * g.dt_s
    vyn = vy + ay * g.dt_s
    if k.next_velocity_in_grid:
        ok = ok & (
            (vxn >= g.vx_mps.min - _BOUND_EPS)
            & (vxn <= g.vx_mps.max + _BOUND_EPS)
            & (vyn >= g.vy_mps.min - _BOUND_EPS)
            & (vyn <= g.vy_mps.max + _BOUND_EPS)
        )
    if k.max_acceleration:
        friction = np.hypot(ax, ay) <= k.friction_circle_mps2 + _BOUND_EPS
        power = (ax <= 0.0) | (ax * vx <= k.power_per_mass_w_per_kg + _BOUND_EPS)
        ok = ok & friction & power
    if k.forward_motion:
        ok = ok & (vxn >= k.min_speed_mps - _BOUND_EPS)
    if k.max_steering_angle:
        within = np.abs(np.arctan2(vyn, vxn)) <= math.radians(k.max_heading_deg) + 1e-12
        turning_back = np.abs(vyn) < np.abs(vy) - 1e-12
        ok = ok & (within | turning_back)
    return np.asarray(ok, dtype=np.bool_)


def _categorical(rng: np.random.Generator, probabilities: FloatArray, size: int) -> NDArray[
    np.int64
]:
    """``size`` draws of an index with the given probabilities (inverse CDF)."""
    cdf = np.cumsum(probabilities)
    cdf /= cdf[-1]
    index = np.searchsorted(cdf, rng.random(size), side="right")
    return np.minimum(index, len(probabilities) - 1).astype(np.int64)


def _inverse_cdf(probabilities: FloatArray, u: FloatArray) -> NDArray[np.int64]:
    """Index with the given probabilities for uniforms ``u`` (the inverse CDF of
    :func:`_categorical`, for draws that persist across steps)."""
    cdf = np.cumsum(probabilities)
    cdf /= cdf[-1]
    index = np.searchsorted(cdf, u, side="right")
    return np.minimum(index, len(probabilities) - 1).astype(np.int64)


@dataclass(frozen=True)
class Latent:
    """Per-sample draws of one step that persist across steps (``step_correlation``): uniforms
    for the maneuver and the beta (inverse CDF of that step's lambda and of the belief, so a
    sample keeps its beta and, while the lambdas allow, its maneuver) and the standard normals
    z [2, n] of the acceleration, an AR(1) over the steps."""

    u_maneuver: FloatArray
    u_beta: FloatArray
    z: FloatArray

    def subset(self, index: NDArray[np.int64]) -> Latent:
        """The draws of the samples ``index``."""
        return Latent(self.u_maneuver[index], self.u_beta[index], self.z[:, index])


def draw_accelerations(
    rng: np.random.Generator,
    step_params: FloatArray,
    betas: FloatArray,
    belief: FloatArray,
    *,
    vx: FloatArray,
    vy: FloatArray,
    grid_config: GridConfig,
    constraints: ConstraintConfig,
    max_redraws: int = 200,
    latent: Latent | None = None,
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Admissible accelerations for samples at velocities (vx, vy) [m/s], each [n].

    ``step_params``: [6, modes] of one step (rows probability, mu_ax, mu_ay, sigma_ax,
    sigma_ay, rho); ``betas``, ``belief``: [nbeta]. Each round draws (m, beta, a) for the
    samples still pending (eq. PDF-beta: a ~ N(mu_m, diag(sigma_m beta) R(rho_m)
    diag(sigma_m beta))) and keeps the admissible ones; after ``max_redraws`` rounds the rest
    take the admissible input-cell centre nearest the mixture mean sum_m lambda_m mu_m
    (distance in input steps). Returns (ax, ay) [m/s^2] and the fallback mask, each [n].
    Raises ValueError when a fallback sample has no admissible input-cell centre either.
    ``latent``: the first round uses these per-sample draws (:class:`Latent`) instead of fresh
    ones; redraws of inadmissible samples are fresh.
    """
    n = vx.shape[0]
    out_ax = np.empty(n, dtype=np.float64)
    out_ay = np.empty(n, dtype=np.float64)
    lam, mu_x, mu_y, s_x, s_y, rho = step_params
    root = np.sqrt(np.clip(1.0 - rho * rho, 0.0, None))
    pending = np.arange(n)
    for round_ in range(max_redraws):
        if pending.size == 0:
            break
        size = int(pending.size)
        if latent is not None and round_ == 0:
            m = _inverse_cdf(lam, latent.u_maneuver)
            b = betas[_inverse_cdf(belief, latent.u_beta)]
            z = latent.z
        else:
            m = _categorical(rng, lam, size)
            b = betas[_categorical(rng, belief, size)]
            z = rng.standard_normal((2, size))
        ax = mu_x[m] + s_x[m] * b * z[0]
        ay = mu_y[m] + s_y[m] * b * (rho[m] * z[0] + root[m] * z[1])
        ok = admissible(
            ax, ay, vx[pending], vy[pending], grid_config=grid_config, constraints=constraints
        )
        out_ax[pending[ok]] = ax[ok]
        out_ay[pending[ok]] = ay[ok]
        pending = pending[~ok]
    fallback = np.zeros(n, dtype=np.bool_)
    if pending.size:
        fallback[pending] = True
        cx, cy = input_centres(grid_config)
        mean_ax = float(np.dot(lam, mu_x))
        mean_ay = float(np.dot(lam, mu_y))
        dist = ((cx - mean_ax) / grid_config.ax_mps2.step) ** 2 + (
            (cy - mean_ay) / grid_config.ay_mps2.step
        ) ** 2
        mask = admissible(
            cx[None, :], cy[None, :], vx[pending, None], vy[pending, None],
            grid_config=grid_config, constraints=constraints,
        )
        cost = np.where(mask, dist[None, :], math.inf)
        nearest = np.argmin(cost, axis=1)
        if not bool(np.isfinite(cost[np.arange(pending.size), nearest]).all()):
            raise ValueError(
                "reference: a sample has no admissible input-cell centre either "
                "(constraints too tight for its velocity)"
            )
        out_ax[pending] = cx[nearest]
        out_ay[pending] = cy[nearest]
    return out_ax, out_ay, fallback


def _validated(
    params: npt.ArrayLike, betas: Sequence[float], belief: Sequence[float], steps: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    # asarray (a CPU torch tensor converts too), then a copy that the renormalisation may change
    p = np.asarray(params, dtype=np.float64).copy()
    if p.ndim != 3 or p.shape[0] != 6 or p.shape[1] < 1 or p.shape[2] < steps:
        raise ValueError(f"params must be [6, modes, >= {steps}] (got {p.shape})")
    p = p[:, :, :steps]
    if not bool(np.isfinite(p).all()) or bool((p[0] < 0).any()) or bool((p[3:5] < 0).any()):
        raise ValueError("params: need finite values, probabilities and sigmas >= 0")
    if bool((np.abs(p[5]) > 1.0).any()):
        raise ValueError("params: need |rho| <= 1")
    total = p[0].sum(axis=0)
    if bool((total <= 0).any()):
        raise ValueError("params: maneuver probabilities of a step sum to 0")
    p[0] = p[0] / total
    b = np.asarray(betas, dtype=np.float64).reshape(-1)
    w = np.asarray(belief, dtype=np.float64).reshape(-1)
    if b.size == 0 or b.shape != w.shape:
        raise ValueError("betas and belief must be non-empty and of the same length")
    if not (bool((b > 0).all()) and bool(np.isfinite(b).all())):
        raise ValueError("betas must be finite and > 0")
    if bool((w < 0).any()) or not float(w.sum()) > 0:
        raise ValueError("belief must be >= 0 with a positive sum")
    return p, b, w / w.sum()


def reference_collision(  # noqa: PLR0917 (the agreed API takes the model positionally)
    params: npt.ArrayLike,
    betas: Sequence[float],
    belief: Sequence[float],
    grid_config: GridConfig,
    constraints: ConstraintConfig,
    vx0_mps: float,
    vy0_mps: float,
    ego_positions: Sequence[tuple[float, float]],
    half_x_m: float,
    half_y_m: float,
    *,
    samples: int = 20000,
    seed: int = 0,
    max_redraws: int = 200,
    step_correlation: float | None = None,
) -> ReferenceResult:
    """Monte Carlo P_col of a surrounding vehicle against the ego plan (module docstring).

    ``params``: [6, modes, >= steps] (numpy, or a CPU torch tensor from
    ``inputs.prediction_tensor``), rows probability, mu_ax, mu_ay [m/s^2], sigma_ax, sigma_ay
    [m/s^2], rho; maneuver probabilities are renormalised per step. ``betas``, ``belief``:
    [nbeta], the belief renormalised. ``grid_config``: dt_s, steps, the position and velocity
    extents and the input range; ``constraints``: the admissibility constraints.
    ``vx0_mps``, ``vy0_mps``: initial velocity [m/s] at position (0, 0) of the SFRS frame.
    ``ego_positions``: the ego's planned (x, y) [m, SFRS frame] at steps 1..steps;
    ``half_x_m`` = (L_ego + L_sur)/2, ``half_y_m`` = (W_ego + W_sur)/2 [m]. Deterministic for
    a ``seed`` (``np.random.default_rng``).

    ``step_correlation`` r (None: the model above, every step drawn independently, as the grid
    SFRS propagates it): a *different* model for studying that assumption. Each sample keeps
    its beta and its maneuver quantile over the steps, and its standard normals follow an AR(1),
    z_k = r z_(k-1) + sqrt(1 - r^2) e_k, so every step keeps the same marginal distribution
    while the acceleration errors of neighbouring steps correlate with r (measured on held-out
    traffic: 0.5-0.95, docs/predict/README.md). A sample whose persistent draw is inadmissible
    is redrawn independently for that step.
    """
    if step_correlation is not None and not -1.0 < step_correlation < 1.0:
        raise ValueError("step_correlation must lie in (-1, 1)")
    g = grid_config
    steps = g.steps
    if samples < 1:
        raise ValueError("samples must be >= 1")
    if len(ego_positions) < steps:
        raise ValueError(f"need an ego position for each of the {steps} steps")
    p, b, w = _validated(params, betas, belief, steps)
    rng = np.random.default_rng(seed)
    n = samples
    dt = g.dt_s
    x_lo, x_hi = _extent(g.x_m)
    y_lo, y_hi = _extent(g.y_m)
    x = np.zeros(n)
    y = np.zeros(n)
    vx = np.full(n, float(vx0_mps))
    vy = np.full(n, float(vy0_mps))
    alive = np.ones(n, dtype=np.bool_)
    hits = np.zeros((n, steps), dtype=np.bool_)
    mean_xy = np.full((steps, 2), math.nan)
    std_xy = np.full((steps, 2), math.nan)
    left: list[float] = []
    fallbacks = 0
    # all samples' persistent draws (step_correlation), advanced by the AR(1) at each step
    persistent = (None if step_correlation is None else
                  Latent(rng.random(n), rng.random(n), rng.standard_normal((2, n))))
    for k in range(steps):
        if persistent is not None and step_correlation is not None and k > 0:
            r = step_correlation
            persistent = replace(persistent, z=r * persistent.z + math.sqrt(
                1.0 - r * r) * rng.standard_normal((2, n)))
        idx = np.flatnonzero(alive)
        if idx.size == 0:
            left.append(0.0)
            continue
        latent = None if persistent is None else persistent.subset(idx)
        ax, ay, fb = draw_accelerations(
            rng, p[:, :, k], b, w, vx=vx[idx], vy=vy[idx], grid_config=g,
            constraints=constraints, max_redraws=max_redraws, latent=latent,
        )
        fallbacks += int(fb.sum())
        vxn = vx[idx] + ax * dt  # eq. propagate
        vyn = vy[idx] + ay * dt
        xn = x[idx] + (vx[idx] + vxn) * dt / 2.0
        yn = y[idx] + (vy[idx] + vyn) * dt / 2.0
        x[idx], y[idx], vx[idx], vy[idx] = xn, yn, vxn, vyn
        outside = (xn < x_lo) | (xn > x_hi) | (yn < y_lo) | (yn > y_hi)
        if not constraints.next_velocity_in_grid:
            outside |= (
                (vxn < g.vx_mps.min - _BOUND_EPS) | (vxn > g.vx_mps.max + _BOUND_EPS)
                | (vyn < g.vy_mps.min - _BOUND_EPS) | (vyn > g.vy_mps.max + _BOUND_EPS)
            )
        left.append(float(outside.sum()) / n)
        alive[idx[outside]] = False
        inside = idx[~outside]
        if inside.size == 0:
            continue
        ex, ey = ego_positions[k]
        hits[inside, k] = (np.abs(x[inside] - ex) < half_x_m) & (
            np.abs(y[inside] - ey) < half_y_m
        )
        mean_xy[k] = x[inside].mean(), y[inside].mean()
        std_xy[k] = x[inside].std(), y[inside].std()
    pk = hits.mean(axis=0)
    p_col = 1.0 - float(np.prod(1.0 - pk))
    # delta method: dP_col/dp_k = prod_{j != k} (1 - p_j); Var = grad' Cov(hits) grad / n
    grad = np.array([float(np.prod(np.delete(1.0 - pk, j))) for j in range(steps)])
    score = hits.astype(np.float64) @ grad
    p_col_se = float(score.std() / math.sqrt(n))
    step_se = tuple(float(math.sqrt(q * (1.0 - q) / n)) for q in pk)
    return ReferenceResult(
        step_probabilities=tuple(float(q) for q in pk),
        collision_probability=p_col,
        collision_probability_stderr=p_col_se,
        step_stderr=step_se,
        mean_xy=mean_xy,
        std_xy=std_xy,
        left_grid=tuple(left),
        fallbacks=fallbacks,
        samples=n,
    )
