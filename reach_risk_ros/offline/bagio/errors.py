"""Errors of bag writing and the highD -> bag conversion."""

from reach_risk_ros.core.errors import ReachRiskError


class BagError(ReachRiskError):
    """A bag cannot be written (target exists, bad topic, bad message)."""


class ConversionError(BagError):
    """A recording cannot be converted (unknown ego, empty frame range, ...)."""
