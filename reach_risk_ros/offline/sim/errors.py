"""Errors of the simulators."""

from reach_risk_ros.core.errors import ReachRiskError


class SimulationError(ReachRiskError):
    """A simulation was configured with impossible values or left its valid state."""
