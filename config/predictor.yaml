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
    # Causal least-squares smoothing of every vehicle's 5 Hz position history (line or
    # quadratic over the last history_smoothing_window samples, 0.2 s apart) before the
    # features, for noisy tracks (core/predict/smoothing.py). -1 / 0 (the defaults) = what the
    # checkpoint records it was trained with (checkpoints from before issue 18 record nothing:
    # then off, the raw positions); 0 = off. A window or degree that contradicts the
    # checkpoint's record stops the node at startup, naming the file and the parameter.
    # Measured on 0.05 m noise: docs/predict/README.md, "Noisy tracks". Read-only.
    history_smoothing_window: -1
    history_smoothing_degree: 0
    # fitted: the checkpoint's sigma calibration (`reach-risk predict calibrate`; per step a
    # core/tail scale mixture, two modes per maneuver; per-step accelerations calibrated
    # within 5 pp on held-out traffic, docs/predict/README.md); paper: the model's raw sigmas
    # (the paper's rule sigma~ = sigma dt^2/2: far too wide from step 1 on). Read-only.
    sigma_calibration: fitted
    # torch device and CPU threads (1 keeps the node on one core)
    device: cpu
    torch_threads: 1
    # frame_id that /tracks and /road must carry (empty: any). /road in another frame is not
    # used; /tracks in another frame is not predicted (empty /predictions, throttled warning,
    # frames_wrong_frame_id on /diagnostics). Read-only.
    expected_frame_id: road
    # Minimum seconds between two warnings
    warn_throttle_s: 5.0
    # Input staleness ("no data" is never "no risk"): /tracks older than input_warn_after_s is
    # late (/diagnostics WARN), older than input_stale_after_s stale (/diagnostics ERROR, the
    # input's status STALE). Ages by the wall clock at arrival, also under use_sim_time
    # (a paused replay freezes the ROS clock). Read-only. [s]
    input_warn_after_s: 0.25
    input_stale_after_s: 0.5
    # QoS of the inputs (read-only, rclpy QoS overrides; README "Running the system"):
    # a best-effort tracker needs the reader to be best effort too, e.g.
    #   qos_overrides:
    #     /tracks:
    #       subscription:
    #         reliability: best_effort    # reliable (default) | best_effort
    #         depth: 1    # default 1 here: a busy node predicts the newest frame, not a
    #                     # backlog (the replaced frames are counted, frames_not_received);
    #                     # 50 predicts every frame in order however late (the old default)
