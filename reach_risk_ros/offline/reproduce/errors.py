"""Errors of the reproduction."""

from reach_risk_ros.core.errors import ReachRiskError


class ReproduceError(ReachRiskError):
    """An experiment cannot run (missing input, inconsistent settings)."""
