"""Compiled features of the online predictor: history resampling and the scene encoder.

:func:`encode_scene_compiled` computes :func:`~reach_risk_ros.core.predict.features.encode_scene`
(without smoothing) and :func:`resample_padded` the arithmetic of
:func:`~reach_risk_ros.core.predict.online.resample_histories`, each as one numba loop instead
of many small numpy operations, element by element and bit for bit (the same float64
operations in the same order, then the same float32 casts; ``test_fast_features.py`` and
``test_online.py`` compare them). ``OnlinePredictor.features`` per 16-vehicle frame: 0.84 ->
0.28 ms (issue 14, interleaved, load 2.8). With ``history_smoothing`` the node keeps
:func:`encode_scene`, which the dataset and training use in every case.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from reach_risk_ros.core.predict.config import PredictorConfig
from reach_risk_ros.core.predict.errors import PredictError
from reach_risk_ros.core.predict.features import FeatureBatch, LaneGeometry, Scene


@njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
def _lane(markings, y):  # type: ignore[no-untyped-def]
    """``LaneGeometry.lane_index`` of one y: searchsorted(side="right") - 1, -1 off the road."""
    count = 0
    for m in markings:
        if m <= y:
            count += 1
    idx = count - 1
    lanes = markings.shape[0] - 1
    return idx if 0 <= idx < lanes else -1


@njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
def _fill(values, valid):  # type: ignore[no-untyped-def]
    """``features.fill_history``: hold the last known sample, the first one for leading gaps."""
    v_count, t_count, dims = values.shape
    out = np.empty_like(values)
    for v in range(v_count):
        first = 0
        while first < t_count and not valid[v, first]:
            first += 1
        last = -1
        for t in range(t_count):
            if valid[v, t]:
                last = t
            source = last if last >= 0 else first
            for d in range(dims):
                out[v, t, d] = values[v, source, d]
    return out


@njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
def _encode(  # type: ignore[no-untyped-def]  # noqa: PLR0917
    raw_pos, raw_acc, valid, targets, markings, grid_rows, cell_length, neighbour_range
):
    """(target_pos, target_acc, maneuver features, grid_pos, grid_mask, on_road)."""
    pos = _fill(raw_pos, valid)
    acc = _fill(raw_acc, valid)
    v_count, t_count, _ = pos.shape
    b_count = targets.shape[0]
    lanes = markings.shape[0] - 1
    lane_now = np.empty(v_count, np.int64)
    for v in range(v_count):
        lane_now[v] = _lane(markings, pos[v, t_count - 1, 1])
    target_pos = np.empty((b_count, t_count, 2), np.float32)
    target_acc = np.empty((b_count, t_count, 2), np.float32)
    man = np.zeros((b_count, t_count, 23), np.float32)
    grid_pos = np.zeros((b_count, grid_rows * 3, t_count, 2), np.float32)
    grid_mask = np.zeros((b_count, grid_rows * 3), np.bool_)
    on_road = np.empty(b_count, np.bool_)
    cell_v = np.empty(grid_rows * 3, np.int64)
    cell_d = np.empty(grid_rows * 3, np.float64)
    slot_v = np.empty(6, np.int64)
    slot_d = np.empty(6, np.float64)
    for b in range(b_count):
        tb = targets[b]
        cx = pos[tb, t_count - 1, 0]
        cy = pos[tb, t_count - 1, 1]
        target_lane = lane_now[tb]
        on_road[b] = target_lane >= 0
        for t in range(t_count):
            dx = pos[tb, t, 0] - cx
            dy = pos[tb, t, 1] - cy
            target_pos[b, t, 0] = dx
            target_pos[b, t, 1] = dy
            man[b, t, 0] = dx
            man[b, t, 1] = dy
            target_acc[b, t, 0] = acc[tb, t, 0]
            target_acc[b, t, 1] = acc[tb, t, 1]
        cell_v[:] = -1
        slot_v[:] = -1
        for v in range(v_count):
            lane_diff = lane_now[v] - target_lane
            if v == tb or lane_now[v] < 0 or target_lane < 0 or abs(lane_diff) > 1:
                continue
            dx_now = pos[v, t_count - 1, 0] - cx
            dist = abs(dx_now)
            row = np.int64(np.floor(dx_now / cell_length + grid_rows / 2.0))
            if 0 <= row < grid_rows:  # the nearer vehicle of a cell; the first on ties
                cell = row * 3 + (1 - lane_diff)
                if cell_v[cell] < 0 or dist < cell_d[cell]:
                    cell_v[cell] = v
                    cell_d[cell] = dist
            if dist <= neighbour_range:  # stage-1 slots: nearest |dx|, the first on ties
                slot = 2 * (1 - lane_diff) + (1 if dx_now < 0.0 else 0)
                if slot_v[slot] < 0 or dist < slot_d[slot]:
                    slot_v[slot] = v
                    slot_d[slot] = dist
        for cell in range(grid_rows * 3):
            v = cell_v[cell]
            if v >= 0:
                grid_mask[b, cell] = True
                for t in range(t_count):
                    grid_pos[b, cell, t, 0] = pos[v, t, 0] - cx
                    grid_pos[b, cell, t, 1] = pos[v, t, 1] - cy
        for slot in range(6):
            v = slot_v[slot]
            if v >= 0:
                for t in range(t_count):
                    man[b, t, 2 + 3 * slot] = pos[v, t, 0] - pos[tb, t, 0]
                    man[b, t, 3 + 3 * slot] = pos[v, t, 1] - pos[tb, t, 1]
                    man[b, t, 4 + 3 * slot] = 1.0
        for t in range(t_count):
            y = pos[tb, t, 1]
            lane = _lane(markings, y)
            man[b, t, 20] = 1.0 if (lane >= 0 and lane + 1 < lanes) else 0.0
            man[b, t, 21] = 1.0 if lane > 0 else 0.0
            if lane >= 0:
                centre = 0.5 * (markings[lane] + markings[lane + 1])
                half = 0.5 * (markings[lane + 1] - markings[lane])
                man[b, t, 22] = min(max((y - centre) / half, -1.0), 1.0)
    return target_pos, target_acc, man, grid_pos, grid_mask, on_road


@njit(cache=True, nogil=True)  # type: ignore[untyped-decorator]
def _resample(data, lengths, times, max_gap_s, tolerance_s):  # type: ignore[no-untyped-def]
    """``online.resample_histories`` on its padded (V, S, 5) array: (V, T, 4), (V, T)."""
    v_count = data.shape[0]
    t_count = times.shape[0]
    values = np.empty((v_count, t_count, 4))
    valid = np.empty((v_count, t_count), np.bool_)
    for k in range(v_count):
        n = lengths[k]
        first = data[k, 0, 0]
        last = data[k, n - 1, 0]
        for j in range(t_count):
            q = times[j]
            if q < first and q >= first - tolerance_s:
                q = first
            hi = 0
            for i in range(n):
                if data[k, i, 0] < q:
                    hi += 1
            hi = min(max(hi, 1), max(n - 1, 1))
            lo = hi - 1
            t_hi = data[k, hi, 0]
            t_lo = data[k, lo, 0]
            span = t_hi - t_lo
            w = min(max((q - t_lo) / (span if span > 0.0 else 1.0), 0.0), 1.0)
            for d in range(4):
                a = data[k, lo, 1 + d]
                values[k, j, d] = a + w * (data[k, hi, 1 + d] - a)
            exact = abs(t_hi - q) <= 1e-9 or abs(t_lo - q) <= 1e-9
            valid[k, j] = (q >= first and q <= last + 1e-9
                           and (exact or (span <= max_gap_s and n > 1)))
    return values, valid


def resample_padded(
    data: NDArray[np.float64],
    lengths: NDArray[np.int64],
    times: NDArray[np.float64],
    max_gap_s: float,
    tolerance_s: float,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """What :func:`~reach_risk_ros.core.predict.online.resample_histories` computes from its
    padded samples ``data`` (V, S >= 2, 5: t [s], x, y, ax, ay; each row padded with its last
    sample) and ``lengths`` (V,), bit for bit: (V, T, 4) values at ``times``, (V, T) validity."""
    values, valid = _resample(
        np.ascontiguousarray(data, np.float64), np.ascontiguousarray(lengths, np.int64),
        np.ascontiguousarray(times, np.float64), float(max_gap_s), float(tolerance_s))
    return values, valid


def encode_scene_compiled(
    scene: Scene, targets: NDArray[np.int64], lanes: LaneGeometry, config: PredictorConfig
) -> tuple[FeatureBatch, NDArray[np.bool_]]:
    """:func:`~reach_risk_ros.core.predict.features.encode_scene` without smoothing, compiled;
    same arguments (``smoothing`` None) and the identical result."""
    t_count = config.history_points
    if scene.pos.shape[1] != t_count:
        raise PredictError(f"scene has {scene.pos.shape[1]} history samples, need {t_count}")
    if config.maneuver_feature_size != 23 or config.grid_cols != 3:
        raise PredictError("the compiled features know the 23 stage-1 inputs on 3 lanes only")
    valid = np.ascontiguousarray(scene.valid, np.bool_)
    if valid.shape[0] and not np.all(valid[:, -1]):
        raise PredictError("every vehicle of a scene needs a valid current sample")
    targets = np.ascontiguousarray(targets, np.int64)
    target_pos, target_acc, man, grid_pos, grid_mask, on_road = _encode(
        np.ascontiguousarray(scene.pos, np.float64),
        np.ascontiguousarray(scene.acc, np.float64),
        valid,
        targets,
        np.asarray(lanes.markings, np.float64),
        config.grid_rows,
        float(config.grid_cell_length_m),
        float(config.maneuver_neighbour_range_m),
    )
    batch = FeatureBatch(
        target_pos=target_pos,
        target_acc=target_acc,
        maneuver_features=man,
        grid_pos=grid_pos,
        grid_mask=grid_mask,
        velocity=scene.velocity[targets].astype(np.float32),
    )
    return batch, on_road


def warm_up() -> None:
    """Compile (or load from numba's disk cache) both kernels now, on a two-vehicle scene,
    so that a node pays it at start and not at its first predicted frame."""
    config = PredictorConfig()
    t_count = config.history_points
    pos = np.zeros((2, t_count, 2))
    pos[1, :, 0] = 10.0
    scene = Scene(pos, np.zeros_like(pos), np.ones((2, t_count), np.bool_), np.zeros((2, 2)))
    encode_scene_compiled(scene, np.array([0], np.int64), LaneGeometry((-2.0, 2.0)), config)
    samples = np.zeros((1, 2, 5))
    samples[0, 1, 0] = 0.2
    resample_padded(samples, np.array([2], np.int64), np.array([0.1]), 0.5, 0.0)

