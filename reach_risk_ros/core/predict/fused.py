"""CPU inference of a :class:`Predictor` as hand-fused numba kernels (float32, numpy in and out).

Same formulas as :class:`~reach_risk_ros.core.predict.fast.FastForward`'s torch path (its
module docstring: constant decoder inputs, only the used steps, convolutions as matrix
products), with the per-op overhead of torch removed: every LSTM step is one BLAS sgemm (numba's
``np.dot``) plus one compiled loop over the gates, every layer's elementwise work is fused into
the loop that produces it. Two further rewrites of the same sums:

* **Encoders**: the embedding (Linear + LeakyReLU) and the LSTM input product W_ih x_t + b of
  all time steps are computed before the recurrence, in one sgemm; step 0 starts from
  h = c = 0 and skips its recurrent product.
* **Social pooling**: most cells of the 13 x 3 grid are empty (zero encodings). conv 3x3 is
  computed per *occupied* cell instead of per window: the encoding e of the cell in row r,
  column c adds e W1[:, :, kr, c]^T to the output row r - kr (kr = 0..2), one sgemm over the
  occupied cells for the three kernel rows of each column.

Gate order i, f, g, o (torch's ``nn.LSTM``); biases b_ih + b_hh. :class:`FusedForward` holds
float32 copies of the weights: rebuild after changing the model's parameters.

Accuracy: float32 throughout, but the summation orders differ from torch's kernels (OpenBLAS
through scipy instead of MKL / oneDNN). On the shipped checkpoints and simulated traffic the
outputs differ from the model's own forward pass by up to about 7e-5 absolute (on sigmas of
about 30 m/s^2, i.e. about 2.5e-6 relative) where FastForward's torch path differs by up to
about 1.5e-5; the float32 forward pass itself is about 2e-5 away from a float64 evaluation of
the same model. Timing: the products run on the calling thread (:meth:`FusedForward.raw`).
"""

from __future__ import annotations

import ctypes
import glob
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from numba import njit
from numpy.typing import NDArray

from reach_risk_ros.core.predict.errors import PredictError
from reach_risk_ros.core.predict.models import MANEUVERS, HistoryEncoder, Predictor

F32 = NDArray[np.float32]
_SLOPE = np.float32(0.1)  # LeakyReLU negative slope of every layer in models.py


def _blas_thread_setter() -> Callable[[int], int] | None:
    """``openblas_set_num_threads_local`` of the OpenBLAS that numba's ``np.dot`` calls
    (scipy's, through scipy.linalg.cython_blas): sets the calling thread's BLAS thread count,
    returns the previous one. None when that library or the symbol is not found."""
    import scipy

    for path in sorted(
        glob.glob(str(Path(scipy.__file__).parent.parent / "scipy.libs" / "*openblas*"))
    ):
        try:
            fn = ctypes.CDLL(path).openblas_set_num_threads_local
        except (OSError, AttributeError):
            continue
        fn.argtypes = [ctypes.c_int]
        fn.restype = ctypes.c_int
        return fn  # type: ignore[no-any-return]
    return None


_BLAS_THREADS = _blas_thread_setter()


def _param(module: torch.nn.Module, name: str) -> torch.Tensor:
    """A parameter or buffer of ``module`` (PredictError when absent)."""
    value = getattr(module, name, None)
    if not isinstance(value, torch.Tensor):
        raise PredictError(f"{type(module).__name__} has no tensor {name!r}")
    return value


def _np(t: torch.Tensor) -> F32:
    return np.ascontiguousarray(t.detach().cpu().numpy(), dtype=np.float32)


