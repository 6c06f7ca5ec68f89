"""Predictor latency: one /tracks frame of N vehicles through OnlinePredictor.update on 1 core.

Feeds a synthetic 3-lane scene at 25 Hz until every vehicle has 2 s of history, then times
``update`` (resampling, features, one batched T-LSTMa forward pass under inference_mode,
conversion to AccelPrediction) per frame, as wall time and as the CPU time of the calling thread
(``frame_cpu_*``: what one core spends; less sensitive to other processes on a shared machine).
Baseline in the same run: the constant-acceleration
kinematic predictor's forward pass on the same feature batch. Budget: <= 5 ms per frame for 16
vehicles (issue 8).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

DEFAULT_MODEL = Path(__file__).resolve().parents[1] / "data" / "models" / "tlstma.pt"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``reach-risk bench predictor``."""
    parser.add_argument("--vehicles", type=int, default=16, help="surrounding vehicles")
    parser.add_argument("--frames", type=int, default=200, help="timed frames")
    parser.add_argument("--model", type=Path, default=DEFAULT_MODEL, help="checkpoint")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (1 = one core)")
    parser.add_argument("--seed", type=int, default=0)


def _frames(vehicles: int, count: int, seed: int) -> list[object]:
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


def run(args: argparse.Namespace) -> dict[str, float]:
    """Figures: per-frame latency (mean, median, p95) and the CA baseline on the same batch."""
    from reach_risk_ros.core.predict.checkpoint import load_checkpoint
    from reach_risk_ros.core.predict.config import PredictorConfig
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
    online = OnlinePredictor(model)
    online.set_road(RoadGeometry(0, "road", (-5.625, -1.875, 1.875, 5.625)))
    warm = 60  # 2.4 s of history at 25 Hz
    frames = _frames(args.vehicles, warm + args.frames, args.seed)
    for f in frames[:warm]:
        online.update(f)  # type: ignore[arg-type]
    times = []
    cpu_times = []
    count = 0
    for f in frames[warm:]:
        start, cpu_start = time.perf_counter(), time.thread_time()
        result = online.update(f)  # type: ignore[arg-type]
        times.append(time.perf_counter() - start)
        cpu_times.append(time.thread_time() - cpu_start)
        count = len(result.predictions.predictions)
    ms = 1e3 * np.asarray(times)
    cpu_ms = 1e3 * np.asarray(cpu_times)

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

    forward_ms = timed(model)
    ca_ms = timed(ca)
    return {
        "vehicles": float(args.vehicles),
        "predicted_vehicles": float(count),
        "trained_checkpoint": float(trained),
        "frame_mean_ms": float(ms.mean()),
        "frame_median_ms": float(np.median(ms)),
        "frame_p95_ms": float(np.percentile(ms, 95)),
        "frame_cpu_mean_ms": float(cpu_ms.mean()),
        "frame_cpu_median_ms": float(np.median(cpu_ms)),
        "forward_only_ms": forward_ms,
        "baseline_ca_forward_ms": ca_ms,
        "frame_over_ca_ratio": float(ms.mean() / ca_ms),
        "budget_ms": 5.0,
    }
