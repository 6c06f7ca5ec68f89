"""The compiled scene encoder (fast_features) gives encode_scene's features bit for bit, on
random scenes built to hit every rule: ties in a grid cell and in a stage-1 slot, gaps in
the histories, vehicles off the road, beyond the stage-1 range, on lane markings."""

from __future__ import annotations

import numpy as np
import pytest

from reach_risk_ros.core.predict.config import PredictorConfig
from reach_risk_ros.core.predict.errors import PredictError
from reach_risk_ros.core.predict.fast_features import encode_scene_compiled
from reach_risk_ros.core.predict.features import LaneGeometry, Scene, encode_scene

LANES = LaneGeometry((-5.625, -1.875, 1.875, 5.625))
CFG = PredictorConfig()
T = CFG.history_points


def _scene(rng: np.random.Generator, v_count: int) -> Scene:
    lanes_y = np.array([-3.75, 0.0, 3.75])
    x0 = rng.choice(np.arange(-120.0, 121.0, 2.3), v_count)  # repeated values: ties
    y0 = lanes_y[rng.integers(0, 3, v_count)] + rng.normal(0.0, 0.6, v_count)
    # off the road, or on a lane marking
    y0[rng.random(v_count) < 0.1] = rng.choice([-7.0, 6.5, -5.625, 1.875], 1)
    steps = CFG.history_dt_s * (np.arange(T) - (T - 1))
    pos = np.empty((v_count, T, 2))
    pos[:, :, 0] = x0[:, None] + 28.0 * steps[None, :] + rng.normal(0.0, 0.2, (v_count, T))
    pos[:, :, 1] = y0[:, None] + rng.normal(0.0, 0.3, (v_count, 1)) * steps[None, :]
    if v_count > 3:  # an exact tie in |dx| in front of and behind vehicle 0
        pos[1, :, 0] = pos[0, :, 0] + 9.2
        pos[2, :, 0] = pos[0, :, 0] + 9.2
        pos[3, :, 0] = pos[0, :, 0] - 9.2
        pos[2, :, 1] = pos[1, :, 1]
    acc = rng.normal(0.0, 1.0, (v_count, T, 2))
    valid = rng.random((v_count, T)) > 0.25
    valid[:, -1] = True
    pos[~valid] = rng.normal(0.0, 50.0, (int((~valid).sum()), 2))  # junk where not valid
    velocity = np.column_stack([rng.normal(28.0, 3.0, v_count), rng.normal(0.0, 0.5, v_count)])
    return Scene(pos, acc, valid, velocity)


@pytest.mark.parametrize("seed", range(40))
def test_compiled_equals_numpy_bit_for_bit(seed: int) -> None:
    rng = np.random.default_rng(seed)
    v_count = int(rng.integers(1, 40))
    scene = _scene(rng, v_count)
    targets = rng.permutation(v_count)[: int(rng.integers(1, v_count + 1))].astype(np.int64)
    want, want_on_road = encode_scene(scene, targets, LANES, CFG)
    got, got_on_road = encode_scene_compiled(scene, targets, LANES, CFG)
    assert np.array_equal(got_on_road, want_on_road)
    for name in ("target_pos", "target_acc", "maneuver_features", "grid_pos", "grid_mask",
                 "velocity"):
        a, b = getattr(got, name), getattr(want, name)
        assert a.dtype == b.dtype, name
        assert a.shape == b.shape, name
        assert np.array_equal(a, b), (name, np.abs(a.astype(float) - b.astype(float)).max())


def test_the_scenes_reach_every_rule() -> None:
    """The random scenes above are not trivial: neighbours in the grid and in every stage-1
    slot, targets off the road, and cells where two vehicles compete."""
    slots = np.zeros(6)
    off_road = occupied = 0
    for seed in range(40):
        rng = np.random.default_rng(seed)
        v_count = int(rng.integers(1, 40))
        scene = _scene(rng, v_count)
        batch, on_road = encode_scene(scene, np.arange(v_count, dtype=np.int64), LANES, CFG)
        slots += batch.maneuver_features[:, -1, 4:20:3].sum(axis=0)
        off_road += int((~on_road).sum())
        occupied += int(batch.grid_mask.sum())
    assert np.all(slots > 0)
    assert off_road > 0
    assert occupied > 100


def test_compiled_refuses_what_encode_scene_refuses() -> None:
    scene = _scene(np.random.default_rng(0), 5)
    bad = Scene(scene.pos, scene.acc, np.zeros_like(scene.valid), scene.velocity)
    with pytest.raises(PredictError, match="current sample"):
        encode_scene_compiled(bad, np.array([0]), LANES, CFG)
    short = Scene(scene.pos[:, 1:], scene.acc[:, 1:], scene.valid[:, 1:], scene.velocity)
    with pytest.raises(PredictError, match="history samples"):
        encode_scene_compiled(short, np.array([0]), LANES, CFG)
