"""Independent solve of the BRS model with ``hj_reachability`` (optional extra, issue 16 item 5).

The same HJI problem as ``brs compute``, set up from the package's own config and dynamics code
(nothing restated): the 5D relative model of the paper (section 4.2), the speed-dependent bounds
beta_max(v_ego) and omega_max(v_sur) of ``InputBounds``, the accelerations saturated at the speed
faces (``RelativeProblem.speed_accelerations``: no braking at the lowest speed node, no speeding
up at the highest), the rotated-box target ``target_values``, the horizon and the CFL number of
the config, on the config's computational domain (stored grid plus padding). What is
independent: the solver (hj_reachability's ENO2 derivatives, TVD-RK2 time steps, Lax-Friedrichs
numerical Hamiltonian, its own time-step control and boundary padding) and the optimal inputs,
which are found here by evaluating p . f(x, u, d) on candidate inputs instead of the closed form
of ``dynamics.py``: max over the ego's (beta, a_ego) of min over the surrounding's (omega, a_sur)
with a_ego, omega, a_sur at their bounds (they enter f linearly) and beta in {-beta_max, beta*,
beta_max}, beta* = clamp(atan2(A, B)) where p . f = c + A' sin(beta) + B' cos(beta) (A', B' =
v_ego A, v_ego B, measured from three evaluations of f at beta = 0, +-pi/2).

Tube: V <- min(V, l) after every Runge-Kutta step (hj's ``value_postprocessor``), as the
package's solver does. Lax-Friedrichs coefficients alpha_i(x) = max over sampled inputs of
|f_i(x, u, d)| (9 values of beta, the bounds of the rest), fixed per node.

jax and hj_reachability are imported inside ``solve_reference`` (``importlib``), so this module
imports without them.
"""

from __future__ import annotations

import importlib
import itertools
import math
import os
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.core.brs.grid import Grid
from reach_risk_ros.offline.brs.config import BrsConfig
from reach_risk_ros.offline.brs.dynamics import RelativeProblem, target_values

FloatArray = NDArray[np.float64]


def limit_threads(threads: int) -> None:
    """Ask XLA for ``threads`` CPU threads (before jax is first imported; 0 = its default)."""
    if threads > 0:
        flags = os.environ.get("XLA_FLAGS", "")
        extra = "--xla_cpu_multi_thread_eigen=false" if threads == 1 else ""
        os.environ["XLA_FLAGS"] = f"{flags} {extra}".strip()
        os.environ.setdefault("OMP_NUM_THREADS", str(threads))


def build_game(config: BrsConfig, grid: Grid) -> tuple[Any, Any]:
    """(game, max_abs_f): the relative model as an ``hj_reachability.Dynamics`` on ``grid``
    (its speed nodes carry the bounds; module doc) and the per-state Lax-Friedrichs bound
    state (5,) -> (5,) [units of x' per axis]."""
    jax = importlib.import_module("jax")
    jnp = importlib.import_module("jax.numpy")
    hj = importlib.import_module("hj_reachability")

    problem = RelativeProblem(config.bounds, grid, config.speed_boundary)
    (ae_lo, ae_hi), (as_lo, as_hi) = problem.speed_accelerations()
    bounds = config.bounds
    v_ego, v_sur = grid.axis(3), grid.axis(4)
    beta_max = jnp.asarray([bounds.beta_max(v) for v in v_ego], dtype=jnp.float32)
    omega_max = jnp.asarray([bounds.omega_max(v) for v in v_sur], dtype=jnp.float32)
    a_ego = jnp.asarray(np.stack([ae_lo, ae_hi], axis=1), dtype=jnp.float32)  # (n_ve, 2)
    a_sur = jnp.asarray(np.stack([as_lo, as_hi], axis=1), dtype=jnp.float32)  # (n_vs, 2)
    l_r = float(bounds.l_r)
    lo = (float(grid.lo[3]), float(grid.lo[4]))
    step = (grid.step(3), grid.step(4))
    last = (grid.n[3] - 1, grid.n[4] - 1)

    def node(value: Any, axis: int) -> Any:
        """Index of the speed node at ``value`` along speed axis 3 or 4."""
        k = axis - 3
        return jnp.clip(jnp.round((value - lo[k]) / step[k]).astype(jnp.int32), 0, last[k])

    def f(state: Any, control: Any, disturbance: Any) -> Any:
        """Relative dynamics (paper section 4.2) for one state (5,), control (beta, a_ego),
        disturbance (omega, a_sur)."""
        x, y, psi, ve, vs = state[0], state[1], state[2], state[3], state[4]
        beta, acc_ego = control[0], control[1]
        omega, acc_sur = disturbance[0], disturbance[1]
        yaw = ve / l_r * jnp.sin(beta)
        return jnp.stack([
            yaw * y + vs * jnp.cos(psi) - ve * jnp.cos(beta),
            -yaw * x + vs * jnp.sin(psi) - ve * jnp.sin(beta),
            omega - yaw,
            acc_ego,
            acc_sur,
        ])

    def input_sets(state: Any, beta_choices: Any) -> tuple[Any, Any]:
        """Candidate controls (K, 2) and disturbances (4, 2) at ``state``."""
        i_ve, i_vs = node(state[3], 3), node(state[4], 4)
        acc = a_ego[i_ve]
        controls = jnp.stack([jnp.stack([b, a]) for b in beta_choices for a in (acc[0], acc[1])])
        w = omega_max[i_vs]
        acs = a_sur[i_vs]
        disturbances = jnp.stack([jnp.stack([o, a]) for o in (-w, w) for a in (acs[0], acs[1])])
        return controls, disturbances

    def max_abs_f(state: Any) -> Any:
        bm = beta_max[node(state[3], 3)]
        betas = tuple(bm * s for s in np.linspace(-1.0, 1.0, 9))
        controls, disturbances = input_sets(state, betas)
        flows = jax.vmap(lambda u: jax.vmap(lambda d: jnp.abs(f(state, u, d)))(disturbances))(
            controls)  # (K, 4, 5)
        return flows.max(axis=(0, 1))

    class RelativeGame(hj.Dynamics):  # type: ignore[misc,name-defined]
        """The relative model as an hj_reachability game: ego maximises, surrounding minimises."""

        def __init__(self) -> None:
            wide = hj.sets.Box(jnp.array([-1.0, -10.0]), jnp.array([1.0, 10.0]))  # unused
            super().__init__("max", "min", wide, wide)

        def __call__(self, state: Any, control: Any, disturbance: Any, time: Any) -> Any:
            return f(state, control, disturbance)

        def optimal_control_and_disturbance(self, state: Any, time: Any, grad: Any) -> Any:
            zero = jnp.zeros(2)

            def pf(beta: float) -> Any:
                return grad @ f(state, jnp.stack([jnp.asarray(beta), 0.0]), zero)

            g_plus, g_minus, g_zero = pf(math.pi / 2), pf(-math.pi / 2), pf(0.0)
            a_coef = 0.5 * (g_plus - g_minus)
            b_coef = g_zero - 0.5 * (g_plus + g_minus)
            bm = beta_max[node(state[3], 3)]
            best = jnp.clip(jnp.arctan2(a_coef, b_coef), -bm, bm)
            controls, disturbances = input_sets(state, (-bm, best, bm))
            table = jax.vmap(lambda u: jax.vmap(lambda d: grad @ f(state, u, d))(disturbances))(
                controls)  # (K, 4)
            k = jnp.argmax(table.min(axis=1))
            return controls[k], disturbances[jnp.argmin(table[k])]

        def partial_max_magnitudes(self, state: Any, time: Any, value: Any, box: Any) -> Any:
            return max_abs_f(state)

    return RelativeGame(), max_abs_f


