"""Online prediction for the node: per-vehicle histories, resampling, one batched forward.

:class:`OnlinePredictor` is ROS-free; ``predictor_node`` only converts messages. Behaviour:

* **History.** Every finite vehicle of every frame (the ego included, as a neighbour) is
  appended to its history at the input rate; histories keep the last
  ``history_steps * history_dt_s + 0.5`` s. At prediction time each history is resampled at
  t - 0.2 j s, j = 10..0, by linear interpolation (exact for 25 Hz input, where those instants
  are input samples), so any input rate >= 5 Hz gives the model the same 5 Hz history as in
  training. A sample is missing where the two bracketing inputs are more than ``max_gap_s``
  apart or it lies before the first input (more than ``start_tolerance_s``).
* **Too little history.** A surrounding vehicle gets a prediction only when all 11 history
  samples exist (it has been tracked for 2 s); otherwise it is left out of the output (reason
  ``history``), and the SFRS node treats it as having no fresh prediction (DEGRADED / HSRS
  fallback). As a neighbour it is used with its missing early samples held at its first one.
* **Vanishing vehicles.** A vehicle absent from a frame gets no prediction in it; its history
  is kept for ``forget_after_s`` (so a short dropout is bridged by interpolation when it is
  shorter than ``max_gap_s``) and erased afterwards.
* **Time going backwards** (stamp smaller than the last one: a replay restarted): every
  history is erased before the frame is used (``reset`` in the result). A frame with the same
  stamp as the last one is not appended again (its predictions are made from the history as is).
* **History smoothing** (``settings.smoothing``, node parameter ``history_smoothing_window``):
  the resampled position histories are smoothed by a causal local least-squares fit inside
  :func:`~reach_risk_ros.core.predict.features.encode_scene`, the same code as the dataset's
  (:mod:`reach_risk_ros.core.predict.smoothing`); None (default) uses them as they are.
* **Forward pass:** :class:`~reach_risk_ros.core.predict.fast.FastForward` (the model's forward
  pass rewritten for inference, only the published steps); ``reference=True`` runs the model's
  own ``forward`` instead (the previous path, kept as the reference the tests compare with).
  ``backend`` (issue 14): "auto" runs the fused numba forward on the CPU where its startup
  check against the model's own forward passes, else the torch rewrite (GPUs, fallback);
  "torch" the torch rewrite (the path before issue 14); :mod:`~reach_risk_ros.core.predict.
  backend`, the choice in ``backend`` (:class:`~reach_risk_ros.core.predict.backend.
  BackendChoice`).
* **Sigma calibration** (``calibration``, from the checkpoint): applied to the forward pass's
  table, so each maneuver is published as two modes (core and tail of a scale mixture,
  :mod:`reach_risk_ros.core.predict.calibration`); None publishes the model's sigmas (the
  paper's rule).
* **No road yet or a vehicle off the lane markings:** no prediction for it (reasons ``no_road``,
  ``off_road``). Non-finite or non-physical tracks: reason ``invalid``. Finite tracks no road
  vehicle can have (:func:`implausible`: a speed above ``MAX_SPEED_MPS``, an acceleration
  above ``MAX_ACCEL_MPS2``, a coordinate beyond ``MAX_COORDINATE_M``): reason ``implausible``;
  they enter no history, so they are nobody's neighbour either (a 1e300 m/s^2 acceleration
  overflowed the float32 forward pass to non-finite predictions, and in the ego it spoiled
  every vehicle of the frame, the ego being every vehicle's neighbour). Such an ego is reported
  in ``OnlineResult.ego_refused``. A prediction with a non-finite number (a corrupt model) is
  not published (reason ``non_finite_output``). An id that occurs more
  than once in a frame: the first occurrence is used, the id is listed in ``duplicate_ids``;
  an object with the ego's id is not predicted (reason ``ego_id``: the first occurrence would
  be the ego, and the object would get the ego's prediction).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch
from numpy.typing import NDArray

from reach_risk_ros.core.predict.backend import BackendChoice, choose_forward
from reach_risk_ros.core.predict.calibration import SigmaCalibration
from reach_risk_ros.core.predict.config import PredictorConfig
from reach_risk_ros.core.predict.errors import CheckpointError, PredictError
from reach_risk_ros.core.predict.fast import FastForward
from reach_risk_ros.core.predict.fast_features import encode_scene_compiled, resample_padded
from reach_risk_ros.core.predict.fast_features import warm_up as warm_up_features
from reach_risk_ros.core.predict.features import FeatureBatch, LaneGeometry, Scene, encode_scene
from reach_risk_ros.core.predict.models import MANEUVERS, Predictor, PredictorOutput, TensorBatch
from reach_risk_ros.core.predict.smoothing import HistorySmoothing
from reach_risk_ros.core.types import (
    AccelPrediction,
    Frame,
    Maneuver,
    ManeuverAccel,
    PredictionFrame,
    RoadGeometry,
    Track,
)

_MANEUVER_ORDER = tuple(Maneuver(m) for m in range(MANEUVERS))

#: Bounds of a plausible track (:func:`implausible`). Far beyond highway traffic (highD's
#: recordings stay below about 60 m/s and 10 m/s^2), well inside what the float32 forward pass
#: carries: with them every feature is finite and so is every published number.
MAX_SPEED_MPS = 150.0
MAX_ACCEL_MPS2 = 50.0
MAX_COORDINATE_M = 1.0e7  # a road frame 10,000 km across


def implausible(track: Track) -> str | None:
    """Why a finite ``track`` cannot be a road vehicle (None: plausible): speed [m/s] or
    acceleration [m/s^2] magnitude, or a coordinate [m], beyond the bounds above."""
    if math.hypot(track.vx, track.vy) > MAX_SPEED_MPS:
        return f"speed {math.hypot(track.vx, track.vy):.3g} m/s > {MAX_SPEED_MPS:g}"
    if math.hypot(track.ax, track.ay) > MAX_ACCEL_MPS2:
        return f"acceleration {math.hypot(track.ax, track.ay):.3g} m/s^2 > {MAX_ACCEL_MPS2:g}"
    if max(abs(track.x), abs(track.y)) > MAX_COORDINATE_M:
        return f"coordinate beyond {MAX_COORDINATE_M:g} m"
    return None


@dataclass(frozen=True)
class OnlinePredictorConfig:
    """Online behaviour (module docstring); times in seconds. ``smoothing``: causal smoothing
    of the 5 Hz position histories before the features (None: raw positions)."""

    forget_after_s: float = 1.0
    max_gap_s: float = 0.5
    start_tolerance_s: float = 0.02
    published_steps: int = 5
    smoothing: HistorySmoothing | None = None

    def __post_init__(self) -> None:
        """Reject non-positive times."""
        if min(self.forget_after_s, self.max_gap_s) <= 0.0 or self.start_tolerance_s < 0.0:
            raise PredictError("forget_after_s and max_gap_s must be > 0, tolerance >= 0")
        if self.published_steps < 1:
            raise PredictError("published_steps must be >= 1")


@dataclass
class OnlineResult:
    """Predictions of one frame, why the other vehicles got none (id -> reason), whether the
    histories were reset, ids that occurred more than once (first occurrence used), and why
    the ego was left out of the histories and the neighbours (None: it was used)."""

    predictions: PredictionFrame
    skipped: dict[int, str] = field(default_factory=dict)
    reset: bool = False
    duplicate_ids: tuple[int, ...] = ()
    ego_refused: str | None = None


@dataclass
class _Observed:
    """What :meth:`OnlinePredictor._observe` found in a frame (fields as in OnlineResult;
    ``present``: the usable tracks by id, the ego included)."""

    reset: bool
    present: dict[int, Track]
    skipped: dict[int, str]
    duplicates: tuple[int, ...]
    ego_refused: str | None


class _History:
    """Time-ordered samples (t [s], x, y, ax, ay) of one vehicle in a growable array."""

    def __init__(self, capacity: int = 128) -> None:
        self.data = np.zeros((capacity, 5), np.float64)
        self.start = 0
        self.end = 0

    def append(self, t_s: float, track: Track, keep_s: float) -> None:
        if self.end > self.start and t_s <= self.data[self.end - 1, 0]:
            return
        if self.end == self.data.shape[0]:  # compact, grow if still full
            live = self.data[self.start : self.end].copy()
            if live.shape[0] * 2 > self.data.shape[0]:
                self.data = np.zeros((self.data.shape[0] * 2, 5), np.float64)
            self.data[: live.shape[0]] = live
            self.start, self.end = 0, live.shape[0]
        self.data[self.end] = (t_s, track.x, track.y, track.ax, track.ay)
        self.end += 1
        times = self.data[self.start : self.end, 0]
        self.start += int(np.searchsorted(times, t_s - keep_s, side="left"))

    def resample(
        self, times: NDArray[np.float64], max_gap_s: float, tolerance_s: float
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """(T, 4) linearly interpolated (x, y, ax, ay) at ``times`` and validity (T,)."""
        data = self.data[self.start : self.end]
        t = data[:, 0]
        n = t.shape[0]
        q = np.where((times < t[0]) & (times >= t[0] - tolerance_s), t[0], times)
        if n == 1:
            exact = np.abs(q - t[0]) <= 1e-9
            return np.repeat(data[:, 1:], q.shape[0], axis=0), exact
        hi = np.clip(np.searchsorted(t, q, side="left"), 1, n - 1)
        lo = hi - 1
        span = t[hi] - t[lo]
        w = np.clip((q - t[lo]) / span, 0.0, 1.0)[:, None]
        values = data[lo, 1:] + w * (data[hi, 1:] - data[lo, 1:])
        exact = (np.abs(t[hi] - q) <= 1e-9) | (np.abs(t[lo] - q) <= 1e-9)
        valid = (q >= t[0]) & (q <= t[-1] + 1e-9) & (exact | (span <= max_gap_s))
        return values, valid


def _padded(histories: list[_History]) -> tuple[NDArray[np.float64], list[int]]:
    """The samples of every history in one (V, S >= 2, 5) array, each row padded with its last
    sample (time repeated), and the lengths."""
    lengths = [h.end - h.start for h in histories]
    s_max = max(*lengths, 2)  # >= 2 so that lo and hi exist
    data = np.empty((len(histories), s_max, 5))
    for k, h in enumerate(histories):
        n = lengths[k]
        data[k, :n] = h.data[h.start : h.end]
        data[k, n:] = h.data[h.end - 1]
    return data, lengths


def resample_histories(
    histories: list[_History],
    times: NDArray[np.float64],
    max_gap_s: float,
    tolerance_s: float,
    compiled: bool = False,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """:meth:`_History.resample` of every history at once: (V, T, 4) values, (V, T) validity.
    ``compiled``: the same arithmetic in one numba loop (``fast_features.resample_padded``,
    bit for bit) instead of numpy's broadcasting (the reference)."""
    data, lengths = _padded(histories)
    if compiled:
        return resample_padded(data, np.asarray(lengths, np.int64), times, max_gap_s,
                               tolerance_s)
    v_count = len(histories)
    t = data[:, :, 0]  # (V, S), non-decreasing
    n_arr = np.asarray(lengths)
    first = t[:, 0:1]
    last = t[np.arange(v_count), n_arr - 1][:, None]
    q = np.broadcast_to(times[None, :], (v_count, times.shape[0]))
    q = np.where((q < first) & (q >= first - tolerance_s), first, q)
    # searchsorted(side="left") per row: number of samples strictly before q
    hi = (t[:, :, None] < q[:, None, :]).sum(axis=1)
    hi = np.clip(hi, 1, np.maximum(n_arr - 1, 1)[:, None])
    lo = hi - 1
    rows = np.arange(v_count)[:, None]
    t_hi, t_lo = t[rows, hi], t[rows, lo]
    span = t_hi - t_lo
    w = np.clip((q - t_lo) / np.where(span > 0.0, span, 1.0), 0.0, 1.0)[:, :, None]
    d_lo, d_hi = data[rows, lo, 1:], data[rows, hi, 1:]
    values = d_lo + w * (d_hi - d_lo)
    exact = (np.abs(t_hi - q) <= 1e-9) | (np.abs(t_lo - q) <= 1e-9)
    valid = (
        (q >= first) & (q <= last + 1e-9) & (exact | ((span <= max_gap_s) & (n_arr[:, None] > 1)))
    )
    return values, valid


