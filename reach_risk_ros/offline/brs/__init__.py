"""BRS offline: the HJI level-set solver, its configuration, exact cases, accuracy and
closed-loop studies and plots (paper section 3.1, step 1). The table and its lookup, which
the gate node runs, are :mod:`reach_risk_ros.core.brs`."""
