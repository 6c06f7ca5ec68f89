"""A seeded stream of hostile but type-correct /tracks frames through the three real nodes.

The project's rule: bad input never crashes a node and never vanishes silently; it gets a
documented status in the output and a throttled log line. A frame that repeats the previous
stamp and brings a vehicle never seen before made predictor_node raise KeyError (exit 1) until
2026-12-22 (core/predict/online.py, ``_features``); this module sends that frame and every
other kind of hostile frame below, mixed with good frames, to the wall-clock pipeline and checks
what the nodes promise (README "Statuses", "When the monitor is behind", "Faults"):

- all three node processes are alive at the end (``NodeProcesses.check_alive``);
- no frame vanishes: sfrs_node refuses at receipt exactly the frames without objects whose ego
  is not physical or whose frame_id is not ``road`` (``check_answerable``; the README's "empty
  frame" row), and its /diagnostics ``bad_messages`` grows by exactly their number; every other
  frame gets a /collision_risk of its own (same stamp, one risk per object, same ids, same
  order, duplicates included) or is counted in ``frames_skipped`` / ``frames_lost`` of the next
  answer: the frames between two answers are exactly those counts
  (reach_risk_ros/offline/accounting.py), matched by stamp and object ids since stamps repeat;
- each risk has a documented status (CollisionRisk constants): INVALID_INPUT for a frame in
  another frame_id, a non-physical ego, or a non-finite / non-positive-size object (detail says
  why); OUT_OF_GRID for an object whose velocity is outside the SFRS grid (the hostile speeds
  here are also outside the BRS table, so never SAFE_BY_BRS); otherwise SAFE_BY_BRS,
  ESTIMATED or DEGRADED, or INVALID_INPUT "coordinates too large" (finite inputs whose
  difference overflows); SAFE_BY_BRS, INVALID_INPUT and OUT_OF_GRID carry P_col 0 exactly
  (not an estimate), the others a P_col in [0, 1] with ``alert`` = P_col >= 0.05; an object
  farther than 1e6 m from the ego has P_col 0; identical duplicates get identical risks;
  ``max_collision_probability`` is the frames' maximum (0 without objects) and ``alert`` any
  risk's alert (the NaN "unknown" is for heartbeats only, which are not answers);
- the bad input is logged, throttled (``warn_throttle_s`` 5 s): sfrs_node "bad /tracks message
  skipped" and the frame_id warning, brs_gate_node "INVALID_INPUT for objects", predictor_node
  "duplicate object ids", "time went backwards" and the frame_id warning; sfrs_node's
  /diagnostics names the bad input messages;
- and the pipeline still predicts: ESTIMATED for the cut-in before the hostile stream and again
  after 2.6 s of good frames after it.

Hostile cases (numpy Generator, fixed seed): NaN / +-inf / huge (1e300) / negative positions,
speeds and accelerations; NaN / inf / zero / negative / huge (3e38, float32) sizes; the same
for the ego; duplicate ids in a frame; the ego's id as an object id; a repeated stamp with a new
vehicle; the stamp going backwards; stamp 0 with objects; an empty objects list (answered with
no risks when the ego is valid and in ``road``, refused otherwise); an empty or wrong frame_id;
60 objects in one frame; ids near 2**32 - 1.

Doubtful behaviour seen while writing this (kept as it is, reported, not asserted away):

- brs_gate_node ignored the objects' sizes (fixed the same day): a vehicle 3e38 m long in the
  ego's lane, 25 m ahead at the ego's speed, overlaps the ego now, yet the gate said IN_DOMAIN
  verified_safe and sfrs_node answered SAFE_BY_BRS with P_col 0 (the SFRS alone gives P_col 1);
  the same for a real truck (an 18 m truck whose centre is 9 m ahead, V 4.96). The table was
  solved for two 4 m x 2 m boxes; the gate now adds the size excess to its margin
  (core/brs/relative.size_excess_m). ``test_a_huge_box_overlapping_the_ego_is_never_verified_safe``
  keeps the case.
- an object with the ego's id was predicted from the ego's own history by predictor_node (its
  "duplicate object ids [1]: first occurrence used" was the ego) and sfrs_node used that
  prediction for the object; since 2026-12-22 such an object is not predicted (reason
  ``ego_id``), so sfrs_node falls back to the HSRS for it (DEGRADED).
- predictor_node logged "time went backwards (replay restarted?): histories reset" on every
  backward stamp, not throttled (12 lines in 6 s in a trial run with 11 backward or zero
  stamps); since 2026-12-22 it is throttled by ``warn_throttle_s`` like bad input (every reset
  is still counted in ``time_resets``).
- brs_gate_node prints numpy's "RuntimeWarning: invalid value encountered in cast"
  (core/brs/table.py, ``interpolate``) for a 1e300 coordinate, once, outside its logger; the
  status (OUT_OF_DOMAIN) is right.
- finite but huge accelerations made predictor_node publish non-finite predictions (no log
  line there); sfrs_node refused them per vehicle (DEGRADED "invalid prediction"); with a huge
  ego acceleration (the ego is in every vehicle's features) that hit the good vehicles of the
  frame too (core in-process: the cut-in DEGRADED "prediction for object 2 is not finite").
  Since 2026-12-22 (second session of the day) such tracks are ``implausible``
  (core/predict/online.py): not predicted, nobody's neighbour, logged; this test checks that
  every /predictions number is finite and that predictor_node logged both kinds.
"""

