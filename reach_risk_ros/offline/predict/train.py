"""Training of the predictors (Adam, lr 1e-3 as the paper; early stopping on validation).

* Stage 1 (:class:`ManeuverNet`, shared by T-LSTMa and T-LSTM, trained once): NLL of the true
  maneuver, -log P(m* | X), averaged over the K steps.
* Stage 2 of the two-stage models and the trajectory part of the joint models: NLL of the true
  future positions under the true maneuver's component (the usual practice of Deo & Trivedi
  2018 for the mixture of eq. nll-revised: the maneuver weights are learnt separately), averaged
  over the K steps. For acceleration models the positions are propagated from the predicted
  accelerations (eq. propagate) with sigma~ = sigma dt^2 / 2. The first ``warmup_epochs`` train
  the means with the mean squared error, as Deo & Trivedi do, because the NLL of a model that
  starts far from the data is badly conditioned.
* Joint models (S-LSTM, S-LSTMa) add the cross entropy of their maneuver head.
* Stages are trained separately; stage 2 never updates stage 1.

Early stopping: after the warm-up, the weights with the lowest validation loss are kept; training
stops after ``patience`` epochs without improvement, after ``max_epochs`` or when the time budget
is spent.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from reach_risk_ros.core.predict.errors import PredictError
from reach_risk_ros.core.predict.gaussian import bivariate_nll
from reach_risk_ros.core.predict.kinematic import KinematicPredictor
from reach_risk_ros.core.predict.models import ManeuverNet, Predictor, PredictorOutput, TensorBatch
from reach_risk_ros.offline.predict.dataset import SampleSet


@dataclass(frozen=True)
class TrainConfig:
    """Optimiser and stopping settings of one training run."""

    batch_size: int = 128
    learning_rate: float = 1e-3
    max_epochs: int = 40
    patience: int = 5
    warmup_epochs: int = 2
    time_budget_s: float = 600.0
    seed: int = 0
    device: str = "cpu"
    show_progress: bool = True


@dataclass
class TrainReport:
    """What one training run did (stored in the checkpoint's ``info``)."""

    epochs: int = 0
    best_epoch: int = -1
    best_val_loss: float = math.inf
    train_loss: list[float] = field(default_factory=list)
    val_loss: list[float] = field(default_factory=list)
    seconds: float = 0.0
    stop_reason: str = ""

    def as_dict(self) -> dict[str, object]:
        """Plain data for the checkpoint."""
        return {
            "epochs": self.epochs,
            "best_epoch": self.best_epoch,
            "best_val_loss": self.best_val_loss,
            "train_loss": list(self.train_loss),
            "val_loss": list(self.val_loss),
            "seconds": self.seconds,
            "stop_reason": self.stop_reason,
        }


@dataclass(frozen=True)
class TensorSamples:
    """A :class:`SampleSet` as tensors: inputs, ``future`` (N, K, 2), ``label`` (N,)."""

    batch: TensorBatch
    future: torch.Tensor
    label: torch.Tensor

    @classmethod
    def from_samples(cls, samples: SampleSet, device: str = "cpu") -> TensorSamples:
        """Copy ``samples`` to tensors on ``device``."""
        return cls(
            batch=TensorBatch.from_features(samples.features, device),
            future=torch.as_tensor(samples.future, device=device),
            label=torch.as_tensor(samples.label, device=device),
        )

    @property
    def size(self) -> int:
        """Number of samples."""
        return int(self.label.shape[0])

    def index(self, rows: torch.Tensor) -> TensorSamples:
        """The samples at ``rows``."""
        return TensorSamples(self.batch.index(rows), self.future[rows], self.label[rows])

    def chunks(self, size: int) -> Iterator[TensorSamples]:
        """Consecutive chunks of at most ``size`` samples."""
        for start in range(0, self.size, size):
            yield self.index(torch.arange(start, min(start + size, self.size)))


def maneuver_nll(log_maneuver: torch.Tensor, label: torch.Tensor) -> torch.Tensor:
    """Mean over batch and steps of -log P(m* | X); ``log_maneuver`` (B, M, K), ``label`` (B,)."""
    b_idx = torch.arange(label.shape[0], device=label.device)
    return -log_maneuver[b_idx, label, :].mean()


def true_mode_loss(
    output: PredictorOutput, future: torch.Tensor, label: torch.Tensor, use_nll: bool
) -> torch.Tensor:
    """NLL (or MSE when ``use_nll`` is False) of ``future`` (B, K, 2) under the true mode."""
    b_idx = torch.arange(label.shape[0], device=label.device)
    mu = output.mu_pos[b_idx, label]
    if not use_nll:
        return ((mu - future) ** 2).sum(dim=-1).mean()
    nll = bivariate_nll(future, mu, output.sigma_pos[b_idx, label], output.rho_pos[b_idx, label])
    return nll.mean()


LossFn = Callable[[TensorSamples, bool], torch.Tensor]


def fit(
    module: nn.Module,
    parameters: list[nn.Parameter],
    loss_fn: LossFn,
    *,
    train: TensorSamples,
    val: TensorSamples,
    settings: TrainConfig,
    description: str,
) -> TrainReport:
    """Minimise ``loss_fn(samples, use_nll)`` over ``parameters`` with early stopping.

    ``use_nll`` is False during the warm-up epochs. The best validation state of ``module``
    (over the post-warm-up epochs) is restored at the end.
    """
    if train.size == 0 or val.size == 0:
        raise PredictError(f"{description}: training needs non-empty train and validation sets")
    torch.manual_seed(settings.seed)
    generator = torch.Generator().manual_seed(settings.seed)
    optimiser = torch.optim.Adam(parameters, lr=settings.learning_rate)
    report = TrainReport()
    best_state = copy.deepcopy(module.state_dict())
    start = time.monotonic()
    stale = 0
    epochs = tqdm(range(settings.max_epochs), desc=description, disable=not settings.show_progress)
    for epoch in epochs:
        use_nll = epoch >= settings.warmup_epochs
        module.train()
        order = torch.randperm(train.size, generator=generator)
        total, count = 0.0, 0
        for begin in range(0, train.size, settings.batch_size):
            rows = order[begin : begin + settings.batch_size]
            loss = loss_fn(train.index(rows), use_nll)
            optimiser.zero_grad()
            loss.backward()  # type: ignore[no-untyped-call]
            nn.utils.clip_grad_norm_(parameters, 10.0)
            optimiser.step()
            total += float(loss.detach()) * rows.shape[0]
            count += rows.shape[0]
        module.eval()
        with torch.no_grad():
            val_total = sum(
                float(loss_fn(chunk, use_nll)) * chunk.size for chunk in val.chunks(1024)
            )
        val_loss = val_total / val.size
        report.train_loss.append(total / count)
        report.val_loss.append(val_loss)
        report.epochs = epoch + 1
        epochs.set_postfix(train=f"{total / count:.3f}", val=f"{val_loss:.3f}")
        if use_nll and math.isfinite(val_loss) and val_loss < report.best_val_loss:
            report.best_val_loss = val_loss
            report.best_epoch = epoch
            best_state = copy.deepcopy(module.state_dict())
            stale = 0
        elif use_nll:
            stale += 1
        if stale >= settings.patience:
            report.stop_reason = f"no validation improvement for {settings.patience} epochs"
            break
        if time.monotonic() - start > settings.time_budget_s:
            report.stop_reason = f"time budget {settings.time_budget_s:.0f} s spent"
            break
    else:
        report.stop_reason = f"max_epochs {settings.max_epochs} reached"
    if report.best_epoch < 0:
        report.stop_reason += "; no post-warm-up epoch, keeping the last weights"
        best_state = copy.deepcopy(module.state_dict())
    module.load_state_dict(best_state)
    module.eval()
    report.seconds = time.monotonic() - start
    return report


def train_maneuver_net(
    net: ManeuverNet, train: TensorSamples, val: TensorSamples, settings: TrainConfig
) -> TrainReport:
    """Stage 1: NLL of the true maneuver (no warm-up needed)."""

    def loss_fn(samples: TensorSamples, _use_nll: bool) -> torch.Tensor:
        return maneuver_nll(net(samples.batch.maneuver_features), samples.label)

    stage1 = TrainConfig(**{**settings.__dict__, "warmup_epochs": 0})
    return fit(
        net,
        list(net.parameters()),
        loss_fn,
        train=train,
        val=val,
        settings=stage1,
        description="stage 1 maneuver",
    )


def train_motion(
    model: Predictor, train: TensorSamples, val: TensorSamples, settings: TrainConfig
) -> TrainReport:
    """Stage 2 of a two-stage model (stage 1 frozen) or the whole of a joint model."""
    net = model.motion_net

    def loss_fn(samples: TensorSamples, use_nll: bool) -> torch.Tensor:
        b = samples.batch
        raw, logits = net(b.target_pos, b.target_acc, b.grid_pos, b.grid_mask)
        steps = model.config.horizon_steps
        dummy = torch.zeros(b.size, 3, steps, device=raw.device)
        output = model.decode(raw, dummy, b.velocity, b.target_acc[:, -1, :])
        loss = true_mode_loss(output, samples.future, samples.label, use_nll)
        if logits is not None:
            loss = loss + nn.functional.cross_entropy(logits, samples.label)
        return loss

    name = model.spec.display_name
    return fit(
        net,
        list(net.parameters()),
        loss_fn,
        train=train,
        val=val,
        settings=settings,
        description=f"{name} motion",
    )


def fit_kinematic(model: KinematicPredictor, train: TensorSamples) -> TrainReport:
    """CV / CA: fit the per-step position sigma on the training samples."""
    start = time.monotonic()
    model.fit_position_sigma(train.batch, train.future)
    return TrainReport(epochs=0, seconds=time.monotonic() - start, stop_reason="closed form")


def sample_summary(samples: SampleSet) -> dict[str, object]:
    """Counts and recordings of a sample set, for checkpoint info."""
    return {
        "samples": samples.size,
        "per_maneuver": samples.counts(),
        "recordings": sorted(int(r) for r in np.unique(samples.recording_id)),
    }
