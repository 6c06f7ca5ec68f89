"""SFRS latency: psrs-5beta for 1 and 10 vehicles, 5 steps, vs the dense full-grid propagation.

The shipped scheme (config/sfrs.yaml: ``mean_offset`` cells, bounded inputs, the Minkowski
collision region) and the previous one (``split`` rounding, open input cells) are timed in the
same run, interleaved repetition by repetition (``old_*`` keys, ``new_over_old_*`` ratios), so
that a busy or slow machine affects both alike; so is the shipped scheme with the mean-offset
kernel before issue 14 (``kernel_before_*``, ``moments._propagate_means``: the same bits as
``mean_kernel.propagate_means_fast``, slower). The internals below (compiled kernel, torch
sparse, dense) are those of the cell propagators, timed on the old scheme.

Timed per vehicle: prediction validation, the exact input-cell integrals for 3 maneuvers x 5
betas x 5 steps (eq. u-betas-assist), the eq. (u) tables, the sparse propagation (the compiled
CPU kernel, the estimator's default) and P_col. Baselines in the same run, on the same tables:
the torch sparse path (``SparsePropagator``, what runs on GPUs) and ``propagate_dense`` (the
paper's Phi(k) p(k) over all 513162 states). Budgets (issue 5): one vehicle <= 5 ms median,
ten vehicles <= 40 ms, on one core. Predictions are synthetic Gaussians (seeded), not a trained
predictor's output.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import time
from typing import TYPE_CHECKING

import numpy as np
import torch

if TYPE_CHECKING:
    from reach_risk_ros.core.types import AccelPrediction


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``reach-risk bench sfrs``."""
    parser.add_argument("--method", default="psrs-5beta",
                        choices=("hsrs", "psrs", "psrs-3beta", "psrs-5beta"))
    parser.add_argument("--repeats", type=int, default=60, help="timed repetitions")
    parser.add_argument("--vehicles", type=int, default=10, help="vehicles of the multi figure")
    parser.add_argument("--dense-repeats", type=int, default=1, help="dense baseline runs")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1 = one core)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--position-rounding", default=None,
                        choices=("nearest", "split", "mean_offset"),
                        help="override grid.position_rounding of config/sfrs.yaml")
    parser.add_argument("--old-rounding", default="split", choices=("nearest", "split"),
                        help="the previous scheme timed beside it (with open input cells)")


def _predictions(count: int, seed: int) -> list[tuple[AccelPrediction, float, float]]:
    from reach_risk_ros.core.types import AccelPrediction, Maneuver, ManeuverAccel

    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        lam = rng.dirichlet([4.0, 1.0, 1.0])
        modes = []
        for m, mean_ay in zip(Maneuver, (0.0, 0.8, -0.8), strict=True):
            modes.append(ManeuverAccel(
                m,
                tuple([float(lam[m])] * 5),
                tuple(float(v) for v in rng.normal(-0.3, 0.5, 5)),
                tuple(float(mean_ay + v) for v in rng.normal(0.0, 0.2, 5)),
                tuple(float(v) for v in rng.uniform(0.5, 1.2, 5)),
                tuple(float(v) for v in rng.uniform(0.2, 0.5, 5)),
                tuple(float(v) for v in rng.uniform(-0.4, 0.4, 5)),
            ))
        out.append((AccelPrediction(i, 0.4, tuple(modes)), float(rng.uniform(24.0, 34.0)),
                    float(rng.uniform(-0.8, 0.8))))
    return out


