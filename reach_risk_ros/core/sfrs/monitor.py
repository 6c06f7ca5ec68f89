"""ROS-free risk monitor: what ``sfrs_node`` does per object, fed with core types.

Per /tracks frame and per surrounding vehicle, in input order (docs/design.md, "The pipeline"):

* track or ego not finite / not physical -> INVALID_INPUT, probability 0, no SFRS;
* the BRS gate of the same frame says verified safe (IN_DOMAIN, V > 0) -> SAFE_BY_BRS,
  probability 0, no SFRS;
* velocity outside the SFRS velocity axes -> OUT_OF_GRID, probability 0, no SFRS;
* a prediction for the vehicle no older than ``prediction_max_age_s`` (and not from the
  future) and method psrs* -> the PSRS with that vehicle's belief, ESTIMATED;
* otherwise the HSRS: ESTIMATED when the method is hsrs, DEGRADED (fallback) when not.

The probabilities reported with INVALID_INPUT and OUT_OF_GRID are not estimates: the status
says so and ``detail`` gives the reason. Ego positions at steps k = 1..steps come from the
/ego_plan (linear interpolation in time) when a plan no older than ``plan_max_age_s`` covers the
horizon; otherwise from a constant-velocity extrapolation of the ego track, said in ``detail``.

Frames wait for their own /predictions and /brs_gate (same stamp) when ``wait_for_inputs``:
a frame is processed as soon as both arrived, or when a newer /tracks frame arrives, or on
``flush``; so a replay gives the same output whatever the message interleaving.

Frame policy (``frame_policy``) when more than one frame is due at once (the node fell behind:
several /tracks frames queued while it computed): ``"all"`` computes every frame, oldest first;
``"latest"`` computes only the newest due frame (complete frames first) and skips the older
pending ones without computing them. Skipped frames still update the beliefs (cheap) and are
counted: ``MonitorOutput.frames_skipped`` = frames skipped since the previous output,
``frames_lost`` = frames the node reported lost before it (``note_lost``, e.g. DDS sequence
gaps counted by ``SequenceGaps``). With one frame pending at a time (lockstep replays) both
policies give identical outputs.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import Counter, deque
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import torch

from reach_risk_ros.core.sfrs.belief import BeliefTracker
from reach_risk_ros.core.sfrs.collision import half_extents
from reach_risk_ros.core.sfrs.config import METHODS, SfrsSettings
from reach_risk_ros.core.sfrs.errors import (
    EmptyFrameError,
    OutOfGridError,
    PredictionError,
    SfrsConfigError,
)
from reach_risk_ros.core.sfrs.estimator import SfrsEstimate, SfrsEstimator
from reach_risk_ros.core.sfrs.inputs import InputTables, prediction_tensor
from reach_risk_ros.core.types import (
    EgoPlan,
    Frame,
    GateFrame,
    GateResult,
    GateStatus,
    PredictionFrame,
    RiskFrame,
    RiskResult,
    RiskStatus,
    Track,
)

_NS = 1_000_000_000

#: ``MonitorConfig.frame_policy`` values: compute the newest due frame / every frame
FRAME_POLICIES = ("latest", "all")
#: ``MonitorConfig.prediction_wait`` values
PREDICTION_WAITS = ("own", "recent")
#: ``detail`` of a vehicle whose SFRS was not built because the ego is out of its reach
OUT_OF_REACH_NOTE = ("SFRS not built: H(k) misses every cell the vehicle can reach in the "
                     "horizon, P_col = 0 exactly")


@dataclass(frozen=True)
class MonitorConfig:
    """Node-level settings of the monitor (config/sfrs.yaml ``sfrs_node``)."""

    method: str = "psrs-5beta"
    alert_threshold: float = 0.05
    prediction_max_age_s: float = 0.6
    plan_max_age_s: float = 1.0
    marker_min_probability: float = 0.01
    wait_for_inputs: bool = True
    forget_after_s: float = 5.0
    frame_policy: str = "all"
    #: build the SFRS also when the ego is out of the vehicle's reach (P_col is 0 either way;
    #: for markers of every vehicle and the reproduction's position-accuracy figures)
    build_out_of_reach: bool = False
    #: worker threads for the vehicles of a frame (the compiled kernels release the GIL); the
    #: outputs do not depend on it
    threads: int = 1
    #: ``own``: a frame waits for its own /predictions (replays: deterministic); ``recent``: it
    #: does not wait when every vehicle has a prediction from the previous /tracks frame or
    #: newer, which is then used aligned by its age (live operation: the SFRS does not run in
    #: series behind the predictor)
    prediction_wait: str = "own"
    #: the frame every input must be in (/tracks and /ego_plan ``frame_id``); "" accepts any.
    #: /tracks in another frame: every object INVALID_INPUT; an /ego_plan in another frame is
    #: not used (constant-velocity ego), said in ``detail``: never silent mixing of frames
    expected_frame_id: str = "road"

    def validate(self) -> None:
        """Raise SfrsConfigError on invalid values."""
        if self.method not in METHODS:
            raise SfrsConfigError(f"method {self.method!r} is not one of {METHODS}")
        if not 0.0 < self.alert_threshold <= 1.0:
            raise SfrsConfigError("alert_threshold must lie in (0, 1]")
        if self.prediction_max_age_s < 0 or self.plan_max_age_s < 0:
            raise SfrsConfigError("prediction_max_age_s and plan_max_age_s must be >= 0")
        if self.threads < 1:
            raise SfrsConfigError("threads must be >= 1")
        if self.frame_policy not in FRAME_POLICIES:
            raise SfrsConfigError(
                f"frame_policy {self.frame_policy!r} is not one of {FRAME_POLICIES}")
        if self.prediction_wait not in PREDICTION_WAITS:
            raise SfrsConfigError(
                f"prediction_wait {self.prediction_wait!r} is not one of {PREDICTION_WAITS}")


@dataclass(frozen=True)
class RiskCell:
    """One SFRS position cell above the marker threshold: step k, road-frame centre, mass."""

    object_id: int
    step: int
    x_m: float
    y_m: float
    probability: float


@dataclass(frozen=True)
class MonitorOutput:
    """Result of one frame: the risks, the marker cells and per-frame statistics.

    ``frames_skipped``: frames received since the previous output and not computed (policy
    ``latest``); ``frames_lost``: frames reported lost before the monitor since then.
    """

    risks: RiskFrame
    cells: tuple[RiskCell, ...]
    compute_ms: float
    status_counts: dict[str, int] = field(default_factory=dict)
    frames_skipped: int = 0
    frames_lost: int = 0


@dataclass(frozen=True)
class _FrameContext:
    frame: Frame
    ego_ok: bool
    ego_road: Sequence[tuple[float, float]]
    ego_note: str
    gates: dict[int, GateResult]


@dataclass
class _Pending:
    frame: Frame
    has_prediction: bool = False
    has_gate: bool = False
    has_plan: bool = False
    lost_before: int = 0  # frames lost between the previous /tracks frame and this one


class RiskMonitor:
    """Keeps predictions, gates, the plan and per-vehicle beliefs; turns frames into risks."""

    def __init__(
        self,
        settings: SfrsSettings,
        config: MonitorConfig | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        self.config = config or MonitorConfig()
        self.config.validate()
        self.settings = settings
        self.estimator = SfrsEstimator(settings, device)
        self.grid = self.estimator.grid
        self.betas = settings.betas_for(self.config.method)
        # per object the last few (stamp, params), so a late frame still finds its own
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
        self._pending: list[_Pending] = []
        self._last_tracks_ns: int | None = None
        self.frames_processed = 0
        self.time_resets = 0
        self.frames_skipped = 0  # total, policy "latest"
        self.frames_lost = 0  # total, as reported by note_lost
        self._skipped_since_output = 0
        self._lost_since_output = 0
        self._lost_unattributed = 0  # noted, not yet attached to the next frame
        self._held = False
        #: False: outputs carry no marker cells (the node turns it off while nobody subscribes
        #: to /risk_markers; collecting them costs about 0.3 ms per SFRS)
        self.emit_cells = True
        self._pool: ThreadPoolExecutor | None = None
        if self.config.threads > 1:
            self._pool = ThreadPoolExecutor(max_workers=self.config.threads,
                                            thread_name_prefix="sfrs",
                                            initializer=self.estimator.prepare_thread)
            for _ in range(self.config.threads):  # start the workers (and their buffers) now
                self._pool.submit(int).result()

    # ------------------------------------------------------------------ inputs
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
        if not frame.objects:
            expected = self.config.expected_frame_id
            problems = [
                *([] if frame.ego.is_physical() else ["its ego is not a physical track"]),
                *([f"frame_id {frame.frame_id!r} is not {expected!r}"]
                  if expected and frame.frame_id != expected else []),
            ]
            if problems:
                raise EmptyFrameError(
                    f"/tracks frame {frame.stamp_ns} has no objects and "
                    + " and ".join(problems) + ": not answered (it would read as no risk)")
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
                tracker = BeliefTracker(self.grid, self.betas, self.settings.belief)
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
        self._pending.append(_Pending(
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

        A node that drains its subscription queues feeds everything that was waiting between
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

    def belief_of(self, object_id: int) -> tuple[float, ...]:
        """Current belief of a vehicle (empty when none is kept)."""
        tracker = self._beliefs.get(object_id)
        return tuple(float(b) for b in tracker.belief) if tracker else ()

    # ------------------------------------------------------------------ processing
    def _ready(self, pending: _Pending) -> bool:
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

    def _complete(self, pending: _Pending) -> bool:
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

    def _emit(self, pending: _Pending) -> MonitorOutput:
        """``_process`` and the skip / loss counts since the previous output."""
        output = dataclasses.replace(self._process(pending.frame),
                                     frames_skipped=self._skipped_since_output,
                                     frames_lost=self._lost_since_output + pending.lost_before)
        self._skipped_since_output = 0
        self._lost_since_output = 0
        return output

    def ego_positions(self, frame: Frame) -> tuple[list[tuple[float, float]], str]:
        """Ego (x, y) [m, road frame] at steps 1..steps and a note on where they came from."""
        known = [t for t in self._plans if t <= frame.stamp_ns]
        plan = self._plans[max(known)] if known else None
        return planned_ego_positions(frame, plan, self.grid.dt_s, self.grid.steps,
                                     self.config.plan_max_age_s, self.config.expected_frame_id)

    def _process(self, frame: Frame) -> MonitorOutput:
        start = time.perf_counter()
        self.frames_processed += 1
        gate_frame = self._gates.get(frame.stamp_ns)
        gates = {g.object_id: g for g in gate_frame.results} if gate_frame else {}
        ego_ok = frame.ego.is_physical()
        ego_road, ego_note = self.ego_positions(frame) if ego_ok else ([], "")
        context = _FrameContext(frame, ego_ok, ego_road, ego_note, gates)
        risks: list[RiskResult] = []
        cells: list[RiskCell] = []
        if self._pool is not None and len(frame.objects) > 1:
            # each object's risk depends only on the frame and the state before it: the same
            # results in any order; map keeps the input order
            results = list(self._pool.map(lambda t: self._object_risk(context, t),
                                          frame.objects))
        else:
            results = [self._object_risk(context, track) for track in frame.objects]
        for track, (risk, estimate) in zip(frame.objects, results, strict=True):
            risks.append(risk)
            if estimate is not None and self.emit_cells:
                cells.extend(self._cells(track, estimate))
        counts = Counter(r.status.name for r in risks)
        return MonitorOutput(
            RiskFrame(frame.stamp_ns, frame.frame_id, tuple(risks)),
            tuple(cells),
            (time.perf_counter() - start) * 1e3,
            dict(counts),
        )

    def _object_risk(
        self, context: _FrameContext, track: Track
    ) -> tuple[RiskResult, SfrsEstimate | None]:
        frame, ego_ok, ego_road, ego_note = (
            context.frame, context.ego_ok, context.ego_road, context.ego_note
        )
        method = self.config.method
        expected = self.config.expected_frame_id
        if expected and frame.frame_id != expected:
            return self._fixed(track.id, RiskStatus.INVALID_INPUT, method,
                               f"/tracks frame_id {frame.frame_id!r}, expected {expected!r} "
                               "(expected_frame_id): not mixed with the road frame"), None
        if not ego_ok or not track.is_physical():
            what = "ego" if not ego_ok else f"object {track.id}"
            return self._fixed(track.id, RiskStatus.INVALID_INPUT, method,
                               f"{what} track is not finite or not physical"), None
        gate = context.gates.get(track.id)
        brs_value = math.nan
        if gate is not None:
            brs_value = gate.value
            if gate.verified_safe and gate.status == GateStatus.IN_DOMAIN:
                return self._fixed(track.id, RiskStatus.SAFE_BY_BRS, method,
                                   "verified safe by the BRS value function", brs_value), None
        belief: tuple[float, ...] = ()
        history = self._predictions.get(track.id, ())
        usable = [h for h in history if h[0] <= frame.stamp_ns]
        stored = max(usable, key=lambda h: h[0]) if usable else None
        max_age_ns = round(self.config.prediction_max_age_s * _NS)
        fresh = stored is not None and frame.stamp_ns - stored[0] <= max_age_ns
        if method != "hsrs" and fresh and stored is not None:
            tracker = self._beliefs.get(track.id)
            belief_t = (
                tracker.belief if tracker is not None
                else torch.full((len(self.betas),), 1.0 / len(self.betas), dtype=torch.float64,
                                device=self.grid.device)
            )
            prediction, shift = aligned_prediction(stored[1], frame.stamp_ns - stored[0],
                                                   self.grid.dt_s, self.grid.steps)

            def tables() -> InputTables:
                return self.estimator.psrs_tables(prediction, self.betas, belief_t)

            status, used, belief = RiskStatus.ESTIMATED, method, tuple(float(b) for b in belief_t)
            detail = ego_note
            if stored[0] != frame.stamp_ns:
                detail = (f"prediction of {(frame.stamp_ns - stored[0]) / _NS:.3f} s ago "
                          f"(stamp {stored[0]} ns), aligned by {shift} step(s); {detail}")
        else:
            def tables() -> InputTables:
                return self.estimator.hsrs_tables(
                    track.ax if math.isfinite(track.ax) else 0.0,
                    track.ay if math.isfinite(track.ay) else 0.0)

            used = "hsrs"
            if method == "hsrs":
                status, detail = RiskStatus.ESTIMATED, ego_note
            else:
                if track.id in self._prediction_errors:
                    why = f"invalid prediction ({self._prediction_errors[track.id]})"
                elif stored is None:
                    why = "no prediction" + (" at or before this frame" if history else "")
                else:
                    age_s = (frame.stamp_ns - stored[0]) / _NS
                    why = (f"prediction too old ({age_s:.2f} s > "
                           f"{self.config.prediction_max_age_s:.2f} s)")
                status, detail = RiskStatus.DEGRADED, f"HSRS fallback: {why}; {ego_note}"
        ego_rel = [(x - track.x, y - track.y) for x, y in ego_road]
        half = half_extents(frame.ego.length, frame.ego.width, track.length, track.width)
        if not all(math.isfinite(c) for xy in ego_rel for c in xy):
            # finite inputs whose difference or extrapolation overflows (|x| ~ 1e308)
            return self._fixed(track.id, RiskStatus.INVALID_INPUT, method,
                               f"ego position relative to object {track.id} is not finite "
                               "(coordinates too large)", brs_value), None
        try:
            if not self.config.build_out_of_reach and self.estimator.out_of_reach(
                    track.vx, track.vy, ego_rel, half):
                # exact: no reachable cell overlaps H(k), so P_col = 0 for any prediction
                estimate = None
                p, steps, outside = 0.0, (0.0,) * self.grid.steps, 0.0
                detail = f"{detail}; {OUT_OF_REACH_NOTE}"
            else:
                estimate = self.estimator.estimate(track.vx, track.vy, tables(), ego_rel, half)
                p, steps, outside = (estimate.collision_probability,
                                     estimate.step_probabilities, estimate.left_grid)
        except OutOfGridError as err:
            return self._fixed(track.id, RiskStatus.OUT_OF_GRID, used, str(err), brs_value), None
        return RiskResult(
            object_id=track.id,
            collision_probability=p,
            step_probabilities=steps,
            alert=p >= self.config.alert_threshold,
            status=status,
            method=used,
            belief=belief,
            brs_value=brs_value,
            probability_outside_grid=outside,
            detail=detail,
        ), estimate

    def _fixed(
        self, object_id: int, status: RiskStatus, method: str, detail: str,
        brs_value: float = math.nan,
    ) -> RiskResult:
        return RiskResult(
            object_id=object_id,
            collision_probability=0.0,
            step_probabilities=(),
            alert=False,
            status=status,
            method=method,
            belief=(),
            brs_value=brs_value,
            detail=detail,
        )

    def _cells(self, track: Track, estimate: SfrsEstimate) -> list[RiskCell]:
        positions = estimate.positions
        hits = (positions > self.config.marker_min_probability).nonzero().tolist()
        return [
            RiskCell(
                object_id=track.id,
                step=k + 1,
                x_m=track.x + float(self.grid.x_values[ix]),
                y_m=track.y + float(self.grid.y_values[iy]),
                probability=float(positions[k, ix, iy]),
            )
            for k, ix, iy in hits
        ]


def planned_ego_positions(  # noqa: PLR0917 (the monitor's and the reference check's inputs)
    frame: Frame, plan: EgoPlan | None, dt_s: float, steps: int, plan_max_age_s: float,
    expected_frame_id: str = "",
) -> tuple[list[tuple[float, float]], str]:
    """Ego (x, y) [m, road frame] at steps 1..steps after ``frame`` and a note on the source.

    From ``plan`` (the newest /ego_plan at or before the frame; linear interpolation in time)
    when it is at most ``plan_max_age_s`` old, covers the horizon and is in
    ``expected_frame_id`` ("" accepts any), else a constant-velocity extrapolation of the ego
    track (said in the note).
    """
    if plan is not None and expected_frame_id and plan.frame_id != expected_frame_id:
        positions, _ = planned_ego_positions(frame, None, dt_s, steps, plan_max_age_s)
        return positions, (f"ego: /ego_plan in frame {plan.frame_id!r} ignored "
                           f"(expected_frame_id {expected_frame_id!r}), constant-velocity "
                           "extrapolation")
    dt_ns = round(dt_s * _NS)
    times = [frame.stamp_ns + k * dt_ns for k in range(1, steps + 1)]
    max_age_ns = round(plan_max_age_s * _NS)
    usable = plan is not None and len(plan.poses) >= 2
    if plan is not None and usable and frame.stamp_ns - plan.stamp_ns <= max_age_ns:
        stamps = [p.stamp_ns for p in plan.poses]
        if stamps[0] <= frame.stamp_ns + dt_ns and stamps[-1] >= times[-1]:
            positions = []
            for t in times:
                j = max(1, min(len(stamps) - 1, _bisect(stamps, t)))
                a, b = plan.poses[j - 1], plan.poses[j]
                span = b.stamp_ns - a.stamp_ns
                s = (t - a.stamp_ns) / span if span > 0 else 0.0
                positions.append((a.x + s * (b.x - a.x), a.y + s * (b.y - a.y)))
            if all(math.isfinite(c) for xy in positions for c in xy):
                return positions, "ego: /ego_plan"
        note = "ego: /ego_plan does not cover the horizon, constant-velocity extrapolation"
    elif plan is None:
        note = "ego: no /ego_plan, constant-velocity extrapolation"
    else:
        note = "ego: /ego_plan stale or too short, constant-velocity extrapolation"
    ego = frame.ego
    return [(ego.x + ego.vx * k * dt_s, ego.y + ego.vy * k * dt_s)
            for k in range(1, steps + 1)], note


def aligned_prediction(
    params: torch.Tensor, age_ns: int, dt_s: float, steps: int
) -> tuple[torch.Tensor, int]:
    """A prediction made ``age_ns`` before this frame, aligned to this frame's steps.

    ``params`` [6, modes, n]: its step j covers [t_p + j dt, t_p + (j + 1) dt). This frame's
    step k then starts (age + k dt) after it: the prediction is shifted by
    ``shift = round(age / dt)`` steps (0 for ages below dt / 2, so lockstep replays, where every
    prediction is this frame's own, are unchanged). Steps beyond the predicted ones hold the
    last predicted step (the predictor publishes ``published_steps``; publish more than the
    SFRS's 5 to avoid that). Returns ([6, modes, steps], shift).
    """
    shift = max(0, round(age_ns / (dt_s * _NS)))
    n = int(params.shape[2])
    index = torch.clamp(torch.arange(steps, device=params.device) + shift, max=n - 1)
    if shift == 0 and n == steps:
        return params, 0
    return params[:, :, index].contiguous(), shift


def _bisect(stamps: Sequence[int], t: int) -> int:
    lo, hi = 0, len(stamps)
    while lo < hi:
        mid = (lo + hi) // 2
        if stamps[mid] < t:
            lo = mid + 1
        else:
            hi = mid
    return lo


def monitor_config_from(settings: SfrsSettings, **overrides: object) -> MonitorConfig:
    """MonitorConfig from the ``sfrs_node`` section of the settings, with overrides."""
    node = dict(settings.node)
    node.update(overrides)
    names = MonitorConfig.__dataclass_fields__
    values = {k: v for k, v in node.items() if k in names}
    if values.get("prediction_wait") == "auto":  # the node's choice by clock; offline: own
        values["prediction_wait"] = "own"
    return MonitorConfig(**values)  # type: ignore[arg-type]


class SequenceGaps:
    """Frames lost before the node, from the publisher's sequence numbers (1, 2, ... per writer).

    ``observe(seq, publishers)`` per received /tracks message returns how many frames are
    missing before it: ``seq - last - 1`` when one publisher is matched. A number not above the
    last one is a new publisher (restarted replay) and only resets the baseline. With several
    publishers the numbers of different writers interleave (Jazzy's MessageInfo has no
    publisher id), so nothing is counted and ``paused`` says why; ``seq is None`` (the RMW
    does not report sequence numbers) sets ``unsupported``.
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
        if seq is None:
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