@dataclass(frozen=True)
class _Lstm:
    """One single-layer LSTM: W_ih^T (D, 4H), W_hh^T (H, 4H), b_ih + b_hh (4H); g columns
    doubled."""

    w_ih_t: F32
    w_hh_t: F32
    bias: F32

    @classmethod
    def of(cls, lstm: torch.nn.LSTM) -> _Lstm:
        if lstm.num_layers != 1 or lstm.bidirectional or lstm.proj_size:
            raise PredictError("the fused path supports single-layer unidirectional LSTMs")
        h = lstm.hidden_size
        scale = np.ones(4 * h, dtype=np.float32)
        scale[2 * h : 3 * h] = 2.0  # g columns doubled: tanh(g) = 2 sigmoid(2 g) - 1
        w_ih, w_hh = _param(lstm, "weight_ih_l0"), _param(lstm, "weight_hh_l0")
        bias = _param(lstm, "bias_ih_l0") + _param(lstm, "bias_hh_l0")
        return cls(
            np.ascontiguousarray(_np(w_ih.t()) * scale),
            np.ascontiguousarray(_np(w_hh.t()) * scale),
            np.ascontiguousarray(_np(bias) * scale),
        )


@dataclass(frozen=True)
class _Encoder:
    """:class:`HistoryEncoder`: input scale (D), embedding W^T (D, 32), b, and its LSTM."""

    scale: F32
    w_emb_t: F32
    b_emb: F32
    lstm: _Lstm

    @classmethod
    def of(cls, encoder: HistoryEncoder, scale: F32) -> _Encoder:
        return cls(
            scale, _np(encoder.embed.weight.t()), _np(encoder.embed.bias), _Lstm.of(encoder.lstm)
        )

    def __call__(self, history: F32) -> F32:
        """(N, T, D) unscaled history -> last hidden state (N, H)."""
        return _encode(history, self.scale, self.w_emb_t, self.b_emb, *self._lstm_args())  # type: ignore[no-any-return]

    def _lstm_args(self) -> tuple[F32, F32, F32]:
        return self.lstm.w_ih_t, self.lstm.w_hh_t, self.lstm.bias


# sigmoid(x) = 1 / (1 + exp(-x)) with exp as Cephes' expf (about 1 ulp): exp(x) = 2^n exp(r),
# r = x - n ln 2 in [-ln 2 / 2, ln 2 / 2], exp(r) by a degree-6 polynomial, 2^n by building the
# float's exponent bits. Plain arithmetic over a whole array, so it compiles to SIMD code
# (libm's exp and tanh are one call per element, about ten times slower here).
# tanh(x) = 2 sigmoid(2 x) - 1: the g-gate columns of the weights and biases are stored doubled
# (exact, a power of 2), so one sigmoid pass over all gates gives i, f, o and g.
_LOG2E = np.float32(1.44269504088896341)
_LN2_HI = np.float32(0.693359375)
_LN2_LO = np.float32(-2.12194440e-4)
_P0 = np.float32(1.9875691500e-4)
_P1 = np.float32(1.3981999507e-3)
_P2 = np.float32(8.3334519073e-3)
_P3 = np.float32(4.1665795894e-2)
_P4 = np.float32(1.6666665459e-1)
_P5 = np.float32(5.0000001201e-1)
_ONE = np.float32(1.0)
_TWO = np.float32(2.0)
_HALF = np.float32(0.5)
_EXP_LO = np.float32(-87.0)
_EXP_HI = np.float32(88.0)
# no reassociation and no approximate functions: the same float32 operations in a fixed order
_FAST = {"nnan", "ninf", "nsz", "contract"}


@njit(cache=True, nogil=True, fastmath=_FAST, error_model="numpy")  # type: ignore[untyped-decorator]
def _sigmoid_(a):  # type: ignore[no-untyped-def]
    """sigmoid of a 1-D contiguous float32 array, in place."""
    n = a.shape[0]
    exponent = np.empty(n, dtype=np.int32)
    for i in range(n):
        x = min(max(-a[i], _EXP_LO), _EXP_HI)
        k = np.floor(x * _LOG2E + _HALF)
        r = x - k * _LN2_HI - k * _LN2_LO
        y = ((((_P0 * r + _P1) * r + _P2) * r + _P3) * r + _P4) * r + _P5
        a[i] = y * (r * r) + r + _ONE  # exp(r)
        exponent[i] = (np.int32(k) + 127) << 23
    scale = exponent.view(np.float32)  # 2^k
    for i in range(n):
        a[i] = _ONE / (_ONE + a[i] * scale[i])


