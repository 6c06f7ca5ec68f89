"""Forward-pass choice at startup (core/predict/backend.py): numba where it matches the model."""

from __future__ import annotations

import pytest
import torch

from reach_risk_ros.bench.predictor import _frames
from reach_risk_ros.core import resources
from reach_risk_ros.core.predict import backend as backend_module
from reach_risk_ros.core.predict.backend import (
    TOLERANCE,
    check_batch,
    choose_forward,
    exact_table,
    reference_table,
    table_difference,
)
from reach_risk_ros.core.predict.checkpoint import load_checkpoint
from reach_risk_ros.core.predict.errors import PredictError
from reach_risk_ros.core.predict.models import Predictor, TensorBatch
from reach_risk_ros.core.predict.online import OnlinePredictor
from reach_risk_ros.core.types import RoadGeometry
from test.core.predict.test_fast import _traffic

ROAD = RoadGeometry(0, "road", (-5.625, -1.875, 1.875, 5.625))


@pytest.fixture(scope="module", params=["tlstma", "slstma"])
def shipped(request: pytest.FixtureRequest) -> Predictor:
    model = load_checkpoint(resources.model_path(request.param), kind=None).model
    assert isinstance(model, Predictor)
    return model


def test_shipped_checkpoints_run_the_checked_numba_forward(shipped: Predictor) -> None:
    fast, choice = choose_forward(shipped, 5)
    assert (choice.backend, choice.requested, choice.reason) == ("numba", "auto", "")
    assert choice.max_scaled_diff is not None
    assert 0.0 < choice.max_scaled_diff <= TOLERANCE
    assert choice.own_scaled_diff is not None
    assert choice.own_scaled_diff <= TOLERANCE
    assert fast.backend == "numba"
    # beyond the check batch: the bench's synthetic frames and test_fast's 12 s of dense
    # simulated traffic with measurement noise, against the float64 model (every 4th frame)
    frames, road = _traffic()
    worst = 0.0
    for sequence, lanes, every in ((_frames(12, 90, seed=3), ROAD, 10), (frames, road, 4)):
        probe = OnlinePredictor(shipped, backend="torch")
        probe.set_road(lanes)
        for k, frame in enumerate(sequence):
            _, features = probe.features(frame)  # type: ignore[arg-type]
            if features is None or k % every:
                continue
            batch = TensorBatch.from_features(features)
            with torch.inference_mode():
                table = fast.acceleration_table(batch)
            worst = max(worst, table_difference(table, exact_table(shipped, batch, 5))[0])
            # and the model's own float32 forward is within the same bound of float64
            own = reference_table(shipped, batch, 5)
            assert table_difference(own, exact_table(shipped, batch, 5))[0] <= TOLERANCE
    assert 0.0 < worst <= TOLERANCE


def test_check_batch_has_neighbours_and_full_history(shipped: Predictor) -> None:
    batch = check_batch(shipped)
    assert batch.size == 16
    assert int(batch.grid_mask.sum()) >= 16  # the social pooling path is exercised


def test_a_failed_check_falls_back_to_torch_and_says_why(
    shipped: Predictor, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(backend_module, "TOLERANCE", 0.0)
    fast, choice = choose_forward(shipped, 5)
    assert choice.backend == "torch"
    assert fast.backend == "torch"
    assert "above 0" in choice.reason
    with pytest.raises(PredictError, match="above 0"):
        choose_forward(shipped, 5, backend="numba")


def test_torch_where_numba_cannot_run(shipped: Predictor) -> None:
    fast, choice = choose_forward(shipped, 5, backend="torch")
    assert (fast.backend, choice.backend, choice.max_scaled_diff) == ("torch", "torch", None)
    double = load_checkpoint(resources.model_path("tlstma"), kind=None).model.double()
    assert isinstance(double, Predictor)
    fast, choice = choose_forward(double, 5)
    assert choice.backend == "torch"
    with pytest.raises(PredictError, match="float32 model on the CPU"):
        choose_forward(double, 5, backend="numba")
    with pytest.raises(PredictError, match="unknown forward backend"):
        choose_forward(shipped, 5, backend="onnx")


def test_online_predictor_default_and_reference(shipped: Predictor) -> None:
    assert OnlinePredictor(shipped).backend.backend == "numba"
    assert OnlinePredictor(shipped, backend="torch").backend.backend == "torch"
    assert OnlinePredictor(shipped, reference=True).backend.backend == "torch"  # unused there
