"""The learned predictors: T-LSTMa and the baselines T-LSTM, S-LSTM, S-LSTMa (torch).

Building blocks (sizes from :class:`PredictorConfig`, the paper's section 5.1):

* :class:`HistoryEncoder`: input embedding (32, LeakyReLU) + LSTM encoder (64) over the 2 s
  history; one for the target, one shared by all neighbours (as Deo & Trivedi 2018).
* :class:`SocialPooling`: neighbour encodings placed in the 13 x 3 grid, conv 3x3 x 64,
  conv 3x1 x 16, max pool 2x1 (padding 1 along the rows, as Deo & Trivedi): 16 x 5 = 80 features.
* :class:`ManeuverNet` (stage 1, "LC" in Fig. 2): embedding + LSTM encoder (64) over the
  stage-1 features x = [x_T, b, d], FC (32), LSTM decoder (128) over the K future steps, softmax
  over keep / left / right per step: P(m | X).
* :class:`MotionNet` (stage 2, "A" in Fig. 2): target encoder -> FC (32), concatenated with the
  social pooling features and a maneuver one-hot, LSTM decoder (128) over K steps, 5 outputs per
  step and maneuver: (mu_1, mu_2, sigma_1, sigma_2, rho) of accelerations [m/s^2] (acceleration
  models) or of positions relative to the current one [m] (trajectory models, as published).
  Acceleration means have a skip connection from the target's current measured acceleration
  (our choice, not in the paper: it makes the untrained model the CA baseline, which trains
  far faster on two CPU cores).

Model kinds (:data:`MODEL_SPECS`):

==========  ===========  =========================  ==========================================
kind        maneuvers    stage-2 target input       output
==========  ===========  =========================  ==========================================
tlstma      stage 1 net  positions + accelerations  accelerations, positions by eq. propagate
tlstm       stage 1 net  positions                  positions (Wang et al. 2021)
slstm       joint head   positions                  positions (CS-LSTM, Deo & Trivedi 2018)
slstma      joint head   positions + accelerations  accelerations, positions by eq. propagate
==========  ===========  =========================  ==========================================

Joint models predict one maneuver distribution from the stage-2 encoding (as CS-LSTM), used
for every step. S-LSTMa gets the same inputs as T-LSTMa so that the two differ only in the
decoupling of the maneuver model, the point the paper's comparison makes.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from reach_risk_ros.core.predict.config import PredictorConfig
from reach_risk_ros.core.predict.errors import PredictError
from reach_risk_ros.core.predict.features import FeatureBatch
from reach_risk_ros.core.predict.gaussian import propagate, propagated_sigma

MANEUVERS = 3


@dataclass(frozen=True)
class ModelSpec:
    """How a model kind is built: two-stage or joint, stage-2 inputs and output kind."""

    kind: str
    display_name: str
    two_stage: bool
    uses_acceleration_input: bool
    outputs_acceleration: bool


MODEL_SPECS: dict[str, ModelSpec] = {
    "tlstma": ModelSpec("tlstma", "T-LSTMa", True, True, True),
    "tlstm": ModelSpec("tlstm", "T-LSTM", True, False, False),
    "slstm": ModelSpec("slstm", "S-LSTM", False, False, False),
    "slstma": ModelSpec("slstma", "S-LSTMa", False, True, True),
}


def model_spec(kind: str) -> ModelSpec:
    """Spec of ``kind``; unknown kinds raise."""
    if kind in MODEL_SPECS:
        return MODEL_SPECS[kind]
    raise PredictError(f"unknown model kind {kind!r}; known: {sorted(MODEL_SPECS)}")


@dataclass(frozen=True)
class PredictorOutput:
    """Predicted distributions for B targets, M = 3 maneuvers, K steps.

    ``log_maneuver`` (B, M, K) log P(m) per step; ``mu_pos``, ``sigma_pos`` (B, M, K, 2) [m]
    relative to the current position; ``rho_pos`` (B, M, K). For acceleration models
    ``mu_acc``, ``sigma_acc`` (B, M, K, 2) [m/s^2] and ``rho_acc`` (B, M, K), else None.
    """

    log_maneuver: torch.Tensor
    mu_pos: torch.Tensor
    sigma_pos: torch.Tensor
    rho_pos: torch.Tensor
    mu_acc: torch.Tensor | None = None
    sigma_acc: torch.Tensor | None = None
    rho_acc: torch.Tensor | None = None


@dataclass(frozen=True)
class TensorBatch:
    """:class:`FeatureBatch` as tensors (same names and shapes)."""

    target_pos: torch.Tensor
    target_acc: torch.Tensor
    maneuver_features: torch.Tensor
    grid_pos: torch.Tensor
    grid_mask: torch.Tensor
    velocity: torch.Tensor

    @classmethod
    def from_features(
        cls, features: FeatureBatch, device: torch.device | str = "cpu"
    ) -> TensorBatch:
        """Copy a numpy feature batch to ``device``."""
        return cls(
            target_pos=torch.as_tensor(features.target_pos, device=device),
            target_acc=torch.as_tensor(features.target_acc, device=device),
            maneuver_features=torch.as_tensor(features.maneuver_features, device=device),
            grid_pos=torch.as_tensor(features.grid_pos, device=device),
            grid_mask=torch.as_tensor(features.grid_mask, device=device),
            velocity=torch.as_tensor(features.velocity, device=device),
        )

    def index(self, rows: torch.Tensor) -> TensorBatch:
        """The rows ``rows`` of every tensor."""
        return TensorBatch(
            target_pos=self.target_pos[rows],
            target_acc=self.target_acc[rows],
            maneuver_features=self.maneuver_features[rows],
            grid_pos=self.grid_pos[rows],
            grid_mask=self.grid_mask[rows],
            velocity=self.velocity[rows],
        )

    @property
    def size(self) -> int:
        """Batch size B."""
        return int(self.target_pos.shape[0])


def run_decoder(lstm: nn.LSTM, inputs: torch.Tensor, steps: int) -> torch.Tensor:
    """Decoder hidden states (N, steps, H) for the same input (N, D) at every step (as the
    decoders of Deo & Trivedi, which are fed the encoding at each step)."""
    out, _ = lstm(inputs.unsqueeze(1).expand(-1, steps, -1))
    result: torch.Tensor = out
    return result


class HistoryEncoder(nn.Module):
    """Embedding + LSTM over a history (N, T, D) -> last hidden state (N, encoder_size)."""

    def __init__(self, input_size: int, config: PredictorConfig) -> None:
        super().__init__()
        self.embed = nn.Linear(input_size, config.embedding_size)
        self.act = nn.LeakyReLU(0.1)
        self.lstm = nn.LSTM(config.embedding_size, config.encoder_size, batch_first=True)

    def forward(self, history: torch.Tensor) -> torch.Tensor:
        """(N, T, D) -> (N, encoder_size)."""
        _, (h, _) = self.lstm(self.act(self.embed(history)))
        last: torch.Tensor = h[-1]
        return last


class SocialPooling(nn.Module):
    """Convolutional social pooling over the (rows x 3) grid of neighbour encodings."""

    def __init__(self, config: PredictorConfig) -> None:
        super().__init__()
        self.rows = config.grid_rows
        self.cols = config.grid_cols
        self.conv1 = nn.Conv2d(config.encoder_size, config.conv1_filters, (3, 3))
        self.conv2 = nn.Conv2d(config.conv1_filters, config.conv2_filters, (3, 1))
        self.pool = nn.MaxPool2d((2, 1), padding=(1, 0))
        self.act = nn.LeakyReLU(0.1)
        pooled_rows = (self.rows - 4 + 2 - 2) // 2 + 1
        self.output_size = config.conv2_filters * pooled_rows

    def forward(self, cells: torch.Tensor) -> torch.Tensor:
        """(B, rows * cols, encoder) -> (B, output_size)."""
        b = cells.shape[0]
        grid = cells.view(b, self.rows, self.cols, -1).permute(0, 3, 1, 2)
        out: torch.Tensor = self.pool(self.act(self.conv2(self.act(self.conv1(grid)))))
        return out.reshape(b, -1)


def _maneuver_feature_scale(config: PredictorConfig) -> torch.Tensor:
    sx, sy = config.position_scale_m
    scale = [sx, sy]
    for _ in range(6):
        scale += [sx, sy, 1.0]
    scale += [1.0, 1.0, 1.0]
    return torch.tensor(scale, dtype=torch.float32)


class ManeuverNet(nn.Module):
    """Stage 1: P(m | X) per future step, (B, T, 23) -> log probabilities (B, M, K)."""

    feature_scale: torch.Tensor

    def __init__(self, config: PredictorConfig) -> None:
        super().__init__()
        self.steps = config.horizon_steps
        self.register_buffer("feature_scale", _maneuver_feature_scale(config))
        self.encoder = HistoryEncoder(config.maneuver_feature_size, config)
        self.fc = nn.Linear(config.encoder_size, config.fc_size)
        self.act = nn.LeakyReLU(0.1)
        self.decoder = nn.LSTM(config.fc_size, config.decoder_size, batch_first=True)
        self.head = nn.Linear(config.decoder_size, MANEUVERS)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """(B, T, 23) raw features -> (B, M, K) log P(m)."""
        enc = self.act(self.fc(self.encoder(features / self.feature_scale)))
        dec = run_decoder(self.decoder, enc, self.steps)
        return torch.log_softmax(self.head(dec), dim=-1).transpose(1, 2)


class MotionNet(nn.Module):
    """Stage 2 with convolutional social pooling; also the whole of the joint models."""

    pos_scale: torch.Tensor
    acc_scale: torch.Tensor

    def __init__(self, config: PredictorConfig, spec: ModelSpec) -> None:
        super().__init__()
        self.config = config
        self.spec = spec
        sx, sy = config.position_scale_m
        ax, ay = config.accel_scale_mps2
        self.register_buffer("pos_scale", torch.tensor([sx, sy], dtype=torch.float32))
        self.register_buffer("acc_scale", torch.tensor([ax, ay], dtype=torch.float32))
        target_inputs = 4 if spec.uses_acceleration_input else 2
        self.target_encoder = HistoryEncoder(target_inputs, config)
        self.neighbour_encoder = HistoryEncoder(2, config)
        self.dyn = nn.Linear(config.encoder_size, config.fc_size)
        self.social = SocialPooling(config)
        self.act = nn.LeakyReLU(0.1)
        encoding = config.fc_size + self.social.output_size
        self.maneuver_head = nn.Linear(encoding, MANEUVERS) if not spec.two_stage else None
        self.decoder = nn.LSTM(encoding + MANEUVERS, config.decoder_size, batch_first=True)
        self.head = nn.Linear(config.decoder_size, 5)

    def forward(
        self,
        target_pos: torch.Tensor,
        target_acc: torch.Tensor,
        grid_pos: torch.Tensor,
        grid_mask: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Raw outputs (B, M, K, 5) and joint maneuver logits (B, M) or None.

        ``target_pos`` (B, T, 2) [m], ``target_acc`` (B, T, 2) [m/s^2], ``grid_pos``
        (B, cells, T, 2) [m], ``grid_mask`` (B, cells) bool.
        """
        b = target_pos.shape[0]
        parts = [target_pos / self.pos_scale]
        if self.spec.uses_acceleration_input:
            parts.append(target_acc / self.acc_scale)
        dyn = self.act(self.dyn(self.target_encoder(torch.cat(parts, dim=-1))))
        cells = torch.zeros(
            b, grid_mask.shape[1], self.config.encoder_size, dtype=dyn.dtype, device=dyn.device
        )
        if bool(grid_mask.any()):
            cells[grid_mask] = self.neighbour_encoder(grid_pos[grid_mask] / self.pos_scale)
        enc = torch.cat([dyn, self.social(cells)], dim=-1)  # (B, E)
        logits = self.maneuver_head(enc) if self.maneuver_head is not None else None
        eye = torch.eye(MANEUVERS, dtype=enc.dtype, device=enc.device)
        per_mode = torch.cat(
            [enc.unsqueeze(1).expand(-1, MANEUVERS, -1), eye.expand(b, -1, -1)], dim=-1
        ).reshape(b * MANEUVERS, -1)
        steps = self.config.horizon_steps
        dec = run_decoder(self.decoder, per_mode, steps)
        return self.head(dec).view(b, MANEUVERS, steps, 5), logits