@njit(cache=True, nogil=True, error_model="numpy")  # type: ignore[untyped-decorator]
def _lstm_cell(gates, c, h, first):  # type: ignore[no-untyped-def]
    """LSTM step, in place: pre-activation gates (N, 4H, g doubled; overwritten) -> c, h (N, H).
    ``first``: the previous c is 0 (the forget gate is unused)."""
    n, four_h = gates.shape
    hid = four_h // 4
    _sigmoid_(gates.reshape(-1))
    c2 = np.empty((n, hid), dtype=np.float32)
    for r in range(n):
        for j in range(hid):
            cc = gates[r, j] * (_TWO * gates[r, 2 * hid + j] - _ONE)  # i tanh(g)
            if not first:
                cc += gates[r, hid + j] * c[r, j]
            c[r, j] = cc
            c2[r, j] = _TWO * cc
    _sigmoid_(c2.reshape(-1))
    for r in range(n):
        for j in range(hid):
            h[r, j] = gates[r, 3 * hid + j] * (_TWO * c2[r, j] - _ONE)  # o tanh(c)


@njit(cache=True, nogil=True, error_model="numpy")  # type: ignore[untyped-decorator]
def _encode(history, scale, w_emb_t, b_emb, w_ih_t, w_hh_t, bias):  # type: ignore[no-untyped-def]  # noqa: PLR0917
    """Embedding + LSTM over (N, T, D) -> last hidden state (N, H), float32."""
    n, steps, d = history.shape
    emb_size = w_emb_t.shape[1]
    hid = w_hh_t.shape[0]
    emb = np.empty((steps * n, emb_size), dtype=np.float32)  # time-major rows
    for t in range(steps):
        for r in range(n):
            row = t * n + r
            for k in range(emb_size):
                emb[row, k] = b_emb[k]
            for q in range(d):
                x = history[r, t, q] / scale[q]
                for k in range(emb_size):
                    emb[row, k] += x * w_emb_t[q, k]
            for k in range(emb_size):
                v = emb[row, k]
                if v < 0.0:
                    emb[row, k] = v * _SLOPE
    gx = np.dot(emb, w_ih_t)  # (T * N, 4H)
    for row in range(steps * n):
        for k in range(4 * hid):
            gx[row, k] += bias[k]
    c = np.zeros((n, hid), dtype=np.float32)
    h = np.zeros((n, hid), dtype=np.float32)
    _lstm_cell(gx[0:n].copy(), c, h, True)
    for t in range(1, steps):
        gates = np.dot(h, w_hh_t)
        gates += gx[t * n : (t + 1) * n]
        _lstm_cell(gates, c, h, False)
    return h


@njit(cache=True, nogil=True, error_model="numpy")  # type: ignore[untyped-decorator]
def _decode(gx, w_hh_t, w_head_t, b_head, steps):  # type: ignore[no-untyped-def]
    """LSTM fed the constant input gates gx (N, 4H) for ``steps`` steps, then the linear head:
    (N, steps, outputs)."""
    n, four_h = gx.shape
    hid = four_h // 4
    outputs = w_head_t.shape[1]
    out = np.empty((n, steps, outputs), dtype=np.float32)
    c = np.zeros((n, hid), dtype=np.float32)
    h = np.zeros((n, hid), dtype=np.float32)
    for k in range(steps):
        if k == 0:
            _lstm_cell(gx.copy(), c, h, True)
        else:
            gates = np.dot(h, w_hh_t)
            gates += gx
            _lstm_cell(gates, c, h, False)
        y = np.dot(h, w_head_t)
        for r in range(n):
            for q in range(outputs):
                out[r, k, q] = y[r, q] + b_head[q]
    return out