def solve_reference(
    config: BrsConfig, grid: Grid, *, progress: bool = True, chunk_s: float = 0.05
) -> tuple[FloatArray, dict[str, Any]]:
    """V [m] at time-to-go ``config.horizon_s`` on ``grid`` (shape grid.shape) solved by
    hj_reachability (module doc), and facts of the solve (versions, seconds, chunks)."""
    jax = importlib.import_module("jax")
    jnp = importlib.import_module("jax.numpy")
    hj = importlib.import_module("hj_reachability")
    from tqdm import tqdm

    game, max_abs_f = build_game(config, grid)
    boundary = (hj.boundary_conditions.extrapolate,) * 5
    hj_grid = hj.Grid.from_lattice_parameters_and_boundary_conditions(
        hj.sets.Box(jnp.asarray(grid.lo, dtype=jnp.float32),
                    jnp.asarray(grid.hi, dtype=jnp.float32)),
        grid.shape, boundary_conditions=boundary)
    states = hj_grid.states
    alpha = jax.jit(jax.vmap(max_abs_f))(states.reshape(-1, 5)).reshape(states.shape)
    target = jnp.asarray(target_values(grid, config.vehicle_length_m, config.vehicle_width_m),
                         dtype=jnp.float32)

    def fixed_alpha(*_: Any) -> Any:
        return alpha

    def min_with_target(_t: Any, v: Any) -> Any:
        return jnp.minimum(v, target)

    settings = hj.SolverSettings(  # hj_reachability's own name (not ours, SolverConfig)
        upwind_scheme=hj.finite_differences.upwind_first.ENO2,
        artificial_dissipation_scheme=fixed_alpha,
        time_integrator=hj.time_integration.second_order_total_variation_diminishing_runge_kutta,
        value_postprocessor=min_with_target,
        CFL_number=float(config.solver.cfl),
    )
    horizon = float(config.horizon_s)
    chunks = max(1, math.ceil(horizon / chunk_s - 1e-9))
    times = np.linspace(0.0, -horizon, chunks + 1)
    values = target
    start, cpu_start = time.perf_counter(), time.process_time()
    bar = tqdm(total=chunks, desc="hj_reachability solve", unit="chunk", disable=not progress,
               postfix={"tau_s": 0.0})
    try:
        for t0, t1 in itertools.pairwise(times):
            values = hj.step(settings, game, hj_grid, float(t0), values, float(t1),
                             progress_bar=False)
            values.block_until_ready()
            bar.set_postfix(tau_s=f"{-t1:.2f}")
            bar.update(1)
    finally:
        bar.close()
    result = np.asarray(values, dtype=np.float64)
    info = {
        "solver": "hj_reachability",
        "hj_reachability_version": str(getattr(hj, "__version__", "?")),
        "jax_version": str(jax.__version__),
        "scheme": "ENO2, TVD-RK2, Lax-Friedrichs (alpha fixed per node), min with target",
        "cfl": float(config.solver.cfl),
        "horizon_s": horizon,
        "chunks": chunks,
        "solve_s": time.perf_counter() - start,
        "solve_cpu_s": time.process_time() - cpu_start,
        "finite": bool(np.isfinite(result).all()),
    }
    return result, info
