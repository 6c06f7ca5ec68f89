# System configuration of `reach-risk run`, `reach-risk demo` and launch/reach_risk.launch.py.
#
# Each node first loads its own file with every parameter and its documentation
# (brs_gate_node: config/brs.yaml, predictor_node: config/predictor.yaml,
# sfrs_node: config/sfrs.yaml), then this file, so what is set here overrides those defaults.
# Put a deployment's choices here (or pass your own file with `reach-risk run --params-file`).
sfrs_node:
  ros__parameters:
    method: psrs-5beta        # hsrs | psrs | psrs-3beta | psrs-5beta
    alert_threshold: 0.05     # alert = P_col >= threshold (paper: 0.05)
