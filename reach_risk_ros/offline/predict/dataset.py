"""Training samples from highD-format recordings (real highD or the project's simulator).

Sampling (paper section 5.1): the 25 Hz tracks are downsampled by ``frame_rate * history_dt_s``
(= 5) frames; a sample at frame f of a track holds its 2 s history f - 50, f - 45, ..., f and its
future positions at f + 10 k, k = 1..8 (steps of 0.4 s, 3.2 s in all), relative to its
position at f. Candidate frames lie on the 5 Hz grid of each track (every 5th frame from its
first) and need the full history and future inside the track; the target must be on the road
(inside the lane markings) at f.

Lane-change label of a sample (keep / left / right): the target's lane at each frame is the
lane between the markings that contains its box centre (:class:`LaneGeometry`; lane 0 the
rightmost). The label is LEFT (RIGHT) when the first lane change after f within the model's
horizon (f, f + 80] is to a lane with a higher (lower) index, i.e. to the left (right) of
travel, and KEEP when the lane does not change in that window. The label is the same for every
step of the sample.

Balancing (as the paper, "equal samples for the three maneuver modes"): with ``balance=True``
each split (all its recordings together) keeps n = min(count per maneuver) samples of every
maneuver, drawn at random with the given seed.

Splits are by recording (:func:`split_recordings`), so no vehicle appears in two splits.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.core.predict.config import PredictorConfig
from reach_risk_ros.core.predict.errors import DatasetError
from reach_risk_ros.core.predict.features import FeatureBatch, LaneGeometry, Scene, encode_scene
from reach_risk_ros.core.predict.smoothing import HistorySmoothing
from reach_risk_ros.core.types import Maneuver
from reach_risk_ros.offline.highd.reader import Recording, read_recording
from reach_risk_ros.offline.highd.road_frame import (
    RoadTrack,
    road_frame_tracks,
    road_lane_markings,
)


@dataclass(frozen=True)
class SampleSet:
    """N samples: model inputs plus truth. ``future`` (N, K, 2) [m] relative to the current
    position at step times k * step_dt_s; ``label`` (N,) Maneuver values; ids for tracing."""

    features: FeatureBatch
    future: NDArray[np.float32]
    label: NDArray[np.int64]
    recording_id: NDArray[np.int64]
    track_id: NDArray[np.int64]
    frame: NDArray[np.int64]

    @property
    def size(self) -> int:
        """Number of samples N."""
        return int(self.label.shape[0])

    def counts(self) -> dict[str, int]:
        """Samples per maneuver name."""
        return {m.name.lower(): int(np.sum(self.label == m.value)) for m in Maneuver}

    def subset(self, index: NDArray[np.int64]) -> SampleSet:
        """The samples at ``index``."""
        f = self.features
        return SampleSet(
            features=FeatureBatch(
                target_pos=f.target_pos[index],
                target_acc=f.target_acc[index],
                maneuver_features=f.maneuver_features[index],
                grid_pos=f.grid_pos[index],
                grid_mask=f.grid_mask[index],
                velocity=f.velocity[index],
            ),
            future=self.future[index],
            label=self.label[index],
            recording_id=self.recording_id[index],
            track_id=self.track_id[index],
            frame=self.frame[index],
        )


def concatenate(sets: Sequence[SampleSet]) -> SampleSet:
    """One set holding all samples of ``sets`` in order."""
    if not sets:
        raise DatasetError("no sample sets to concatenate")
    fs = [s.features for s in sets]
    return SampleSet(
        features=FeatureBatch(
            target_pos=np.concatenate([f.target_pos for f in fs]),
            target_acc=np.concatenate([f.target_acc for f in fs]),
            maneuver_features=np.concatenate([f.maneuver_features for f in fs]),
            grid_pos=np.concatenate([f.grid_pos for f in fs]),
            grid_mask=np.concatenate([f.grid_mask for f in fs]),
            velocity=np.concatenate([f.velocity for f in fs]),
        ),
        future=np.concatenate([s.future for s in sets]),
        label=np.concatenate([s.label for s in sets]),
        recording_id=np.concatenate([s.recording_id for s in sets]),
        track_id=np.concatenate([s.track_id for s in sets]),
        frame=np.concatenate([s.frame for s in sets]),
    )


@dataclass(frozen=True)
class _Candidate:
    track_index: int
    row: int
    label: int


def frames_per_history_step(frame_rate_hz: float, config: PredictorConfig) -> int:
    """Frames between two history samples (25 Hz x 0.2 s = 5); must be an integer."""
    ratio = frame_rate_hz * config.history_dt_s
    if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
        raise DatasetError(
            f"frame rate {frame_rate_hz} Hz is not a multiple of 1/{config.history_dt_s} s"
        )
    return round(ratio)


def lane_change_labels(
    lanes: NDArray[np.int64], rows: NDArray[np.int64], window: int
) -> NDArray[np.int64]:
    """Maneuver label of each row of one track (module docstring) from its per-frame lanes.

    ``lanes`` (T,) lane index per frame (-1 off-road); ``rows`` (N,) current rows; ``window``
    frames of look-ahead. A move onto or off the road (-1) is not a lane change.
    """
    t_count = lanes.shape[0]
    change = np.zeros(t_count, bool)
    change[1:] = lanes[1:] != lanes[:-1]
    # next_change[i] = smallest j > i where lanes[j] != lanes[j-1] (t_count if none)
    next_change = np.full(t_count + 1, t_count, np.int64)
    for i in range(t_count - 1, -1, -1):
        next_change[i] = i + 1 if i + 1 < t_count and change[i + 1] else next_change[i + 1]
    out = np.full(rows.shape[0], Maneuver.KEEP.value, np.int64)
    j = next_change[rows]
    has = (j <= rows + window) & (j < t_count)
    j_safe = np.minimum(j, t_count - 1)
    before = lanes[np.maximum(j_safe - 1, 0)]
    after = lanes[j_safe]
    real = has & (before >= 0) & (after >= 0)
    out[real & (after > before)] = Maneuver.LEFT.value
    out[real & (after < before)] = Maneuver.RIGHT.value
    return out


def _direction_candidates(
    tracks: Sequence[RoadTrack],
    lanes: LaneGeometry,
    *,
    stride: int,
    history: int,
    future: int,
) -> list[_Candidate]:
    out: list[_Candidate] = []
    for index, track in enumerate(tracks):
        n = track.frame.shape[0]
        if n < history + future + 1:
            continue
        if not np.all(np.diff(track.frame) == 1):
            raise DatasetError(f"track {track.track_id} has non-consecutive frames")
        lane = lanes.lane_index(track.y)
        rows = np.arange(history, n - future, stride, dtype=np.int64)
        rows = rows[lane[rows] >= 0]
        if rows.size == 0:
            continue
        labels = lane_change_labels(lane, rows, future)
        out.extend(_Candidate(index, int(r), int(m)) for r, m in zip(rows, labels, strict=True))
    return out


def balance_candidates(labels: NDArray[np.int64], rng: np.random.Generator) -> NDArray[np.int64]:
    """Indices keeping n = min(count per maneuver) samples of each maneuver (sorted)."""
    groups = [np.flatnonzero(labels == m.value) for m in Maneuver]
    n = min(g.shape[0] for g in groups)
    if n == 0:
        counts = {m.name.lower(): int(g.shape[0]) for m, g in zip(Maneuver, groups, strict=True)}
        raise DatasetError(f"cannot balance maneuvers, a class is empty: {counts}")
    picked = [rng.choice(g, size=n, replace=False) for g in groups]
    return np.sort(np.concatenate(picked))


@dataclass(frozen=True)
class _RecordingCandidates:
    stride: int
    steps: int
    per_direction: list[tuple[list[RoadTrack], LaneGeometry]]
    flat: list[tuple[int, _Candidate]]

    @property
    def labels(self) -> NDArray[np.int64]:
        return np.array([c.label for _, c in self.flat], np.int64)


def _recording_candidates(recording: Recording, config: PredictorConfig) -> _RecordingCandidates:
    stride = frames_per_history_step(recording.frame_rate_hz, config)
    steps = round(config.step_dt_s / config.history_dt_s)
    history = stride * config.history_steps
    future = stride * steps * config.horizon_steps
    all_tracks = road_frame_tracks(recording)
    per_direction: list[tuple[list[RoadTrack], LaneGeometry]] = []
    flat: list[tuple[int, _Candidate]] = []
    for direction in (1, 2):
        tracks = [t for t in all_tracks.values() if t.driving_direction == direction]
        if not tracks:
            continue
        lanes = LaneGeometry(road_lane_markings(recording, direction))
        cands = _direction_candidates(tracks, lanes, stride=stride, history=history, future=future)
        flat.extend((len(per_direction), c) for c in cands)
        per_direction.append((tracks, lanes))
    return _RecordingCandidates(stride, steps, per_direction, flat)


def _encode_chosen(
    recording: Recording,
    config: PredictorConfig,
    cands: _RecordingCandidates,
    keep: NDArray[np.int64],
    smoothing: HistorySmoothing | None = None,
) -> SampleSet | None:
    chosen = [cands.flat[int(i)] for i in keep]
    parts: list[SampleSet] = []
    for d, (tracks, lanes) in enumerate(cands.per_direction):
        mine = [c for dd, c in chosen if dd == d]
        if mine:
            parts.append(
                _encode_candidates(
                    recording, tracks, lanes, mine, config, stride=cands.stride,
                    steps=cands.steps, smoothing=smoothing,
                )
            )
    return concatenate(parts) if parts else None


def _cap(
    keep: NDArray[np.int64],
    labels: NDArray[np.int64],
    limit: int,
    balance: bool,
    rng: np.random.Generator,
) -> NDArray[np.int64]:
    """At most ``limit`` of ``keep``, keeping the maneuver balance when ``balance``."""
    if keep.shape[0] <= limit:
        return keep
    if balance:
        per = max(limit // 3, 1)
        picked = [rng.choice(keep[labels[keep] == m.value], per, replace=False) for m in Maneuver]
        return np.sort(np.concatenate(picked))
    return np.sort(rng.choice(keep, limit, replace=False))


def samples_from_recording(
    recording: Recording,
    config: PredictorConfig,
    balance: bool,
    rng: np.random.Generator,
    max_samples: int | None = None,
    *,
    smoothing: HistorySmoothing | None = None,
) -> SampleSet | None:
    """All (or balanced / capped) samples of one recording; None when it yields none.

    ``max_samples`` caps the count after balancing (keeping the balance: each maneuver keeps
    max_samples // 3 when balanced, a random subset otherwise). ``smoothing``: of the
    position histories before the features (:func:`features.encode_scene`).
    """
    cands = _recording_candidates(recording, config)
    if not cands.flat:
        return None
    labels = cands.labels
    keep = balance_candidates(labels, rng) if balance else np.arange(labels.shape[0])
    if max_samples is not None:
        keep = _cap(keep, labels, max_samples, balance, rng)
    return _encode_chosen(recording, config, cands, keep, smoothing)


def _encode_candidates(
    recording: Recording,
    tracks: Sequence[RoadTrack],
    lanes: LaneGeometry,
    cands: Sequence[_Candidate],
    config: PredictorConfig,
    *,
    stride: int,
    steps: int,
    smoothing: HistorySmoothing | None = None,
) -> SampleSet:
    first = np.array([int(t.frame[0]) for t in tracks], np.int64)
    last = np.array([int(t.frame[-1]) for t in tracks], np.int64)
    by_frame: dict[int, list[_Candidate]] = {}
    for c in cands:
        by_frame.setdefault(int(tracks[c.track_index].frame[c.row]), []).append(c)
    t_points = config.history_points
    offsets = stride * (np.arange(t_points) - config.history_steps)  # (T,) frames, <= 0
    fut_offsets = stride * steps * np.arange(1, config.horizon_steps + 1)
    sets: list[SampleSet] = []
    for frame, group in sorted(by_frame.items()):
        present = np.flatnonzero((first <= frame) & (last >= frame))
        v_count = present.shape[0]
        pos = np.zeros((v_count, t_points, 2))
        acc = np.zeros((v_count, t_points, 2))
        valid = np.zeros((v_count, t_points), bool)
        vel = np.zeros((v_count, 2))
        slot_of = {int(ti): k for k, ti in enumerate(present)}
        for k, ti in enumerate(present):
            tr = tracks[int(ti)]
            rows = frame + offsets - int(tr.frame[0])
            ok = rows >= 0
            r = np.where(ok, rows, 0)
            pos[k, :, 0], pos[k, :, 1] = tr.x[r], tr.y[r]
            acc[k, :, 0], acc[k, :, 1] = tr.ax[r], tr.ay[r]
            valid[k] = ok
            now = frame - int(tr.frame[0])
            vel[k] = (tr.vx[now], tr.vy[now])
        targets = np.array([slot_of[c.track_index] for c in group], np.int64)
        batch, _ = encode_scene(Scene(pos, acc, valid, vel), targets, lanes, config, smoothing)
        fut = np.zeros((len(group), config.horizon_steps, 2), np.float32)
        for n, c in enumerate(group):
            tr = tracks[c.track_index]
            rows = c.row + fut_offsets
            fut[n, :, 0] = tr.x[rows] - tr.x[c.row]
            fut[n, :, 1] = tr.y[rows] - tr.y[c.row]
        sets.append(
            SampleSet(
                features=batch,
                future=fut,
                label=np.array([c.label for c in group], np.int64),
                recording_id=np.full(len(group), recording.recording_id, np.int64),
                track_id=np.array([tracks[c.track_index].track_id for c in group], np.int64),
                frame=np.full(len(group), frame, np.int64),
            )
        )
    return concatenate(sets)


def find_recording_ids(data_dir: Path) -> list[int]:
    """Recording ids with an ``XX_tracks.csv`` in ``data_dir``, ascending."""
    if not data_dir.is_dir():
        raise DatasetError(f"data directory {data_dir} does not exist")
    ids = []
    for path in data_dir.glob("*_tracks.csv"):
        stem = path.name[: -len("_tracks.csv")]
        if stem.isdigit():
            ids.append(int(stem))
    if not ids:
        raise DatasetError(f"no highD recordings (XX_tracks.csv) in {data_dir}")
    return sorted(ids)


def split_recordings(
    recording_ids: Sequence[int], val_fraction: float, test_fraction: float, seed: int
) -> tuple[list[int], list[int], list[int]]:
    """(train, val, test) recording ids, disjoint, drawn at random with ``seed``.

    Each of val and test gets ceil(fraction * n) recordings when its fraction is > 0; train
    must keep at least one.
    """
    ids = sorted({int(i) for i in recording_ids})
    n = len(ids)
    n_val = math.ceil(val_fraction * n) if val_fraction > 0 else 0
    n_test = math.ceil(test_fraction * n) if test_fraction > 0 else 0
    if n - n_val - n_test < 1:
        raise DatasetError(
            f"{n} recordings cannot give {n_val} validation and {n_test} test recordings "
            "and keep one for training"
        )
    order = np.random.default_rng(seed).permutation(n)
    shuffled = [ids[int(i)] for i in order]
    val = sorted(shuffled[:n_val])
    test = sorted(shuffled[n_val : n_val + n_test])
    train = sorted(shuffled[n_val + n_test :])
    return train, val, test


def build_samples(
    data_dir: Path,
    recording_ids: Sequence[int],
    config: PredictorConfig,
    *,
    balance: bool,
    seed: int,
    max_samples_per_recording: int | None = None,
    smoothing: HistorySmoothing | None = None,
) -> SampleSet:
    """Samples of the given recordings of ``data_dir`` (see the module docstring).

    ``smoothing``: causal smoothing of the position histories before the features (None: raw;
    the shipped checkpoints were trained on raw histories).

    Balancing is over all the given recordings together (a recording may lack a maneuver);
    ``max_samples_per_recording`` caps the total at that many times the number of recordings.
    Each recording is read twice (labels first, then features) to keep the memory small.
    """
    rng = np.random.default_rng(seed)
    label_sets = []
    for rid in recording_ids:
        label_sets.append(_recording_candidates(read_recording(data_dir, int(rid)), config).labels)
    labels = np.concatenate(label_sets) if label_sets else np.zeros(0, np.int64)
    if labels.size == 0:
        raise DatasetError(f"recordings {list(recording_ids)} of {data_dir} gave no samples")
    keep = balance_candidates(labels, rng) if balance else np.arange(labels.shape[0])
    if max_samples_per_recording is not None:
        keep = _cap(keep, labels, max_samples_per_recording * len(label_sets), balance, rng)
    sets: list[SampleSet] = []
    offset = 0
    for rid, part_labels in zip(recording_ids, label_sets, strict=True):
        n = part_labels.shape[0]
        mine = keep[(keep >= offset) & (keep < offset + n)] - offset
        offset += n
        if mine.size == 0:
            continue
        rec = read_recording(data_dir, int(rid))
        part = _encode_chosen(rec, config, _recording_candidates(rec, config), mine, smoothing)
        if part is not None:
            sets.append(part)
    if not sets:
        raise DatasetError(f"recordings {list(recording_ids)} of {data_dir} gave no samples")
    return concatenate(sets)


def with_future_from(samples: SampleSet, truth_dir: Path, config: PredictorConfig) -> SampleSet:
    """``samples`` with ``future`` (N, K, 2) [m] recomputed from the recordings of ``truth_dir``.

    For separating what tracking noise does to a model's *inputs* from the noise on the
    ground truth itself: features from a noisy recording, truth from its noise-free twin
    (same recording ids, tracks and frames, e.g. ``simulate traffic`` with and without
    ``--noise`` for one seed). The future is the twin's displacement from its own position at
    the sample's frame (the true displacement), at the same step times as
    :func:`build_samples`. Raises :class:`DatasetError` naming the file when a sample's track
    or frames are missing there.
    """
    future = np.empty_like(samples.future)
    steps = round(config.step_dt_s / config.history_dt_s)
    for rid in np.unique(samples.recording_id):
        rec = read_recording(truth_dir, int(rid))
        stride = frames_per_history_step(rec.frame_rate_hz, config)
        offsets = stride * steps * np.arange(1, config.horizon_steps + 1)
        tracks = road_frame_tracks(rec)
        where = f"{truth_dir}/{int(rid):02d}_tracks.csv"
        for n in np.flatnonzero(samples.recording_id == rid):
            track = tracks.get(int(samples.track_id[n]))
            if track is None:
                raise DatasetError(f"{where}: no track {int(samples.track_id[n])} (the truth "
                                   "recordings must be the same traffic as --data)")
            row = int(samples.frame[n]) - int(track.frame[0])
            rows = row + offsets
            if row < 0 or rows[-1] >= track.frame.shape[0]:
                first = int(samples.frame[n])
                raise DatasetError(f"{where}: track {track.track_id} lacks frames "
                                   f"{first}..{first + int(offsets[-1])}")
            future[n, :, 0] = track.x[rows] - track.x[row]
            future[n, :, 1] = track.y[rows] - track.y[row]
    return dataclasses.replace(samples, future=future)
