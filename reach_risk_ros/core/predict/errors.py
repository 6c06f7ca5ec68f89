"""Errors of the predictor: dataset building, checkpoints and online prediction."""

from reach_risk_ros.core.errors import ReachRiskError


class PredictError(ReachRiskError):
    """Base class of every predictor error."""


class DatasetError(PredictError):
    """Recordings cannot be turned into samples (too few recordings, no samples, bad lanes)."""


class CheckpointError(PredictError):
    """A model checkpoint is missing, unreadable or incompatible; the message names the file."""
