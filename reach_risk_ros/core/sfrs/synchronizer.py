"""Frame synchronisation and policy of the risk monitor (issue 17, item 2).

:class:`FrameSynchronizer` keeps every input by stamp (/predictions validated into tensors,
/brs_gate, /ego_plan), the /tracks frames that wait for them, and each vehicle's belief over the
betas (observed in every frame, skipped ones included; fed each prediction). It decides which
frames are computed when, as :class:`~reach_risk_ros.core.sfrs.monitor_config.MonitorConfig`
says (``wait_for_inputs``, ``prediction_wait``, ``frame_policy``), counts skipped and lost
frames, forgets vehicles not seen for ``forget_after_s`` and starts over when time goes
backwards (a replay restarting). Computing a frame is not its business: it calls
``compute(frame)`` (:class:`~reach_risk_ros.core.sfrs.object_risk.ObjectRiskEstimator`, which
reads the inputs back through the read-view methods) and adds the skip and loss counts to the
output. The rules themselves are described in :mod:`reach_risk_ros.core.sfrs.monitor`.
"""

from __future__ import annotations

import dataclasses
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch

from reach_risk_ros.core.sfrs.belief import BeliefTracker
from reach_risk_ros.core.sfrs.config import BeliefConfig
from reach_risk_ros.core.sfrs.errors import EmptyFrameError, PredictionError
from reach_risk_ros.core.sfrs.grid import SfrsGrid
from reach_risk_ros.core.sfrs.inputs import prediction_tensor
from reach_risk_ros.core.sfrs.monitor_config import MonitorConfig
from reach_risk_ros.core.sfrs.object_risk import MonitorOutput
from reach_risk_ros.core.types import EgoPlan, Frame, GateFrame, PredictionFrame

_NS = 1_000_000_000


@dataclass
class PendingFrame:
    """A /tracks frame waiting for its inputs, and what has come."""

    frame: Frame
    has_prediction: bool = False
    has_gate: bool = False
    has_plan: bool = False
    lost_before: int = 0  # frames lost between the previous /tracks frame and this one


def check_answerable(frame: Frame, expected_frame_id: str) -> None:
    """Raise :class:`EmptyFrameError` for a frame without objects whose ego is not physical or
    whose ``frame_id`` is not ``expected_frame_id`` ("" accepts any): no object could carry its
    INVALID_INPUT, and an answer without risks would read as "no risk". sfrs_node calls it on
    receipt, so such a frame never counts as a usable /tracks (staleness)."""
    if frame.objects:
        return
    problems = [
        *([] if frame.ego.is_physical() else ["its ego is not a physical track"]),
        *([f"frame_id {frame.frame_id!r} is not {expected_frame_id!r}"]
          if expected_frame_id and frame.frame_id != expected_frame_id else []),
    ]
    if problems:
        raise EmptyFrameError(
            f"/tracks frame {frame.stamp_ns} has no objects and "
            + " and ".join(problems) + ": not answered (it would read as no risk)")


