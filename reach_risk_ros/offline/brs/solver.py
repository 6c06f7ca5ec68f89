"""Level-set solver of the HJI PDE for the backward reachable tube (paper eq. HJI).

In time-to-go tau = -t the value obeys V_tau = H(x, grad V) with V(x, 0) = l(x) (the target
function), and the tube is kept by V <- min(V, l) after every step (``min with target``), so that
V(x, tau) = the worst-case (over the surrounding's inputs) best (over the ego's inputs) smallest l
along the trajectory within tau. BRT(tau) = {V <= 0}.

Discretisation (Osher & Fedkiw, Level Set Methods, ch. 3-5 and 14):

* spatial derivatives: second-order ENO (ENO2) one-sided differences per axis,
  D-_i = (Delta_{i-1/2} + s_{i-1/2} / 2) / h and D+_i = (Delta_{i+1/2} - s_{i+1/2} / 2) / h, where
  Delta are first undivided differences and s_{i+1/2} the second undivided difference of smaller
  magnitude among those at i and i+1;
* numerical Hamiltonian: Lax-Friedrichs,
  rate = H(x, (D+ + D-) / 2) + sum_i alpha_i (D+_i - D-_i) / 2,
  alpha_i >= max over inputs of |f_i| (local in the state; the sign is + because the equation runs
  forward in tau);
* time: TVD Runge-Kutta of order 2 (Heun) or 3 (Shu-Osher), fixed step
  dt = T / ceil(T / dt_cfl), dt_cfl = cfl / max_x sum_i alpha_i / h_i.

Boundaries: ghost nodes by linear extrapolation on every face (the first difference continues,
the second difference is zero), i.e. the value is assumed to continue linearly outside the grid.
Where characteristics enter through a face that assumption decides the values near it; the speed
faces are handled by the problem (``RelativeProblem.speed_boundary``) and any axis can be padded
so that the stored region lies away from the faces (``brs compute``).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol, cast

import numpy as np
import torch
from numpy.typing import NDArray

from reach_risk_ros.core.brs.errors import BrsConfigError, SolveCheckpointError
from reach_risk_ros.core.brs.grid import Grid

Tensor = torch.Tensor
INTEGRATORS: tuple[str, ...] = ("rk2", "rk3")
SCHEMES: tuple[str, ...] = ("lf", "sl_speed")
DTYPES: dict[str, torch.dtype] = {"float32": torch.float32, "float64": torch.float64}


class HamiltonianProblem(Protocol):
    """What the solver needs from a problem: H and the Lax-Friedrichs dissipation bounds."""

    @property
    def grid(self) -> Grid: ...

    def coefficients(self, dtype: torch.dtype, device: torch.device) -> dict[str, Tensor]:
        """Broadcastable state-dependent tensors, computed once."""
        ...

    def hamiltonian(self, c: dict[str, Tensor], p: Sequence[Tensor]) -> Tensor:
        """H(x, p) on the grid; ``p[i]`` has the grid's shape."""
        ...

    def dissipation(self, c: dict[str, Tensor]) -> tuple[Tensor, ...]:
        """alpha_i(x) >= max over inputs of |f_i(x, u, d)|, broadcastable to the grid."""
        ...


@dataclass(frozen=True)
class SolverConfig:
    """Solver options. ``cfl`` in (0, 1]; ``integrator`` rk2 | rk3; ``dtype`` float32 | float64;
    ``device`` a torch device string; ``checkpoint_every_steps`` (0 = never); ``compile``: fuse
    one time step with ``torch.compile`` (about 30 s to compile, about 7x faster per step on the
    paper grid on CPU; needs a C++ compiler). ``scheme``: ``lf`` (ENO2 + Lax-Friedrichs on every
    axis, this module) or ``sl_speed`` (Strang splitting: ENO2 + Lax-Friedrichs on the position
    axes, an exact semi-Lagrangian step along the two speed axes, ``offline/brs/split.py``).
    ``godunov_axis``: an axis that gets Godunov's flux instead of Lax-Friedrichs dissipation
    (``lax_friedrichs_rate``; the relative model supports 2, psi_rel), None = none."""

    cfl: float = 0.75
    integrator: str = "rk2"
    dtype: str = "float32"
    device: str = "cpu"
    checkpoint_every_steps: int = 25
    compile: bool = False
    scheme: str = "lf"
    godunov_axis: int | None = None

    def __post_init__(self) -> None:
        if not 0.0 < self.cfl <= 1.0:
            raise BrsConfigError(f"cfl must be in (0, 1], got {self.cfl}")
        if self.integrator not in INTEGRATORS:
            raise BrsConfigError(f"integrator must be one of {INTEGRATORS}, got {self.integrator}")
        if self.dtype not in DTYPES:
            raise BrsConfigError(f"dtype must be one of {tuple(DTYPES)}, got {self.dtype}")
        if self.scheme not in SCHEMES:
            raise BrsConfigError(f"scheme must be one of {SCHEMES}, got {self.scheme!r}")
        if self.godunov_axis is not None and self.godunov_axis < 0:
            raise BrsConfigError(f"godunov_axis must be an axis index, got {self.godunov_axis}")
        if self.checkpoint_every_steps < 0:
            raise BrsConfigError("checkpoint_every_steps must be >= 0")

    def as_dict(self) -> dict[str, Any]:
        """Plain dict for the table metadata."""
        return asdict(self)