from __future__ import annotations

import copy
import math
import re
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pytest
from reach_risk_msgs.msg import AccelPredictionArray, CollisionRisk, CollisionRiskArray

from reach_risk_ros.core.predict.online import finite_prediction
from reach_risk_ros.core.types import Frame, Track
from reach_risk_ros.ros import conversions as conv
from reach_risk_ros.ros.launcher import NodeProcesses
from reach_risk_ros.ros.qos import qos_for

from .client import PipelineClient, connected, cv_plan
from .test_reliability import _cut_in, _ego

SEED = 20261222
STEP_NS = 40_000_000  # 25 Hz
SFRS = "sfrs_node: collision risk"
ALERT_THRESHOLD = 0.05  # config/reach_risk.yaml
GRID_VX, GRID_VY = (20.0, 40.0), (-2.5, 2.5)  # config/sfrs.yaml velocity axes
FIXED = {CollisionRisk.SAFE_BY_BRS, CollisionRisk.INVALID_INPUT, CollisionRisk.OUT_OF_GRID}
COMPUTED = {CollisionRisk.SAFE_BY_BRS, CollisionRisk.ESTIMATED, CollisionRisk.DEGRADED}
DOCUMENTED = FIXED | COMPUTED
NON_FINITE = (math.nan, math.inf, -math.inf)
#: hostile values per field; finite speeds here lie outside the SFRS grid and the BRS table
HOSTILE: dict[str, tuple[float, ...]] = {
    "x": (*NON_FINITE, 1e300, -1e300, -1e6),
    "y": (*NON_FINITE, 1e300, -1e300, -1e6),
    "vx": (*NON_FINITE, 1e300, -1e300, -30.0, 55.0, 0.0),
    "vy": (*NON_FINITE, 1e300, -1e300, 40.0, -40.0),
    "ax": (*NON_FINITE, 1e300, -1e300, -50.0),
    "ay": (*NON_FINITE, 1e300, -1e300, 50.0),
    "length": (*NON_FINITE, 0.0, -4.0, -3e38, 3e38),  # float32 fields
    "width": (*NON_FINITE, 0.0, -2.0, -3e38, 3e38),
}
RECOVERY_NS = 100 * 1_000_000_000  # the good frames after the hostile stream start here
BIG_IDS = (2**32 - 1, 2**32 - 2, 2**31, 2**32 - 3)


def _far(t: float, oid: int) -> Track:
    """In the next lane, 20-30 m ahead at the ego's speed: verified safe by the BRS."""
    return Track(oid, x=120.0 + oid % 10 + 30.0 * t, y=3.75, vx=30.0, vy=0.0, lane_id=2)


def _good(t: float) -> tuple[Track, ...]:
    return _cut_in(t), _far(t, 10), _far(t, 11)


@dataclass(frozen=True)
class Sent:
    """One /tracks frame as sent; ``refused``: sfrs_node refuses it at receipt."""

    frame: Frame
    kind: str
    refused: bool


