# Predictor node parameters (reach_risk_ros/nodes/predictor_node.py). A valid ROS 2 parameter
# file. The model (T-LSTMa by default) was trained on the project's simulated highD-format
# recordings; see docs/predict/README.md.
predictor_node:
  ros__parameters:
    # Checkpoint written by `reach-risk predict train`; empty = the T-LSTMa shipped in the
    # package (reach_risk_ros/data/models/tlstma.pt). Any acceleration model works (tlstma,
    # slstma). Read-only: restart the node to change it.
    model_path: ""
    # Topics
    tracks_topic: /tracks
    road_topic: /road
    predictions_topic: /predictions
    # Steps of 0.4 s per maneuver mode (5 = 2 s, the SFRS horizon; the model predicts 8)
    published_steps: 5
    # A vanished vehicle's history is kept this long [s], then erased
    forget_after_s: 1.0
    # Longest gap between two inputs of a vehicle that is bridged by interpolation [s]
    max_gap_s: 0.5
    # torch device and CPU threads (1 keeps the node on one core)
    device: cpu
    torch_threads: 1
    # Minimum seconds between two warnings
    warn_throttle_s: 5.0