@dataclass
class SolveResult:
    """Solution: ``values`` (grid.shape) at the horizon, optional snapshots at ``snapshot_taus``
    [s] (each grid.shape), the step count and size [s], the wall time and the CPU time of this
    process (all threads) [s], and where the wall time went (``timings``, [s] per part; only the
    split scheme fills it)."""

    values: NDArray[np.float32] | NDArray[np.float64]
    steps: int
    dt_s: float
    seconds: float
    snapshot_taus: list[float] = field(default_factory=list)
    snapshots: list[NDArray[np.float64]] = field(default_factory=list)
    resumed_from_step: int = 0
    cpu_seconds: float = 0.0
    timings: dict[str, float] = field(default_factory=dict)


def eno2_derivatives(phi: Tensor, axis: int, h: float) -> tuple[Tensor, Tensor]:
    """Left/right ENO2 derivatives (D-, D+) of ``phi`` along ``axis`` (spacing ``h``).

    Ghost nodes by linear extrapolation: the boundary first difference is repeated and the second
    differences beyond the faces are zero. Both outputs have ``phi``'s shape.
    """
    n = phi.shape[axis]
    delta = torch.diff(phi, dim=axis)  # interfaces 1/2 .. n-3/2
    delta = torch.cat([delta.narrow(axis, 0, 1), delta, delta.narrow(axis, n - 2, 1)], dim=axis)
    # delta[k] is the difference across interface k - 1/2, k = 0..n.
    second = torch.diff(delta, dim=axis)  # node j = 0..n-1
    left = second.narrow(axis, 0, n - 1)
    right = second.narrow(axis, 1, n - 1)
    chosen = torch.where(left.abs() <= right.abs(), left, right)  # interfaces 1/2 .. n-3/2
    zero = torch.zeros_like(chosen.narrow(axis, 0, 1))
    chosen = torch.cat([zero, chosen, zero], dim=axis)  # interfaces -1/2 .. n-1/2
    d_minus = (delta.narrow(axis, 0, n) + 0.5 * chosen.narrow(axis, 0, n)) / h
    d_plus = (delta.narrow(axis, 1, n) - 0.5 * chosen.narrow(axis, 1, n)) / h
    return d_minus, d_plus


def godunov_along_axis(
    hamiltonian: Callable[[Sequence[Tensor]], Tensor],
    kinks: Sequence[Tensor],
    centred: Sequence[Tensor],
    *,
    axis: int,
    d_minus: Tensor,
    d_plus: Tensor,
) -> Tensor:
    """Godunov's numerical Hamiltonian along one axis, the other components centred.

    For V_tau = H(p) (H = -Hhat of phi_t + Hhat = 0): max of H over p_axis in [D-, D+] where
    D- <= D+, min over [D+, D-] otherwise (Osher & Fedkiw section 5.3.3). ``kinks`` are the
    points where H is not smooth in p_axis (the candidates besides the two ends); between them
    H must be convex or concave (then the extremum is at an end or a kink).
    """
    lo = torch.minimum(d_minus, d_plus)
    hi = torch.maximum(d_minus, d_plus)
    upper: Tensor | None = None
    lower: Tensor | None = None
    for candidate in (d_minus, d_plus, *(torch.clamp(k, lo, hi) for k in kinks)):
        p = list(centred)
        p[axis] = candidate
        value = hamiltonian(p)
        upper = value if upper is None else torch.maximum(upper, value)
        lower = value if lower is None else torch.minimum(lower, value)
    assert upper is not None
    assert lower is not None
    return torch.where(d_minus <= d_plus, upper, lower)