class OnlinePredictor:
    """Keeps histories and predicts every vehicle of a frame in one batched forward pass."""

    def __init__(
        self,
        model: Predictor,
        settings: OnlinePredictorConfig | None = None,
        device: str = "cpu",
        reference: bool = False,
        calibration: SigmaCalibration | None = None,
        *,
        backend: str = "auto",
        compiled_features: bool = True,
    ) -> None:
        if not model.spec.outputs_acceleration:
            raise CheckpointError(
                f"model kind {model.spec.kind!r} predicts positions; the node needs an "
                "acceleration model (tlstma or slstma)"
            )
        self.model = model.to(device).eval()
        self.config: PredictorConfig = model.config
        self.settings = settings or OnlinePredictorConfig(
            published_steps=self.config.published_steps)
        if self.settings.published_steps > self.config.horizon_steps:
            raise PredictError(
                f"published_steps {self.settings.published_steps} > model horizon "
                f"{self.config.horizon_steps}"
            )
        self.device = device
        self.reference = reference
        # the compiled features (fast_features), bit for bit the numpy ones; False: numpy, as
        # the reference path and as before issue 14 (the bench's baseline)
        self.compiled_features = compiled_features and not reference
        self.calibration = calibration
        self._fast: FastForward
        self.backend: BackendChoice  # the forward pass in use and its startup check
        self._fast, self.backend = choose_forward(
            self.model, self.settings.published_steps, device, "torch" if reference else backend)
        if self.compiled_features:
            warm_up_features()  # the compiled features: at start, not at the first frame
        self.lanes: LaneGeometry | None = None
        self._histories: dict[int, _History] = {}
        self._last_seen_s: dict[int, float] = {}
        self._last_stamp_ns: int | None = None
        history_s = self.config.history_steps * self.config.history_dt_s
        self._keep_s = history_s + 0.5
        self._offsets_s = self.config.history_dt_s * (
            np.arange(self.config.history_points, dtype=np.float64) - self.config.history_steps
        )

    def set_road(self, road: RoadGeometry) -> None:
        """Use ``road``'s lane markings from now on (PredictError when they are unusable)."""
        self.lanes = LaneGeometry(tuple(road.lane_markings))

    def reset(self) -> None:
        """Forget every history."""
        self._histories.clear()
        self._last_seen_s.clear()
        self._last_stamp_ns = None

    @property
    def tracked_ids(self) -> tuple[int, ...]:
        """Ids that currently have a history."""
        return tuple(sorted(self._histories))

    def update(self, frame: Frame) -> OnlineResult:
        """Append ``frame`` to the histories and predict its objects (module docstring)."""
        seen = self._observe(frame)
        skipped = seen.skipped
        object_ids = [o.id for o in frame.objects if o.id in seen.present and o.id not in skipped]
        object_ids = list(dict.fromkeys(object_ids))

        def result(predictions: PredictionFrame) -> OnlineResult:
            return OnlineResult(predictions, skipped, seen.reset, seen.duplicates,
                                seen.ego_refused)

        if self.lanes is None:
            skipped.update(dict.fromkeys(object_ids, "no_road"))
            return result(self._empty(frame))
        targets, batch = self._features(frame, seen.present, object_ids, skipped)
        if batch is None:
            return result(self._empty(frame))
        return result(self._predict(frame, targets, batch, skipped))

    def features(self, frame: Frame) -> tuple[list[int], FeatureBatch | None]:
        """Append ``frame`` like :meth:`update` and return the model inputs instead."""
        seen = self._observe(frame)
        object_ids = [o.id for o in frame.objects
                      if o.id in seen.present and o.id not in seen.skipped]
        return self._features(frame, seen.present, list(dict.fromkeys(object_ids)), seen.skipped)

    def _observe(self, frame: Frame) -> _Observed:
        """Append the frame's usable tracks to the histories (module docstring)."""
        result_reset = False
        if self._last_stamp_ns is not None and frame.stamp_ns < self._last_stamp_ns:
            self.reset()
            result_reset = True
        t_s = frame.stamp_ns * 1e-9
        fresh = self._last_stamp_ns is None or frame.stamp_ns > self._last_stamp_ns
        skipped: dict[int, str] = {}
        duplicates: set[int] = set()
        present: dict[int, Track] = {}
        ego_refused: str | None = None
        for index, track in enumerate((frame.ego, *frame.objects)):
            is_object = index > 0
            if is_object and track.id == frame.ego.id:
                skipped[track.id] = "ego_id"  # not the ego's history, not the ego's prediction
                duplicates.add(track.id)
                continue
            if track.id in present or track.id in skipped:
                if is_object:
                    duplicates.add(track.id)
                continue
            if not track.is_physical():
                if is_object:
                    skipped[track.id] = "invalid"
                else:
                    ego_refused = "invalid (not finite, or a size <= 0)"
                continue
            why = implausible(track)
            if why is not None:
                if is_object:
                    skipped[track.id] = "implausible"
                else:
                    ego_refused = f"implausible ({why})"
                continue
            present[track.id] = track
        if fresh:
            for tid, track in present.items():
                history = self._histories.get(tid)
                if history is None:  # (setdefault built a 128 x 5 buffer per vehicle per frame)
                    history = self._histories[tid] = _History()
                history.append(t_s, track, self._keep_s)
                self._last_seen_s[tid] = t_s
            self._last_stamp_ns = frame.stamp_ns
        for tid in [
            i for i, seen in self._last_seen_s.items() if t_s - seen > self.settings.forget_after_s
        ]:
            del self._histories[tid]
            del self._last_seen_s[tid]
        return _Observed(result_reset, present, skipped, tuple(sorted(duplicates)), ego_refused)

    def _predict(
        self, frame: Frame, targets: list[int], batch: FeatureBatch, skipped: dict[int, str]
    ) -> PredictionFrame:
        """One batched forward pass -> the frame's predictions; a target whose row holds a
        non-finite number is left out (reason ``non_finite_output``)."""
        tensors = TensorBatch.from_features(batch, self.device)
        steps = self.settings.published_steps
        with torch.inference_mode():
            if self.reference:
                table = _reference_table(self.model(tensors), steps)
            else:
                table = self._fast.acceleration_table(tensors)
            if self.calibration is not None:
                table = self.calibration.apply(table)
            table = table.double()
            finite = torch.isfinite(table).flatten(1).all(dim=1).tolist()
            rows = table.tolist()  # (B, modes, 6, steps), one copy
        if not all(finite):
            skipped.update((t, "non_finite_output") for t, ok in zip(targets, finite, strict=True)
                           if not ok)
            rows = [r for r, ok in zip(rows, finite, strict=True) if ok]
            targets = [t for t, ok in zip(targets, finite, strict=True) if ok]
        dt = self.config.step_dt_s
        predictions = [
            AccelPrediction(
                object_id=target,
                dt_s=dt,
                modes=tuple(
                    ManeuverAccel(
                        maneuver=_MANEUVER_ORDER[m % MANEUVERS],
                        probability=tuple(mode[0]),
                        mu_ax=tuple(mode[1]),
                        mu_ay=tuple(mode[2]),
                        sigma_ax=tuple(mode[3]),
                        sigma_ay=tuple(mode[4]),
                        rho=tuple(mode[5]),
                    )
                    for m, mode in enumerate(row)
                ),
            )
            for row, target in zip(rows, targets, strict=True)
        ]
        return PredictionFrame(frame.stamp_ns, frame.frame_id, tuple(predictions))

    def _features(
        self,
        frame: Frame,
        present: dict[int, Track],
        object_ids: list[int],
        skipped: dict[int, str],
    ) -> tuple[list[int], FeatureBatch | None]:
        """Targets with full history on the road and their features (None when there are none).

        Adds the reasons of the others to ``skipped``.
        """
        if self.lanes is None:
            raise PredictError("no road geometry")
        t_s = frame.stamp_ns * 1e-9
        scene_ids = [i for i in present if i in self._histories]
        times = t_s + self._offsets_s
        t_count = self.config.history_points
        v_count = len(scene_ids)
        pos = np.zeros((v_count, t_count, 2))
        acc = np.zeros((v_count, t_count, 2))
        valid = np.zeros((v_count, t_count), bool)
        vel = np.zeros((v_count, 2))
        if v_count:
            values, ok = resample_histories(
                [self._histories[tid] for tid in scene_ids],
                times,
                self.settings.max_gap_s,
                self.settings.start_tolerance_s,
                compiled=self.compiled_features,
            )
            current = np.array(
                [(present[t].x, present[t].y, present[t].ax, present[t].ay) for t in scene_ids]
            )
            values[:, -1, :] = current  # the current frame exactly
            ok[:, -1] = True
            pos, acc, valid = values[:, :, 0:2], values[:, :, 2:4], ok
            vel = np.array([(present[t].vx, present[t].vy) for t in scene_ids])
        slot = {tid: k for k, tid in enumerate(scene_ids)}
        candidates = []
        for tid in object_ids:
            # no history at all: first seen in a frame that repeats the last stamp (a
            # republished frame, a tracker stuck at stamp 0), which adds no history
            if tid not in slot or not bool(valid[slot[tid]].all()):
                skipped[tid] = "history"
            else:
                candidates.append(tid)
        if not candidates:
            return [], None
        target_idx = np.array([slot[t] for t in candidates], np.int64)
        scene = Scene(pos, acc, valid, vel)
        if self.settings.smoothing is None and self.compiled_features:
            # the same features bit for bit, compiled (fast_features); the reference path and
            # smoothing keep the numpy code the dataset uses
            batch, on_road = encode_scene_compiled(scene, target_idx, self.lanes, self.config)
        else:
            batch, on_road = encode_scene(
                scene, target_idx, self.lanes, self.config, self.settings.smoothing
            )
        for i in np.flatnonzero(~on_road):
            skipped[candidates[int(i)]] = "off_road"
        rows = np.flatnonzero(on_road)
        if rows.size == 0:
            return [], None
        targets = [candidates[int(i)] for i in rows]
        if rows.size < len(candidates):
            batch = _take(batch, rows)
        return targets, batch

    @staticmethod
    def _empty(frame: Frame) -> PredictionFrame:
        return PredictionFrame(frame.stamp_ns, frame.frame_id, ())


