"""Input features of the predictors, computed identically offline (dataset) and online (node).

A *scene* is every vehicle of one driving direction at one instant with its 2 s history sampled
every ``history_dt_s`` (index 0 oldest, index ``history_steps`` the current instant), in the road
frame (x along travel, y to the left, box centre). :func:`encode_scene` turns a scene and the
indices of the vehicles to predict into the model inputs, vectorised over targets:

* ``target_pos`` (B, T, 2): target's history positions relative to its current position [m];
* ``target_acc`` (B, T, 2): target's history accelerations (ax, ay) [m/s^2];
* ``maneuver_features`` (B, T, 23): the stage-1 input x = [x_T, b, d] of section 3.1 per step:
  target position relative to its current position (2), the preceding and following vehicle in
  the left, own and right lane (chosen at the current instant, nearest within
  ``maneuver_neighbour_range_m``) as (dx, dy) relative to the target at the same step plus a
  presence flag (6 x 3), can-turn-left / can-turn-right flags of the target's lane at that step
  (2) and the lateral deviation from that lane's centre normalised by half the lane width,
  clipped to [-1, 1] (1);
* ``grid_pos`` (B, 39, T, 2) and ``grid_mask`` (B, 39): the convolutional social pooling grid of
  Deo & Trivedi (2018): 13 longitudinal cells of ``grid_cell_length_m`` = 4.6 m (15 ft, one car
  length, as in that paper; the grid spans +-29.9 m around the target) by 3 lanes (column 0 the
  left lane, 1 the target's lane, 2 the right lane, lanes from the road's lane markings, not
  from lateral distance). Cell index = row * 3 + column, row 0 the rearmost. A neighbour's
  history positions are relative to the target's *current* position. When two vehicles fall in
  one cell the nearer one (smaller |dx|) is kept.

History samples a vehicle does not have (it entered the scene less than 2 s ago) are filled by
holding its nearest known sample (earliest for leading gaps, latest for inner gaps).

With ``smoothing`` (:mod:`reach_risk_ros.core.predict.smoothing`), every vehicle's history
positions are first replaced by a causal local least-squares fit (for noisy tracks); the
accelerations and the current velocity are used as given.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.core.predict.config import PredictorConfig
from reach_risk_ros.core.predict.errors import PredictError
from reach_risk_ros.core.predict.smoothing import HistorySmoothing

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class LaneGeometry:
    """Lanes of one driving direction from its lane markings (y [m], ascending, >= 2)."""

    markings: tuple[float, ...]

    def __post_init__(self) -> None:
        """Reject fewer than two markings or markings that are not strictly ascending."""
        m = np.asarray(self.markings, np.float64)
        if m.ndim != 1 or m.shape[0] < 2 or not np.all(np.isfinite(m)):
            raise PredictError(f"need >= 2 finite lane markings, got {self.markings}")
        if not np.all(np.diff(m) > 0.0):
            raise PredictError(f"lane markings must be strictly ascending, got {self.markings}")

    @property
    def lane_count(self) -> int:
        """Number of lanes (markings - 1)."""
        return len(self.markings) - 1

    def lane_index(self, y: FloatArray) -> NDArray[np.int64]:
        """Lane of each lateral position y [m]: 0 the rightmost (lowest y), -1 outside the road."""
        m = np.asarray(self.markings, np.float64)
        idx = np.searchsorted(m, np.asarray(y, np.float64), side="right") - 1
        idx = np.where((idx >= 0) & (idx < self.lane_count), idx, -1)
        return idx.astype(np.int64)

    def normalised_deviation(self, y: FloatArray, lane: NDArray[np.int64]) -> FloatArray:
        """(y - lane centre) / (half lane width), clipped to [-1, 1]; 0 where lane is -1."""
        m = np.asarray(self.markings, np.float64)
        safe = np.clip(lane, 0, self.lane_count - 1)
        centre = 0.5 * (m[safe] + m[safe + 1])
        half = 0.5 * (m[safe + 1] - m[safe])
        dev = np.clip((np.asarray(y, np.float64) - centre) / half, -1.0, 1.0)
        return np.where(lane >= 0, dev, 0.0)


@dataclass(frozen=True)
class Scene:
    """All vehicles of one direction at one instant with history (V vehicles, T samples).

    ``pos`` (V, T, 2) road-frame box centre [m]; ``acc`` (V, T, 2) [m/s^2]; ``valid`` (V, T) bool
    (the current sample, index T-1, must be valid for every vehicle); ``velocity`` (V, 2) current
    (vx, vy) [m/s].
    """

    pos: FloatArray
    acc: FloatArray
    valid: NDArray[np.bool_]
    velocity: FloatArray


@dataclass(frozen=True)
class FeatureBatch:
    """Model inputs for B targets (shapes in the module docstring), float32 arrays."""

    target_pos: NDArray[np.float32]
    target_acc: NDArray[np.float32]
    maneuver_features: NDArray[np.float32]
    grid_pos: NDArray[np.float32]
    grid_mask: NDArray[np.bool_]
    velocity: NDArray[np.float32]

    @property
    def size(self) -> int:
        """Number of targets B."""
        return int(self.target_pos.shape[0])


def fill_history(values: FloatArray, valid: NDArray[np.bool_]) -> FloatArray:
    """Hold the nearest known sample over missing ones; ``values`` (V, T, D), ``valid`` (V, T)."""
    v_count, t_count = valid.shape
    if v_count == 0:
        return values.copy()
    if not np.all(valid[:, -1]):
        raise PredictError("every vehicle of a scene needs a valid current sample")
    steps = np.arange(t_count)
    last_known = np.maximum.accumulate(np.where(valid, steps[None, :], -1), axis=1)
    first_known = np.argmax(valid, axis=1)
    source = np.where(last_known >= 0, last_known, first_known[:, None])
    return np.take_along_axis(values, source[:, :, None], axis=1)


def encode_scene(
    scene: Scene,
    targets: NDArray[np.int64],
    lanes: LaneGeometry,
    config: PredictorConfig,
    smoothing: HistorySmoothing | None = None,
) -> tuple[FeatureBatch, NDArray[np.bool_]]:
    """Features of the vehicles ``targets`` (B,) of ``scene``; see the module docstring.

    ``smoothing``: causal smoothing of the position histories first (None: raw positions).

    Returns the batch and ``on_road`` (B,): False for targets whose current position lies
    outside the lane markings (their features are still computed, with lane-dependent parts
    zero; callers exclude them).
    """
    t_count = config.history_points
    if scene.pos.shape[1] != t_count:
        raise PredictError(f"scene has {scene.pos.shape[1]} history samples, need {t_count}")
    raw_pos = scene.pos
    if smoothing is not None:
        raw_pos, _ = smoothing.smooth(scene.pos, scene.valid, config.history_dt_s)
    pos = fill_history(raw_pos, scene.valid)
    acc = fill_history(scene.acc, scene.valid)
    targets = np.asarray(targets, np.int64)
    b_count = targets.shape[0]
    v_count = pos.shape[0]
    current = pos[targets, -1, :]  # (B, 2)
    target_pos = pos[targets] - current[:, None, :]
    target_acc = acc[targets]

    lane_now = lanes.lane_index(pos[:, -1, 1])  # (V,)
    target_lane = lane_now[targets]  # (B,)
    on_road = target_lane >= 0

    rel_now = pos[None, :, -1, :] - current[:, None, :]  # (B, V, 2)
    dx_now = rel_now[:, :, 0]
    lane_diff = lane_now[None, :] - target_lane[:, None]  # +1: neighbour in the left lane
    other = np.ones((b_count, v_count), bool)
    other[np.arange(b_count), targets] = False
    usable = other & (lane_now[None, :] >= 0) & on_road[:, None] & (np.abs(lane_diff) <= 1)

    # Social grid: rows along x (row 0 rearmost), columns left / own / right lane.
    rows = np.floor(dx_now / config.grid_cell_length_m + config.grid_rows / 2.0).astype(np.int64)
    cols = 1 - lane_diff
    in_grid = usable & (rows >= 0) & (rows < config.grid_rows)
    cells = rows * config.grid_cols + cols
    grid_pos = np.zeros((b_count, config.grid_cells, t_count, 2), np.float32)
    grid_mask = np.zeros((b_count, config.grid_cells), bool)
    b_idx, v_idx = np.nonzero(in_grid)
    if b_idx.size:
        cell_idx = cells[b_idx, v_idx]
        order = np.lexsort((np.abs(dx_now[b_idx, v_idx]), cell_idx, b_idx))
        b_s, v_s, c_s = b_idx[order], v_idx[order], cell_idx[order]
        first = np.ones(b_s.shape[0], bool)
        first[1:] = (b_s[1:] != b_s[:-1]) | (c_s[1:] != c_s[:-1])
        b_s, v_s, c_s = b_s[first], v_s[first], c_s[first]
        grid_pos[b_s, c_s] = pos[v_s] - current[b_s, None, :]
        grid_mask[b_s, c_s] = True

    # Stage-1 neighbours: preceding / following in left, own, right lane (current instant).
    # Slot s = 2 * (1 - lane_diff) + (behind): left ahead, left behind, own ahead, own behind,
    # right ahead, right behind; in each slot the nearest |dx| (first index on ties).
    in_range = usable & (np.abs(dx_now) <= config.maneuver_neighbour_range_m)
    man = np.zeros((b_count, t_count, config.maneuver_feature_size), np.float64)
    man[:, :, 0:2] = target_pos
    if v_count and b_count:
        slot_of = 2 * (1 - lane_diff) + (dx_now < 0.0)  # (B, V)
        slots = np.arange(6)[:, None, None]
        dist = np.where(in_range[None] & (slot_of[None] == slots), np.abs(dx_now)[None], np.inf)
        nearest = np.argmin(dist, axis=2)  # (6, B)
        present = np.isfinite(np.take_along_axis(dist, nearest[:, :, None], axis=2)[:, :, 0])
        rel = pos[nearest] - pos[targets][None]  # (6, B, T, 2) relative at the same step
        block = np.empty((b_count, t_count, 6, 3), np.float64)
        block[:, :, :, 0:2] = np.where(present[:, :, None, None], rel, 0.0).transpose(1, 2, 0, 3)
        block[:, :, :, 2] = present.T[:, None, :]
        man[:, :, 2 : 2 + 18] = block.reshape(b_count, t_count, 18)
    lane_hist = lanes.lane_index(pos[targets, :, 1])  # (B, T)
    base = 2 + 3 * 6
    man[:, :, base] = ((lane_hist >= 0) & (lane_hist + 1 < lanes.lane_count)).astype(np.float64)
    man[:, :, base + 1] = (lane_hist > 0).astype(np.float64)
    man[:, :, base + 2] = lanes.normalised_deviation(pos[targets, :, 1], lane_hist)

    batch = FeatureBatch(
        target_pos=target_pos.astype(np.float32),
        target_acc=target_acc.astype(np.float32),
        maneuver_features=man.astype(np.float32),
        grid_pos=grid_pos,
        grid_mask=grid_mask,
        velocity=scene.velocity[targets].astype(np.float32),
    )
    return batch, on_road
