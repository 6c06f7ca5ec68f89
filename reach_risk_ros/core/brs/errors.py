"""Errors of the BRS subpackage."""

from __future__ import annotations

from reach_risk_ros.core.errors import ConfigError, ReachRiskError


class BrsError(ReachRiskError):
    """Base class of every error raised on purpose by ``reach_risk_ros.core.brs``."""


class BrsConfigError(BrsError, ConfigError):
    """A BRS setting (grid, bounds, horizon, solver) is missing or invalid."""


class ValueTableError(BrsError):
    """A value-table file is missing, corrupt, truncated or does not match what is expected."""


class CheckpointError(BrsError):
    """A solver checkpoint cannot be used to resume this solve."""