def _take(batch: FeatureBatch, rows: NDArray[np.int64]) -> FeatureBatch:
    return FeatureBatch(
        target_pos=batch.target_pos[rows],
        target_acc=batch.target_acc[rows],
        maneuver_features=batch.maneuver_features[rows],
        grid_pos=batch.grid_pos[rows],
        grid_mask=batch.grid_mask[rows],
        velocity=batch.velocity[rows],
    )


def _reference_table(out: PredictorOutput, steps: int) -> torch.Tensor:
    """(B, M, 6, steps) table of FastForward.acceleration_table from a full PredictorOutput."""
    if out.mu_acc is None or out.sigma_acc is None or out.rho_acc is None:
        raise PredictError("acceleration model returned no accelerations")
    return torch.cat(
        [
            torch.exp(out.log_maneuver[:, :, :steps]).unsqueeze(2),
            out.mu_acc[:, :, :steps].transpose(2, 3),
            out.sigma_acc[:, :, :steps].transpose(2, 3),
            out.rho_acc[:, :, :steps].unsqueeze(2),
        ],
        dim=2,
    )


def finite_prediction(prediction: AccelPrediction) -> bool:
    """True when every number of ``prediction`` is finite (used by tests and the node)."""
    for mode in prediction.modes:
        for seq in (
            mode.probability,
            mode.mu_ax,
            mode.mu_ay,
            mode.sigma_ax,
            mode.sigma_ay,
            mode.rho,
        ):
            if not all(math.isfinite(v) for v in seq):
                return False
    return True
