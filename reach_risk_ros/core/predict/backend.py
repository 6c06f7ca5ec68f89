"""Which forward pass the online predictor runs (issue 14 item 2), chosen and checked at startup.

On the CPU with a float32 model the default (``backend="auto"``) is the hand-fused numba
forward (:mod:`~reach_risk_ros.core.predict.fused`, about 0.6x the CPU time of the torch fast
path for 16 vehicles), after a **startup check against the model's own forward pass**: a fixed,
seeded batch of simulated highway traffic (:func:`check_batch`: 16 vehicles on three lanes,
2 s of history, neighbours in the social grid) through the fused forward, through the model's
own forward pass and through a float64 copy of the model; every published number compared.
Where the check fails (or numba is unusable) the torch fast path runs and the reason is kept
(:class:`BackendChoice`); on other devices torch runs (the GPU path), unchecked as before.

**Criterion** (:data:`TOLERANCE`): every published number p (P(m), mu, sigma, rho) within
1e-5 max(1, |p|) of the **float64 evaluation of the same model** (the model's function, exact
to about 1e-15), i.e. the issue's 1e-5, absolute for numbers of order 1 and relative above.
Why against float64 and not against the model's own float32 forward: both are float32
evaluations with different summation orders, each with its own rounding, and on the shipped
T-LSTMa the model's own float32 forward is itself up to 6.1e-6 from the float64 value on the
maneuver probabilities (12 s of dense simulated traffic, 4065 predictions, test_fast's
traffic): two such evaluations can differ by the sum of their errors (the fused forward and the
model's own: up to 1.03e-5 there) although each is within 7e-6 of the model. The torch fast
path agrees with the model's own forward more closely only because it runs the same MKL kernels
in the same order. Why relative above 1: the published sigmas reach about 30 m/s^2 in the
tails, where one float32 ulp is 1.9e-6. Measured (README, Performance; test_backend).
"""

from __future__ import annotations

import copy
import weakref
from dataclasses import dataclass

import numpy as np
import torch

from reach_risk_ros.core.predict.errors import PredictError
from reach_risk_ros.core.predict.fast import FastForward
from reach_risk_ros.core.predict.features import LaneGeometry, Scene, encode_scene
from reach_risk_ros.core.predict.models import Predictor, TensorBatch

BACKEND_CHOICES = ("auto", "numba", "torch")
#: relative to max(1, |reference|): module docstring
TOLERANCE = 1e-5
_LANE_MARKINGS = (-5.625, -1.875, 1.875, 5.625)
_CHECKED: weakref.WeakKeyDictionary[Predictor, tuple[object, tuple[float, float, tuple[
    float, float]]]] = weakref.WeakKeyDictionary()
_LANE_CENTRES = (-3.75, 0.0, 3.75)


@dataclass(frozen=True)
class BackendChoice:
    """The forward pass in use (``backend``: "numba" or "torch"), the one asked for, and the
    startup check: ``max_scaled_diff`` = max |p - p64| / max(1, |p64|) over the check batch
    against the float64 model (None when not checked), ``reason`` why torch runs where numba
    was asked for."""

    backend: str
    requested: str
    max_scaled_diff: float | None = None
    max_abs_diff: float | None = None
    reason: str = ""
    #: the same two figures of the fused forward against the model's own float32 forward
    own_scaled_diff: float | None = None
    own_abs_diff: float | None = None


def check_batch(model: Predictor, vehicles: int = 16, seed: int = 14) -> TensorBatch:
    """A fixed batch of simulated traffic in the model's layout: ``vehicles`` targets on three
    3.75 m lanes at 24-34 m/s with lateral oscillations and accelerations, 2 s of history at
    the model's history step, all of them neighbours of each other (features.encode_scene)."""
    cfg = model.config
    rng = np.random.default_rng(seed)
    times = cfg.history_dt_s * (np.arange(cfg.history_points) - cfg.history_steps)  # [T] s
    x0 = rng.uniform(-40.0, 60.0, vehicles)
    lane = np.array([_LANE_CENTRES[i % 3] for i in range(vehicles)])
    v = rng.uniform(24.0, 34.0, vehicles)
    ax = rng.uniform(-1.5, 1.0, vehicles)
    phase = rng.uniform(0.0, 2.0 * np.pi, vehicles)
    amp = rng.uniform(0.05, 0.6, vehicles)
    t = times[None, :]
    pos = np.stack([x0[:, None] + v[:, None] * t + 0.5 * ax[:, None] * t**2,
                    lane[:, None] + amp[:, None] * np.sin(0.8 * t + phase[:, None])], axis=-1)
    acc = np.stack([np.broadcast_to(ax[:, None], (vehicles, times.shape[0])),
                    -amp[:, None] * 0.64 * np.sin(0.8 * t + phase[:, None])], axis=-1)
    vel = np.stack([v, amp * 0.8 * np.cos(phase)], axis=-1)
    scene = Scene(pos, np.ascontiguousarray(acc), np.ones(pos.shape[:2], bool), vel)
    lanes = LaneGeometry(_LANE_MARKINGS)
    features, on_road = encode_scene(scene, np.arange(vehicles), lanes, cfg)
    if not bool(on_road.all()):  # the synthetic scene lies within its own markings
        raise PredictError("the backend check scene left the road")
    return TensorBatch.from_features(features)


