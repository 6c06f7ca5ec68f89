"""Backward reachable set online (paper section 3.1, step 1 of the framework): the cached
value table, its grid and lookup, the relative state. ROS-free, numpy. The solver is
:mod:`reach_risk_ros.offline.brs`."""