class FuzzClient(PipelineClient):  # type: ignore[misc]  # rclpy is untyped
    """PipelineClient that also keeps every computed /collision_risk in arrival order (stamps
    repeat here, so the client's by-stamp dict cannot tell two answers apart), with a deep
    queue: the test must not lose what it judges."""

    def __init__(self) -> None:
        super().__init__()
        self.answers: list[CollisionRiskArray] = []
        deep = copy.copy(qos_for("/collision_risk"))
        deep.depth = 5000
        self.node.create_subscription(CollisionRiskArray, "/collision_risk", self._keep, deep)
        self.predictions = 0
        self.non_finite_predictions: list[int] = []  # object ids
        self.node.create_subscription(AccelPredictionArray, "/predictions", self._check,
                                      qos_for("/predictions"))

    def _keep(self, msg: CollisionRiskArray) -> None:
        if not conv.is_heartbeat(msg):
            self.answers.append(msg)

    def _check(self, msg: AccelPredictionArray) -> None:
        for p in conv.prediction_frame_from_msg(msg).predictions:
            self.predictions += 1
            if not finite_prediction(p):
                self.non_finite_predictions.append(p.object_id)

    def bad_messages(self) -> int:
        """sfrs_node's /diagnostics total ``bad_messages`` (the largest seen; 0 before any)."""
        return max((int(kv.value) for st in self.diagnostics[SFRS] for kv in st.values
                    if kv.key == "bad_messages"), default=0)


@pytest.fixture(scope="module")
def fuzz_client(live_pipeline: NodeProcesses) -> Iterator[FuzzClient]:
    yield from connected(FuzzClient)


class Sender:
    """Publishes frames (each with a constant-velocity /ego_plan of the nominal ego) and keeps
    them in order."""

    def __init__(self, client: FuzzClient) -> None:
        self.client = client
        self.sent: list[Sent] = []

    def send(self, frame: Frame, kind: str, wait: bool, nominal_ego: Track) -> None:
        refused = not frame.objects and (not frame.ego.is_physical() or frame.frame_id != "road")
        self.sent.append(Sent(frame, kind, refused))
        self.client.send(frame, cv_plan(frame.stamp_ns, nominal_ego))
        if wait:
            self._wait_answer(frame)
        else:
            self.client.spin_for(STEP_NS / 1e9)

    def _wait_answer(self, frame: Frame, timeout_s: float = 10.0) -> CollisionRiskArray:
        ids = [o.id for o in frame.objects]
        deadline = time.monotonic() + timeout_s
        while True:
            for msg in reversed(self.client.answers[-5:]):
                if (conv.stamp_to_ns(msg.header.stamp) == frame.stamp_ns
                        and [r.object_id for r in msg.risks] == ids):
                    return msg
            assert time.monotonic() < deadline, f"no /collision_risk for {frame.stamp_ns}"
            self.client.executor.spin_once(timeout_sec=0.01)

    def lockstep(self, start_ns: int, seconds: float) -> CollisionRiskArray:
        """Good frames (cut-in and two far vehicles), each after the previous one's answer;
        the last answer."""
        for i in range(round(seconds / (STEP_NS / 1e9))):
            t = i * STEP_NS / 1e9
            self.send(Frame(start_ns + i * STEP_NS, "road", _ego(t), _good(t)), "good", True,
                      _ego(t))
        return self._wait_answer(self.sent[-1].frame)


def _hostile(track: Track, rng: np.random.Generator, oid: int) -> Track:
    field = str(rng.choice(list(HOSTILE)))
    value = float(rng.choice(HOSTILE[field]))
    return Track(**{**vars(track), field: value, "id": oid})


def _random_track(rng: np.random.Generator, t: float, oid: int) -> Track:
    """A plausible vehicle around the ego (any lane, -50..80 m, 22..38 m/s)."""
    ego = _ego(t)
    lane = int(rng.integers(0, 3))
    return Track(oid, x=ego.x + float(rng.uniform(-50.0, 80.0)), y=(-3.75, 0.0, 3.75)[lane],
                 vx=float(rng.uniform(22.0, 38.0)), vy=float(rng.uniform(-0.5, 0.5)),
                 lane_id=(4, 3, 2)[lane])


#: the hostile kinds, each sent at least once; then more drawn at random
KINDS = ("bad_fields", "bad_ego", "duplicates", "ego_id", "repeat_new", "backwards", "stamp_0",
         "empty_road", "empty_refused", "frame_id", "many", "big_ids")
