"""Backward reachable set (paper section 3.1, step 1 of the framework): HJI level-set solver,
the cached value table and its lookup. ROS-free; torch for the solve, numpy for the lookup."""