def reference_table(model: Predictor, batch: TensorBatch, steps: int) -> torch.Tensor:
    """(B, M, 6, steps): the model's own forward pass as the table the node publishes."""
    from reach_risk_ros.core.predict.online import _reference_table

    with torch.inference_mode():
        return _reference_table(model(batch), steps)


def exact_table(model: Predictor, batch: TensorBatch, steps: int) -> torch.Tensor:
    """(B, M, 6, steps): a float64 copy of the model on the batch in float64 (the model's
    function without float32 rounding)."""
    double = copy.deepcopy(model).double()
    fields = ("target_pos", "target_acc", "maneuver_features", "grid_pos", "grid_mask",
              "velocity")
    b64 = TensorBatch(*(getattr(batch, f).double() if getattr(batch, f).is_floating_point()
                        else getattr(batch, f) for f in fields))
    return reference_table(double, b64, steps)  # type: ignore[arg-type]


def table_difference(table: torch.Tensor, reference: torch.Tensor) -> tuple[float, float]:
    """(max |a - b| / max(1, |b|), max |a - b|) over every number of two tables."""
    a, b = table.double(), reference.double()
    diff = (a - b).abs()
    return float((diff / b.abs().clamp(min=1.0)).max()), float(diff.max())


def choose_forward(
    model: Predictor, steps: int, device: str | torch.device = "cpu", backend: str = "auto",
) -> tuple[FastForward, BackendChoice]:
    """The :class:`FastForward` the online predictor runs, and why (module docstring).

    ``backend``: "auto" (numba where the check passes, else torch), "numba" (PredictError
    where it is unusable or fails the check), "torch" (unchecked, as before issue 14)."""
    if backend not in BACKEND_CHOICES:
        raise PredictError(f"unknown forward backend {backend!r}; known: {BACKEND_CHOICES}")
    if backend == "torch":
        return FastForward(model, steps, backend="torch"), BackendChoice("torch", backend)
    on_cpu = torch.device(device).type == "cpu" and all(
        p.device.type == "cpu" and p.dtype == torch.float32 for p in model.parameters())
    if not on_cpu:
        if backend == "numba":
            raise PredictError("the numba forward needs a float32 model on the CPU")
        return (FastForward(model, steps, backend="torch"),
                BackendChoice("torch", backend,
                              reason=f"not a float32 model on the CPU (device {device})"))
    try:
        fused = FastForward(model, steps, backend="numba")
        # the check once per model, steps and parameter state (tests build many predictors)
        key = (steps, tuple((p.data_ptr(), p._version) for p in model.parameters()))
        cached = _CHECKED.get(model)
        if cached is not None and cached[0] == key:
            scaled, absolute, own = cached[1]
        else:
            batch = check_batch(model)
            with torch.inference_mode():
                table = fused.acceleration_table(batch)
            scaled, absolute = table_difference(table, exact_table(model, batch, steps))
            own = table_difference(table, reference_table(model, batch, steps))
            _CHECKED[model] = (key, (scaled, absolute, own))
    except Exception as exc:  # numba / BLAS load failures: fall back, say why
        if backend == "numba":
            raise PredictError(f"the numba forward is unusable: {exc!r}") from exc
        return (FastForward(model, steps, backend="torch"),
                BackendChoice("torch", backend, reason=f"numba unusable: {exc!r}"))
    if scaled <= TOLERANCE:
        return fused, BackendChoice("numba", backend, scaled, absolute, "", *own)
    reason = (f"numba forward {scaled:.3g} (scaled) from the float64 model on the check "
              f"batch, above {TOLERANCE:g}")
    if backend == "numba":
        raise PredictError(reason)
    return (FastForward(model, steps, backend="torch"),
            BackendChoice("torch", backend, scaled, absolute, reason, *own))