#: kinds that send the stamp back (predictor_node then needs 2 s of history again): drawn less
RESETS, RESETS_WEIGHT = ("backwards", "stamp_0", "empty_refused"), 0.25


def _fuzz(sender: Sender, rng: np.random.Generator, start_ns: int, hostile: int) -> None:
    """``hostile`` hostile frames, each after 1..3 good ones, every 40 ms (no waiting)."""
    weights = np.array([RESETS_WEIGHT if k in RESETS else 1.0 for k in KINDS])
    kinds = [*KINDS, *(str(k) for k in rng.choice(KINDS, hostile - len(KINDS),
                                                  p=weights / weights.sum()))]
    rng.shuffle(kinds)
    index, new_id, swept = 0, 5000, False
    for kind in kinds:
        for _ in range(int(rng.integers(1, 4))):
            t = index * STEP_NS / 1e9
            sender.send(Frame(start_ns + index * STEP_NS, "road", _ego(t), _good(t)), "good",
                        False, _ego(t))
            index += 1
        t = index * STEP_NS / 1e9
        stamp = start_ns + index * STEP_NS
        ego, objects, frame_id = _ego(t), list(_good(t)), "road"
        if kind == "bad_fields" and not swept:  # the first: every hostile value of each field
            objects += [Track(**{**vars(_cut_in(t)), field: value, "id": 20 + k})
                        for k, (field, value) in enumerate(
                            (f, v) for f, values in HOSTILE.items() for v in values)]
            swept = True
        elif kind == "bad_fields":
            objects += [_hostile(_cut_in(t), rng, 20 + k) for k in range(int(rng.integers(1, 4)))]
        elif kind == "bad_ego":
            ego = _hostile(ego, rng, ego.id)
        elif kind == "duplicates":
            objects += [_cut_in(t), _hostile(_far(t, 10), rng, 10)]
        elif kind == "ego_id":
            objects.append(replace(_far(t, 12), id=ego.id))
        elif kind == "repeat_new":  # the previous (good) frame again, plus a vehicle never seen
            previous = sender.sent[-1].frame
            stamp, objects = previous.stamp_ns, [*previous.objects, _random_track(rng, t, new_id)]
            ego = previous.ego
            new_id += 1
        elif kind == "backwards":
            stamp -= int(rng.integers(1, 4)) * 1_000_000_000
        elif kind == "stamp_0":
            stamp = 0
        elif kind == "empty_road":
            objects = []
        elif kind == "empty_refused":
            variant = int(rng.integers(0, 4))
            objects = []
            if variant == 0:  # ObjectTrackArray(): stamp 0, frame "", all-zero ego
                stamp, frame_id, ego = 0, "", Track(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0)
            elif variant == 1:
                frame_id = str(rng.choice(["", "map"]))
            elif variant == 2:
                ego = replace(ego, x=math.nan)
            else:
                ego = replace(ego, length=float(rng.choice([0.0, -4.0])))
        elif kind == "frame_id":
            frame_id = str(rng.choice(["", "map", "Road", "road "]))
        elif kind == "many":
            objects = [_random_track(rng, t, 100 + k) for k in range(60)]
            for k in rng.choice(60, 6, replace=False):
                objects[int(k)] = _hostile(objects[int(k)], rng, objects[int(k)].id)
        elif kind == "big_ids":
            objects = [replace(o, id=big) for o, big in zip(_good(t), BIG_IDS, strict=False)]
            objects.append(replace(_far(t, 13), id=BIG_IDS[3]))
        sender.send(Frame(stamp, frame_id, ego, tuple(objects)), kind, False, _ego(t))
        index += 1


def _allowed(frame: Frame, track: Track) -> set[int]:
    """The statuses the README and the code promise for ``track`` in ``frame``."""
    if frame.frame_id != "road" or not frame.ego.is_physical() or not track.is_physical():
        return {CollisionRisk.INVALID_INPUT}
    if not (GRID_VX[0] <= track.vx <= GRID_VX[1] and GRID_VY[0] <= track.vy <= GRID_VY[1]):
        return {CollisionRisk.OUT_OF_GRID}
    return COMPUTED | {CollisionRisk.INVALID_INPUT}  # the latter: "coordinates too large"


