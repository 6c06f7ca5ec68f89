"""Dataset builder: labels, sampling, truth, balancing and recording splits."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from reach_risk_ros.core.predict.config import PredictorConfig
from reach_risk_ros.core.predict.errors import DatasetError
from reach_risk_ros.core.predict.features import LaneGeometry
from reach_risk_ros.core.types import Maneuver
from reach_risk_ros.offline.highd.noise import add_position_noise
from reach_risk_ros.offline.highd.reader import Recording, write_recording
from reach_risk_ros.offline.highd.road_frame import road_frame_tracks, road_lane_markings
from reach_risk_ros.offline.predict.dataset import (
    build_samples,
    find_recording_ids,
    lane_change_labels,
    samples_from_recording,
    split_recordings,
    with_future_from,
)

CFG = PredictorConfig()


def _slow_label(lanes: np.ndarray, row: int, window: int) -> int:
    for j in range(row + 1, min(row + window, lanes.shape[0] - 1) + 1):
        if lanes[j] != lanes[j - 1]:
            if lanes[j] < 0 or lanes[j - 1] < 0:
                return Maneuver.KEEP.value
            return Maneuver.LEFT.value if lanes[j] > lanes[j - 1] else Maneuver.RIGHT.value
    return Maneuver.KEEP.value


def test_labels_match_brute_force() -> None:
    rng = np.random.default_rng(0)
    for _ in range(30):
        n = int(rng.integers(5, 120))
        lanes = np.cumsum(rng.choice([0, 0, 0, 0, 0, 0, 1, -1], size=n)).astype(np.int64)
        lanes = np.clip(lanes, -1, 3)
        rows = np.arange(n, dtype=np.int64)
        window = int(rng.integers(1, 40))
        got = lane_change_labels(lanes, rows, window)
        assert got.tolist() == [_slow_label(lanes, int(r), window) for r in rows]


def test_samples_carry_the_recorded_truth(toy_recording: Recording) -> None:
    samples = samples_from_recording(toy_recording, CFG, False, np.random.default_rng(0))
    assert samples is not None
    assert samples.size > 200
    f = samples.features
    t = CFG.history_points
    assert f.target_pos.shape == (samples.size, t, 2)
    assert f.grid_pos.shape == (samples.size, 39, t, 2)
    assert samples.future.shape == (samples.size, CFG.horizon_steps, 2)
    tracks = road_frame_tracks(toy_recording)
    for i in np.random.default_rng(1).choice(samples.size, 25, replace=False):
        tr = tracks[int(samples.track_id[i])]
        row = tr.index_of_frame(int(samples.frame[i]))
        fut_rows = row + 10 * np.arange(1, 9)  # 0.4 s steps at 25 Hz
        np.testing.assert_allclose(samples.future[i, :, 0], tr.x[fut_rows] - tr.x[row], atol=1e-3)
        np.testing.assert_allclose(samples.future[i, :, 1], tr.y[fut_rows] - tr.y[row], atol=1e-3)
        hist_rows = row - 5 * np.arange(10, -1, -1)  # 0.2 s history steps
        np.testing.assert_allclose(f.target_pos[i, :, 0], tr.x[hist_rows] - tr.x[row], atol=1e-3)
        np.testing.assert_allclose(f.target_acc[i, :, 1], tr.ay[hist_rows], atol=1e-5)
        np.testing.assert_allclose(f.velocity[i], [tr.vx[row], tr.vy[row]], atol=1e-5)
        lanes = LaneGeometry(road_lane_markings(toy_recording, tr.driving_direction))
        lane = lanes.lane_index(tr.y)
        assert samples.label[i] == _slow_label(lane, row, 80)
    # the toy traffic has lane changes both ways
    counts = samples.counts()
    assert counts["left"] > 0
    assert counts["right"] > 0


def test_balanced_samples_have_equal_counts(toy_recording: Recording) -> None:
    samples = samples_from_recording(toy_recording, CFG, True, np.random.default_rng(0))
    assert samples is not None
    counts = samples.counts()
    assert counts["keep"] == counts["left"] == counts["right"] > 0
    capped = samples_from_recording(toy_recording, CFG, True, np.random.default_rng(0), 30)
    assert capped is not None
    assert capped.counts() == {"keep": 10, "left": 10, "right": 10}


def test_split_by_recording_is_disjoint_and_covers_all() -> None:
    ids = list(range(1, 11))
    train, val, test = split_recordings(ids, 0.2, 0.1, seed=4)
    assert (len(train), len(val), len(test)) == (7, 2, 1)
    assert sorted(train + val + test) == ids
    assert not set(train) & set(val)
    assert not set(train) & set(test)
    assert not set(val) & set(test)
    with pytest.raises(DatasetError, match="keep one for training"):
        split_recordings([1, 2], 0.5, 0.5, seed=0)


def test_build_samples_from_files_and_no_vehicle_in_two_splits(
    tmp_path: Path, toy_factory: Callable[..., Recording]
) -> None:
    for rid in (1, 2, 3):
        write_recording(tmp_path, toy_factory(rid, seed=rid, vehicles=10))
    ids = find_recording_ids(tmp_path)
    assert ids == [1, 2, 3]
    train_ids, val_ids, _ = split_recordings(ids, 0.34, 0.0, seed=0)
    train = build_samples(tmp_path, train_ids, CFG, balance=True, seed=0)
    val = build_samples(tmp_path, val_ids, CFG, balance=True, seed=1)
    train_vehicles = {
        (int(r), int(t)) for r, t in zip(train.recording_id, train.track_id, strict=True)
    }
    val_vehicles = {(int(r), int(t)) for r, t in zip(val.recording_id, val.track_id, strict=True)}
    assert train_vehicles
    assert val_vehicles
    assert not train_vehicles & val_vehicles
    assert set(np.unique(val.recording_id).tolist()) == set(val_ids)


def test_missing_directory_and_empty_directory(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="does not exist"):
        find_recording_ids(tmp_path / "nope")
    with pytest.raises(DatasetError, match="no highD recordings"):
        find_recording_ids(tmp_path)


def test_future_from_the_noise_free_twin(
    tmp_path: Path, toy_factory: Callable[..., Recording]
) -> None:
    # features from a noisy copy, truth from the clean recording: the future is the clean
    # displacement; a recording of other traffic is refused naming the file
    clean_dir, noisy_dir, other_dir = tmp_path / "clean", tmp_path / "noisy", tmp_path / "other"
    clean = toy_factory(3, seed=3, vehicles=10)
    write_recording(clean_dir, clean)
    write_recording(noisy_dir, add_position_noise(clean, 0.05, np.random.default_rng(0)))
    write_recording(other_dir, toy_factory(3, seed=4, vehicles=4))
    truth = build_samples(clean_dir, [3], CFG, balance=False, seed=0)
    noisy = build_samples(noisy_dir, [3], CFG, balance=False, seed=0)
    same = (noisy.track_id[:, None] == truth.track_id[None]) & (
        noisy.frame[:, None] == truth.frame[None])
    pairs = np.argwhere(same)
    assert pairs.shape[0] >= 0.9 * truth.size  # noise moves few samples on / off the road
    assert np.abs(noisy.future[pairs[:, 0]] - truth.future[pairs[:, 1]]).max() > 0.05
    fixed = with_future_from(noisy, clean_dir, CFG)
    np.testing.assert_allclose(fixed.future[pairs[:, 0]], truth.future[pairs[:, 1]], atol=1e-5)
    np.testing.assert_array_equal(fixed.features.target_pos, noisy.features.target_pos)
    with pytest.raises(DatasetError, match=r"03_tracks\.csv"):
        with_future_from(noisy, other_dir, CFG)
