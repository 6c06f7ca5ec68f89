"""Node-level settings of the risk monitor (config/sfrs.yaml, section ``sfrs_node``)."""

from __future__ import annotations

from dataclasses import dataclass

from reach_risk_ros.core.config_fields import config_from
from reach_risk_ros.core.sfrs.config import METHODS, SfrsConfig
from reach_risk_ros.core.sfrs.errors import SfrsConfigError

#: ``MonitorConfig.frame_policy`` values: compute the newest due frame / every frame
FRAME_POLICIES = ("latest", "all")
#: ``MonitorConfig.prediction_wait`` values
PREDICTION_WAITS = ("own", "recent")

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


def monitor_config_from(settings: SfrsConfig, **overrides: object) -> MonitorConfig:
    """MonitorConfig from the ``sfrs_node`` section of the settings, with overrides."""
    values = {**settings.node, **overrides}
    if values.get("prediction_wait") == "auto":  # the node's choice by clock; offline: own
        values["prediction_wait"] = "own"
    return config_from(MonitorConfig, values)