def _check_answer(msg: CollisionRiskArray, frame: Frame, kind: str) -> None:
    where = f"{kind} frame {frame.stamp_ns}"
    assert msg.monitor_status == CollisionRiskArray.MONITOR_OK, where
    assert msg.header.frame_id == frame.frame_id, where
    assert msg.tracks_age_s == 0.0, where
    probabilities = []
    for risk, track in zip(msg.risks, frame.objects, strict=True):
        p, status = float(risk.collision_probability), int(risk.status)
        what = f"{where}, object {track}: status {status} P {p} detail {risk.detail!r}"
        assert status in DOCUMENTED, what
        assert status in _allowed(frame, track), what
        if status in FIXED:
            assert p == 0.0, what
            assert not risk.alert, what
            assert list(risk.step_probabilities) == [], what
        else:
            assert 0.0 <= p <= 1.0, what
            assert bool(risk.alert) == (p >= ALERT_THRESHOLD), what
            assert all(0.0 <= s <= 1.0 for s in risk.step_probabilities), what
            ego = frame.ego
            if (max(abs(ego.x), abs(ego.y)) < 1e5
                    and max(abs(track.x - ego.x), abs(track.y - ego.y)) > 1e6):
                assert p == 0.0, what  # out of reach in 2 s
        if status == CollisionRisk.INVALID_INPUT:
            assert risk.detail, what
            if frame.frame_id != "road":
                assert "frame_id" in risk.detail, what
            elif frame.ego.is_physical() and track.is_physical():
                assert "too large" in risk.detail, what
        if status == CollisionRisk.OUT_OF_GRID:
            assert "outside the SFRS grid" in risk.detail, what
        probabilities.append(p)
    assert float(msg.max_collision_probability) == max(probabilities, default=0.0), where
    assert bool(msg.alert) == any(r.alert for r in msg.risks), where
    seen: dict[Track, Any] = {}
    for risk, track in zip(msg.risks, frame.objects, strict=True):  # identical duplicates
        if track in seen:
            first = seen[track]
            assert (first.status, first.collision_probability) == (
                risk.status, risk.collision_probability), where
        seen[track] = risk


def _account(sent: list[Sent], answers: list[CollisionRiskArray]) -> dict[str, int]:
    """Match the answers (in arrival order) to the usable frames (in sending order): after
    an answer, the next answer is for the usable frame that follows its frames_skipped +
    frames_lost unanswered ones, with that frame's stamp and object ids; no usable frame is
    left after the last answer. Returns the counts per class."""
    usable = [s for s in sent if not s.refused]
    position, answered, skipped, lost = 0, 0, 0, 0
    for msg in answers:
        stamp = conv.stamp_to_ns(msg.header.stamp)
        ids = [r.object_id for r in msg.risks]
        match = position + msg.frames_skipped + msg.frames_lost
        assert match < len(usable), f"answer {stamp} accounts for frames never sent"
        frame, kind = usable[match].frame, usable[match].kind
        assert (frame.stamp_ns, [o.id for o in frame.objects]) == (stamp, ids), (
            f"the answer for stamp {stamp} (ids {ids[:8]}, frames_skipped "
            f"{msg.frames_skipped}, frames_lost {msg.frames_lost}) is not for the next usable "
            f"frame after those: that is the {kind} frame {frame.stamp_ns} with ids "
            f"{[o.id for o in frame.objects][:8]}; unanswered in between: "
            f"{[u.kind for u in usable[position:match]]}")
        _check_answer(msg, frame, kind)
        answered += 1
        skipped += msg.frames_skipped
        lost += msg.frames_lost
        position = match + 1
    assert position == len(usable), (
        f"{len(usable) - position} frame(s) after the last answer vanished: "
        f"{[u.kind for u in usable[position:]]}")
    return {"answered": answered, "skipped": skipped, "lost": lost}


def _log(pipeline: NodeProcesses, node: str) -> str:
    assert pipeline.log_dir is not None
    return (pipeline.log_dir / f"{node}.log").read_text(errors="replace")