class FrameSynchronizer:
    """Inputs by stamp, pending frames, beliefs; ``compute`` is called for each due frame."""

    def __init__(self, config: MonitorConfig, grid: SfrsGrid, betas: Sequence[float],
                 belief_settings: BeliefConfig,
                 compute: Callable[[Frame], MonitorOutput]) -> None:
        self.config = config
        self.grid = grid
        self.betas = tuple(betas)
        self._belief_settings = belief_settings
        self._compute = compute
        self._predictions: dict[int, deque[tuple[int, torch.Tensor]]] = {}
        self._prediction_errors: dict[int, str] = {}
        self._prediction_stamps: set[int] = set()
        self._gates: dict[int, GateFrame] = {}
        # plans by stamp: a frame uses the newest plan not newer than itself, whatever the
        # order in which /ego_plan and /tracks callbacks ran
        self._plans: dict[int, EgoPlan] = {}
        # True once a plan arrived with the stamp of a /tracks frame (bag replays, simulators):
        # from then on a frame also waits for its own plan
        self._plans_follow_frames = False
        self._frame_stamps: deque[int] = deque(maxlen=64)
        # stamps of the inputs that arrived since the last /tracks frame: after a restart
        # (time going backwards) only these can belong to the new run
        self._since_tracks: dict[str, set[int]] = {"gate": set(), "prediction": set(),
                                                   "plan": set()}
        self._beliefs: dict[int, BeliefTracker] = {}
        self._last_seen: dict[int, int] = {}
        self._pending: list[PendingFrame] = []
        self._last_tracks_ns: int | None = None
        self.time_resets = 0
        self.frames_skipped = 0  # total, policy "latest"
        self.frames_lost = 0  # total, as reported by note_lost
        self._skipped_since_output = 0
        self._lost_since_output = 0
        self._lost_unattributed = 0  # noted, not yet attached to the next frame
        self._held = False

    def add_plan(self, plan: EgoPlan) -> list[MonitorOutput]:
        """Store an ego plan (the last 64, by stamp); returns the frames that became ready.

        When plans carry the stamps of /tracks frames (a replay publishes each frame's plan with
        it), a frame waits for its own plan as for its prediction and gate, so the output does
        not depend on which callback ran first. This is learnt from the stream: the very first
        frame cannot wait for a plan that has not yet been seen to follow the frames.
        """
        self._plans[plan.stamp_ns] = plan
        self._since_tracks["plan"].add(plan.stamp_ns)
        if len(self._plans) > 64:
            # the longest-kept one, never the plan just stored (after time went backwards it
            # has the smallest stamp and its frame still needs it)
            del self._plans[next(s for s in self._plans if s != plan.stamp_ns)]
        if plan.stamp_ns in self._frame_stamps:
            self._plans_follow_frames = True
        for p in self._pending:
            if p.frame.stamp_ns == plan.stamp_ns:
                p.has_plan = True
                self._plans_follow_frames = True
        return self._process_ready()

    def add_predictions(self, frame: PredictionFrame) -> list[MonitorOutput]:
        """Store predictions (validated); returns the frames that became ready."""
        for prediction in frame.predictions:
            try:
                params = prediction_tensor(
                    prediction, self.grid.steps, self.grid.dt_s, self.grid.device,
                    keep_extra=True,
                )
            except PredictionError as err:
                self._prediction_errors[prediction.object_id] = str(err)
                self._predictions.pop(prediction.object_id, None)
                continue
            self._prediction_errors.pop(prediction.object_id, None)
            history = self._predictions.setdefault(prediction.object_id, deque(maxlen=8))
            history.append((frame.stamp_ns, params))
            tracker = self._beliefs.get(prediction.object_id)
            if tracker is not None:
                tracker.add_prediction(frame.stamp_ns, params)
        self._prediction_stamps.add(frame.stamp_ns)
        self._since_tracks["prediction"].add(frame.stamp_ns)
        for p in self._pending:
            if p.frame.stamp_ns == frame.stamp_ns:
                p.has_prediction = True
        return self._process_ready()

    def add_gate(self, frame: GateFrame) -> list[MonitorOutput]:
        """Store a gate frame; returns the frames that became ready."""
        self._gates[frame.stamp_ns] = frame
        self._since_tracks["gate"].add(frame.stamp_ns)
        for stamp in [s for s in self._gates if s < frame.stamp_ns - 10 * _NS]:
            del self._gates[stamp]
        for p in self._pending:
            if p.frame.stamp_ns == frame.stamp_ns:
                p.has_gate = True
        return self._process_ready()

    def add_tracks(self, frame: Frame) -> list[MonitorOutput]:
        """Feed a /tracks frame; returns the outputs of every frame ready now (oldest first).

        Time going backwards (a replay restarting) first processes the frames still waiting,
        then forgets everything newer than the frame and every belief, so that a replay gives
        the same output as on a freshly started node.

        A frame without objects whose ego is not physical or whose ``frame_id`` is not
        ``expected_frame_id`` (e.g. a default-constructed message: stamp 0, frame "", all-zero
        ego) raises :class:`EmptyFrameError` and changes nothing: no object could carry its
        INVALID_INPUT, and an answer without risks would read as "no risk".
        """
        check_answerable(frame, self.config.expected_frame_id)
        outputs: list[MonitorOutput] = []
        if self._last_tracks_ns is not None and frame.stamp_ns < self._last_tracks_ns:
            outputs.extend(self.flush())
            self._restart_at(frame.stamp_ns)
        for arrived in self._since_tracks.values():
            arrived.clear()
        self._last_tracks_ns = frame.stamp_ns
        self._frame_stamps.append(frame.stamp_ns)
        if frame.stamp_ns in self._plans:
            self._plans_follow_frames = True
        for track in frame.objects:
            if not track.is_finite():
                continue
            self._last_seen[track.id] = frame.stamp_ns
            tracker = self._beliefs.get(track.id)
            if tracker is None and self.betas:
                tracker = BeliefTracker(self.grid, self.betas, self._belief_settings)
                # Predictions may arrive before the vehicle's first /tracks frame: seed the new
                # tracker with them so the belief does not depend on message interleaving.
                for stamp_ns, params in self._predictions.get(track.id, ()):
                    tracker.add_prediction(stamp_ns, params)
                self._beliefs[track.id] = tracker
            if tracker is not None:
                tracker.observe(frame.stamp_ns, track.vx, track.vy)
        forget_ns = round(self.config.forget_after_s * _NS)
        for oid in [o for o, t in self._last_seen.items() if t < frame.stamp_ns - forget_ns]:
            self._last_seen.pop(oid)
            self._beliefs.pop(oid, None)
            self._predictions.pop(oid, None)
        self._pending.append(PendingFrame(
            frame,
            has_prediction=frame.stamp_ns in self._prediction_stamps,
            has_gate=frame.stamp_ns in self._gates,
            has_plan=frame.stamp_ns in self._plans,
            lost_before=self._lost_unattributed,
        ))
        self._lost_unattributed = 0
        return outputs + self._schedule()  # older frames: wait no more

    def _restart_at(self, stamp_ns: int) -> None:
        """Forget the previous run (time went backwards to ``stamp_ns``).

        Kept: only inputs that arrived since the last /tracks frame and are not newer than
        ``stamp_ns`` (the new run's first inputs may precede its first /tracks frame). Beliefs
        and last-seen times are cleared.
        """
        self.time_resets += 1
        self._beliefs.clear()
        self._last_seen.clear()
        new = {k: {t for t in v if t <= stamp_ns} for k, v in self._since_tracks.items()}
        for oid in list(self._predictions):
            kept = deque((h for h in self._predictions[oid] if h[0] in new["prediction"]),
                         maxlen=8)
            if kept:
                self._predictions[oid] = kept
            else:
                del self._predictions[oid]
        self._prediction_stamps = set(new["prediction"])
        self._gates = {t: g for t, g in self._gates.items() if t in new["gate"]}
        self._plans = {t: p for t, p in self._plans.items() if t in new["plan"]}

    def flush(self) -> list[MonitorOutput]:
        """Process the waiting frames with what has arrived (``latest``: the newest only)."""
        return self._schedule(flushing=True)

    def hold(self) -> None:
        """Defer decisions: frames fed from now on only queue, until ``release``.

        A node that takes a batch of inputs at once (sfrs_node's worker) feeds everything between
        ``hold`` and ``release`` so that policy ``latest`` sees every frame that is due at once.
        """
        self._held = True

    def release(self) -> list[MonitorOutput]:
        """End ``hold`` and process what is due now, as the policy says."""
        self._held = False
        return self._schedule()

    def note_lost(self, count: int) -> None:
        """Count ``count`` /tracks frames lost before the next ``add_tracks`` frame; they are
        reported with the output of that frame (or of the first newer one if it is skipped)."""
        if count > 0:
            self.frames_lost += count
            self._lost_unattributed += count

    @property
    def has_pending(self) -> bool:
        """True while a frame waits for its /predictions or /brs_gate."""
        return bool(self._pending)

    @property
    def pending_frames(self) -> int:
        """Number of frames waiting (more than one only while held or behind)."""
        return len(self._pending)

    @property
    def oldest_pending_stamp(self) -> int | None:
        """Stamp [ns] of the oldest frame waiting for its inputs (None: none waits)."""
        return self._pending[0].frame.stamp_ns if self._pending else None

    def belief_of(self, object_id: int) -> tuple[float, ...]:
        """Current belief of a vehicle (empty when none is kept)."""
        tracker = self._beliefs.get(object_id)
        return tuple(tracker.belief.tolist()) if tracker else ()

    # ------------------------------------------------------------------ policy
    def _ready(self, pending: PendingFrame) -> bool:
        needs_prediction = self.config.method != "hsrs"
        needs_plan = self._plans_follow_frames
        predicted = (pending.has_prediction or not needs_prediction
                     or (self.config.prediction_wait == "recent"
                         and self._recent_predictions(pending.frame)))
        return pending.has_gate and predicted and (pending.has_plan or not needs_plan)

    def _recent_predictions(self, frame: Frame) -> bool:
        """True when every vehicle of ``frame`` has a valid prediction stamped at or after the
        previous /tracks frame (and not after this one): ``prediction_wait: recent``."""
        earlier = [t for t in self._frame_stamps if t < frame.stamp_ns]
        if not earlier or not frame.objects:
            return False
        previous = max(earlier)
        for track in frame.objects:
            history = self._predictions.get(track.id)
            if not history or not any(previous <= t <= frame.stamp_ns for t, _ in history):
                return False
        return True

    def _process_ready(self) -> list[MonitorOutput]:
        return self._schedule()

    def _complete(self, pending: PendingFrame) -> bool:
        return not self.config.wait_for_inputs or self._ready(pending)

    def _schedule(self, flushing: bool = False) -> list[MonitorOutput]:
        """Compute the due frames as the policy says; a frame is due when it is complete, when
        a newer frame arrived (superseded) or on ``flush``.

        ``all``: every due frame, oldest first. ``latest``: one frame, the newest complete one,
        else (flush or superseded frames) the newest due one; every older pending frame is
        skipped. Frames newer than the computed one keep waiting.
        """
        pending = self._pending
        if not pending or (self._held and not flushing):
            return []
        if self.config.frame_policy == "all":
            due = [flushing or i < len(pending) - 1 or self._complete(p)
                   for i, p in enumerate(pending)]
            self._pending = [p for p, d in zip(pending, due, strict=True) if not d]
            return [self._emit(p) for p, d in zip(pending, due, strict=True) if d]
        complete = [i for i, p in enumerate(pending) if self._complete(p)]
        if flushing:
            chosen = len(pending) - 1
        elif complete:
            chosen = complete[-1]
        elif len(pending) > 1:
            chosen = len(pending) - 2
        else:
            return []
        self.frames_skipped += chosen
        self._skipped_since_output += chosen
        self._lost_since_output += sum(p.lost_before for p in pending[:chosen])
        self._pending = pending[chosen + 1:]
        return [self._emit(pending[chosen])]

    def _emit(self, pending: PendingFrame) -> MonitorOutput:
        """``compute`` the frame, with the skip / loss counts since the previous output."""
        output = dataclasses.replace(self._compute(pending.frame),
                                     frames_skipped=self._skipped_since_output,
                                     frames_lost=self._lost_since_output + pending.lost_before)
        self._skipped_since_output = 0
        self._lost_since_output = 0
        return output

    # ------------------------------------------------------------------ read view
    def gate_frame(self, stamp_ns: int) -> GateFrame | None:
        """The /brs_gate answer of the frame ``stamp_ns`` (None: none came)."""
        return self._gates.get(stamp_ns)

    def plan_at(self, stamp_ns: int) -> EgoPlan | None:
        """The newest /ego_plan not newer than ``stamp_ns`` (None: none)."""
        known = [t for t in self._plans if t <= stamp_ns]
        return self._plans[max(known)] if known else None

    def prediction_history(self, object_id: int) -> Sequence[tuple[int, torch.Tensor]]:
        """The vehicle's last predictions, (stamp [ns], params [6, modes, n]), oldest first."""
        return self._predictions.get(object_id, ())

    def prediction_error(self, object_id: int) -> str | None:
        """Why the vehicle's last prediction was refused (None: it was not)."""
        return self._prediction_errors.get(object_id)

    def belief_tracker(self, object_id: int) -> BeliefTracker | None:
        """The vehicle's belief over the betas (None: none kept, e.g. hsrs)."""
        return self._beliefs.get(object_id)


