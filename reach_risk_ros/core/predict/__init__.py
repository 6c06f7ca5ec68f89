"""Two-stage acceleration predictor T-LSTMa, its baselines, dataset builder and metrics.

Paper section 3.1 ("Acceleration prediction of a surrounding vehicle") and docs/design.md.
ROS-free; torch on CPU by default. See ``docs/predict/README.md`` for every choice the paper
leaves open (grid size, labels, horizons, metric definitions).
"""
