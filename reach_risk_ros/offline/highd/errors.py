"""Errors of the highD reader, writer and road-frame conversion."""

from reach_risk_ros.core.errors import ReachRiskError


class HighDError(ReachRiskError):
    """Base class of every highD-format error."""


class HighDFormatError(HighDError):
    """A highD CSV file is malformed; the message names the file, the line and the problem."""


class HighDConsistencyError(HighDError):
    """A recording's parts contradict each other (e.g. a track id missing from tracksMeta)."""
