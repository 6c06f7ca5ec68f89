"""Model outputs, invariances, training that learns, kinematic baselines, checkpoints."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from reach_risk_ros.core.predict.checkpoint import build_model, load_checkpoint, save_checkpoint
from reach_risk_ros.core.predict.config import PredictorConfig
from reach_risk_ros.core.predict.errors import CheckpointError
from reach_risk_ros.core.predict.gaussian import propagate, propagated_sigma
from reach_risk_ros.core.predict.kinematic import KinematicPredictor
from reach_risk_ros.core.predict.models import MODEL_SPECS, Predictor, TensorBatch
from reach_risk_ros.offline.highd.reader import Recording
from reach_risk_ros.offline.predict.dataset import SampleSet, samples_from_recording
from reach_risk_ros.offline.predict.pipeline import model_metrics
from reach_risk_ros.offline.predict.train import (
    TensorSamples,
    TrainConfig,
    train_maneuver_net,
    train_motion,
)

CFG = PredictorConfig()


@pytest.fixture(scope="module")
def toy_samples(toy_recording: Recording) -> SampleSet:
    samples = samples_from_recording(toy_recording, CFG, True, np.random.default_rng(0))
    assert samples is not None
    return samples


@pytest.mark.parametrize("kind", sorted(MODEL_SPECS))
def test_output_shapes_and_ranges(kind: str, toy_samples: SampleSet) -> None:
    torch.manual_seed(0)
    model = Predictor(kind, CFG).eval()
    batch = TensorBatch.from_features(toy_samples.subset(np.arange(20)).features)
    with torch.inference_mode():
        out = model(batch)
    k = CFG.horizon_steps
    assert out.mu_pos.shape == (20, 3, k, 2)
    assert out.log_maneuver.shape == (20, 3, k)
    torch.testing.assert_close(out.log_maneuver.exp().sum(dim=1), torch.ones(20, k))
    assert bool((out.sigma_pos > 0).all())
    assert bool((out.rho_pos.abs() < 1).all())
    if MODEL_SPECS[kind].outputs_acceleration:
        assert out.mu_acc is not None
        assert out.sigma_acc is not None
        v0 = batch.velocity.unsqueeze(1).expand(-1, 3, -1)
        torch.testing.assert_close(out.mu_pos, propagate(out.mu_acc, v0, CFG.step_dt_s))
        torch.testing.assert_close(out.sigma_pos, propagated_sigma(out.sigma_acc, 0.4))
    else:
        assert out.mu_acc is None


def test_empty_grid_cells_do_not_matter(toy_samples: SampleSet) -> None:
    model = Predictor("tlstma", CFG).eval()
    batch = TensorBatch.from_features(toy_samples.subset(np.arange(10)).features)
    noisy = torch.where(
        batch.grid_mask[:, :, None, None], batch.grid_pos, torch.randn_like(batch.grid_pos) * 50
    )
    changed = TensorBatch(
        batch.target_pos, batch.target_acc, batch.maneuver_features, noisy, batch.grid_mask,
        batch.velocity,
    )  # fmt: skip
    with torch.inference_mode():
        torch.testing.assert_close(model(batch).mu_pos, model(changed).mu_pos)


def test_batched_equals_one_by_one(toy_samples: SampleSet) -> None:
    model = Predictor("tlstma", CFG).eval()
    batch = TensorBatch.from_features(toy_samples.subset(np.arange(8)).features)
    with torch.inference_mode():
        full = model(batch)
        for i in range(8):
            one = model(batch.index(torch.tensor([i])))
            torch.testing.assert_close(one.mu_acc, full.mu_acc[i : i + 1], atol=1e-5, rtol=1e-5)
            torch.testing.assert_close(
                one.log_maneuver, full.log_maneuver[i : i + 1], atol=1e-5, rtol=1e-5
            )


def test_short_training_learns(toy_samples: SampleSet) -> None:
    """A few epochs on the toy data beat the untrained model (= CA) and the uniform prior."""
    n = toy_samples.size
    order = np.random.default_rng(0).permutation(n)
    train = TensorSamples.from_samples(toy_samples.subset(order[: int(0.75 * n)]))
    val = TensorSamples.from_samples(toy_samples.subset(order[int(0.75 * n) :]))
    settings = TrainConfig(
        batch_size=32, max_epochs=6, warmup_epochs=2, patience=10, show_progress=False
    )
    torch.manual_seed(0)
    model = Predictor("tlstma", CFG)
    before = model_metrics("tlstma", model.eval(), val)
    assert model.maneuver_net is not None
    s1 = train_maneuver_net(model.maneuver_net, train, val, settings)
    s2 = train_motion(model, train, val, settings)
    after = model_metrics("tlstma", model.eval(), val)
    assert s1.best_val_loss < np.log(3.0)  # better than the uniform maneuver prior
    assert s2.best_epoch >= 2
    # untrained, the skip connection makes T-LSTMa the CA predictor: training must improve on it
    assert after["ade_m_2s_overall"] < 0.9 * before["ade_m_2s_overall"]
    assert after["nll_2s_overall"] < before["nll_2s_overall"] - 10.0


def test_kinematic_baselines_are_exact_on_their_own_motion(toy_samples: SampleSet) -> None:
    batch = TensorBatch.from_features(toy_samples.features)
    ca = KinematicPredictor("ca", CFG)
    t = CFG.step_dt_s * torch.arange(1, CFG.horizon_steps + 1)[None, :, None]
    expected = batch.velocity[:, None, :] * t + 0.5 * batch.target_acc[:, -1:, :] * t**2
    torch.testing.assert_close(ca.mean_positions(batch), expected, atol=1e-3, rtol=1e-5)
    cv = KinematicPredictor("cv", CFG)
    torch.testing.assert_close(cv.mean_positions(batch), batch.velocity[:, None, :] * t)
    future = torch.as_tensor(toy_samples.future)
    ca.fit_position_sigma(batch, future)
    resid = future - ca.mean_positions(batch)
    torch.testing.assert_close(ca.sigma_pos[-1], resid[:, -1].pow(2).mean(0).sqrt())


def test_checkpoint_round_trip_and_errors(tmp_path: Path, toy_samples: SampleSet) -> None:
    torch.manual_seed(1)
    model = build_model("tlstma", CFG)
    path = tmp_path / "m.pt"
    save_checkpoint(path, "tlstma", model, CFG, metrics={"x": 1.0}, info={"data": "toy"})
    loaded = load_checkpoint(path, kind="tlstma")
    assert loaded.metrics == {"x": 1.0}
    assert path.stat().st_size < 5 * 1024 * 1024
    batch = TensorBatch.from_features(toy_samples.subset(np.arange(5)).features)
    with torch.inference_mode():
        torch.testing.assert_close(loaded.model(batch).mu_pos, model.eval()(batch).mu_pos)
    with pytest.raises(CheckpointError, match=r"nope\.pt does not exist"):
        load_checkpoint(tmp_path / "nope.pt")
    with pytest.raises(CheckpointError, match="holds a 'tlstma' model, expected 'slstm'"):
        load_checkpoint(path, kind="slstm")
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match=r"bad\.pt is unreadable"):
        load_checkpoint(tmp_path / "bad.pt")
    small = PredictorConfig(decoder_size=64)
    save_checkpoint(tmp_path / "odd.pt", "tlstma", model, small)  # weights of another size
    with pytest.raises(CheckpointError, match=r"odd\.pt is incompatible"):
        load_checkpoint(tmp_path / "odd.pt")
    torch.save({"format": "something else"}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="not a reach_risk_ros predictor checkpoint"):
        load_checkpoint(tmp_path / "other.pt")