@njit(cache=True, nogil=True, error_model="numpy")  # type: ignore[untyped-decorator]
def _affine(x, w_t, b):  # type: ignore[no-untyped-def]
    """x W^T + b (b broadcast over the rows), float32, with numba's BLAS (the calling thread's
    thread count, :meth:`FusedForward.raw`; numpy's own OpenBLAS would start its threads)."""
    y = np.dot(x, w_t)
    n, m = y.shape
    for r in range(n):
        for k in range(m):
            y[r, k] += b[k]
    return y


@njit(cache=True, nogil=True, error_model="numpy")  # type: ignore[untyped-decorator]
def _leaky_fc(x, w_t, b):  # type: ignore[no-untyped-def]
    """LeakyReLU(x W^T + b)."""
    y = np.dot(x, w_t)
    n, m = y.shape
    for r in range(n):
        for k in range(m):
            v = y[r, k] + b[k]
            y[r, k] = v if v >= 0.0 else v * _SLOPE
    return y


@njit(cache=True, nogil=True, error_model="numpy")  # type: ignore[untyped-decorator]
def _social(enc, target, row, col, batch, rows, w1_cols, b1, w2, b2):  # type: ignore[no-untyped-def]  # noqa: PLR0917
    """Social pooling of neighbour encodings enc (N, E) in cells (row, col) of targets
    ``target`` -> (batch, C2 * pooled rows), channel-major as ``SocialPooling``.

    ``w1_cols`` (3, E, 3 * C1): for kernel column c, [W1[:, :, 0, c]^T | W1[:, :, 1, c]^T |
    W1[:, :, 2, c]^T]; ``w2`` (3 * C1, C2) the conv 3x1 kernel over stacked rows."""
    c1 = b1.shape[0]
    c2 = b2.shape[0]
    out1 = rows - 2
    x1 = np.zeros((batch, out1, c1), dtype=np.float32)
    for col_k in range(3):
        sel = np.nonzero(col == col_k)[0]
        if sel.size == 0:
            continue
        part = np.dot(np.ascontiguousarray(enc[sel]), w1_cols[col_k])  # (n_c, 3 * C1)
        for s in range(sel.size):
            n = sel[s]
            b = target[n]
            r = row[n]
            for kr in range(3):
                i = r - kr
                if 0 <= i < out1:
                    for o in range(c1):
                        x1[b, i, o] += part[s, kr * c1 + o]
    for b in range(batch):
        for i in range(out1):
            for o in range(c1):
                v = x1[b, i, o] + b1[o]
                x1[b, i, o] = v if v >= 0.0 else v * _SLOPE
    out2 = out1 - 2
    win = np.empty((batch * out2, 3 * c1), dtype=np.float32)
    for b in range(batch):
        for i in range(out2):
            for kr in range(3):
                for o in range(c1):
                    win[b * out2 + i, kr * c1 + o] = x1[b, i + kr, o]
    x2 = np.dot(win, w2)  # (B * out2, C2)
    for q in range(batch * out2):
        for o in range(c2):
            v = x2[q, o] + b2[o]
            x2[q, o] = v if v >= 0.0 else v * _SLOPE
    # max pool (2, 1), padding 1 along rows: row 0 alone, then pairs (1, 2), (3, 4), ...
    pooled = out2 // 2 + 1
    result = np.empty((batch, c2 * pooled), dtype=np.float32)
    for b in range(batch):
        for o in range(c2):
            for p in range(pooled):
                lo = 2 * p - 1
                best = -np.inf
                for i in (lo, lo + 1):
                    if 0 <= i < out2:
                        v = x2[b * out2 + i, o]
                        best = max(best, v)
                result[b, o * pooled + p] = best
    return result


