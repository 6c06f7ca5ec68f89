"""reach_risk_ros: reachability-based, confidence-aware collision-risk monitoring for highways."""

__version__ = "0.1.0"
