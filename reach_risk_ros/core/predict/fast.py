"""Inference-only forward pass of a :class:`Predictor`, the same function computed with less work.

:meth:`Predictor.forward` (models.py) stays the reference (training, evaluation, tests);
:class:`FastForward` is what the online predictor runs per frame. It gives the same outputs up
to float32 rounding (summation order, tanh via sigmoid; ``test/core/predict/test_fast.py``
checks 1e-5 relative + 2e-6 absolute on the shipped checkpoints). The savings, all rewrites of
the same formulas:

* **Decoders** (stage 1 and stage 2, fed the same input at every step): the input part of
  the LSTM gates, W_ih x + b_ih + b_hh, is computed once instead of once per step; the first
  step starts from h = c = 0, so its recurrent product is skipped. For stage 2 the input is
  [encoding (E), one-hot maneuver (3)], so W_ih [enc, e_m] = W_enc enc + W_ih[:, E + m]: the
  encoding part is computed once per target instead of once per (target, maneuver). The
  recurrence is a Python loop over the steps with tanh(x) = 2 sigmoid(2x) - 1 (:class:`_Decoder`).
* **Only the steps that are used**: decoders are causal (step k depends on steps <= k only), so
  ``steps`` < horizon_steps (the node publishes 5 of the 8 model steps) computes exactly the
  first ``steps`` outputs of the full forward pass and skips the rest.
* **Social pooling**: conv 3x3 over a 3-column grid has one output column, so it is a single
  matrix product of the (B * 11, 3 * 3 * 64) row windows with the reshaped kernel; the same for
  conv 3x1; max pool 2x1 with padding 1 on 9 rows = row 0 alone, then pairs (1, 2) ... (7, 8).

The neighbour encoder is not shared between targets: a neighbour's history enters relative to
the *target's* current position (features.py), so each (target, neighbour) pair has its own
LSTM input and its own encoding; reusing one encoding per vehicle would change the model.

:meth:`FastForward.acceleration_table` returns only what the node publishes (no position
propagation). Weights are copied at construction: rebuild after changing the model's parameters.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as nnf

from reach_risk_ros.core.predict.errors import PredictError
from reach_risk_ros.core.predict.fused import FusedForward
from reach_risk_ros.core.predict.models import (
    MANEUVERS,
    HistoryEncoder,
    Predictor,
    PredictorOutput,
    TensorBatch,
)

_SLOPE = 0.1  # LeakyReLU negative slope of every layer in models.py
BACKENDS = ("torch", "numba")


def _tensor(module: nn.Module, name: str) -> torch.Tensor:
    """A parameter or buffer of ``module`` as a detached copy (PredictError when absent)."""
    value = getattr(module, name, None)
    if not isinstance(value, torch.Tensor):
        raise PredictError(f"{type(module).__name__} has no tensor {name!r}")
    return value.detach().clone()


class _Decoder:
    """An ``nn.LSTM`` decoder fed a constant input: gates_x given, hidden states out.

    tanh(x) = 2 sigmoid(2 x) - 1 (torch's tanh costs several sigmoids on the CPU): the g-gate
    rows of the weights and biases are stored doubled (exact, a power of 2), so one sigmoid
    over all gates gives i, f, o and g; the cell state is kept doubled, c2 = 2 c, so that
    tanh(c) = 2 sigmoid(c2) - 1. Same function as the LSTM, float32 rounding aside.
    """

    def __init__(self, lstm: nn.LSTM) -> None:
        if lstm.num_layers != 1 or lstm.bidirectional or lstm.proj_size:
            raise PredictError("the fast path supports single-layer unidirectional decoders")
        h = lstm.hidden_size
        w_ih = _tensor(lstm, "weight_ih_l0")
        scale = torch.ones(4 * h, dtype=w_ih.dtype, device=w_ih.device)
        scale[2 * h : 3 * h] = 2.0  # gate order i, f, g, o
        self.w_ih = w_ih * scale[:, None]  # (4H, D), g rows doubled
        self.w_hh_t = (_tensor(lstm, "weight_hh_l0") * scale[:, None]).t().contiguous()
        self.bias = (_tensor(lstm, "bias_ih_l0") + _tensor(lstm, "bias_hh_l0")) * scale
        self.hidden = h

    def run(self, gates_x: torch.Tensor, steps: int) -> torch.Tensor:
        """Hidden states (N, steps, H) for constant input gates (N, 4H): ``gates_x`` = x
        ``w_ih``^T + ``bias`` with this object's (g-doubled) weights."""
        sig = torch.sigmoid(gates_x)  # step 0 from h = c = 0: c = i g
        i, _, g, o = sig.chunk(4, dim=1)
        c2 = i * (g * 4.0 - 2.0)  # 2 i tanh(g)
        h = torch.addcmul(-o, o, torch.sigmoid(c2), value=2.0)  # o tanh(c)
        hidden = [h]
        for _ in range(1, steps):
            i, f, g, o = torch.sigmoid(torch.addmm(gates_x, h, self.w_hh_t)).chunk(4, dim=1)
            c2 = torch.addcmul(f * c2, i, g * 4.0 - 2.0)  # g * 4 - 2 = 2 tanh(g)
            h = torch.addcmul(-o, o, torch.sigmoid(c2), value=2.0)
            hidden.append(h)
        return torch.stack(hidden, dim=1)


class FastForward:
    """Inference forward pass of ``model`` (any kind of MODEL_SPECS); call under inference mode.

    ``fast(batch)`` returns the :class:`PredictorOutput` of ``model(batch)`` restricted to the
    first ``steps`` future steps (default: all ``horizon_steps``), K = ``steps`` in its shapes.

    ``backend``: "torch" (default, what the online predictor runs) is the torch rewrite of this
    module, on any device. "numba" runs the network as the fused CPU kernels of
    :mod:`~reach_risk_ros.core.predict.fused` (a float32 model on the CPU; a batch on another
    device falls back to torch): about 1.6 times as fast for 16 vehicles, but its float32 rounding
    differs from torch's (other summation orders in every product), up to about 7e-5 on the
    published sigmas of the shipped checkpoints against the model's own forward pass, where the
    torch rewrite stays within about 1.5e-5. Since issue 14 the online predictor runs it by
    default on the CPU after a startup check against the model's own forward pass (1e-5 of
    max(1, |value|), :mod:`~reach_risk_ros.core.predict.backend`; ``reach-risk bench
    predictor`` reports both).
    """

    def __init__(self, model: Predictor, steps: int | None = None, backend: str = "torch") -> None:
        if backend not in BACKENDS:
            raise PredictError(f"unknown backend {backend!r}; known: {BACKENDS}")
        self.model = model
        self.config = cfg = model.config
        if steps is not None and not 1 <= steps <= cfg.horizon_steps:
            raise PredictError(f"steps {steps} outside 1..{cfg.horizon_steps}")
        motion = model.motion_net
        self.spec = model.spec
        self.pos_scale = motion.pos_scale.detach().clone()
        self.acc_scale = motion.acc_scale.detach().clone()
        self.steps = cfg.horizon_steps if steps is None else steps
        self.encoder_size = cfg.encoder_size
        self.target = motion.target_encoder
        self.neighbour = motion.neighbour_encoder
        self.dyn = motion.dyn
        stage1 = model.maneuver_net
        self.stage1 = stage1
        if stage1 is not None:
            self.feature_scale = stage1.feature_scale.detach().clone()
            self.stage1_decoder = _Decoder(stage1.decoder)
        # social pooling as matrix products (module docstring)
        social = motion.social
        self.rows, self.cols = social.rows, social.cols
        w1 = social.conv1.weight.detach()  # (C1, E, 3, 3)
        self.conv1_w = w1.permute(2, 3, 1, 0).reshape(-1, w1.shape[0]).contiguous()
        self.conv1_b = _tensor(social.conv1, "bias")
        w2 = social.conv2.weight.detach()  # (C2, C1, 3, 1)
        self.conv2_w = w2.permute(2, 3, 1, 0).reshape(-1, w2.shape[0]).contiguous()
        self.conv2_b = _tensor(social.conv2, "bias")
        self.conv2_filters = w2.shape[0]
        # stage-2 decoder: input [enc (E), one-hot (3)]
        self.decoder = _Decoder(motion.decoder)
        enc_size = motion.decoder.input_size - MANEUVERS
        self.dec_w_enc_t = self.decoder.w_ih[:, :enc_size].t().contiguous()  # (E, 4H)
        self.dec_mode = (self.decoder.w_ih[:, enc_size:].t() + self.decoder.bias).contiguous()
        self.head = motion.head
        self.maneuver_head = motion.maneuver_head
        on_cpu = all(
            p.device.type == "cpu" and p.dtype == torch.float32 for p in model.parameters()
        )
        if backend == "numba" and not on_cpu:
            raise PredictError("the numba backend needs a float32 model on the CPU")
        self.backend = backend
        self._fused = FusedForward(model, self.steps) if backend == "numba" else None

    @staticmethod
    def _encode(encoder: HistoryEncoder, history: torch.Tensor) -> torch.Tensor:
        embedded = nnf.leaky_relu(
            nnf.linear(history, encoder.embed.weight, encoder.embed.bias), _SLOPE
        )
        _, (h, _) = encoder.lstm(embedded)
        last: torch.Tensor = h[-1]
        return last

    def _social(self, cells: torch.Tensor) -> torch.Tensor:
        """(B, rows * cols, E) neighbour encodings -> (B, C2 * pooled rows) as SocialPooling."""
        b = cells.shape[0]
        grid = cells.view(b, self.rows, self.cols * self.encoder_size)
        out1_rows = self.rows - 2
        win1 = torch.cat([grid[:, i : i + out1_rows] for i in range(3)], dim=2)
        x1 = torch.addmm(self.conv1_b, win1.reshape(b * out1_rows, -1), self.conv1_w)
        x1 = nnf.leaky_relu(x1, _SLOPE).view(b, out1_rows, -1)
        out2_rows = out1_rows - 2
        win2 = torch.cat([x1[:, i : i + out2_rows] for i in range(3)], dim=2)
        x2 = torch.addmm(self.conv2_b, win2.reshape(b * out2_rows, -1), self.conv2_w)
        x2 = nnf.leaky_relu(x2, _SLOPE).view(b, out2_rows, self.conv2_filters)
        # max pool (2, 1), padding 1 along rows: row 0 alone, then pairs (1, 2), (3, 4), ...
        pairs = (out2_rows - 1) // 2
        paired = x2[:, 1 : 1 + 2 * pairs].reshape(b, pairs, 2, -1).amax(dim=2)
        parts = [x2[:, 0:1], paired]
        if (out2_rows - 1) % 2:
            parts.append(x2[:, 1 + 2 * pairs :])
        pooled = torch.cat(parts, dim=1)  # (B, pooled rows, C2)
        return pooled.transpose(1, 2).reshape(b, -1)

    def __call__(self, batch: TensorBatch) -> PredictorOutput:
        """Same as ``model(batch)`` (shapes in :class:`PredictorOutput`)."""
        raw, log_m = self._raw(batch)
        return self.model.decode(raw, log_m, batch.velocity, batch.target_acc[:, -1, :])

    def acceleration_table(self, batch: TensorBatch) -> torch.Tensor:
        """What the node publishes, (B, M, 6, K): P(m), mu_ax, mu_ay [m/s^2], sigma_ax,
        sigma_ay [m/s^2], rho per step; as :meth:`Predictor.decode` without the positions."""
        if not self.spec.outputs_acceleration:
            raise PredictError(f"model kind {self.spec.kind!r} predicts no accelerations")
        cfg = self.config
        raw, log_m = self._raw(batch)
        mu = raw[..., 0:2] * self.acc_scale + batch.target_acc[:, None, None, -1, :]
        log_sigma = raw[..., 2:4].clamp(cfg.min_log_sigma, cfg.max_log_sigma)
        sigma = torch.exp(log_sigma) * self.acc_scale
        rho = torch.tanh(raw[..., 4:5]) * 0.99
        table = torch.cat([torch.exp(log_m).unsqueeze(-1), mu, sigma, rho], dim=-1)
        return table.transpose(2, 3)

    def _raw(self, batch: TensorBatch) -> tuple[torch.Tensor, torch.Tensor]:
        """Raw stage-2 outputs (B, M, K, 5) and log P(m) (B, M, K)."""
        fused = self._fused
        if fused is not None and batch.target_pos.device.type == "cpu":
            raw, log_m = fused.raw(
                batch.target_pos.numpy(),
                batch.target_acc.numpy(),
                batch.maneuver_features.numpy(),
                batch.grid_pos.numpy(),
                batch.grid_mask.numpy(),
            )
            return torch.from_numpy(raw), torch.from_numpy(log_m)
        return self._raw_torch(batch)

    def _raw_torch(self, batch: TensorBatch) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`_raw` in torch (any device): today's GPU path and the CPU fallback."""
        b = batch.size
        target_in = batch.target_pos / self.pos_scale
        if self.spec.uses_acceleration_input:
            target_in = torch.cat([target_in, batch.target_acc / self.acc_scale], dim=-1)
        target_enc = self._encode(self.target, target_in)
        dyn = nnf.leaky_relu(nnf.linear(target_enc, self.dyn.weight, self.dyn.bias), _SLOPE)
        cells = torch.zeros(
            b, batch.grid_mask.shape[1], self.encoder_size, dtype=dyn.dtype, device=dyn.device
        )
        occupied = batch.grid_mask.view(-1).nonzero().squeeze(1)  # flat (target, cell) indices
        if occupied.numel():
            neighbours = batch.grid_pos.flatten(0, 1).index_select(0, occupied) / self.pos_scale
            cells.view(-1, self.encoder_size).index_copy_(
                0, occupied, self._encode(self.neighbour, neighbours)
            )
        enc = torch.cat([dyn, self._social(cells)], dim=-1)  # (B, E)
        gates = (enc @ self.dec_w_enc_t).unsqueeze(1) + self.dec_mode  # (B, M, 4H)
        dec = self.decoder.run(gates.reshape(b * MANEUVERS, -1), self.steps)
        raw = nnf.linear(dec, self.head.weight, self.head.bias).view(b, MANEUVERS, self.steps, 5)
        if self.stage1 is not None:
            s1 = self.stage1
            stage1_enc = self._encode(s1.encoder, batch.maneuver_features / self.feature_scale)
            fc = nnf.leaky_relu(nnf.linear(stage1_enc, s1.fc.weight, s1.fc.bias), _SLOPE)
            gx = torch.addmm(self.stage1_decoder.bias, fc, self.stage1_decoder.w_ih.t())
            s1_dec = self.stage1_decoder.run(gx, self.steps)
            logits = nnf.linear(s1_dec, s1.head.weight, s1.head.bias)
            log_m = torch.log_softmax(logits, dim=-1).transpose(1, 2)
        else:
            if self.maneuver_head is None:
                raise PredictError("a joint model needs its maneuver head")
            log_p = torch.log_softmax(self.maneuver_head(enc), dim=-1)
            log_m = log_p.unsqueeze(-1).expand(-1, -1, self.steps)
        return raw, log_m
