"""Predictor offline: dataset building, training, metrics, evaluation pipeline and the
sigma calibration fit and report (paper section 3.1; docs/predict/README.md). Inference,
which the predictor node runs, is :mod:`reach_risk_ros.core.predict`."""