def lax_friedrichs_rate(
    problem: HamiltonianProblem,
    coefficients: dict[str, Tensor],
    alphas: Sequence[Tensor],
    phi: Tensor,
    steps: Sequence[float],
    *,
    godunov_axis: int | None = None,
) -> Tensor:
    """dV/dtau on the grid: H(x, (D+ + D-)/2) + sum_i alpha_i (D+_i - D-_i) / 2.

    With ``godunov_axis`` that axis gets Godunov's flux (``godunov_along_axis``, kinks from
    ``problem.flux_kinks``) instead of the Lax-Friedrichs dissipation (the other axes keep it;
    the mixed flux stays monotone because alpha_i bounds |dH/dp_i| at every p_axis).
    """
    centred = []
    dissipation = torch.zeros_like(phi)
    one_sided: tuple[Tensor, Tensor] | None = None
    for axis, h in enumerate(steps):
        d_minus, d_plus = eno2_derivatives(phi, axis, h)
        centred.append(0.5 * (d_minus + d_plus))
        if axis == godunov_axis:
            one_sided = (d_minus, d_plus)
        else:
            dissipation = dissipation + alphas[axis] * (0.5 * (d_plus - d_minus))
        del d_minus, d_plus
    if godunov_axis is None or one_sided is None:
        return problem.hamiltonian(coefficients, centred) + dissipation
    kinks = cast(Any, problem).flux_kinks(coefficients, centred, godunov_axis)
    flux = godunov_along_axis(
        lambda p: problem.hamiltonian(coefficients, p), kinks, centred, axis=godunov_axis,
        d_minus=one_sided[0], d_plus=one_sided[1],
    )
    return flux + dissipation


def cfl_time_step(alphas: Sequence[Tensor], steps: Sequence[float], cfl: float) -> float:
    """dt_cfl = cfl / max_x sum_i alpha_i(x) / h_i [s]."""
    total: Tensor | float = 0.0
    for alpha, h in zip(alphas, steps, strict=True):
        total = total + alpha / h
    rate = float(torch.as_tensor(total).max())
    if not math.isfinite(rate) or rate <= 0.0:
        raise BrsConfigError(f"CFL rate {rate} is not a positive number")
    return cfl / rate


def settings_fingerprint(payload: dict[str, Any]) -> str:
    """sha256 of a JSON-serialisable description of a solve (for checkpoints)."""
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def _save_checkpoint(path: Path, phi: Tensor, step: int, fingerprint: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"phi": phi.cpu(), "step": step, "fingerprint": fingerprint}, tmp)
    os.replace(tmp, path)


def _load_checkpoint(path: Path, fingerprint: str) -> tuple[Tensor, int]:
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many kinds on a damaged file
        raise SolveCheckpointError(
            f"checkpoint {path} cannot be read ({err}); delete it to start over"
        ) from err
    if payload.get("fingerprint") != fingerprint:
        raise SolveCheckpointError(
            f"checkpoint {path} belongs to a different solve (settings differ); delete it or "
            "pass another --checkpoint path"
        )
    return payload["phi"], int(payload["step"])