@pytest.mark.slow
def test_a_hostile_track_stream_neither_crashes_nor_vanishes(
        fuzz_client: FuzzClient, live_pipeline: NodeProcesses) -> None:
    client = fuzz_client
    began = time.monotonic()
    rng = np.random.default_rng(SEED)
    sender = Sender(client)
    warm = sender.lockstep(10 * 1_000_000_000, 2.6)
    assert warm.risks[0].status == CollisionRisk.ESTIMATED, warm.risks[0]
    bad_before = client.bad_messages()  # good frames only so far: 0 unless the 1 Hz count lags
    diag_mark = len(client.diagnostics[SFRS])
    fuzz_began = time.monotonic()
    first_fuzz = len(client.answers)
    _fuzz(sender, rng, 20 * 1_000_000_000, hostile=60)
    fuzz_s = time.monotonic() - fuzz_began
    live_pipeline.check_alive()
    assert client.predictions > 0
    assert client.non_finite_predictions == [], "predictor_node published non-finite numbers"
    # good frames again, far later (histories forgotten): answered, and ESTIMATED once the
    # predictor has 2 s of history
    last = sender.lockstep(RECOVERY_NS, 2.6)
    live_pipeline.check_alive()

    counts = _account(sender.sent, client.answers)
    # the pipeline also predicted between the hostile frames (2 s of history between resets)
    estimated = sum(r.status == CollisionRisk.ESTIMATED
                    for a in client.answers[first_fuzz:]
                    if conv.stamp_to_ns(a.header.stamp) < RECOVERY_NS for r in a.risks)
    assert estimated > 0
    refused = sum(s.refused for s in sender.sent)
    deadline = time.monotonic() + 3.0  # the 1 Hz /diagnostics
    while client.bad_messages() - bad_before < refused and time.monotonic() < deadline:
        client.spin_for(0.1)
    assert client.bad_messages() - bad_before == refused
    messages = [st.message for st in client.diagnostics[SFRS][diag_mark:]]
    assert any("bad input message" in m for m in messages), messages
    assert last.risks[0].status == CollisionRisk.ESTIMATED, last.risks[0]

    logs = {node: _log(live_pipeline, node) for node in live_pipeline.processes}
    for node, text in {"sfrs_node": ("bad /tracks message skipped", "/tracks frame_id"),
                       "brs_gate_node": ("INVALID_INPUT for objects",),
                       "predictor_node": ("duplicate object ids", "time went backwards",
                                          "/tracks frame_id", "'implausible'",
                                          "not used as a neighbour")}.items():
        for line in text:
            assert line in logs[node], f"{node} never logged {line!r}"
    throttled = len(re.findall("bad /tracks message skipped", logs["sfrs_node"]))
    assert throttled <= (time.monotonic() - began) / 5.0 + 1, throttled
    # time resets: every one counted on /diagnostics, the log line throttled (warn_throttle_s)
    resets = sum(s.kind in RESETS for s in sender.sent)
    reset_lines = len(re.findall("time went backwards", logs["predictor_node"]))
    print(f"\ninput fuzz: {resets} frames back in time, {reset_lines} 'time went backwards' lines")
    assert reset_lines <= (time.monotonic() - began) / 5.0 + 1, (reset_lines, resets)
    kinds = {k: sum(s.kind == k for s in sender.sent) for k in ("good", *KINDS)}
    print(f"\ninput fuzz (seed {SEED}): {len(sender.sent)} frames sent ({kinds}); "
          f"{counts}, {refused} refused (bad_messages); {estimated} risks ESTIMATED among "
          f"the hostile frames; hostile stream {fuzz_s:.1f} s; "
          f"whole test {time.monotonic() - began:.1f} s")
    live_pipeline.check_alive()


@pytest.mark.slow
def test_a_huge_box_overlapping_the_ego_is_never_verified_safe(
        fuzz_client: FuzzClient, live_pipeline: NodeProcesses) -> None:
    sender = Sender(fuzz_client)
    start = 300 * 1_000_000_000
    for i in range(3):
        t = i * STEP_NS / 1e9
        ahead = Track(30, x=_ego(t).x + 25.0, y=0.0, vx=30.0, vy=0.0, length=3e38, lane_id=3)
        sender.send(Frame(start + i * STEP_NS, "road", _ego(t), (ahead,)), "huge box", True,
                    _ego(t))
    answer = sender._wait_answer(sender.sent[-1].frame)
    live_pipeline.check_alive()
    risk = answer.risks[0]
    assert risk.status != CollisionRisk.SAFE_BY_BRS, (risk.status, risk.detail)
    assert risk.collision_probability == 1.0, (risk.status, risk.detail)
