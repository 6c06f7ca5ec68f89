"""Errors of the BRS subpackage."""

from __future__ import annotations

from reach_risk_ros.core.errors import ConfigError, ReachRiskError


class BrsError(ReachRiskError):
    """Base of every error raised on purpose by the BRS code (``core.brs``, ``offline.brs``)."""


class BrsConfigError(BrsError, ConfigError):
    """A BRS setting (grid, bounds, horizon, solver) is missing or invalid."""


class ValueTableError(BrsError):
    """A value-table file is missing, corrupt, truncated or does not match what is expected."""


class SolveCheckpointError(BrsError):
    """A solver checkpoint cannot be used to resume this solve (not a predictor checkpoint:
    that is :class:`reach_risk_ros.core.predict.errors.CheckpointError`)."""