#: what an RMW without sequence numbers reports (RMW_MESSAGE_INFO_SEQUENCE_NUMBER_UNSUPPORTED,
#: UINT64_MAX in rmw/types.h); rclpy passes it on as an int, never None
SEQUENCE_NUMBER_UNSUPPORTED = 2**64 - 1


class SequenceGaps:
    """Frames lost before the node, from the publisher's sequence numbers (1, 2, ... per writer).

    ``observe(seq, publishers)`` per received /tracks message returns how many frames are
    missing before it: ``seq - last - 1`` when one publisher is matched. A number not above the
    last one is a new publisher (restarted replay) and only resets the baseline. With several
    publishers the numbers of different writers interleave (Jazzy's MessageInfo has no
    publisher id), so nothing is counted and ``paused`` says why; the RMW's "unsupported"
    number (:data:`SEQUENCE_NUMBER_UNSUPPORTED`) or None sets ``unsupported``.
    """

    def __init__(self) -> None:
        self.lost = 0
        self.restarts = 0
        self.unsupported = False
        self.paused = False
        self._last: int | None = None

    @property
    def detection(self) -> str:
        """Whether losses are counted now, for /diagnostics: ``on``, ``paused: ...`` or
        ``unsupported ...``."""
        if self.unsupported:
            return "unsupported by the RMW (no sequence numbers)"
        return "paused: several /tracks publishers" if self.paused else "on"

    def observe(self, seq: int | None, publishers: int = 1) -> int:
        """Frames missing before this message (0 when none or not countable)."""
        if seq is None or seq == SEQUENCE_NUMBER_UNSUPPORTED:
            self.unsupported = True
            self._last = None
            return 0
        self.unsupported = False
        self.paused = publishers > 1
        last, self._last = self._last, seq
        if self.paused or last is None:
            return 0
        if seq <= last:
            self.restarts += 1
            return 0
        missing = seq - last - 1
        self.lost += missing
        return missing
