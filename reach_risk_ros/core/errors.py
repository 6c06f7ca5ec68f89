"""Root of the core's error hierarchy; each subpackage derives its own errors from it."""


class ReachRiskError(Exception):
    """Base class of every error raised on purpose by reach_risk_ros."""


class ConfigError(ReachRiskError):
    """A configuration value is missing, of the wrong type or outside its valid range."""
