"""ROS-free risk monitor: what ``sfrs_node`` does per object, fed with core types.

Two parts (issue 17, item 2): :class:`~reach_risk_ros.core.sfrs.synchronizer.FrameSynchronizer`
(inputs by stamp, pending frames, beliefs, the frame policy, skipped and lost counts) and
:class:`~reach_risk_ros.core.sfrs.object_risk.ObjectRiskEstimator` (the per-object decision
and SFRS); :class:`RiskMonitor` joins them behind one interface, which the node and the tools
use.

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

import torch

from reach_risk_ros.core.sfrs.config import SfrsConfig
from reach_risk_ros.core.sfrs.estimator import SfrsEstimator
from reach_risk_ros.core.sfrs.monitor_config import (
    FRAME_POLICIES,
    PREDICTION_WAITS,
    MonitorConfig,
    monitor_config_from,
)
from reach_risk_ros.core.sfrs.object_risk import (
    OUT_OF_REACH_NOTE,
    FrameContext,
    MonitorOutput,
    ObjectRiskEstimator,
    RiskCell,
    aligned_prediction,
    planned_ego_positions,
)
from reach_risk_ros.core.sfrs.synchronizer import FrameSynchronizer, SequenceGaps
from reach_risk_ros.core.types import EgoPlan, Frame, GateFrame, PredictionFrame

__all__ = [
    "FRAME_POLICIES",
    "OUT_OF_REACH_NOTE",
    "PREDICTION_WAITS",
    "FrameContext",
    "MonitorConfig",
    "MonitorOutput",
    "RiskCell",
    "RiskMonitor",
    "SequenceGaps",
    "aligned_prediction",
    "monitor_config_from",
    "planned_ego_positions",
]


class RiskMonitor:
    """Keeps predictions, gates, the plan and per-vehicle beliefs; turns frames into risks.

    ``keep_estimates``: every output also carries each object's full SFRS estimate
    (``MonitorOutput.estimates``; the reproduction's accuracy figures need it).
    """

    def __init__(
        self,
        settings: SfrsConfig,
        config: MonitorConfig | None = None,
        device: str | torch.device = "cpu",
        keep_estimates: bool = False,
    ) -> None:
        self.config = config or MonitorConfig()
        self.config.validate()
        self.settings = settings
        self.estimator = SfrsEstimator(settings, device)
        self.grid = self.estimator.grid
        self.betas = settings.betas_for(self.config.method)
        self.frames_processed = 0
        self.inputs = FrameSynchronizer(self.config, self.grid, self.betas, settings.belief,
                                        self._compute)
        self.objects = ObjectRiskEstimator(self.config, self.estimator, self.betas,
                                           self.inputs, keep_estimates)

    def _compute(self, frame: Frame) -> MonitorOutput:
        self.frames_processed += 1
        return self.objects.frame_output(frame)

    # ------------------------------------------------------------------ inputs
    def add_plan(self, plan: EgoPlan) -> list[MonitorOutput]:
        """Store an ego plan; the frames that became ready (FrameSynchronizer.add_plan)."""
        return self.inputs.add_plan(plan)

    def add_predictions(self, frame: PredictionFrame) -> list[MonitorOutput]:
        """Store predictions (validated); the frames that became ready."""
        return self.inputs.add_predictions(frame)

    def add_gate(self, frame: GateFrame) -> list[MonitorOutput]:
        """Store a gate frame; the frames that became ready."""
        return self.inputs.add_gate(frame)

    def add_tracks(self, frame: Frame) -> list[MonitorOutput]:
        """Feed a /tracks frame; the outputs of every frame ready now, oldest first
        (FrameSynchronizer.add_tracks: restarts, EmptyFrameError)."""
        return self.inputs.add_tracks(frame)

    def flush(self) -> list[MonitorOutput]:
        """Process the waiting frames with what has arrived (``latest``: the newest only)."""
        return self.inputs.flush()

    def hold(self) -> None:
        """Defer decisions until ``release`` (a node feeding a batch of inputs at once)."""
        self.inputs.hold()

    def release(self) -> list[MonitorOutput]:
        """End ``hold`` and process what is due now, as the policy says."""
        return self.inputs.release()

    def note_lost(self, count: int) -> None:
        """Count ``count`` /tracks frames lost before the next ``add_tracks`` frame."""
        self.inputs.note_lost(count)

    # ------------------------------------------------------------------ state
    @property
    def emit_cells(self) -> bool:
        """False: outputs carry no marker cells (nobody subscribes to /risk_markers)."""
        return self.objects.emit_cells

    @emit_cells.setter
    def emit_cells(self, value: bool) -> None:
        self.objects.emit_cells = value

    @property
    def has_pending(self) -> bool:
        """True while a frame waits for its /predictions or /brs_gate."""
        return self.inputs.has_pending

    @property
    def pending_frames(self) -> int:
        """Number of frames waiting (more than one only while held or behind)."""
        return self.inputs.pending_frames

    @property
    def oldest_pending_stamp(self) -> int | None:
        """Stamp [ns] of the oldest frame waiting for its inputs (None: none waits)."""
        return self.inputs.oldest_pending_stamp

    @property
    def frames_skipped(self) -> int:
        """Frames skipped by policy ``latest`` (total)."""
        return self.inputs.frames_skipped

    @property
    def frames_lost(self) -> int:
        """Frames reported lost before the monitor (total)."""
        return self.inputs.frames_lost

    @property
    def time_resets(self) -> int:
        """Times the stamps went backwards (a replay restarted)."""
        return self.inputs.time_resets

    def belief_of(self, object_id: int) -> tuple[float, ...]:
        """Current belief of a vehicle (empty when none is kept)."""
        return self.inputs.belief_of(object_id)

    def ego_positions(self, frame: Frame) -> tuple[list[tuple[float, float]], str]:
        """Ego (x, y) [m, road frame] at steps 1..steps and a note on where they came from."""
        return self.objects.ego_positions(frame)
