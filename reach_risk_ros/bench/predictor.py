"""Predictor latency: one /tracks frame of N vehicles through OnlinePredictor.update on 1 core.

Feeds a synthetic 3-lane scene at 25 Hz until every vehicle has 2 s of history, then times
``update`` (resampling, features, one batched T-LSTMa forward pass under inference_mode,
conversion to AccelPrediction) per frame, as wall time and as the CPU time of the calling thread
(``frame_cpu_*``: what one core spends; less sensitive to other processes on a shared machine).

Baselines in the same run: ``torch_*`` is the same frame through an OnlinePredictor with
``backend="torch"`` (the torch fast path, the default before issue 14; the shipped default is
``backend="auto"``, the fused numba forward where its startup check passes: ``forward_backend``,
``backend_check_*``); ``features_cpu_mean_ms`` is the resampling and feature encoding of the
frame alone; ``reference_*`` is the same frame through a second OnlinePredictor
with ``reference=True`` (the model's own forward pass over all 8 steps: the path before the
fast forward pass), timed alternately with the fast one frame by frame so that both see the same
machine load (``fast_over_reference_cpu_ratio``; ``reference_max_abs_diff`` is the largest
difference of any published number between the two); and the constant-acceleration kinematic
predictor's forward pass on the same feature batch. Budget: <= 5 ms per frame for 16 vehicles
(issue 8).

Where the fused forward's time goes (``forward_part_*``, issue 14): each part of the numba
forward timed alone on the last feature batch collected (every tenth timed frame; CPU ms and
GFLOP/s, from :meth:`~reach_risk_ros.core.predict.fused.FusedForward.multiply_adds`), and the
same run's single-thread sgemm rate of the same BLAS on the two largest product shapes
(``sgemm_*_gflops``). ``forward_product_floor_ms`` is the forward's FLOPs at the better of those
two rates: what the products alone take at the best rate this BLAS reached on those shapes, an
estimate of the floor (not a proof: other shapes may run somewhat faster).
"""

from __future__ import annotations

import argparse
import copy
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from reach_risk_ros.core import resources

DEFAULT_MODEL = resources.model_path("tlstma")

