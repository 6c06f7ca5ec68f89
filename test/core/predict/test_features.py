"""Lane geometry, history filling and the scene encoder against hand-made and brute-force cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reach_risk_ros.core.predict.config import PredictorConfig
from reach_risk_ros.core.predict.errors import PredictError
from reach_risk_ros.core.predict.features import LaneGeometry, Scene, encode_scene, fill_history

LANES = LaneGeometry((-5.625, -1.875, 1.875, 5.625))  # three 3.75 m lanes, lane 1 centred at 0
CFG = PredictorConfig()
T = CFG.history_points


def test_lane_index_and_deviation() -> None:
    y = np.array([-6.0, -5.0, -1.875, 0.0, 1.0, 5.6, 5.625, 7.0])
    assert LANES.lane_index(y).tolist() == [-1, 0, 1, 1, 1, 2, -1, -1]
    lane = LANES.lane_index(np.array([0.9375, -1.8, 3.75]))
    dev = LANES.normalised_deviation(np.array([0.9375, -1.8, 3.75]), lane)
    np.testing.assert_allclose(dev, [0.5, -0.96, 0.0], atol=1e-12)


@pytest.mark.parametrize("markings", [(1.0,), (0.0, 0.0, 3.0), (3.0, 1.0), (0.0, math.nan)])
def test_bad_markings_raise(markings: tuple[float, ...]) -> None:
    with pytest.raises(PredictError, match="lane markings"):
        LaneGeometry(markings)


def test_fill_history_holds_nearest_known_sample() -> None:
    values = np.arange(5, dtype=float).reshape(1, 5, 1) * 10.0
    valid = np.array([[False, True, False, False, True]])
    out = fill_history(values, valid)
    assert out[0, :, 0].tolist() == [10.0, 10.0, 10.0, 10.0, 40.0]
    with pytest.raises(PredictError, match="current sample"):
        fill_history(values, np.array([[True, True, True, True, False]]))


def _straight_scene(x_now: list[float], y_now: list[float], v: float = 30.0) -> Scene:
    n = len(x_now)
    offsets = CFG.history_dt_s * (np.arange(T) - CFG.history_steps)
    pos = np.zeros((n, T, 2))
    pos[:, :, 0] = np.asarray(x_now)[:, None] + v * offsets[None, :]
    pos[:, :, 1] = np.asarray(y_now)[:, None]
    acc = np.zeros_like(pos)
    return Scene(pos, acc, np.ones((n, T), bool), np.tile([v, 0.0], (n, 1)))


def test_grid_cells_by_hand() -> None:
    # target 0 in lane 1; 1: left lane 10 m ahead; 2: own lane 3 m behind; 3: right lane 29 m
    # ahead; 4: own lane 40 m ahead (outside the grid); 5: same cell as 1 but farther.
    scene = _straight_scene([0, 10, -3, 29, 40, 10.5], [0, 3.75, 0.2, -3.75, 0, 3.0])
    batch, on_road = encode_scene(scene, np.array([0]), LANES, CFG)
    assert on_road.tolist() == [True]
    occupied = set(np.flatnonzero(batch.grid_mask[0]).tolist())
    # row = floor(dx / 4.6 + 6.5): 10 -> 8, -3 -> 5, 29 -> 12; cols left 0, own 1, right 2
    assert occupied == {8 * 3 + 0, 5 * 3 + 1, 12 * 3 + 2}
    np.testing.assert_allclose(batch.grid_pos[0, 24], scene.pos[1] - scene.pos[0, -1], atol=1e-5)
    # stage-1 slots: (left ahead, left behind, own ahead, own behind, right ahead, right behind)
    man = batch.maneuver_features[0, -1]
    presence = [man[2 + 3 * s + 2] for s in range(6)]
    assert presence == [1.0, 0.0, 1.0, 1.0, 1.0, 0.0]
    np.testing.assert_allclose(man[2:4], [10.0, 3.75], atol=1e-5)  # nearest left-ahead is 1
    np.testing.assert_allclose(man[8:10], [40.0, 0.0], atol=1e-5)  # own-lane preceding is 4
    assert man[20:22].tolist() == [1.0, 1.0]  # middle lane: can turn left and right
    assert man[22] == pytest.approx(0.0)


def test_edge_lane_flags_and_off_road() -> None:
    scene = _straight_scene([0.0, 5.0], [4.0, 9.0])
    batch, on_road = encode_scene(scene, np.array([0, 1]), LANES, CFG)
    assert on_road.tolist() == [True, False]
    assert batch.maneuver_features[0, -1, 20:22].tolist() == [0.0, 1.0]  # leftmost lane
    assert not batch.grid_mask.any()  # the off-road vehicle is nobody's neighbour


def _slow_grid(scene: Scene, target: int) -> dict[int, int]:
    """Reference: cell -> neighbour index, by explicit loops."""
    lane = [int(LANES.lane_index(np.array([p]))[0]) for p in scene.pos[:, -1, 1]]
    best: dict[int, tuple[float, int]] = {}
    for j in range(scene.pos.shape[0]):
        if j == target or lane[j] < 0 or lane[target] < 0 or abs(lane[j] - lane[target]) > 1:
            continue
        dx = scene.pos[j, -1, 0] - scene.pos[target, -1, 0]
        row = math.floor(dx / CFG.grid_cell_length_m + CFG.grid_rows / 2)
        if not 0 <= row < CFG.grid_rows:
            continue
        cell = row * 3 + (1 - (lane[j] - lane[target]))
        if cell not in best or abs(dx) < best[cell][0]:
            best[cell] = (abs(dx), j)
    return {c: j for c, (_, j) in best.items()}


def test_vectorised_grid_matches_loops_on_random_scenes() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        n = int(rng.integers(2, 30))
        scene = _straight_scene(
            rng.uniform(-50, 50, n).tolist(), rng.uniform(-6.5, 6.5, n).tolist()
        )
        targets = np.arange(n)
        batch, _ = encode_scene(scene, targets, LANES, CFG)
        for b in range(n):
            ref = _slow_grid(scene, b)
            assert set(np.flatnonzero(batch.grid_mask[b]).tolist()) == set(ref)
            for cell, j in ref.items():
                np.testing.assert_allclose(
                    batch.grid_pos[b, cell], scene.pos[j] - scene.pos[b, -1], atol=1e-4
                )


def test_scene_history_length_checked() -> None:
    scene = _straight_scene([0.0], [0.0])
    short = Scene(scene.pos[:, 1:], scene.acc[:, 1:], scene.valid[:, 1:], scene.velocity)
    with pytest.raises(PredictError, match="history samples"):
        encode_scene(short, np.array([0]), LANES, CFG)


def _slow_stage1_neighbours(scene: Scene, target: int) -> list[int | None]:
    """Reference: the six stage-1 neighbours (left/own/right lane x ahead/behind), by loops."""
    pos = fill_history(scene.pos, scene.valid)
    lane = [int(LANES.lane_index(np.array([p]))[0]) for p in pos[:, -1, 1]]
    slots: list[int | None] = []
    for diff in (1, 0, -1):
        for ahead in (True, False):
            best: tuple[float, int] | None = None
            for j in range(pos.shape[0]):
                if j == target or min(lane[j], lane[target]) < 0:
                    continue
                if lane[j] - lane[target] != diff:
                    continue
                dx = pos[j, -1, 0] - pos[target, -1, 0]
                if (dx >= 0.0) != ahead or abs(dx) > CFG.maneuver_neighbour_range_m:
                    continue
                if best is None or abs(dx) < best[0]:
                    best = (abs(dx), j)
            slots.append(None if best is None else best[1])
    return slots


def test_vectorised_stage1_neighbours_match_loops_on_random_scenes() -> None:
    rng = np.random.default_rng(5)
    for _ in range(20):
        n = int(rng.integers(1, 30))
        base = _straight_scene(
            rng.uniform(-120, 120, n).tolist(), rng.uniform(-6.5, 6.5, n).tolist()
        )
        pos = base.pos + rng.normal(0.0, 0.3, base.pos.shape)  # histories that wander
        valid = rng.uniform(size=base.valid.shape) < 0.8
        valid[:, -1] = True
        scene = Scene(pos, base.acc, valid, base.velocity)
        targets = rng.permutation(n)[: int(rng.integers(1, n + 1))]
        batch, _ = encode_scene(scene, targets, LANES, CFG)
        filled = fill_history(pos, valid)
        for row, b in enumerate(targets):
            for s, j in enumerate(_slow_stage1_neighbours(scene, int(b))):
                got = batch.maneuver_features[row, :, 2 + 3 * s : 5 + 3 * s]
                if j is None:
                    assert not got.any()
                else:
                    want = (filled[j] - filled[b]).astype(np.float32)
                    np.testing.assert_array_equal(got[:, 0:2], want)  # bit-identical
                    assert (got[:, 2] == 1.0).all()
