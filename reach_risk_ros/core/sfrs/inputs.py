"""Input probabilities of the prediction-based SFRS (eqs. u, u-assist, u-betas-assist).

``mode_cell_probabilities``: exact cell integrals of each maneuver's bivariate normal with its
sigmas scaled by each beta, [steps, modes, betas, nu]. ``mixture_input_probabilities``: the
sum over maneuvers (weights lambda_m^k) and betas (belief b(beta)), [steps, nu]
(eq. u-betas-assist, state independent). ``normalised_input_table``: eq. (u), the mixture
restricted to the inputs admissible in each velocity pair and renormalised, [nw, nu].
``psrs_input_tables``: all of it from a prediction, on the CPU through the compiled
``fast_inputs.mixture_tables`` (same values; the torch functions stay the reference and run
on other devices).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import chain

import numpy as np
import torch
from numba import njit
from numpy.typing import NDArray

from reach_risk_ros.core.sfrs.bvn import rectangle_probabilities
from reach_risk_ros.core.sfrs.errors import PredictionError
from reach_risk_ros.core.sfrs.fast_inputs import mixture_tables
from reach_risk_ros.core.sfrs.grid import SfrsGrid
from reach_risk_ros.core.types import AccelPrediction

#: Admissible input mass of a velocity pair at or below which eq. (u) is not renormalised but
#: the nearest-input fallback is used. The cell integrals are differences of CDFs, accurate to
#: about 1e-15 absolute; renormalising a mass below 1e-12 would turn that rounding noise into
#: O(1) probabilities (found by hypothesis: sigma_y = 0.008 left some pairs 1e-300 of mass).
ADMISSIBLE_MASS_FLOOR = 1e-12

_FIELDS = ("probability", "mu_ax", "mu_ay", "sigma_ax", "sigma_ay", "rho")


#: PredictionError messages by ``_validation_code`` (0: valid), in the order they are checked
_PROBLEMS = ("", "prediction for object {object_id} is not finite",
             "negative maneuver probability or sigma in prediction",
             "correlation |rho| > 1 in prediction",
             "maneuver probabilities of a step sum to 0",
             "maneuver probabilities of a step sum to infinity")


@njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
def _validation_code(t: NDArray[np.float64], total: NDArray[np.float64]) -> int:
    """First problem of prediction parameters t [6, modes, steps] (``_PROBLEMS`` index): a
    non-finite value, a negative probability or sigma, |rho| > 1, a step whose probabilities
    sum to <= 0, one whose sum overflows. ``total`` [steps] receives the per-step sums of the
    probabilities, added mode after mode as numpy's ``t[0].sum(axis=0)`` adds them (the same
    bits, ``test_inputs.py``)."""
    fields, modes, steps = t.shape
    for f in range(fields):
        for m in range(modes):
            for k in range(steps):
                if not math.isfinite(t[f, m, k]):
                    return 1
    for f in (0, 3, 4):
        for m in range(modes):
            for k in range(steps):
                if t[f, m, k] < 0.0:
                    return 2
    for m in range(modes):
        for k in range(steps):
            if abs(t[5, m, k]) > 1.0:
                return 3
    zero = False
    overflow = False
    for k in range(steps):
        step_total = t[0, 0, k]
        for m in range(1, modes):
            step_total += t[0, m, k]
        total[k] = step_total
        zero = zero or step_total <= 0.0
        overflow = overflow or not math.isfinite(step_total)
    if zero:
        return 4
    return 5 if overflow else 0


def warm_up() -> int:
    """Compile (or load numba's on-disk cache of) ``_validation_code`` now, not on the first
    prediction a node receives; returns its code for a valid one-mode, one-step input (0)."""
    t = np.zeros((6, 1, 1))
    t[0] = 1.0
    return int(_validation_code(t, np.empty(1)))


def prediction_tensor(
    prediction: AccelPrediction, steps: int, dt_s: float, device: torch.device,
    keep_extra: bool = False,
) -> torch.Tensor:
    """Validated prediction parameters as a tensor [6, modes, steps] (order of ``_FIELDS``);
    ``keep_extra``: keep every step the prediction has (at least ``steps``, all modes cut to the
    shortest), for the age alignment of ``monitor.aligned_prediction``.

    Maneuver probabilities are renormalised per step. Raises PredictionError when the
    prediction has no modes, a different dt, fewer than ``steps`` steps, non-finite values,
    a negative sigma, |rho| > 1 or a step whose maneuver probabilities sum to 0.
    """
    if not prediction.modes:
        raise PredictionError(f"prediction for object {prediction.object_id} has no modes")
    if not math.isclose(prediction.dt_s, dt_s, rel_tol=1e-6, abs_tol=1e-9):
        raise PredictionError(
            f"prediction dt {prediction.dt_s} s differs from the SFRS step {dt_s} s"
        )
    values = [[getattr(mode, f) for f in _FIELDS] for mode in prediction.modes]
    lengths = [len(v) for row in values for v in row]
    shortest = min(lengths)
    if shortest < steps:
        raise PredictionError(
            f"prediction for object {prediction.object_id} has fewer than {steps} steps"
        )
    keep = shortest if keep_extra else steps
    if max(lengths) == keep:  # every field as long as kept (the predictor's messages)
        flat = np.fromiter(chain.from_iterable(chain.from_iterable(values)), np.float64,
                           len(lengths) * keep)
        t = np.ascontiguousarray(flat.reshape(len(values), len(_FIELDS), keep).transpose(1, 0, 2))
    else:  # cut every field to the kept steps; [modes, 6, keep] -> [6, modes, keep]
        values = [[v[:keep] for v in row] for row in values]
        t = np.ascontiguousarray(np.array(values, dtype=np.float64).transpose(1, 0, 2))
    # the checks in one compiled pass (seven numpy reductions and an errstate cost about
    # 25 us per vehicle, issue 14); the same conditions in the same order
    total = np.empty(keep)
    problem = _PROBLEMS[_validation_code(t, total)]
    if problem:
        raise PredictionError(problem.format(object_id=prediction.object_id))
    t[0] = t[0] / total
    tensor = torch.from_numpy(t)
    return tensor if device.type == "cpu" else tensor.to(device)


def mode_cell_probabilities(
    params: torch.Tensor, grid: SfrsGrid, betas: Sequence[float]
) -> torch.Tensor:
    """Cell integrals of f_m^k(a1, a2, beta) (eq. PDF-beta) over every input cell.

    ``params``: [6, modes, steps] from ``prediction_tensor``; returns [steps, modes, nbeta, nu].
    """
    beta = torch.tensor(list(betas), dtype=torch.float64, device=params.device)
    mu_x = params[1].T[:, :, None].expand(-1, -1, len(beta))
    mu_y = params[2].T[:, :, None].expand(-1, -1, len(beta))
    s_x = params[3].T[:, :, None] * beta
    s_y = params[4].T[:, :, None] * beta
    rho = params[5].T[:, :, None].expand(-1, -1, len(beta))
    cells = rectangle_probabilities(
        grid.edges_ax, grid.edges_ay, mu_x=mu_x, mu_y=mu_y, sigma_x=s_x, sigma_y=s_y, rho=rho
    )
    return cells.reshape(*cells.shape[:3], grid.nu)


def mixture_input_probabilities(
    params: torch.Tensor, cells: torch.Tensor, belief: torch.Tensor
) -> torch.Tensor:
    """Eq. u-betas-assist: sum_m sum_beta lambda_m^k b(beta) P_cell, [steps, nu].

    ``cells``: [steps, modes, nbeta, nu]; ``belief``: [nbeta] summing to 1.
    """
    lam = params[0].T  # [steps, modes]
    return torch.einsum("sm,b,smbu->su", lam, belief, cells)


def mixture_mean(params: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Mixture mean acceleration per step (ax, ay), each [steps]."""
    lam = params[0]
    return (lam * params[1]).sum(0), (lam * params[2]).sum(0)


def normalised_input_table(
    grid: SfrsGrid,
    ptilde: torch.Tensor,
    mean_ax: torch.Tensor,
    mean_ay: torch.Tensor,
) -> torch.Tensor:
    """Eq. (u): p_i^u = ptilde^u / sum over admissible u of ptilde^u, per velocity pair.

    ``ptilde``: [steps, nu] (state independent), ``mean_ax``, ``mean_ay``: [steps] mixture
    means; returns [steps, nw, nu], rows summing to 1 over the admissible inputs. A velocity
    pair whose admissible inputs have a total probability of at most ``ADMISSIBLE_MASS_FLOOR``
    (only for a degenerate or very narrow prediction) takes the admissible input nearest to
    the mixture mean (in units of the input steps), the beta -> 0 limit of the paper.
    """
    adm = grid.admissible_f64  # [nw, nu]
    total = ptilde @ adm.T  # [steps, nw]
    usable = total > ADMISSIBLE_MASS_FLOOR
    inv = torch.where(usable, 1.0 / torch.where(usable, total, 1.0), 0.0)
    table = adm * ptilde[:, None, :] * inv[:, :, None]
    empty = (~usable).nonzero()
    if len(empty):
        c = grid.config
        k, w = empty[:, 0], empty[:, 1]
        dist = ((grid.input_ax_t[None, :] - mean_ax[k, None]) / c.ax_mps2.step) ** 2 + (
            (grid.input_ay_t[None, :] - mean_ay[k, None]) / c.ay_mps2.step
        ) ** 2
        dist = torch.where(grid.admissible[w], dist, math.inf)
        nearest = dist.argmin(dim=1)
        table[k, w] = 0.0
        table[k, w, nearest] = 1.0
    return table


@dataclass(frozen=True)
class InputTables:
    """Eq. (u) in factored form for the fast path, [steps] of them.

    p_i^u(k) = admissible[w, u] * ptilde[k, u] / sum_u' admissible[w, u'] * ptilde[k, u'],
    evaluated by the propagator only for the velocity pairs w that carry probability. In the
    steps of ``fallback_steps`` some velocity pair has no admissible mass (at most
    ``ADMISSIBLE_MASS_FLOOR``) and takes the nearest-input fallback; ``explicit`` holds the full
    table [nw, nu] of such a step where it was built (``input_tables(build_explicit=True)``).
    The compiled kernel evaluates the fallback rows itself and needs no explicit tables; the
    torch path builds a missing one with ``dense``. ``ptilde``: [steps, nu].
    """

    ptilde: torch.Tensor
    explicit: dict[int, torch.Tensor]
    mean_ax: torch.Tensor
    mean_ay: torch.Tensor
    fallback_steps: tuple[int, ...] = ()
    #: ``position_rounding: mean_offset`` only: the conditional mean acceleration of each input
    #: cell, E[a | a in cell u] under the mixture, [steps, nu] (``moments.psrs_mean_tables``);
    #: None: the inputs act at their cell centres
    abar_x: torch.Tensor | None = None
    abar_y: torch.Tensor | None = None
    #: ``mean_offset`` only: the variance of a within each input cell [(m/s^2)^2], [steps, nu]
    avar_x: torch.Tensor | None = None
    avar_y: torch.Tensor | None = None

    @property
    def steps(self) -> int:
        """Number of steps."""
        return int(self.ptilde.shape[0])

    def dense(self, grid: SfrsGrid) -> torch.Tensor:
        """The full tables [steps, nw, nu] (for the dense reference and tests)."""
        return normalised_input_table(grid, self.ptilde, self.mean_ax, self.mean_ay)


def input_tables(
    grid: SfrsGrid,
    ptilde: torch.Tensor,
    mean_ax: torch.Tensor,
    mean_ay: torch.Tensor,
    *,
    build_explicit: bool = True,
) -> InputTables:
    """Factored eq. (u) tables; same values as ``normalised_input_table``, cheaper to build.

    Every velocity pair has at least one admissible input (checked by the grid), so the
    admissible mass can fall to ``ADMISSIBLE_MASS_FLOOR`` only where ``ptilde`` does; only
    then are totals computed. ``build_explicit=False`` (the compiled CPU path) only lists the
    fallback steps: building their [nw, nu] tables cost more than the propagation's own
    evaluation of the few fallback rows it meets.
    """
    explicit: dict[int, torch.Tensor] = {}
    fallback: tuple[int, ...] = ()
    if bool((ptilde <= ADMISSIBLE_MASS_FLOOR).any()):
        total = ptilde @ grid.admissible_f64.T  # [steps, nw]
        bad = (total <= ADMISSIBLE_MASS_FLOOR).any(dim=1)
        fallback = tuple(bad.nonzero().flatten().tolist())
        if fallback and build_explicit:
            full = normalised_input_table(grid, ptilde, mean_ax, mean_ay)
            for k in fallback:
                explicit[k] = full[k]
    return InputTables(ptilde, explicit, mean_ax, mean_ay, fallback)


def _compiled_edges(
    grid: SfrsGrid, params: torch.Tensor, compiled: bool
) -> tuple[np.ndarray, np.ndarray, bool] | None:
    """Edges for the compiled kernel when it applies (CPU tensors), else None: (finite edges x,
    finite edges y, bounded). Open-ended outer cells: the inner edges; bounded cells
    (``input_cells: bounded``): all edges, the kernel's open outer ring is dropped after."""
    edges_x, edges_y = grid.edges_ax, grid.edges_ay
    if not (compiled and params.device.type == "cpu" and edges_x.device.type == "cpu"):
        return None
    ex = edges_x.numpy()
    ey = edges_y.numpy()
    if ex.shape[0] < 3 or ey.shape[0] < 3:
        return None
    if ex[0] == -math.inf and ex[-1] == math.inf and ey[0] == -math.inf and ey[-1] == math.inf:
        return np.ascontiguousarray(ex[1:-1]), np.ascontiguousarray(ey[1:-1]), False
    if bool(np.isfinite(ex).all() and np.isfinite(ey).all()):
        return np.ascontiguousarray(ex), np.ascontiguousarray(ey), True
    return None


def _compiled_mixture(
    params: torch.Tensor, betas: Sequence[float], belief: np.ndarray,
    edges: tuple[np.ndarray, np.ndarray, bool],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``fast_inputs.mixture_tables``: (ptilde [steps, nu], mean_ax, mean_ay [steps])."""
    steps = params.shape[2]
    nx, ny = edges[0].shape[0] + 1, edges[1].shape[0] + 1
    ptilde = np.empty((steps, nx * ny))
    mean_ax = np.empty(steps)
    mean_ay = np.empty(steps)
    mixture_tables(
        np.ascontiguousarray(params.detach().numpy(), dtype=np.float64),
        np.asarray(betas, dtype=np.float64).reshape(-1),
        np.ascontiguousarray(belief, dtype=np.float64),
        edges[0], edges[1], ptilde, mean_ax, mean_ay,
    )
    if edges[2]:  # bounded cells: drop the open ring outside the input range
        ptilde = np.ascontiguousarray(ptilde.reshape(steps, nx, ny)[:, 1:-1, 1:-1]
                                      .reshape(steps, -1))
    return ptilde, mean_ax, mean_ay


def psrs_input_tables(
    grid: SfrsGrid,
    params: torch.Tensor,
    betas: Sequence[float],
    belief: torch.Tensor,
    compiled: bool = True,
    *,
    build_explicit: bool = True,
) -> InputTables:
    """Eq. (u) tables of a prediction: cell integrals, mixture (eq. u-betas-assist), means.

    ``params``: [6, modes, steps] from ``prediction_tensor`` (exactly ``grid.steps`` steps);
    ``belief``: [nbeta]. On the CPU (open-ended or bounded input cells) the compiled kernel
    computes ``ptilde`` and the means in one call; otherwise, or with
    ``compiled=False``, the torch functions of this module. Both agree to 1e-14 (tests).
    ``build_explicit``: as in ``input_tables``.
    """
    edges = _compiled_edges(grid, params, compiled)
    if edges is not None:
        ptilde, mean_ax, mean_ay = _compiled_mixture(
            params, betas, belief.detach().cpu().numpy(), edges)
        return input_tables(
            grid, torch.from_numpy(ptilde), torch.from_numpy(mean_ax),
            torch.from_numpy(mean_ay), build_explicit=build_explicit,
        )
    cells = mode_cell_probabilities(params, grid, betas)
    ptilde_t = mixture_input_probabilities(params, cells, belief)
    mean_ax_t, mean_ay_t = mixture_mean(params)
    return input_tables(grid, ptilde_t, mean_ax_t, mean_ay_t, build_explicit=build_explicit)


def maneuver_mixture_per_beta(
    grid: SfrsGrid, params: torch.Tensor, betas: Sequence[float], compiled: bool = True
) -> torch.Tensor:
    """sum_m lambda_m^k P_cell(beta) for each beta separately (eq. u-assist), [steps, nbeta, nu]
    (the belief update needs each beta's own input probabilities). Compiled on the CPU as
    ``psrs_input_tables``; the torch path otherwise."""
    edges = _compiled_edges(grid, params, compiled)
    if edges is not None:
        one = np.ones(1)
        return torch.from_numpy(np.stack(
            [_compiled_mixture(params, (beta,), one, edges)[0] for beta in betas], axis=1))
    cells = mode_cell_probabilities(params, grid, betas)  # [steps, modes, nbeta, nu]
    return torch.einsum("sm,smbu->sbu", params[0].T, cells)
