"""Scheme ``sl_speed``: the HJI solve split into position and speed sub-steps (issue 16).

The relative model's speeds obey v_ego' = a_ego, v_sur' = a_sur (paper section 4.2): they do
not depend on the other states and the inputs enter separably, so the Hamiltonian of the
paper's eq. HJI splits into H = H_pos(x, p1, p2, p3) + max_a p4 a_ego + min_a p5 a_sur
(``RelativeProblem.position_hamiltonian``, ``speed_accelerations``). One macro step of length
dt_v (Strang splitting, second order in dt_v) is

    P(dt_v / 2)  S(dt_v)  P(dt_v / 2)

* P: the (x_rel, y_rel, psi_rel) equation V_tau = H_pos with the speeds frozen at each node's,
  ENO2 + Lax-Friedrichs + TVD-RK with dissipation only on the three position axes and CFL
  sub-steps (``solver.lax_friedrichs_rate`` restricted to those axes);
* S: the exact dynamic-programming step of the speed sub-game over dt_v,
  V(ve, vs, tau + dt_v) = max_{a_ego} min_{a_sur} V(ve + a_ego dt_v, vs + a_sur dt_v, tau),
  with V linearly interpolated between speed nodes (the shifted speed is clamped to the face:
  the ``saturate`` boundary). The inner min of a piecewise-linear function over the shift
  interval is exact from its end points and the nodes inside; the outer max is taken over the
  same candidates (at most a cell-size pessimism, never optimism). The ego commits first, so
  the discrete game favours the pursuer (conservative).

dt_v = h_v / |a_min| by default: braking, the decisive input of the collision game, then moves
exactly one node per step and the speed axes get no numerical dissipation at all (Lax-Friedrichs
there smooths the value's kinks by ~(alpha h tau)^(1/2), several m/s at 1 m/s nodes). Only an
accelerating player is interpolated (a shift of 0.6 node). The positional kinematics of the
splitting are exact for piecewise-constant accelerations (trapezoidal rule of the speed).
After every sub-step V <- min(V, l) (tube); l does not depend on the speeds, so S commutes with it.

The padded v_sur nodes (``pad_cells``, cut off before storing) only serve as the domain of
dependence of the stored ones: with ``keep_v_sur`` each macro step solves only the v_sur nodes
the stored ones still depend on, a range that shrinks by the speed sub-step's stencil per step
(``speed_windows``, which gives the argument why the stored values are the same bit for bit).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol, cast

import numpy as np
import torch
from numpy.typing import NDArray

from reach_risk_ros.core.brs.errors import BrsConfigError
from reach_risk_ros.core.brs.grid import Grid
from reach_risk_ros.offline.brs.solver import (
    DTYPES,
    SolverConfig,
    SolveResult,
    _load_checkpoint,
    _save_checkpoint,
    cfl_time_step,
    eno2_derivatives,
    godunov_along_axis,
)

Tensor = torch.Tensor
FloatArray = NDArray[np.float64]
SPEED_AXES: tuple[int, int] = (3, 4)


class SplitProblem(Protocol):
    """What the split scheme needs: the position Hamiltonian, the dissipation bounds (the
    first three are used) and the per-node acceleration limits of the two speed axes."""

    @property
    def grid(self) -> Grid: ...

    def coefficients(self, dtype: torch.dtype, device: torch.device) -> dict[str, Tensor]:
        """Broadcastable state-dependent tensors."""
        ...

    def position_hamiltonian(self, c: dict[str, Tensor], p: Sequence[Tensor]) -> Tensor:
        """H without the speed terms."""
        ...

    def dissipation(self, c: dict[str, Tensor]) -> tuple[Tensor, ...]:
        """alpha_i >= max |f_i| per axis."""
        ...

    def speed_accelerations(self) -> tuple[tuple[FloatArray, FloatArray], ...]:
        """((a_lo, a_hi) per v_ego node, (a_lo, a_hi) per v_sur node) [m/s^2]."""
        ...


def speed_step_length(grid: Grid, accelerations: Sequence[tuple[FloatArray, FloatArray]]) -> float:
    """Nominal dt_v [s]: the time in which the strongest braking moves one speed node."""
    candidates = []
    for axis, (a_lo, _) in zip(SPEED_AXES, accelerations, strict=True):
        brake = float(np.max(np.abs(a_lo)))
        if brake > 0.0:
            candidates.append(grid.step(axis) / brake)
    if not candidates:
        raise BrsConfigError("sl_speed needs a braking input on a speed axis")
    return min(candidates)


def shift_candidates(
    a_lo: FloatArray, a_hi: FloatArray, dt_s: float, h: float
) -> list[FloatArray]:
    """Candidate shifts [nodes] per node for one player: both ends of [a_lo, a_hi] dt / h and
    every whole node in between (clipped per node to its interval), each distinct array once;
    near-integers are snapped."""
    lo = np.asarray(a_lo, dtype=np.float64) * dt_s / h
    hi = np.asarray(a_hi, dtype=np.float64) * dt_s / h
    lo = np.where(np.abs(lo - np.round(lo)) < 1e-9, np.round(lo), lo)
    hi = np.where(np.abs(hi - np.round(hi)) < 1e-9, np.round(hi), hi)
    out = [lo, hi]
    for k in range(math.ceil(float(lo.min())), math.floor(float(hi.max())) + 1):
        shift = np.clip(float(k), lo, hi)
        if not any(np.array_equal(shift, kept) for kept in out):  # a repeat changes no extremum
            out.append(shift)
    return out


def interpolation_nodes(shift: FloatArray) -> tuple[NDArray[np.int64], FloatArray]:
    """(i0, w) of the linear interpolation at node index + shift, clamped to the axis: the
    value at node j is V[i0[j]] + w[j] (V[i0[j] + 1] - V[i0[j]]), so node j reads nodes
    i0[j] and i0[j] + 1 (both, also where w is 0 or 1)."""
    n = shift.shape[0]
    q = np.clip(np.arange(n) + shift, 0.0, n - 1.0)
    i0 = np.clip(np.floor(q).astype(np.int64), 0, n - 2)
    return i0, q - i0


class _Shift:
    """Linear interpolation of V at node index + shift (clamped to the axis) along ``axis``.

    ``window``: only the output nodes ``window[1]`` (a [lo, hi) range of the axis) are
    computed, from an input that holds the nodes from ``window[0]`` on (the solve that shrinks
    the v_sur range, ``speed_windows``); each output node reads the same two nodes with the same
    weight as without the window."""

    def __init__(self, shift: FloatArray, axis: int, ndim: int, dtype: torch.dtype,
                 device: torch.device, *,
                 window: tuple[int, tuple[int, int]] | None = None) -> None:
        i0, w = interpolation_nodes(shift)
        if window is not None:
            first, (lo, hi) = window
            i0, w = i0[lo:hi] - first, w[lo:hi]
            if i0.size and i0.min() < 0:
                raise ValueError(f"window {window} reads below its input's first node")
        shape = [1] * ndim
        shape[axis] = w.shape[0]
        self.axis = axis
        self.i0 = torch.as_tensor(i0, device=device)
        self.i1 = self.i0 + 1
        self.w = torch.as_tensor(w, dtype=dtype, device=device).reshape(shape)
        self.exact = bool(np.all((w == 0.0) | (w == 1.0)))

    def __call__(self, phi: Tensor) -> Tensor:
        lower = phi.index_select(self.axis, self.i0)
        upper = phi.index_select(self.axis, self.i1)
        return lower + self.w * (upper - lower)


CHUNK_AXIS = 3  # v_ego: the position step does not couple it
DTYPE_BYTES = {torch.float32: 4, torch.float64: 8}
NUMPY_DTYPES: dict[torch.dtype, type[np.floating[Any]]] = {
    torch.float32: np.float32, torch.float64: np.float64}


def _blocks(shape: Sequence[int], axis: int, max_nodes: int) -> list[slice]:
    """Slices along ``axis`` whose blocks hold at most ``max_nodes`` nodes (at least 1 slice)."""
    per_node = math.prod(shape) // shape[axis]
    width = max(1, max_nodes // max(per_node, 1))
    return [slice(k, min(k + width, shape[axis])) for k in range(0, shape[axis], width)]


def speed_windows(shifts: Sequence[FloatArray], keep: tuple[int, int],
                  n_macro: int) -> list[tuple[int, int]]:
    """The v_sur nodes [lo, hi) whose values after macro step m = 0 (the target) .. n_macro
    the solve needs so that the nodes ``keep`` ([lo, hi), the stored ones) are exact after
    n_macro steps: entry n_macro is ``keep``, entry m - 1 the nodes that the speed sub-step of
    macro step m reads for the nodes of entry m (``interpolation_nodes`` of every v_sur shift
    candidate ``shifts``), entry m included.

    Why computing only these nodes gives the stored values bit for bit: the padded v_sur nodes
    are not stored; they only serve as the domain of dependence of the stored ones. Within one
    macro step P(dt_v/2) S(dt_v) P(dt_v/2) the position sub-step P couples x, y, psi only (the
    speeds are frozen at each node: its coefficients, dissipation bounds, Godunov flux kinks and
    the min with the target are per node, its ENO2 stencils run along axes 0-2), so P maps the
    values at one (v_ego, v_sur) node to new values at the same node; the speed sub-step S gives
    node j the max-min over candidates of V[i0] + w (V[i0 + 1] - V[i0]), which reads v_sur
    nodes i0[j], i0[j] + 1 of each candidate only (the face clamps are part of i0 and w, so a
    face node inside a window keeps its saturated treatment). Every needed node is therefore
    computed from the same operands by the same element-wise operations (the same order of
    min / max over candidates, the same dt and dissipation, which are fixed before the first
    step from the whole grid), whether its neighbours along v_sur are computed or not. (That
    also assumes that torch computes an element-wise operation the same for any block shape or
    memory layout, as the blocked solve already does; test_split.py and the re-solved shipped
    table check it bit for bit, docs/brs/shipped_table.md.) A window one node too narrow
    would read a node that was not solved: the speed step refuses it. The windows only
    shrink: braking moves one node per step (dt_v = h / |a_min|) and accelerating 0.6 node, so
    S reads one node below and one above. With the shipped 10 + 6 pad cells (37 v_sur nodes,
    10 macro steps) the window loses one node per step at the bottom; its top stays at the
    46 m/s face for the first 4 steps (the face clamp is still part of the stored values'
    domain of dependence) and then loses one node per step: the position sub-steps run on 604
    instead of 740 node-layers (both halves of each macro step), 18 % fewer."""
    index = [interpolation_nodes(np.asarray(s, dtype=np.float64))[0] for s in shifts]
    lo, hi = keep
    out = [(lo, hi)]
    for _ in range(n_macro):
        below = min([lo, *(int(i0[lo:hi].min()) for i0 in index)])
        above = max([hi, *(int(i0[lo:hi].max()) + 2 for i0 in index)])
        lo, hi = below, above
        out.append((lo, hi))
    return out[::-1]


def _index(axis: int, block: slice) -> tuple[slice, ...]:
    return (slice(None),) * axis + (block,)


def _window(t: Tensor, window: tuple[int, int]) -> Tensor:
    """``t`` restricted to the v_sur nodes ``window`` ([lo, hi))."""
    return t[_index(SPEED_AXES[1], slice(*window))]


def _major(t: Tensor) -> Tensor:
    """V with v_sur as its first axis (contiguous): one v_sur node is a contiguous block."""
    return t.permute(SPEED_AXES[1], 0, 1, 2, 3).contiguous()


def _minor(t: Tensor) -> Tensor:
    """The inverse of ``_major`` (a view in the grid's axis order)."""
    return t.permute(1, 2, 3, 4, 0)


def _embed(values: Tensor, window: tuple[int, int], n: int,
           dtype: type[np.floating[Any]] = np.float64) -> NDArray[Any]:
    """The window's values on the whole v_sur axis (``dtype``), NaN outside it."""
    shape = list(values.shape)
    shape[SPEED_AXES[1]] = n
    out = np.full(shape, np.nan, dtype=dtype)
    out[_index(SPEED_AXES[1], slice(*window))] = values.cpu().numpy()
    return out


def _along(t: Tensor, axis: int, block: slice) -> Tensor:
    """``t`` restricted to ``block`` along ``axis`` if it varies there (else broadcast as is)."""
    if t.dim() > axis and t.shape[axis] > 1:
        return t[_index(axis, block)].contiguous()
    return t


def _keep_freed_memory() -> None:
    """glibc only: keep freed blocks of up to 32 MB in the heap instead of unmapping them.
    The solve frees and re-allocates the same temporaries every sub-step; with glibc's default
    trimming a third of its CPU time went to page faults (measured on the reduced study
    domain: 28 s system time of 80 s). No-op where there is no glibc."""
    import ctypes

    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.mallopt(-3, 32 * 2**20)  # M_MMAP_THRESHOLD [bytes]
        libc.mallopt(-1, 2**31 - 1)  # M_TRIM_THRESHOLD [bytes]
    except (OSError, AttributeError):
        return


def solve_split(
    problem: SplitProblem,
    target: NDArray[np.float64] | NDArray[np.float32],
    horizon_s: float,
    settings: SolverConfig,
    *,
    snapshot_taus: Sequence[float] = (),
    checkpoint_path: Path | None = None,
    fingerprint: str = "",
    progress: bool = True,
    on_step: Callable[[int, int], None] | None = None,
    position_block_bytes: int = 16 * 2**20,
    keep_v_sur: tuple[int, int] | None = None,
) -> SolveResult:
    """Backward reachable tube with the split scheme (module doc); same contract as
    ``solver.solve``. Steps count the position sub-steps; checkpoints (every macro step when
    ``checkpoint_every_steps`` > 0) and snapshots lie on macro-step boundaries. Both sub-steps
    run in blocks of at most about ``position_block_bytes`` (v_ego nodes for the position
    step, x nodes for the speed step; the same values as one block).

    ``keep_v_sur`` = (lo, hi): only the v_sur nodes lo..hi-1 are needed (the stored ones; the
    others are padding). Each macro step then solves only the nodes that those depend on
    (``speed_windows``: the v_sur range shrinks as the solve advances; the same values there bit
    for bit), the position step per v_sur node (one compiled shape for every window), and
    ``values`` and each snapshot are NaN outside the nodes that were exact at that time."""
    from tqdm import tqdm

    _keep_freed_memory()
    grid = problem.grid
    if grid.ndim != 5:
        raise BrsConfigError("sl_speed needs the 5D relative grid (speeds on axes 3 and 4)")
    if tuple(target.shape) != grid.shape:
        raise BrsConfigError(f"target shape {target.shape} != grid shape {grid.shape}")
    if not horizon_s > 0.0:
        raise BrsConfigError(f"horizon must be > 0 s, got {horizon_s}")
    dtype = DTYPES[settings.dtype]
    device = torch.device(settings.device)
    started = time.perf_counter()
    started_cpu = time.process_time()
    accelerations = problem.speed_accelerations()
    n_macro = max(1, math.ceil(horizon_s / speed_step_length(grid, accelerations) - 1e-9))
    dt_v = horizon_s / n_macro
    with torch.inference_mode():
        coefficients = problem.coefficients(dtype, device)
        alphas = problem.dissipation(coefficients)[:3]
        steps_h = grid.steps[:3]
        n_sub = max(1, math.ceil(0.5 * dt_v / cfl_time_step(alphas, steps_h, settings.cfl) - 1e-9))
        dt = 0.5 * dt_v / n_sub
        ego = [
            _Shift(s, SPEED_AXES[0], 5, dtype, device)
            for s in shift_candidates(*accelerations[0], dt_v, grid.step(SPEED_AXES[0]))
        ]
        sur_shifts = shift_candidates(*accelerations[1], dt_v, grid.step(SPEED_AXES[1]))
        sur = [_Shift(s, SPEED_AXES[1], 5, dtype, device) for s in sur_shifts]
        target_t = torch.as_tensor(np.asarray(target), dtype=dtype, device=device)
        n_vs = grid.shape[SPEED_AXES[1]]
        windows = [(0, n_vs)] * (n_macro + 1)
        if keep_v_sur is not None:
            if not 0 <= keep_v_sur[0] < keep_v_sur[1] <= n_vs:
                raise BrsConfigError(f"keep_v_sur {keep_v_sur} is not inside 0..{n_vs}")
            windows = speed_windows(sur_shifts, keep_v_sur, n_macro)
            windows = [(max(lo, 0), min(hi, n_vs)) for lo, hi in windows]
        shrinking = any(w != (0, n_vs) for w in windows)
        phi = target_t.clone()
        start = 0
        if checkpoint_path is not None and checkpoint_path.exists():
            loaded, start = _load_checkpoint(checkpoint_path, fingerprint)
            phi = loaded.to(device=device, dtype=dtype)
        phi = _window(phi, windows[start]).contiguous()
        snapshot_steps = {round(t / dt_v): t for t in snapshot_taus}
        snapshots: dict[int, NDArray[np.float64]] = {}
        if 0 in snapshot_steps:
            snapshots[0] = _embed(_window(target_t, windows[0]), windows[0], n_vs)

        g_axis = settings.godunov_axis

        def rate(values: Tensor, c: dict[str, Tensor], a: Sequence[Tensor]) -> Tensor:
            centred = []
            dissipation = torch.zeros_like(values)
            one_sided: tuple[Tensor, Tensor] | None = None
            for axis, h in enumerate(steps_h):
                d_minus, d_plus = eno2_derivatives(values, axis, h)
                centred.append(0.5 * (d_minus + d_plus))
                if axis == g_axis:
                    one_sided = (d_minus, d_plus)
                else:
                    dissipation = dissipation + a[axis] * (0.5 * (d_plus - d_minus))
            if g_axis is None or one_sided is None:
                return problem.position_hamiltonian(c, centred) + dissipation
            kinks = cast(Any, problem).flux_kinks(c, centred, g_axis)
            return dissipation + godunov_along_axis(
                lambda p: problem.position_hamiltonian(c, p), kinks, centred,
                axis=g_axis, d_minus=one_sided[0], d_plus=one_sided[1],
            )

        def position_block(values: Tensor, c: dict[str, Tensor], a: Sequence[Tensor],
                           target_block: Tensor) -> Tensor:
            if settings.integrator == "rk2":
                stage = values + dt * rate(values, c, a)
                nxt = 0.5 * values + 0.5 * (stage + dt * rate(stage, c, a))
            else:
                stage = values + dt * rate(values, c, a)
                stage = 0.75 * values + 0.25 * (stage + dt * rate(stage, c, a))
                nxt = values / 3.0 + (2.0 / 3.0) * (stage + dt * rate(stage, c, a))
            return torch.minimum(nxt, target_block)

        block_fn: Callable[..., Tensor] = position_block
        if settings.compile:
            block_fn = torch.compile(position_block, dynamic=False)
        # The position step couples x, y, psi only: it is solved in blocks of v_ego nodes, each
        # small enough for the allocator to reuse its temporaries (``_keep_freed_memory``).
        blocks = _blocks(grid.shape, CHUNK_AXIS, position_block_bytes // DTYPE_BYTES[dtype])
        block_args = [] if shrinking else [
            ({k: _along(v, CHUNK_AXIS, b) for k, v in coefficients.items()},
             [_along(v, CHUNK_AXIS, b) for v in alphas], _along(target_t, CHUNK_AXIS, b))
            for b in blocks
        ]

        # The shrinking solve keeps V with v_sur as the first axis during the position step
        # (``_major``) and solves it per v_sur node: each block is a contiguous view of the
        # same shape for every window (one compiled shape); its arguments are cut once.
        node_args: dict[int, tuple[dict[str, Tensor], list[Tensor], Tensor]] = {}

        def node_arguments(node: int) -> tuple[dict[str, Tensor], list[Tensor], Tensor]:
            if node not in node_args:
                b = slice(node, node + 1)
                axis = SPEED_AXES[1]
                node_args[node] = (
                    {k: _along(v, axis, b) for k, v in coefficients.items()},
                    [_along(v, axis, b) for v in alphas], _along(target_t, axis, b),
                )
            return node_args[node]

        def step_fn(values: Tensor, window: tuple[int, int]) -> Tensor:
            if shrinking:  # values: v_sur major, the nodes of ``window``
                out = torch.empty_like(values)
                for k in range(window[1] - window[0]):
                    out[k] = block_fn(values[k].unsqueeze(-1), *node_arguments(window[0] + k))[
                        ..., 0]
                return out
            if len(blocks) == 1:
                return block_fn(values, *block_args[0])
            out = torch.empty_like(values)
            for b, args in zip(blocks, block_args, strict=True):
                out[_index(CHUNK_AXIS, b)] = block_fn(
                    values[_index(CHUNK_AXIS, b)].contiguous(), *args
                )
            return out

        speed_blocks = _blocks(grid.shape, 0, position_block_bytes // DTYPE_BYTES[dtype])

        def speed_block(values: Tensor, target_block: Tensor,
                        shifts: Sequence[_Shift]) -> Tensor:
            best: Tensor | None = None
            for shift_e in ego:
                moved = shift_e(values)
                worst: Tensor | None = None
                for shift_s in shifts:
                    candidate = shift_s(moved)
                    worst = candidate if worst is None else torch.minimum(worst, candidate)
                assert worst is not None
                best = worst if best is None else torch.maximum(best, worst)
            assert best is not None
            return torch.minimum(best, target_block)

        def speed_step(values: Tensor, window_in: tuple[int, int],
                       window_out: tuple[int, int]) -> Tensor:
            """The speed sub-step in blocks of x nodes (it couples the speed axes only), from
            the v_sur nodes ``window_in`` to those of ``window_out``."""
            shifts = sur
            if shrinking:
                shifts = [
                    _Shift(s, SPEED_AXES[1], 5, dtype, device, window=(window_in[0], window_out))
                    for s in sur_shifts
                ]
                if any(int(s.i1.max()) >= window_in[1] - window_in[0] for s in shifts):
                    raise ValueError(f"{window_out} reads above the v_sur nodes {window_in}")
            target_out = _window(target_t, window_out)
            shape = list(values.shape)
            shape[SPEED_AXES[1]] = window_out[1] - window_out[0]
            out = values.new_empty(shape)
            for b in speed_blocks:
                out[b] = speed_block(values[b], target_out[b], shifts)
            return out
        total = n_macro * 2 * n_sub
        bar = tqdm(total=total, initial=start * 2 * n_sub, desc="HJI solve (sl_speed)",
                   unit="step", disable=not progress)
        timings = {"position_s": 0.0, "speed_s": 0.0, "snapshots_and_checkpoints_s": 0.0}
        layers = 0
        if shrinking:
            phi = _major(phi)
        for macro in range(start, n_macro):
            for half in range(2):
                window = windows[macro + half]
                t0 = time.perf_counter()
                for _ in range(n_sub):
                    phi = step_fn(phi, window)
                    bar.update(1)
                layers += n_sub * (window[1] - window[0])
                t1 = time.perf_counter()
                timings["position_s"] += t1 - t0
                if half == 0 and shrinking:
                    phi = _major(speed_step(_minor(phi), windows[macro], windows[macro + 1]))
                    timings["speed_s"] += time.perf_counter() - t1
                elif half == 0:
                    phi = speed_step(phi, windows[macro], windows[macro + 1])
                    timings["speed_s"] += time.perf_counter() - t1
            t2 = time.perf_counter()
            done = macro + 1
            if done in snapshot_steps:
                snapshots[done] = _embed(_minor(phi) if shrinking else phi, windows[done], n_vs)
            if (
                checkpoint_path is not None
                and settings.checkpoint_every_steps > 0
                and done < n_macro
            ):
                saved = phi
                if shrinking:  # the whole grid, NaN outside the window (a resume cuts it again)
                    saved = torch.from_numpy(
                        _embed(_minor(phi), windows[done], n_vs, NUMPY_DTYPES[dtype]))
                _save_checkpoint(checkpoint_path, saved, done, fingerprint)
            timings["snapshots_and_checkpoints_s"] += time.perf_counter() - t2
            if on_step is not None:
                on_step(done, n_macro)
        bar.close()
        values: NDArray[np.float32] | NDArray[np.float64] = phi.cpu().numpy()
        if shrinking:  # NaN outside the stored nodes
            values = _embed(_minor(phi), windows[-1], n_vs, NUMPY_DTYPES[dtype])
    ordered = sorted(snapshots)
    return SolveResult(
        values=values,
        steps=total,
        dt_s=dt,
        seconds=time.perf_counter() - started,
        snapshot_taus=[k * dt_v for k in ordered],
        snapshots=[snapshots[k] for k in ordered],
        resumed_from_step=start,
        cpu_seconds=time.process_time() - started_cpu,
        timings={**timings, "position_substeps": (n_macro - start) * 2 * n_sub,
                 "speed_steps": n_macro - start,
                 "speed_candidates": len(ego) * len(sur),
                 "v_sur_node_layers": layers,
                 "v_sur_node_layers_unshrunk": (n_macro - start) * 2 * n_sub * n_vs},
    )