@njit(cache=True, nogil=True, error_model="numpy")  # type: ignore[untyped-decorator]
def _log_softmax_rows(x):  # type: ignore[no-untyped-def]
    """log_softmax over the last axis of a 2-D array (float32 in, float32 out)."""
    n, m = x.shape
    out = np.empty_like(x)
    for r in range(n):
        top = x[r, 0]
        for k in range(1, m):
            top = max(top, x[r, k])
        total = 0.0
        for k in range(m):
            total += np.exp(np.float64(x[r, k] - top))
        log_total = np.float32(np.log(total))
        for k in range(m):
            out[r, k] = x[r, k] - top - log_total
    return out


class FusedForward:
    """CPU forward pass of ``model`` (any kind of MODEL_SPECS) in numba; numpy in and out.

    :meth:`raw` returns what ``FastForward._raw`` returns (raw stage-2 outputs (B, M, K, 5) and
    log P(m) (B, M, K)) for the first ``steps`` steps.
    """

    def __init__(self, model: Predictor, steps: int) -> None:
        cfg = model.config
        if not 1 <= steps <= cfg.horizon_steps:
            raise PredictError(f"steps {steps} outside 1..{cfg.horizon_steps}")
        self.steps = steps
        self._history_points = cfg.history_points
        self.rows, self.cols = cfg.grid_rows, cfg.grid_cols
        motion = model.motion_net
        pos_scale = _np(motion.pos_scale)
        acc_scale = _np(motion.acc_scale)
        self.uses_acc = model.spec.uses_acceleration_input
        target_scale = np.concatenate([pos_scale, acc_scale]) if self.uses_acc else pos_scale
        self.target = _Encoder.of(motion.target_encoder, target_scale)
        self.neighbour = _Encoder.of(motion.neighbour_encoder, pos_scale)
        self.dyn_w_t, self.dyn_b = _np(motion.dyn.weight.t()), _np(motion.dyn.bias)
        social = motion.social
        w1 = social.conv1.weight.detach()  # (C1, E, 3, 3)
        # (3 columns, E, 3 kernel rows * C1)
        self.w1_cols = _np(w1.permute(3, 1, 2, 0).reshape(3, w1.shape[1], -1))
        self.b1 = _np(_param(social.conv1, "bias"))
        w2 = social.conv2.weight.detach()  # (C2, C1, 3, 1)
        self.w2 = _np(w2[..., 0].permute(2, 1, 0).reshape(-1, w2.shape[0]))
        self.b2 = _np(_param(social.conv2, "bias"))
        dec = _Lstm.of(motion.decoder)
        enc_size = motion.decoder.input_size - MANEUVERS
        self.dec_w_enc_t = np.ascontiguousarray(dec.w_ih_t[:enc_size])  # (E, 4H)
        self.dec_mode = np.ascontiguousarray(dec.w_ih_t[enc_size:] + dec.bias)  # (M, 4H)
        self.dec_w_hh_t = dec.w_hh_t
        self.head_w_t, self.head_b = _np(motion.head.weight.t()), _np(motion.head.bias)
        self.joint_w_t: F32 | None = None
        self.joint_b: F32 | None = None
        if motion.maneuver_head is not None:
            self.joint_w_t = _np(motion.maneuver_head.weight.t())
            self.joint_b = _np(motion.maneuver_head.bias)
        self.stage1: _Encoder | None = None
        stage1 = model.maneuver_net
        if stage1 is not None:
            self.stage1 = _Encoder.of(stage1.encoder, _np(stage1.feature_scale))
            self.fc_w_t, self.fc_b = _np(stage1.fc.weight.t()), _np(stage1.fc.bias)
            s1 = _Lstm.of(stage1.decoder)
            self.s1_w_ih_t, self.s1_bias, self.s1_w_hh_t = s1.w_ih_t, s1.bias, s1.w_hh_t
            self.s1_head_w_t = _np(stage1.head.weight.t())
            self.s1_head_b = _np(stage1.head.bias)
        elif self.joint_w_t is None:
            raise PredictError("a joint model needs its maneuver head")

    def multiply_adds(self, batch: int, pairs: int) -> dict[str, int]:
        """Multiply-adds of one :meth:`raw` call per part, for ``batch`` targets and ``pairs``
        occupied (target, neighbour cell) pairs: the products of each layer (embeddings, LSTM
        input and recurrent products, heads, convolutions); elementwise work is not counted.
        A FLOP count is twice these."""

        def encoder(enc: _Encoder, rows: int, steps: int) -> int:
            d, emb = enc.w_emb_t.shape
            hid = enc.lstm.w_hh_t.shape[0]
            return int(rows * steps * (d * emb + emb * 4 * hid)
                       + rows * (steps - 1) * hid * 4 * hid)

        def decoder(rows: int, w_hh_t: F32, w_head_t: F32) -> int:
            hid = w_hh_t.shape[0]
            return int(rows * ((self.steps - 1) * hid * 4 * hid
                               + self.steps * hid * w_head_t.shape[1]))

        steps_in = self._history_points
        c1, c2 = self.b1.shape[0], self.b2.shape[0]
        out2 = self.rows - 4
        enc_size, four_h = self.dec_w_enc_t.shape
        parts = {
            "target_encoder": encoder(self.target, batch, steps_in)
            + batch * self.dyn_w_t.shape[0] * self.dyn_w_t.shape[1],
            "neighbour_encoder": encoder(self.neighbour, pairs, steps_in),
            "social_pooling": pairs * self.w1_cols.shape[1] * 3 * c1 + batch * out2 * 3 * c1 * c2,
            "decoder": batch * enc_size * four_h
            + decoder(batch * MANEUVERS, self.dec_w_hh_t, self.head_w_t),
        }
        if self.stage1 is not None:
            fc_in, fc_out = self.fc_w_t.shape
            parts["maneuver_net"] = (
                encoder(self.stage1, batch, steps_in) + batch * fc_in * fc_out
                + batch * self.s1_w_ih_t.shape[0] * self.s1_w_ih_t.shape[1]
                + decoder(batch, self.s1_w_hh_t, self.s1_head_w_t))
        elif self.joint_w_t is not None:  # a joint model's maneuver head on the encoding
            parts["maneuver_net"] = batch * self.joint_w_t.shape[0] * self.joint_w_t.shape[1]
        return parts

    def raw(
        self,
        target_pos: F32,
        target_acc: F32,
        maneuver_features: F32,
        grid_pos: F32,
        grid_mask: NDArray[np.bool_],
    ) -> tuple[F32, F32]:
        """Raw stage-2 outputs (B, M, K, 5) and log P(m) (B, M, K), float32.

        Runs on the calling thread alone: the products are small (at most a few hundred rows),
        and OpenBLAS's own threads cost more than they save here (and compete with the node's
        other work); the calling thread's BLAS thread count is restored afterwards. Every
        product goes through numba's BLAS (scipy's OpenBLAS, whose thread count is set here):
        until issue 14 three of them were numpy's ``@``, whose OpenBLAS started its own threads
        (16 vehicles at load 5: 8.5 ms of CPU and 34 ms of wall time per frame instead of 2.9
        and 5.7, ``OPENBLAS_NUM_THREADS=1`` gave the latter)."""
        set_threads = _BLAS_THREADS
        previous = set_threads(1) if set_threads is not None else 0
        try:
            return self._raw(target_pos, target_acc, maneuver_features, grid_pos, grid_mask)
        finally:
            if set_threads is not None:
                set_threads(previous)

    def _raw(
        self,
        target_pos: F32,
        target_acc: F32,
        maneuver_features: F32,
        grid_pos: F32,
        grid_mask: NDArray[np.bool_],
    ) -> tuple[F32, F32]:
        """Raw stage-2 outputs (B, M, K, 5) and log P(m) (B, M, K), float32: the parts below
        in turn (``reach-risk bench predictor`` times each)."""
        dyn = self.dynamics(target_pos, target_acc)
        neighbours, tgt, cell = self.neighbours(grid_pos, grid_mask)
        enc = np.concatenate([dyn, self.pooled(neighbours, tgt, cell, dyn.shape[0])], axis=1)
        return self.decoded(enc), self.maneuver_log_probabilities(maneuver_features, enc)

    def dynamics(self, target_pos: F32, target_acc: F32) -> F32:
        """Target history (B, T, 2) (and accelerations where the model reads them) -> the
        encoder's dynamics features LeakyReLU(dyn(h)), (B, dyn)."""
        target_in = (
            np.concatenate([target_pos, target_acc], axis=-1) if self.uses_acc else (target_pos)
        )
        return _leaky_fc(  # type: ignore[no-any-return]
            self.target(np.ascontiguousarray(target_in, np.float32)), self.dyn_w_t, self.dyn_b
        )

    def neighbours(
        self, grid_pos: F32, grid_mask: NDArray[np.bool_]
    ) -> tuple[F32, NDArray[np.intp], NDArray[np.intp]]:
        """Encodings (N, E) of the N occupied (target, cell) pairs of the grids (B, C, T, 2),
        with their target and cell indices."""
        tgt, cell = np.nonzero(grid_mask)
        if tgt.size:
            neighbours = self.neighbour(np.ascontiguousarray(grid_pos[tgt, cell], np.float32))
        else:
            neighbours = np.zeros((0, self.dec_w_enc_t.shape[0]), np.float32)
        return neighbours, tgt, cell

    def pooled(
        self, neighbours: F32, tgt: NDArray[np.intp], cell: NDArray[np.intp], batch: int
    ) -> F32:
        """Social pooling of the neighbour encodings (module docstring) -> (batch, pooled)."""
        return _social(  # type: ignore[no-any-return]
            neighbours, tgt, cell // self.cols, cell % self.cols, batch, self.rows,
            self.w1_cols, self.b1, self.w2, self.b2,
        )

    def decoded(self, enc: F32) -> F32:
        """Stage-2 decoder of each maneuver over the encoding (B, E) -> raw (B, M, K, 5)."""
        b, k = enc.shape[0], self.steps
        zero = np.zeros(self.dec_w_enc_t.shape[1], np.float32)
        gates = _affine(enc, self.dec_w_enc_t, zero)[:, None, :] + self.dec_mode  # (B, M, 4H)
        return _decode(  # type: ignore[no-any-return]
            gates.reshape(b * MANEUVERS, -1), self.dec_w_hh_t, self.head_w_t, self.head_b, k
        ).reshape(b, MANEUVERS, k, 5)

    def maneuver_log_probabilities(self, maneuver_features: F32, enc: F32) -> F32:
        """log P(m) (B, M, K): the stage-1 maneuver net on its features, or a joint model's
        maneuver head on the encoding (B, E)."""
        b, k = enc.shape[0], self.steps
        if self.stage1 is not None:
            s1_enc = self.stage1(np.ascontiguousarray(maneuver_features, np.float32))
            fc = _leaky_fc(s1_enc, self.fc_w_t, self.fc_b)
            gx = _affine(fc, self.s1_w_ih_t, self.s1_bias)
            logits = _decode(gx, self.s1_w_hh_t, self.s1_head_w_t, self.s1_head_b, k)
            log_m = _log_softmax_rows(logits.reshape(b * k, MANEUVERS)).reshape(b, k, MANEUVERS)
            return np.ascontiguousarray(log_m.transpose(0, 2, 1))
        if self.joint_w_t is None or self.joint_b is None:
            raise PredictError("a joint model needs its maneuver head")
        log_p = _log_softmax_rows(_affine(enc, self.joint_w_t, self.joint_b))
        return np.ascontiguousarray(np.broadcast_to(log_p[:, :, None], (b, MANEUVERS, k)))
