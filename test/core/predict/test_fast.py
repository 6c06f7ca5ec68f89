"""FastForward (the online forward pass) against the models' own forward pass, the reference.

Real inputs: the shipped checkpoints, and /tracks-like frames of the project's traffic simulator
(IDM + MOBIL lane changes, measurement noise on, 25 Hz) fed through OnlinePredictor.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator
from functools import cache
from pathlib import Path

import numpy as np
import pytest
import torch

from reach_risk_ros.core.predict.checkpoint import load_checkpoint
from reach_risk_ros.core.predict.errors import PredictError
from reach_risk_ros.core.predict.fast import FastForward
from reach_risk_ros.core.predict.models import Predictor, PredictorOutput, TensorBatch
from reach_risk_ros.core.predict.online import OnlinePredictor
from reach_risk_ros.core.types import Frame, RoadGeometry
from reach_risk_ros.offline.highd.road_frame import (
    frame_stamp_ns,
    road_frame_tracks,
    road_lane_markings,
)
from reach_risk_ros.offline.sim.traffic import TrafficConfig, simulate_traffic

MODELS = Path(__file__).resolve().parents[3] / "reach_risk_ros" / "data" / "models"
RTOL, ATOL = 1e-5, 2e-6
FIELDS = ("log_maneuver", "mu_pos", "sigma_pos", "rho_pos", "mu_acc", "sigma_acc", "rho_acc")


@cache
def _shipped(kind: str) -> Predictor:
    model = load_checkpoint(MODELS / f"{kind}.pt", kind=kind).model
    assert isinstance(model, Predictor)
    return model.eval()


@cache
def _traffic() -> tuple[tuple[Frame, ...], RoadGeometry]:
    """12 s of dense simulated direction-2 traffic as frames (ego: the longest-lived vehicle)."""
    config = TrafficConfig(
        duration_s=12.0, seed=11, warmup_s=15.0, flow_per_lane_vph=2200.0, measurement_noise=True
    )
    recording = simulate_traffic(config).recording
    tracks = [t for t in road_frame_tracks(recording).values() if t.driving_direction == 2]
    ego = max(tracks, key=lambda t: t.frame.shape[0])
    first = min(int(t.frame[0]) for t in tracks)
    last = max(int(t.frame[-1]) for t in tracks)
    frames = []
    for f in range(first, last + 1):
        objects = tuple(
            t.track_at(t.index_of_frame(f))
            for t in tracks
            if t is not ego and t.frame[0] <= f <= t.frame[-1]
        )
        if ego.frame[0] <= f <= ego.frame[-1]:
            frames.append(
                Frame(
                    frame_stamp_ns(f, recording.frame_rate_hz),
                    "road",
                    ego.track_at(ego.index_of_frame(f)),
                    objects,
                )
            )
    road = RoadGeometry(0, "road", road_lane_markings(recording, 2))
    return tuple(frames), road


def _batches() -> Iterator[TensorBatch]:
    """Feature batches of every 10th frame with predictable vehicles (>= 5 such frames)."""
    frames, road = _traffic()
    online = OnlinePredictor(_shipped("tlstma"))
    online.set_road(road)
    count = 0
    for k, frame in enumerate(frames):
        _, batch = online.features(frame)
        if batch is not None and k % 10 == 0:
            count += 1
            yield TensorBatch.from_features(batch)
    assert count >= 5


def _assert_same(fast: PredictorOutput, ref: PredictorOutput, steps: int, *,
                 rtol: float = RTOL, atol: float = ATOL) -> None:
    for name in FIELDS:
        a, b = getattr(fast, name), getattr(ref, name)
        if b is None:
            assert a is None
            continue
        assert a.shape[2] == steps
        torch.testing.assert_close(a, b[:, :, :steps], rtol=rtol, atol=atol, msg=name)


@pytest.mark.parametrize("kind", ["tlstma", "slstma", "tlstm", "slstm"])
def test_fast_forward_equals_reference_on_shipped_checkpoints(kind: str) -> None:
    model = _shipped(kind)
    full, published = FastForward(model), FastForward(model, model.config.published_steps)
    batches = list(_batches())
    assert max(b.size for b in batches) >= 10  # a busy road: many targets, full grids
    assert max(int(b.grid_mask.sum()) for b in batches) >= 25
    with torch.inference_mode():
        for batch in batches:
            ref = model(batch)
            _assert_same(full(batch), ref, model.config.horizon_steps)
            _assert_same(published(batch), ref, model.config.published_steps)


def test_fast_forward_empty_grid_and_single_target() -> None:
    model = _shipped("tlstma")
    fast = FastForward(model)
    batch = next(_batches()).index(torch.tensor([0]))
    empty = _without_neighbours(batch)
    with torch.inference_mode():
        for b in (batch, empty):
            _assert_same(fast(b), model(b), model.config.horizon_steps)


def test_fast_forward_rejects_bad_step_counts_and_trajectory_tables() -> None:
    with pytest.raises(PredictError, match="steps"):
        FastForward(_shipped("tlstma"), 0)
    with pytest.raises(PredictError, match="steps"):
        FastForward(_shipped("tlstma"), 9)
    batch = next(_batches())
    with pytest.raises(PredictError, match="no accelerations"), torch.inference_mode():
        FastForward(_shipped("tlstm")).acceleration_table(batch)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["tlstma", "slstma"])
def test_online_fast_path_equals_reference_path(kind: str) -> None:
    """Every published number of every frame of the simulated sequence, fast vs reference."""
    frames, road = _traffic()
    # the torch fast path (the default before issue 14, the GPU path); the fused numba default
    # is held to its own criterion against the float64 model in test_backend.py
    fast = OnlinePredictor(_shipped(kind), backend="torch")
    ref = OnlinePredictor(_shipped(kind), reference=True)
    fast.set_road(road)
    ref.set_road(road)
    predicted = 0
    for frame in frames:
        a, b = fast.update(frame), ref.update(frame)
        assert a.skipped == b.skipped
        pa, pb = a.predictions.predictions, b.predictions.predictions
        assert [p.object_id for p in pa] == [p.object_id for p in pb]
        predicted += len(pa)
        for x, y in zip(pa, pb, strict=True):
            assert x.dt_s == y.dt_s
            for mx, my in zip(x.modes, y.modes, strict=True):
                assert mx.maneuver == my.maneuver
                for name in ("probability", "mu_ax", "mu_ay", "sigma_ax", "sigma_ay", "rho"):
                    np.testing.assert_allclose(
                        getattr(mx, name), getattr(my, name), rtol=RTOL, atol=ATOL, err_msg=name
                    )
    assert predicted >= 1000


# FastForward's numba backend (fused.py) against the models' own forward pass, on the same
# inputs. The numba kernels round differently from torch (other summation orders), so they are
# held to a looser bound than the torch rewrite: 5e-5 relative + 1e-5 absolute. A wrong gate
# order, a wrong weight or a dropped bias changes the outputs by far more (checked below).
NUMBA_RTOL, NUMBA_ATOL = 5e-5, 1e-5


def _assert_numba_close(fast: PredictorOutput, ref: PredictorOutput, steps: int) -> None:
    _assert_same(fast, ref, steps, rtol=NUMBA_RTOL, atol=NUMBA_ATOL)


def _max_diff(fast: PredictorOutput, ref: PredictorOutput) -> float:
    worst = 0.0
    for name in FIELDS:
        a, b = getattr(fast, name), getattr(ref, name)
        if b is not None:
            worst = max(worst, float((a - b[:, :, : a.shape[2]]).abs().max()))
    return worst


def _without_neighbours(batch: TensorBatch) -> TensorBatch:
    return TensorBatch(
        batch.target_pos,
        batch.target_acc,
        batch.maneuver_features,
        batch.grid_pos,
        torch.zeros_like(batch.grid_mask),
        batch.velocity,
    )


@pytest.mark.parametrize("kind", ["tlstma", "slstma", "tlstm", "slstm"])
def test_numba_backend_equals_reference_on_shipped_checkpoints(kind: str) -> None:
    model = _shipped(kind)
    full = FastForward(model, backend="numba")
    published = FastForward(model, model.config.published_steps, backend="numba")
    assert full.backend == "numba"
    batches = list(_batches())
    big = max(batches, key=lambda b: b.size)
    assert big.size >= 16
    extra = [
        big.index(torch.arange(16)),  # batch size 16
        big.index(torch.tensor([3])),  # batch size 1
        _without_neighbours(big.index(torch.tensor([0]))),  # no neighbours at all
        _without_neighbours(big),
    ]
    partial = big.grid_mask.clone()
    partial[::2] = False  # every other target without neighbours, the rest with
    extra.append(TensorBatch(*(partial if n == "grid_mask" else v for n, v in vars(big).items())))
    with torch.inference_mode():
        for batch in [*batches, *extra]:
            ref = model(batch)
            _assert_numba_close(full(batch), ref, model.config.horizon_steps)
            _assert_numba_close(published(batch), ref, model.config.published_steps)
            table = (
                published.acceleration_table(batch) if model.spec.outputs_acceleration else None
            )
            if table is not None:
                torch_table = FastForward(model, model.config.published_steps).acceleration_table(
                    batch
                )
                torch.testing.assert_close(table, torch_table, rtol=NUMBA_RTOL, atol=NUMBA_ATOL)


def _swap_if(lstm: torch.nn.LSTM) -> None:
    """Swap the input and forget gate rows of an LSTM (a wrong gate order)."""
    h = lstm.hidden_size
    with torch.no_grad():
        for name in ("weight_ih_l0", "weight_hh_l0", "bias_ih_l0", "bias_hh_l0"):
            p = getattr(lstm, name)
            p.copy_(torch.cat([p[h : 2 * h], p[:h], p[2 * h :]]))


@pytest.mark.parametrize(
    "break_it",
    [
        lambda m: _swap_if(m.motion_net.neighbour_encoder.lstm),
        lambda m: _swap_if(m.motion_net.target_encoder.lstm),
        lambda m: _swap_if(m.motion_net.decoder),
        lambda m: _swap_if(m.maneuver_net.decoder),
        lambda m: m.motion_net.social.conv1.weight.data.mul_(1.01),
        lambda m: m.motion_net.social.conv2.bias.data.zero_(),
        lambda m: m.maneuver_net.encoder.embed.weight.data[0, 0].add_(0.05),
    ],
    ids=[
        "nb-gates",
        "target-gates",
        "decoder-gates",
        "stage1-gates",
        "conv1",
        "conv2-bias",
        "emb",
    ],
)
def test_a_wrong_gate_order_or_weight_is_detected(break_it: object) -> None:
    """The bound above is tight enough: a model with one thing wrong is far outside it."""
    model = _shipped("tlstma")
    broken = copy.deepcopy(model)
    break_it(broken)  # type: ignore[operator]
    wrong = FastForward(broken, backend="numba")
    batch = max(_batches(), key=lambda b: b.size)
    with torch.inference_mode():
        diff = _max_diff(wrong(batch), model(batch))
    assert diff > 100 * NUMBA_ATOL


def test_numba_backend_rejects_unknown_backends_and_non_float32_models() -> None:
    with pytest.raises(PredictError, match="backend"):
        FastForward(_shipped("tlstma"), backend="onnx")
    with pytest.raises(PredictError, match="float32"):
        FastForward(copy.deepcopy(_shipped("tlstma")).double(), backend="numba")
    with pytest.raises(PredictError, match="steps"):
        FastForward(_shipped("tlstma"), 0, backend="numba")