class Predictor(nn.Module):
    """One learned model of :data:`MODEL_SPECS`: optional stage 1 plus :class:`MotionNet`."""

    def __init__(self, kind: str, config: PredictorConfig) -> None:
        super().__init__()
        self.spec = model_spec(kind)
        self.config = config
        self.maneuver_net = ManeuverNet(config) if self.spec.two_stage else None
        self.motion_net = MotionNet(config, self.spec)

    def maneuver_log_probs(
        self, maneuver_features: torch.Tensor, joint_logits: torch.Tensor | None
    ) -> torch.Tensor:
        """(B, M, K) log P(m) from stage 1 or from the joint head."""
        if self.maneuver_net is not None:
            stage1: torch.Tensor = self.maneuver_net(maneuver_features)
            return stage1
        if joint_logits is None:
            raise PredictError("a joint model needs its maneuver head")
        log_p = torch.log_softmax(joint_logits, dim=-1)
        return log_p.unsqueeze(-1).expand(-1, -1, self.config.horizon_steps)

    def forward(self, batch: TensorBatch) -> PredictorOutput:
        """Distributions for a batch (shapes in :class:`PredictorOutput`)."""
        raw, logits = self.motion_net(
            batch.target_pos, batch.target_acc, batch.grid_pos, batch.grid_mask
        )
        log_m = self.maneuver_log_probs(batch.maneuver_features, logits)
        return self.decode(raw, log_m, batch.velocity, batch.target_acc[:, -1, :])

    def decode(
        self,
        raw: torch.Tensor,
        log_maneuver: torch.Tensor,
        velocity: torch.Tensor,
        current_acc: torch.Tensor,
    ) -> PredictorOutput:
        """Raw stage-2 outputs (B, M, K, 5) -> distributions (eq. propagate for accelerations).

        ``velocity`` and ``current_acc`` (B, 2) are the target's current measured state.
        Acceleration models have a skip connection: the network's mean output is added to the
        current measured acceleration (so an untrained network starts as the CA baseline).
        """
        cfg = self.config
        log_sigma = raw[..., 2:4].clamp(cfg.min_log_sigma, cfg.max_log_sigma)
        rho = torch.tanh(raw[..., 4]) * 0.99
        if self.spec.outputs_acceleration:
            acc_scale = self.motion_net.acc_scale
            mu_acc = raw[..., 0:2] * acc_scale + current_acc[:, None, None, :]
            sigma_acc = torch.exp(log_sigma) * acc_scale
            v0 = velocity.unsqueeze(1).expand(-1, MANEUVERS, -1)
            return PredictorOutput(
                log_maneuver=log_maneuver,
                mu_pos=propagate(mu_acc, v0, cfg.step_dt_s),
                sigma_pos=propagated_sigma(sigma_acc, cfg.step_dt_s),
                rho_pos=rho,
                mu_acc=mu_acc,
                sigma_acc=sigma_acc,
                rho_acc=rho,
            )
        pos_scale = self.motion_net.pos_scale
        return PredictorOutput(
            log_maneuver=log_maneuver,
            mu_pos=raw[..., 0:2] * pos_scale,
            sigma_pos=torch.exp(log_sigma) * pos_scale,
            rho_pos=rho,
        )