if TYPE_CHECKING:
    from reach_risk_ros.core.predict.online import OnlinePredictor
    from reach_risk_ros.core.types import Frame, RoadGeometry


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``reach-risk bench predictor``."""
    parser.add_argument("--vehicles", type=int, default=16, help="surrounding vehicles")
    parser.add_argument("--frames", type=int, default=200, help="timed frames")
    parser.add_argument("--model", type=Path, default=DEFAULT_MODEL, help="checkpoint")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1 = one core)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--compare-sizes", default="", metavar="FIELD=N,...",
        help="also time, interleaved in the same frames, an untrained T-LSTMa with these "
        "network sizes (PredictorConfig fields, e.g. decoder_size=64,encoder_size=32; the "
        "cost of a smaller network does not depend on its weights)")


def _frames(vehicles: int, count: int, seed: int) -> list[Frame]:
    from reach_risk_ros.core.types import Frame, Track

    rng = np.random.default_rng(seed)
    lanes_y = (-1 * 3.75, 0.0, 3.75)
    x0 = rng.uniform(-40.0, 60.0, vehicles)
    y0 = np.array([lanes_y[i % 3] for i in range(vehicles)]) + rng.uniform(-0.3, 0.3, vehicles)
    v = rng.uniform(24.0, 34.0, vehicles)
    frames = []
    for k in range(count):
        t = k / 25.0
        ego = Track(id=0, x=28.0 * t, y=0.0, vx=28.0, vy=0.0)
        objs = tuple(
            Track(
                id=i + 1,
                x=float(x0[i] + v[i] * t),
                y=float(y0[i] + 0.1 * np.sin(0.5 * t + i)),
                vx=float(v[i]),
                vy=float(0.05 * np.cos(0.5 * t + i)),
                ax=0.0,
                ay=float(-0.025 * np.sin(0.5 * t + i)),
            )
            for i in range(vehicles)
        )
        frames.append(Frame(stamp_ns=round(t * 1e9), frame_id="road", ego=ego, objects=objs))
    return frames


def _max_abs_diff(a: object, b: object) -> float:
    """Largest |difference| of any published number of two OnlineResults (inf: other ids)."""
    pa, pb = a.predictions.predictions, b.predictions.predictions  # type: ignore[attr-defined]
    if [p.object_id for p in pa] != [p.object_id for p in pb]:
        return float("inf")
    worst = 0.0
    for x, y in zip(pa, pb, strict=True):
        for mx, my in zip(x.modes, y.modes, strict=True):
            for name in ("probability", "mu_ax", "mu_ay", "sigma_ax", "sigma_ay", "rho"):
                diff = np.abs(np.subtract(getattr(mx, name), getattr(my, name)))
                worst = max(worst, float(diff.max()))
    return worst


def run(args: argparse.Namespace) -> dict[str, float]:
    """Figures: per-frame latency (mean, median, p95) and the CA baseline on the same batch."""
    from reach_risk_ros.core.predict.checkpoint import load_checkpoint
    from reach_risk_ros.core.predict.config import PredictorConfig
    from reach_risk_ros.core.predict.fast import FastForward
    from reach_risk_ros.core.predict.features import Scene, encode_scene
    from reach_risk_ros.core.predict.kinematic import KinematicPredictor
    from reach_risk_ros.core.predict.models import Predictor, TensorBatch
    from reach_risk_ros.core.predict.online import OnlinePredictor
    from reach_risk_ros.core.types import RoadGeometry

    torch.set_num_threads(max(args.threads, 1))
    trained = args.model.is_file()
    if trained:
        model = load_checkpoint(args.model, kind=None).model
        if not isinstance(model, Predictor):
            raise SystemExit(f"{args.model} is not a learned acceleration model")
    else:  # same architecture, same cost; reported as untrained
        model = Predictor("tlstma", PredictorConfig())
    road = RoadGeometry(0, "road", (-5.625, -1.875, 1.875, 5.625))
    online = OnlinePredictor(model)  # the shipped default (backend auto: numba where checked)
    # the default before issue 14: the torch forward and the numpy features
    torch_path = OnlinePredictor(model, backend="torch", compiled_features=False)
    reference = OnlinePredictor(model, reference=True)
    online.set_road(road)
    torch_path.set_road(road)
    reference.set_road(road)
    sized = _sized_predictor(args.compare_sizes, road)
    warm = 60  # 2.4 s of history at 25 Hz
    frames = _frames(args.vehicles, warm + args.frames, args.seed)
    probe = OnlinePredictor(model)  # the timed frames' feature batches, for the candidates
    probe.set_road(road)
    for f in frames[:warm]:
        online.update(f)  # type: ignore[arg-type]
        torch_path.update(f)  # type: ignore[arg-type]
        reference.update(f)  # type: ignore[arg-type]
        probe.features(f)  # type: ignore[arg-type]
        if sized is not None:
            sized.update(f)  # type: ignore[arg-type]
    sized_cpu_times: list[float] = []
    frame_batches: list[object] = []
    times: list[float] = []
    cpu_times: list[float] = []
    ref_times: list[float] = []
    ref_cpu_times: list[float] = []
    torch_times: list[float] = []
    torch_cpu_times: list[float] = []
    feature_cpu_times: list[float] = []
    count = 0
    max_diff = 0.0
    for k, f in enumerate(frames[warm:]):
        trio = [(online, times, cpu_times), (torch_path, torch_times, torch_cpu_times),
                (reference, ref_times, ref_cpu_times)]
        if sized is not None:
            trio.append((sized, [], sized_cpu_times))
        results = {}
        turn = k % len(trio)
        for predictor, wall, cpu in trio[turn:] + trio[:turn]:  # rotate the order
            start, cpu_start = time.perf_counter(), time.thread_time()
            results[id(predictor)] = predictor.update(f)  # type: ignore[arg-type]
            wall.append(time.perf_counter() - start)
            cpu.append(time.thread_time() - cpu_start)
        cpu_start = time.thread_time()
        _, features = probe.features(f)  # type: ignore[arg-type]
        feature_cpu_times.append(time.thread_time() - cpu_start)
        if features is not None and k % 10 == 0:
            frame_batches.append(TensorBatch.from_features(features))
        result = results[id(online)]
        count = len(result.predictions.predictions)
        max_diff = max(max_diff, _max_abs_diff(result, results[id(reference)]))
    ms, cpu_ms = 1e3 * np.asarray(times), 1e3 * np.asarray(cpu_times)
    torch_cpu_ms = 1e3 * np.asarray(torch_cpu_times)
    ref_ms, ref_cpu_ms = 1e3 * np.asarray(ref_times), 1e3 * np.asarray(ref_cpu_times)

    # Baseline: CA forward and T-LSTMa forward alone on the same feature batch.
    config = model.config
    n = args.vehicles
    rng = np.random.default_rng(args.seed)
    pos = np.zeros((n, config.history_points, 2))
    pos[:, :, 0] = rng.uniform(-40, 60, n)[:, None] + 28.0 * online._offsets_s[None, :]
    pos[:, :, 1] = np.array([(-3.75, 0.0, 3.75)[i % 3] for i in range(n)])[:, None]
    scene = Scene(pos, np.zeros_like(pos), np.ones(pos.shape[:2], bool), np.full((n, 2), 28.0))
    feats, _ = encode_scene(scene, np.arange(n), online.lanes, config)  # type: ignore[arg-type]
    batch = TensorBatch.from_features(feats)
    ca = KinematicPredictor("ca", config)

    def timed(fn: object, reps: int = 100) -> float:
        with torch.inference_mode():
            for _ in range(5):
                fn(batch)  # type: ignore[operator]
            start = time.perf_counter()
            for _ in range(reps):
                fn(batch)  # type: ignore[operator]
        return 1e3 * (time.perf_counter() - start) / reps

    fast = FastForward(model, online.settings.published_steps)  # torch (before issue 14)
    forward_ms = timed(fast)
    online_forward_ms = timed(online._fast)  # what the shipped default runs
    reference_forward_ms = timed(model)
    ca_ms = timed(ca)
    candidates = _candidates(model, online.settings.published_steps, batch, frame_batches)
    parts = _forward_parts(model, online.settings.published_steps,
                           frame_batches[-1] if frame_batches else batch)
    return {
        "vehicles": float(args.vehicles),
        "predicted_vehicles": float(count),
        "trained_checkpoint": float(trained),
        "frame_mean_ms": float(ms.mean()),
        "frame_median_ms": float(np.median(ms)),
        "frame_p95_ms": float(np.percentile(ms, 95)),
        "frame_cpu_mean_ms": float(cpu_ms.mean()),
        "frame_cpu_median_ms": float(np.median(cpu_ms)),
        "forward_backend": online.backend.backend,  # type: ignore[dict-item]
        "backend_check_max_scaled_diff": float(online.backend.max_scaled_diff or float("nan")),
        "backend_check_max_abs_diff": float(online.backend.max_abs_diff or float("nan")),
        "torch_frame_mean_ms": float(1e3 * np.mean(torch_times)),
        "torch_frame_cpu_mean_ms": float(torch_cpu_ms.mean()),
        "frame_over_torch_cpu_ratio": float(cpu_ms.mean() / torch_cpu_ms.mean()),
        "features_cpu_mean_ms": float(1e3 * np.mean(feature_cpu_times)),
        "online_forward_only_ms": online_forward_ms,
        "reference_frame_mean_ms": float(ref_ms.mean()),
        "reference_frame_cpu_mean_ms": float(ref_cpu_ms.mean()),
        "fast_over_reference_cpu_ratio": float(cpu_ms.mean() / ref_cpu_ms.mean()),
        "reference_max_abs_diff": max_diff,
        "forward_only_ms": forward_ms,
        "reference_forward_only_ms": reference_forward_ms,
        "baseline_ca_forward_ms": ca_ms,
        "frame_over_ca_ratio": float(ms.mean() / ca_ms),
        "budget_ms": 5.0,
        **candidates,
        **parts,
        **_sized_figures(args.compare_sizes, sized_cpu_times, float(cpu_ms.mean())),
    }


def _sized_predictor(sizes: str, road: RoadGeometry) -> OnlinePredictor | None:
    """An untrained T-LSTMa with the ``--compare-sizes`` network sizes (None without)."""
    if not sizes:
        return None
    from reach_risk_ros.core.predict.config import with_network_sizes
    from reach_risk_ros.core.predict.errors import PredictError
    from reach_risk_ros.core.predict.models import Predictor
    from reach_risk_ros.core.predict.online import OnlinePredictor

    try:
        config = with_network_sizes(sizes)
    except PredictError as err:
        raise SystemExit(f"--compare-sizes: {err}") from err
    torch.manual_seed(0)
    sized = OnlinePredictor(Predictor("tlstma", config))
    sized.set_road(road)
    return sized


def _sized_figures(sizes: str, cpu_times: list[float], model_cpu_mean_ms: float) -> dict[str, Any]:
    """``--compare-sizes`` figures: its frame CPU mean [ms] and the ratio to the model's."""
    if not sizes:
        return {}
    sized_mean_ms = 1e3 * float(np.mean(cpu_times))
    return {
        "compare_sizes": sizes,
        "sizes_frame_cpu_mean_ms": sized_mean_ms,
        "sizes_over_model_cpu_ratio": sized_mean_ms / model_cpu_mean_ms,
    }


