"""OnlinePredictor: same features as the dataset, history rules, vanishing, time jumps."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from reach_risk_ros.core.predict.config import PredictorConfig
from reach_risk_ros.core.predict.errors import CheckpointError
from reach_risk_ros.core.predict.models import Predictor
from reach_risk_ros.core.predict.online import (
    MAX_ACCEL_MPS2,
    MAX_SPEED_MPS,
    OnlinePredictor,
    OnlinePredictorConfig,
    finite_prediction,
    implausible,
)
from reach_risk_ros.core.predict.smoothing import HistorySmoothing
from reach_risk_ros.core.types import Frame, Maneuver, RoadGeometry, Track
from reach_risk_ros.offline.highd.reader import Recording
from reach_risk_ros.offline.highd.road_frame import road_frame_tracks, road_lane_markings
from reach_risk_ros.offline.predict.dataset import samples_from_recording

CFG = PredictorConfig()
LANE_Y = (-3.75, 0.0, 3.75)
ROAD = RoadGeometry(0, "road", (-5.625, -1.875, 1.875, 5.625))
FAR_EGO = Track(id=100_000, x=-1e4, y=1e3, vx=30.0, vy=0.0)  # off the road: nobody's neighbour


def _model() -> Predictor:
    torch.manual_seed(0)
    return Predictor("tlstma", CFG).eval()


def _frame(k: int, ids: list[int], rate_hz: float = 25.0, t0_s: float = 0.0) -> Frame:
    t = t0_s + k / rate_hz
    objs = tuple(
        Track(id=i, x=10.0 * i + 30.0 * t, y=LANE_Y[i % 3], vx=30.0, vy=0.0, ax=0.1, ay=0.0)
        for i in ids
    )
    return Frame(stamp_ns=round(t * 1e9), frame_id="road", ego=FAR_EGO, objects=objs)


@pytest.mark.parametrize("smoothing", [None, HistorySmoothing(5, 1), HistorySmoothing(6, 2)])
def test_online_features_equal_dataset_features(
    toy_recording: Recording, smoothing: HistorySmoothing | None
) -> None:
    samples = samples_from_recording(toy_recording, CFG, False, np.random.default_rng(0),
                                     smoothing=smoothing)
    assert samples is not None
    tracks = [t for t in road_frame_tracks(toy_recording).values() if t.driving_direction == 2]
    markings = road_lane_markings(toy_recording, 2)
    direction2_ids = [t.track_id for t in tracks]
    in_dir2 = np.isin(samples.track_id, direction2_ids)
    frame_of_interest = int(np.bincount(samples.frame[in_dir2]).argmax())  # busiest frame
    online = OnlinePredictor(_model(), OnlinePredictorConfig(smoothing=smoothing))
    online.set_road(RoadGeometry(0, "road", markings))
    first = min(int(t.frame[0]) for t in tracks)
    targets: list[int] = []
    batch = None
    for f in range(first, frame_of_interest + 1):
        objs = []
        for tr in tracks:
            if tr.frame[0] <= f <= tr.frame[-1]:
                r = f - int(tr.frame[0])
                objs.append(
                    Track(tr.track_id, tr.x[r], tr.y[r], tr.vx[r], tr.vy[r], tr.ax[r], tr.ay[r])
                )
        frame = Frame(round(f / 25.0 * 1e9), "road", FAR_EGO, tuple(objs))
        targets, batch = online.features(frame)
    assert batch is not None
    direction2 = np.isin(samples.track_id, [t.track_id for t in tracks])
    rows = np.flatnonzero((samples.frame == frame_of_interest) & direction2)
    assert rows.size >= 2
    for row in rows:
        i = targets.index(int(samples.track_id[row]))
        for name in ("target_pos", "target_acc", "maneuver_features", "grid_pos", "velocity"):
            np.testing.assert_allclose(
                getattr(batch, name)[i], getattr(samples.features, name)[row], atol=2e-3
            )
        assert (batch.grid_mask[i] == samples.features.grid_mask[row]).all()


def test_history_requirement_then_predictions() -> None:
    online = OnlinePredictor(_model())
    online.set_road(ROAD)
    ids = [1, 2, 3, 4]
    for k in range(50):  # 0 .. 1.96 s: less than 2 s of history
        result = online.update(_frame(k, ids))
        assert result.predictions.predictions == ()
        assert result.skipped == dict.fromkeys(ids, "history")
    result = online.update(_frame(50, ids))  # t = 2.0 s: full history
    preds = result.predictions.predictions
    assert [p.object_id for p in preds] == ids
    assert result.predictions.stamp_ns == round(2.0 * 1e9)
    for p in preds:
        assert finite_prediction(p)
        assert p.dt_s == pytest.approx(0.4)
        assert [m.maneuver for m in p.modes] == [Maneuver.KEEP, Maneuver.LEFT, Maneuver.RIGHT]
        assert all(m.steps == CFG.published_steps for m in p.modes)
        total = np.sum([m.probability for m in p.modes], axis=0)
        np.testing.assert_allclose(total, 1.0, atol=1e-6)
        assert all(min(m.sigma_ax) > 0 for m in p.modes)


def test_batched_online_equals_single_vehicle_forward() -> None:
    model = _model()
    online = OnlinePredictor(model)
    online.set_road(ROAD)
    ids = list(range(1, 17))
    for k in range(51):
        result = online.update(_frame(k, ids))
    _, batch = online.features(_frame(51, ids))
    assert batch is not None
    from reach_risk_ros.core.predict.models import TensorBatch

    tb = TensorBatch.from_features(batch)
    with torch.inference_mode():
        full = model(tb)
        for i in (0, 7, 15):
            one = model(tb.index(torch.tensor([i])))
            assert one.mu_acc is not None
            assert full.mu_acc is not None
            torch.testing.assert_close(one.mu_acc[0], full.mu_acc[i], atol=1e-5, rtol=1e-5)
    assert len(result.predictions.predictions) == 16


def test_lower_input_rate_gives_the_same_history() -> None:
    """10 Hz input: the 5 Hz history samples are input samples, features equal the 25 Hz ones."""
    fast, slow = OnlinePredictor(_model()), OnlinePredictor(_model())
    fast.set_road(ROAD)
    slow.set_road(ROAD)
    for k in range(51):
        fast.features(_frame(k, [1, 2]))
    for k in range(21):
        slow.features(_frame(k, [1, 2], rate_hz=10.0))
    _, a = fast.features(_frame(51, [1, 2]))  # t = 2.04 s
    _, b = slow.features(_frame(k, [1, 2], rate_hz=10.0, t0_s=0.04))
    assert a is not None
    assert b is not None
    np.testing.assert_allclose(a.target_pos, b.target_pos, atol=1e-4)


def test_vanishing_vehicle_is_forgotten_and_needs_new_history() -> None:
    online = OnlinePredictor(_model(), OnlinePredictorConfig(forget_after_s=1.0, max_gap_s=0.5))
    online.set_road(ROAD)
    for k in range(60):
        online.update(_frame(k, [1, 2]))
    for k in range(60, 70):  # vehicle 2 absent for 0.4 s: kept, bridged
        result = online.update(_frame(k, [1]))
        assert [p.object_id for p in result.predictions.predictions] == [1]
    assert 2 in online.tracked_ids
    result = online.update(_frame(70, [1, 2]))
    assert [p.object_id for p in result.predictions.predictions] == [1, 2]
    for k in range(71, 110):  # absent for 1.56 s > forget_after_s: erased
        online.update(_frame(k, [1]))
    assert 2 not in online.tracked_ids
    result = online.update(_frame(110, [1, 2]))
    assert result.skipped == {2: "history"}


def test_time_going_backwards_resets() -> None:
    online = OnlinePredictor(_model())
    online.set_road(ROAD)
    for k in range(60):
        online.update(_frame(k, [1, 2]))
    result = online.update(_frame(5, [1, 2]))  # replay restarted
    assert result.reset
    assert result.predictions.predictions == ()
    assert result.skipped == {1: "history", 2: "history"}
    again = online.update(_frame(5, [1, 2]))  # same stamp: not appended twice
    assert not again.reset


def test_a_new_vehicle_in_a_frame_that_repeats_the_stamp_is_skipped_not_a_crash() -> None:
    """A republished frame, or a tracker stuck at one stamp, brings a vehicle never seen
    before: a repeated stamp adds no history, so it has none (this raised KeyError in the
    node's callback: predictor_node exit 1). It is skipped for history; the known one is
    predicted as before, and the new one gets its history from the next fresh frame."""
    online = OnlinePredictor(_model())
    online.set_road(ROAD)
    for k in range(60):
        online.update(_frame(k, [1]))
    repeated = _frame(59, [1, 2])
    for _ in range(2):
        result = online.update(repeated)
        assert result.skipped == {2: "history"}
        assert [p.object_id for p in result.predictions.predictions] == [1]
    assert 2 not in online.tracked_ids
    online.update(_frame(60, [1, 2]))
    assert 2 in online.tracked_ids


def test_an_object_with_the_egos_id_is_not_predicted_from_the_egos_history() -> None:
    """A tracker that gives an object the ego's id: the first occurrence of that id is the
    ego, so the object got the ego's prediction (the hostile-input test saw it). It is
    skipped (``ego_id``) and listed as a duplicate; the other vehicles are predicted."""
    online = OnlinePredictor(_model())
    online.set_road(ROAD)
    ego_id = FAR_EGO.id
    for k in range(60):
        frame = _frame(k, [1, 2])
        impostor = Track(id=ego_id, x=frame.objects[0].x + 20.0, y=0.0, vx=30.0, vy=0.0)
        result = online.update(Frame(frame.stamp_ns, "road", FAR_EGO,
                                     (*frame.objects, impostor)))
    assert result.skipped == {ego_id: "ego_id"}
    assert result.duplicate_ids == (ego_id,)
    assert [p.object_id for p in result.predictions.predictions] == [1, 2]


def _with(frame: Frame, ego: Track | None = None, **fields: float) -> Frame:
    """``frame`` with object 2 changed by ``fields`` (and another ego)."""
    objects = tuple(Track(**{**o.__dict__, **fields}) if o.id == 2 else o for o in frame.objects)
    return Frame(frame.stamp_ns, frame.frame_id, ego or frame.ego, objects)


def _predicted(online: OnlinePredictor, frame: Frame) -> dict[int, object]:
    return {p.object_id: p for p in online.update(frame).predictions.predictions}


def test_implausible_tracks_are_neither_predicted_nor_neighbours() -> None:
    """A finite track no road vehicle can have (1e300 m/s^2 here) overflowed the float32
    forward pass: non-finite predictions, published without a log line, and through the
    neighbour grid it spoiled the vehicles beside it; in the ego, every vehicle of the frame.
    Now it is skipped (``implausible``) and kept out of the histories: the others get exactly
    the prediction they get without it, finite."""
    twin = [OnlinePredictor(_model()) for _ in range(2)]
    for online in twin:
        online.set_road(ROAD)
    ego = Track(id=0, x=5.0, y=0.0, vx=30.0, vy=0.0)  # beside object 1: its neighbour
    for k in range(60):
        for online in twin:
            online.update(_with(_frame(k, [1, 2]), ego))
    frame = _with(_frame(60, [1, 2]), ego)
    hostile = _with(frame, ego, ax=1e300)
    result = twin[0].update(hostile)
    assert result.skipped == {2: "implausible"}
    assert result.ego_refused is None
    without = Frame(frame.stamp_ns, "road", ego, frame.objects[:1])
    assert result.predictions.predictions == twin[1].update(without).predictions.predictions
    assert all(finite_prediction(p) for p in result.predictions.predictions)
    # the ego: left out of the neighbours, reported; the objects are predicted as with an
    # unusable (non-finite) ego, which is left out the same way
    bad_ego = Track(**{**ego.__dict__, "ay": -1e300})
    nan_ego = Track(**{**ego.__dict__, "x": math.nan})
    later = _frame(61, [1, 2])
    result = twin[0].update(_with(later, bad_ego))
    assert result.ego_refused is not None
    assert result.ego_refused.startswith("implausible")
    assert "acceleration" in result.ego_refused
    reference = twin[1].update(_with(later, nan_ego))
    assert reference.ego_refused is not None
    assert reference.ego_refused.startswith("invalid")
    assert result.predictions.predictions == reference.predictions.predictions
    assert sorted(p.object_id for p in result.predictions.predictions) == [1, 2]
    assert all(finite_prediction(p) for p in result.predictions.predictions)


def test_tracks_at_the_plausibility_bounds_are_predicted_finite() -> None:
    """The bounds lie inside what the forward pass carries: a vehicle at the speed and the
    acceleration bound (its whole history) still gets a finite prediction; just beyond, it is
    implausible."""
    assert implausible(Track(id=1, x=0.0, y=0.0, vx=MAX_SPEED_MPS, vy=0.0,
                             ax=0.0, ay=-MAX_ACCEL_MPS2)) is None
    assert "speed" in str(implausible(Track(id=1, x=0.0, y=0.0, vx=MAX_SPEED_MPS + 0.1, vy=0.0)))
    assert "acceleration" in str(implausible(Track(id=1, x=0.0, y=0.0, vx=0.0, vy=0.0,
                                                   ax=MAX_ACCEL_MPS2, ay=1.0)))
    assert "coordinate" in str(implausible(Track(id=1, x=0.0, y=-2e7, vx=0.0, vy=0.0)))
    online = OnlinePredictor(_model())
    online.set_road(ROAD)
    for k in range(60):
        frame = _frame(k, [1, 2])
        edge = Track(id=2, x=20.0 + MAX_SPEED_MPS * k / 25.0, y=3.75, vx=MAX_SPEED_MPS, vy=0.0,
                     ax=-MAX_ACCEL_MPS2, ay=0.0)
        result = online.update(Frame(frame.stamp_ns, "road", FAR_EGO, (frame.objects[0], edge)))
    assert result.skipped == {}
    assert sorted(p.object_id for p in result.predictions.predictions) == [1, 2]
    assert all(finite_prediction(p) for p in result.predictions.predictions)


def test_a_prediction_with_a_non_finite_number_is_not_published() -> None:
    """A corrupt model (a NaN in the output head) gives non-finite rows: those targets are
    left out (``non_finite_output``), not published."""
    model = _model()
    with torch.no_grad():
        model.motion_net.head.bias[0] = math.nan
    online = OnlinePredictor(model, backend="torch")
    online.set_road(ROAD)
    for k in range(60):
        result = online.update(_frame(k, [1, 2]))
    assert result.predictions.predictions == ()
    assert result.skipped == {1: "non_finite_output", 2: "non_finite_output"}


def test_no_road_invalid_and_duplicate_tracks() -> None:
    online = OnlinePredictor(_model())
    frame = _frame(0, [1])
    bad = Track(id=9, x=math.nan, y=0.0, vx=30.0, vy=0.0)
    dup = frame.objects[0]
    frame = Frame(frame.stamp_ns, "road", FAR_EGO, (*frame.objects, bad, dup))
    result = online.update(frame)
    assert result.skipped == {1: "no_road", 9: "invalid"}
    assert result.duplicate_ids == (1,)
    online.set_road(ROAD)
    for k in range(1, 51):
        online.update(_frame(k, [1]))
    again = Frame(_frame(51, [1]).stamp_ns, "road", FAR_EGO, (*_frame(51, [1]).objects, bad, dup))
    result = online.update(again)
    assert result.skipped == {9: "invalid"}
    assert result.duplicate_ids == (1,)
    assert [p.object_id for p in result.predictions.predictions] == [1]


def test_trajectory_model_is_rejected() -> None:
    with pytest.raises(CheckpointError, match="needs an acceleration model"):
        OnlinePredictor(Predictor("tlstm", CFG))


def test_vectorised_resampling_matches_per_vehicle_resampling() -> None:
    from reach_risk_ros.core.predict.online import _History, resample_histories

    rng = np.random.default_rng(5)
    histories = []
    for _ in range(25):
        h = _History(capacity=8)  # small capacity: exercises compaction and growth
        n = int(rng.integers(1, 70))
        t = np.sort(rng.choice(np.arange(0, 3.0, 0.04), size=n, replace=False))
        for ts in t:
            h.append(float(ts), Track(1, *rng.normal(size=2), 30.0, 0.0, *rng.normal(size=2)), 9.0)
        histories.append(h)
    times = 2.9 + 0.2 * (np.arange(11) - 10.0)
    values, valid = resample_histories(histories, times, 0.3, 0.02)
    for k, h in enumerate(histories):
        ref_values, ref_valid = h.resample(times, 0.3, 0.02)
        assert valid[k].tolist() == ref_valid.tolist()
        np.testing.assert_allclose(values[k][ref_valid], ref_values[ref_valid], atol=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_compiled_resampling_is_the_vectorised_one_bit_for_bit(seed: int) -> None:
    """fast_features.resample_padded (what the node runs) against resample_histories' numpy
    arithmetic: histories of 1..70 samples with gaps, queries before, inside and after them."""
    from reach_risk_ros.core.predict.online import _History, resample_histories

    rng = np.random.default_rng(100 + seed)
    histories = []
    for _ in range(30):
        h = _History(capacity=8)
        n = int(rng.integers(1, 70))
        t = np.sort(rng.choice(np.arange(0, 3.0, 0.04), size=n, replace=False))
        for ts in t:
            h.append(float(ts), Track(1, *rng.normal(size=2), 30.0, 0.0, *rng.normal(size=2)), 9.0)
        histories.append(h)
    for end in (0.5, 2.9, 3.3):
        times = end + 0.2 * (np.arange(11) - 10.0)
        want = resample_histories(histories, times, 0.3, 0.02)
        got = resample_histories(histories, times, 0.3, 0.02, compiled=True)
        assert np.array_equal(got[1], want[1])
        assert np.array_equal(got[0], want[0])


def test_compiled_features_publish_what_the_numpy_features_publish() -> None:
    """The node's path (compiled features) and the numpy features give the same predictions,
    frame by frame, on dense simulated traffic (the bench's scene, 16 vehicles)."""
    from reach_risk_ros.bench.predictor import _frames

    torch.manual_seed(3)
    model = Predictor("tlstma", CFG)
    fast = OnlinePredictor(model)
    numpy_features = OnlinePredictor(model, compiled_features=False)
    assert fast.compiled_features
    assert not numpy_features.compiled_features
    fast.set_road(ROAD)
    numpy_features.set_road(ROAD)
    predicted = 0
    for frame in _frames(16, 90, 1):
        a, b = fast.update(frame), numpy_features.update(frame)  # type: ignore[arg-type]
        assert a.predictions == b.predictions
        assert a.skipped == b.skipped
        predicted += len(a.predictions.predictions)
    assert predicted > 16 * 30  # most frames after the 2 s of history predict every vehicle
