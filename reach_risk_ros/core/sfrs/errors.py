"""Errors of the SFRS subpackage."""

from reach_risk_ros.core.errors import ConfigError, ReachRiskError


class SfrsError(ReachRiskError):
    """Base class of the SFRS errors."""


class SfrsConfigError(SfrsError, ConfigError):
    """The SFRS grid, constraints, beta sets or heuristics are inconsistent."""


class PredictionError(SfrsError):
    """An acceleration prediction is malformed (non-finite, negative sigma, |rho| > 1, ...)."""


class OutOfGridError(SfrsError):
    """A vehicle's initial state lies outside the SFRS grid."""


class EmptyFrameError(SfrsError):
    """A /tracks frame with no objects whose ego or frame is invalid (a broken tracker's empty
    message): it has no object to carry INVALID_INPUT, and answering it with no risks would
    read as "nothing around, no risk"."""