def run(args: argparse.Namespace) -> dict[str, float]:
    """Measure and return the figures (keys carry units)."""
    from reach_risk_ros.core.sfrs.config import load_sfrs_config
    from reach_risk_ros.core.sfrs.estimator import SfrsEstimator
    from reach_risk_ros.core.sfrs.inputs import prediction_tensor, psrs_input_tables
    from reach_risk_ros.core.sfrs.propagate import initial_distribution, propagate_dense

    torch.set_num_threads(args.threads)
    settings = load_sfrs_config()
    if args.position_rounding is not None:
        settings = dataclasses.replace(settings, grid=dataclasses.replace(
            settings.grid, position_rounding=args.position_rounding))
    old_settings = dataclasses.replace(settings, grid=dataclasses.replace(
        settings.grid, position_rounding=args.old_rounding, input_cells="open"))
    estimator = SfrsEstimator(settings, args.device)
    old_estimator = SfrsEstimator(old_settings, args.device)
    # the same scheme with the mean-offset kernel before issue 14 (same bits): ``kernel_*``
    kernel_estimator = SfrsEstimator(settings, args.device, reference_kernel=True)
    grid = estimator.grid
    betas = settings.betas_for(args.method)
    belief = torch.full((max(len(betas), 1),), 1.0 / max(len(betas), 1), dtype=torch.float64,
                        device=grid.device)
    cases = _predictions(max(args.vehicles, 1), args.seed)
    ego = [(-6.0 + 12.5 * k, 3.0) for k in range(1, 6)]

    def one(case: tuple[object, float, float], est: SfrsEstimator) -> float:
        pred, vx, vy = case
        with torch.inference_mode():
            if args.method == "hsrs":
                tables = est.hsrs_tables(0.0, 0.0)
            else:
                params = prediction_tensor(
                    pred, grid.steps, grid.dt_s, grid.device  # type: ignore[arg-type]
                )
                tables = est.psrs_tables(params, betas, belief)
            return est.estimate(vx, vy, tables, ego).collision_probability

    for case in cases[:3]:  # warm-up
        one(case, estimator)
        one(case, old_estimator)
        one(case, kernel_estimator)
    single: list[float] = []
    old_single: list[float] = []
    kernel_single: list[float] = []
    for r in range(args.repeats):
        for est, out in ((estimator, single), (old_estimator, old_single),
                         (kernel_estimator, kernel_single)):
            t0 = time.perf_counter()
            one(cases[r % len(cases)], est)
            out.append((time.perf_counter() - t0) * 1e3)
    multi: list[float] = []
    old_multi: list[float] = []
    kernel_multi: list[float] = []
    # the same repetitions as CPU time of this thread (what one core spends; a shared machine
    # adds its waiting for a core to the wall time only)
    multi_cpu: list[float] = []
    kernel_multi_cpu: list[float] = []
    cpu_of = {id(estimator): multi_cpu, id(kernel_estimator): kernel_multi_cpu}
    for _ in range(max(args.repeats // 5, 3)):
        for est, out in ((estimator, multi), (old_estimator, old_multi),
                         (kernel_estimator, kernel_multi)):
            t0, c0 = time.perf_counter(), time.thread_time()
            for case in cases[: args.vehicles]:
                one(case, est)
            out.append((time.perf_counter() - t0) * 1e3)
            if id(est) in cpu_of:
                cpu_of[id(est)].append((time.thread_time() - c0) * 1e3)
    means_figures: dict[str, float] = {}
    if grid.mean_offset and args.method != "hsrs":
        from reach_risk_ros.core.sfrs.moments import (
            mean_start,
            propagate_means_torch,
            region_table,
        )

        pred, vx, vy = cases[0]
        params = prediction_tensor(pred, grid.steps, grid.dt_s,
                                   grid.device)  # type: ignore[arg-type]
        tables = estimator.psrs_tables(params, betas, belief)
        start, region = mean_start(grid, vx, vy), region_table(grid, ego, 4.0, 2.0)
        fast_ms, torch_ms, kernel_ms = [], [], []
        for _ in range(max(args.repeats // 3, 3)):
            t0 = time.perf_counter()
            fast = estimator.propagate_means(vx, vy, tables, ego)
            fast_ms.append((time.perf_counter() - t0) * 1e3)
            t0 = time.perf_counter()
            before = kernel_estimator.propagate_means(vx, vy, tables, ego)
            kernel_ms.append((time.perf_counter() - t0) * 1e3)
            t0 = time.perf_counter()
            ref = propagate_means_torch(grid, start, tables, region)
            torch_ms.append((time.perf_counter() - t0) * 1e3)
        means_figures = {
            "mean_offset_compiled_median_ms": statistics.median(fast_ms),
            "mean_offset_kernel_before_median_ms": statistics.median(kernel_ms),
            "mean_offset_compiled_over_before_ratio": (
                statistics.median(fast_ms) / statistics.median(kernel_ms)),
            "mean_offset_compiled_vs_before_max_abs_diff": max(
                float((fast.positions - before.positions).abs().max()),
                float((fast.step_probabilities - before.step_probabilities).abs().max())),
            "mean_offset_torch_median_ms": statistics.median(torch_ms),
            "mean_offset_compiled_vs_torch_max_abs_diff": float(
                (fast.positions - ref.positions).abs().max()),
        }
    figures_new = {
        "one_vehicle_median_ms": statistics.median(single),
        "one_vehicle_p90_ms": float(np.percentile(single, 90)),
        f"vehicles_{args.vehicles}_median_ms": statistics.median(multi),
        "old_one_vehicle_median_ms": statistics.median(old_single),
        f"old_vehicles_{args.vehicles}_median_ms": statistics.median(old_multi),
        f"vehicles_{args.vehicles}_cpu_median_ms": statistics.median(multi_cpu),
        f"kernel_before_vehicles_{args.vehicles}_cpu_median_ms": statistics.median(
            kernel_multi_cpu),
        "kernel_before_one_vehicle_median_ms": statistics.median(kernel_single),
        f"kernel_before_vehicles_{args.vehicles}_median_ms": statistics.median(kernel_multi),
        f"new_over_kernel_before_vehicles_{args.vehicles}_ratio": (
            statistics.median(multi) / statistics.median(kernel_multi)),
        "new_over_old_one_vehicle_ratio": statistics.median(single) / statistics.median(
            old_single),
        f"new_over_old_vehicles_{args.vehicles}_ratio": (
            statistics.median(multi) / statistics.median(old_multi)),
        **means_figures,
    }
    estimator = old_estimator  # the cell propagators' internals below
    grid = estimator.grid

    pred, vx, vy = cases[0]
    with torch.inference_mode():
        params = prediction_tensor(
            pred, grid.steps, grid.dt_s, grid.device  # type: ignore[arg-type]
        )
        tables = (estimator.psrs_tables(params, betas, belief) if args.method != "hsrs"
                  else estimator.hsrs_tables(0.0, 0.0))
        sparse_start = initial_distribution(grid, grid.initial_state(vx, vy))
        compiled_ms = []
        assert estimator.compiled is not None or args.device != "cpu"
        for _ in range(args.repeats if estimator.compiled is not None else 0):
            t0 = time.perf_counter()
            compiled = estimator.compiled.propagate(sparse_start, tables)  # type: ignore[union-attr]
            compiled_ms.append((time.perf_counter() - t0) * 1e3)
        # input tables (eq. u-betas-assist + eq. u): compiled kernel vs the torch reference
        tables_ms: dict[bool, list[float]] = {True: [], False: []}
        for _ in range(args.repeats if args.method != "hsrs" else 0):
            for compiled_tables in (True, False):
                t0 = time.perf_counter()
                # as the estimator builds them: the compiled path leaves the fallback rows to
                # the kernel, the torch path builds their full tables
                psrs_input_tables(grid, params[:, :, : grid.steps], betas, belief,
                                  compiled=compiled_tables, build_explicit=not compiled_tables)
                tables_ms[compiled_tables].append((time.perf_counter() - t0) * 1e3)
        sparse_ms = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            sparse = estimator.propagator.propagate(sparse_start, tables)
            sparse_ms.append((time.perf_counter() - t0) * 1e3)
        dense_ms = []
        for _ in range(max(args.dense_repeats, 1)):
            t0 = time.perf_counter()
            dense, _ = propagate_dense(grid, sparse_start.to_dense(grid.n_states),
                                       tables.dense(grid))
            dense_ms.append((time.perf_counter() - t0) * 1e3)
        full = estimator.propagator.propagate(sparse_start, tables, keep_states=True)
        marginal = dense[-1].reshape(grid.nx, grid.ny, -1).sum(-1)
        max_diff = float((sparse.positions[-1] - marginal).abs().max())
    sparse_median = statistics.median(sparse_ms)
    dense_median = statistics.median(dense_ms)
    compiled_figures = {}
    if tables_ms[True]:
        compiled_figures["tables_compiled_median_ms"] = statistics.median(tables_ms[True])
        compiled_figures["tables_torch_median_ms"] = statistics.median(tables_ms[False])
    if compiled_ms:
        compiled_median = statistics.median(compiled_ms)
        compiled_figures |= {
            "compiled_propagation_median_ms": compiled_median,
            "torch_sparse_over_compiled_ratio": sparse_median / compiled_median,
            "dense_over_compiled_ratio": dense_median / compiled_median,
            "compiled_vs_dense_max_abs_diff": float(
                (compiled.positions[-1] - marginal).abs().max()),
        }
    return {
        **figures_new,
        **compiled_figures,
        "torch_sparse_propagation_median_ms": sparse_median,
        "dense_propagation_median_ms": dense_median,
        "dense_over_torch_sparse_ratio": dense_median / sparse_median,
        "dense_states": float(grid.n_states),
        "sparse_states_step4": float(full.states[-1].index.numel()),
        "sparse_vs_dense_max_abs_diff": max_diff,
        "one_vehicle_min_ms": min(single),
        # the scheme of the headline figures (not that of the internals, timed on the old one)
        "position_rounding": settings.grid.position_rounding,  # type: ignore[dict-item]
        "old_position_rounding": grid.config.position_rounding,  # type: ignore[dict-item]
        "threads": float(args.threads),
        "load_average_1min": os.getloadavg()[0],
    }