def _forward_parts(model: object, steps: int, batch: object) -> dict[str, float]:
    """CPU ms and GFLOP/s of each part of the fused forward on ``batch`` (a frame's
    TensorBatch), the same run's sgemm rates and the product floor (module docstring)."""
    from numba import njit

    from reach_risk_ros.core.predict import fused
    from reach_risk_ros.core.predict.models import MANEUVERS

    ff = fused.FusedForward(model, steps)  # type: ignore[arg-type]
    b = batch  # type: ignore[assignment]
    tp, ta = b.target_pos.numpy(), b.target_acc.numpy()  # type: ignore[attr-defined]
    mf, gp = b.maneuver_features.numpy(), b.grid_pos.numpy()  # type: ignore[attr-defined]
    gm = b.grid_mask.numpy()  # type: ignore[attr-defined]
    n = tp.shape[0]
    # the parts of FusedForward.raw, each on the outputs of the ones before it
    enc_n, tgt, cell = ff.neighbours(gp, gm)
    enc = np.concatenate([ff.dynamics(tp, ta), ff.pooled(enc_n, tgt, cell, n)], axis=1)
    calls: dict[str, Callable[[], object]] = {
        "target_encoder": lambda: ff.dynamics(tp, ta),
        "neighbour_encoder": lambda: ff.neighbours(gp, gm),
        "social_pooling": lambda: ff.pooled(enc_n, tgt, cell, n),
        "decoder": lambda: ff.decoded(enc),
        "maneuver_net": lambda: ff.maneuver_log_probabilities(mf, enc),
        "whole_forward": lambda: ff.raw(tp, ta, mf, gp, gm),
    }
    macs = ff.multiply_adds(n, int(tgt.size))
    macs["whole_forward"] = sum(macs.values())

    @njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
    def repeated_dot(x, w, reps):  # type: ignore[no-untyped-def]
        total = 0.0
        for _ in range(reps):
            total += np.dot(x, w)[0, 0]
        return total

    shapes = {"decoder": (n * MANEUVERS, ff.dec_w_hh_t), "neighbour": (max(int(tgt.size), 1),
                                                                       ff.neighbour.lstm.w_hh_t)}
    figures: dict[str, float] = {"forward_pairs": float(tgt.size), "forward_targets": float(n)}
    setter = fused._BLAS_THREADS
    previous = setter(1) if setter is not None else 0
    try:
        rates = []
        for name, (rows, w) in shapes.items():
            x = np.random.default_rng(0).random((rows, w.shape[0])).astype(np.float32)
            repeated_dot(x, w, 20)
            reps = 400
            start = time.thread_time()
            repeated_dot(x, w, reps)
            seconds = (time.thread_time() - start) / reps
            rate = 2.0 * rows * w.shape[0] * w.shape[1] / seconds / 1e9
            figures[f"sgemm_{name}_{rows}x{w.shape[0]}x{w.shape[1]}_gflops"] = rate
            rates.append(rate)
        for name, fn in calls.items():
            for _ in range(5):
                fn()
            samples = []
            for _ in range(15):
                start = time.thread_time()
                for _ in range(10):
                    fn()
                samples.append((time.thread_time() - start) / 10)
            ms = 1e3 * float(np.median(samples))
            figures[f"forward_part_{name}_cpu_ms"] = ms
            figures[f"forward_part_{name}_gflops"] = 2.0 * macs[name] / (ms * 1e-3) / 1e9
        figures["forward_mflop"] = 2.0 * macs["whole_forward"] / 1e6
        figures["forward_product_floor_ms"] = 2.0 * macs["whole_forward"] / max(rates) / 1e6
    finally:
        if setter is not None:
            setter(previous)
    return figures