def solve(
    problem: HamiltonianProblem,
    target: NDArray[np.float64] | NDArray[np.float32],
    horizon_s: float,
    settings: SolverConfig,
    *,
    snapshot_taus: Sequence[float] = (),
    checkpoint_path: Path | None = None,
    fingerprint: str = "",
    progress: bool = True,
    on_step: Callable[[int, int], None] | None = None,
    cropped: tuple[tuple[int, int], ...] | None = None,
) -> SolveResult:
    """Backward reachable tube V(x, horizon_s) from target values ``target`` (grid.shape).

    ``snapshot_taus``: times-to-go [s] at which copies of V are kept (rounded to the step grid).
    With ``checkpoint_path`` the state is saved every ``settings.checkpoint_every_steps`` steps
    and an existing checkpoint with the same ``fingerprint`` is resumed. ``cropped``: (below,
    above) nodes per axis that the caller cuts off (``compute.crop_padding``); the split scheme
    then solves v_sur nodes only while the kept ones depend on them (``split.speed_windows``:
    the kept values and snapshots are the same bit for bit, the cut-off ones NaN); ``lf``
    solves every node.
    """
    from tqdm import tqdm

    if settings.godunov_axis is not None and not hasattr(problem, "flux_kinks"):
        raise BrsConfigError("godunov_axis needs a problem with flux_kinks (RelativeProblem)")
    if settings.scheme == "sl_speed":
        from reach_risk_ros.offline.brs.split import solve_split

        if not hasattr(problem, "position_hamiltonian"):
            raise BrsConfigError("scheme sl_speed needs the 5D relative problem (RelativeProblem)")
        return solve_split(
            cast(Any, problem), target, horizon_s, settings, snapshot_taus=snapshot_taus,
            checkpoint_path=checkpoint_path, fingerprint=fingerprint, progress=progress,
            on_step=on_step,
            keep_v_sur=None if cropped is None else (
                cropped[4][0], problem.grid.shape[4] - cropped[4][1]),
        )
    grid = problem.grid
    if tuple(target.shape) != grid.shape:
        raise BrsConfigError(f"target shape {target.shape} != grid shape {grid.shape}")
    if not horizon_s > 0.0:
        raise BrsConfigError(f"horizon must be > 0 s, got {horizon_s}")
    if settings.godunov_axis is not None and not hasattr(problem, "flux_kinks"):
        raise BrsConfigError("godunov_axis needs a problem with flux_kinks (RelativeProblem)")
    dtype = DTYPES[settings.dtype]
    device = torch.device(settings.device)
    started = time.perf_counter()
    started_cpu = time.process_time()
    with torch.inference_mode():
        coefficients = problem.coefficients(dtype, device)
        alphas = problem.dissipation(coefficients)
        steps_h = grid.steps
        dt_cfl = cfl_time_step(alphas, steps_h, settings.cfl)
        n_steps = max(1, math.ceil(horizon_s / dt_cfl - 1e-9))
        dt = horizon_s / n_steps
        target_t = torch.as_tensor(np.asarray(target), dtype=dtype, device=device)
        phi = target_t.clone()
        start_step = 0
        if checkpoint_path is not None and checkpoint_path.exists():
            loaded, start_step = _load_checkpoint(checkpoint_path, fingerprint)
            phi = loaded.to(device=device, dtype=dtype)
        snapshot_steps = {round(t / dt): t for t in snapshot_taus}
        snapshots: dict[int, NDArray[np.float64]] = {}
        if 0 in snapshot_steps:
            snapshots[0] = target_t.cpu().double().numpy()

        def rate(values: Tensor) -> Tensor:
            return lax_friedrichs_rate(
                problem, coefficients, alphas, values, steps_h,
                godunov_axis=settings.godunov_axis,
            )

        def time_step(values: Tensor) -> Tensor:
            """One TVD-RK step of size dt followed by the min with the target."""
            if settings.integrator == "rk2":
                stage = values + dt * rate(values)
                nxt = 0.5 * values + 0.5 * (stage + dt * rate(stage))
            elif settings.integrator == "rk3":
                stage = values + dt * rate(values)
                stage = 0.75 * values + 0.25 * (stage + dt * rate(stage))
                nxt = values / 3.0 + (2.0 / 3.0) * (stage + dt * rate(stage))
            else:
                raise BrsConfigError(f"unknown integrator {settings.integrator!r}")
            return torch.minimum(nxt, target_t)

        step_fn: Callable[[Tensor], Tensor] = time_step
        if settings.compile:
            step_fn = torch.compile(time_step, dynamic=False)

        bar = tqdm(
            total=n_steps, initial=start_step, desc="HJI solve", unit="step", disable=not progress
        )
        for step in range(start_step, n_steps):
            phi = step_fn(phi)
            done = step + 1
            if done in snapshot_steps:
                snapshots[done] = phi.cpu().double().numpy()
            if (
                checkpoint_path is not None
                and settings.checkpoint_every_steps > 0
                and done % settings.checkpoint_every_steps == 0
                and done < n_steps
            ):
                _save_checkpoint(checkpoint_path, phi, done, fingerprint)
            bar.update(1)
            if on_step is not None:
                on_step(done, n_steps)
        bar.close()
        values = phi.cpu().numpy()
    ordered = sorted(snapshots)
    return SolveResult(
        values=values,
        steps=n_steps,
        dt_s=dt,
        seconds=time.perf_counter() - started,
        snapshot_taus=[k * dt for k in ordered],
        snapshots=[snapshots[k] for k in ordered],
        resumed_from_step=start_step,
        cpu_seconds=time.process_time() - started_cpu,
    )