def _table_diff(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a.double() - b.double()).abs().max())


def _candidates(
    model: object, steps: int, batch: object, frame_batches: list[object]
) -> dict[str, float]:
    """Mean CPU time [ms] of each forward-pass candidate on ``batch`` and its max |difference|
    to the model's own forward pass on ``batch`` and ``frame_batches`` (module docstring)."""
    from reach_risk_ros.core.predict.fast import FastForward
    from reach_risk_ros.core.predict.models import TensorBatch
    from reach_risk_ros.core.predict.online import _reference_table

    names = ("target_pos", "target_acc", "maneuver_features", "grid_pos", "grid_mask")
    batches = [batch, *frame_batches]
    fns: dict[str, object] = {}
    fns["torch_fast"] = FastForward(model, steps, backend="torch").acceleration_table  # type: ignore[arg-type]
    fns["numba"] = FastForward(model, steps, backend="numba").acceleration_table  # type: ignore[arg-type]
    frozen = copy.deepcopy(model).requires_grad_(False)  # type: ignore[attr-defined]
    torch_fast = FastForward(frozen, steps, backend="torch")

    class _Traced(torch.nn.Module):
        def forward(self, *tensors: torch.Tensor) -> torch.Tensor:
            b = batch  # type: ignore[assignment]
            tb = TensorBatch(*tensors, b.velocity)  # type: ignore[attr-defined,call-arg]
            return torch_fast.acceleration_table(tb)

    class _TracedReference(torch.nn.Module):
        """The model's own forward pass (ONNX export: FastForward's in-place index_copy_ into
        a view is not exported faithfully by torch.onnx)."""

        def forward(self, *tensors: torch.Tensor) -> torch.Tensor:
            b = batch  # type: ignore[assignment]
            tb = TensorBatch(*tensors, b.velocity)  # type: ignore[attr-defined,call-arg]
            return _reference_table(frozen(tb), steps)

    def args_of(b: object) -> tuple[torch.Tensor, ...]:
        return tuple(getattr(b, n) for n in names)

    figures: dict[str, float] = {}
    with torch.inference_mode():
        example = args_of(batch)
    try:  # traced with neighbours present (the branches are fixed): every timed batch has some
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # tracer and deprecation warnings of torch.jit
            traced = torch.jit.trace(  # type: ignore[no-untyped-call]
                _Traced(), example, check_trace=False)
            script = torch.jit.optimize_for_inference(torch.jit.freeze(traced.eval()))
        fns["torchscript"] = lambda b: script(*args_of(b))
    except Exception as exc:
        print(f"torchscript candidate failed: {exc!r}")
    try:
        import onnxruntime as ort

        with torch.no_grad(), tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
            warnings.simplefilter("ignore")  # tracer and deprecation warnings of torch.onnx
            path = str(Path(tmp) / "fast.onnx")
            torch.onnx.export(
                _TracedReference(),
                example,
                path,
                dynamo=False,
                input_names=list(names),
                output_names=["table"],
                dynamic_axes={n: {0: "b"} for n in names} | {"table": {0: "b"}},
            )
            options = ort.SessionOptions()
            options.intra_op_num_threads = 1
            options.inter_op_num_threads = 1
            session = ort.InferenceSession(path, options, providers=["CPUExecutionProvider"])

        inputs = [i.name for i in session.get_inputs()]
        print(f"onnxruntime inputs: {inputs}")

        def ort_fn(b: object) -> torch.Tensor:
            feed = {n: getattr(b, n).numpy() for n in inputs}
            return torch.from_numpy(session.run(None, feed)[0])

        fns["onnxruntime"] = ort_fn
    except ImportError:
        pass
    except Exception as exc:
        print(f"onnxruntime candidate failed: {exc!r}")
    with torch.inference_mode():
        refs = [_reference_table(model(b), steps) for b in batches]  # type: ignore[operator]
        for name, fn in fns.items():
            figures[f"{name}_max_abs_diff"] = max(
                _table_diff(fn(b), r)  # type: ignore[operator]
                for b, r in zip(batches, refs, strict=True)
            )
        # interleaved rounds: every candidate sees the same machine load
        cpu: dict[str, list[float]] = {name: [] for name in fns}
        for _ in range(5):
            for fn in fns.values():
                fn(batch)  # type: ignore[operator]
        for _ in range(30):
            for name, fn in fns.items():
                start = time.thread_time()
                for _ in range(5):
                    fn(batch)  # type: ignore[operator]
                cpu[name].append((time.thread_time() - start) / 5)
    base = float(np.mean(cpu["torch_fast"]))
    for name, values in cpu.items():
        mean = float(np.mean(values))
        figures[f"{name}_mean_ms"] = 1e3 * mean
        figures[f"{name}_median_ms"] = 1e3 * float(np.median(values))
        figures[f"{name}_over_torch_fast_ratio"] = mean / base
    return figures
