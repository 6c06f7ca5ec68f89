# SFRS node and grid settings (docs/design.md, "Grids and numbers"; paper section 3 and section 5.1 "setup").
# ROS parameter file (node_name: ros__parameters: ...). The node declares the scalar
# parameters; the core reads the whole file (reach_risk_ros.core.sfrs.config.load_sfrs_config)
# for the grid, constraints, beta sets and HSRS heuristics (nested keys = dotted ROS names,
# which the node does not declare; they are read from ``config_file``).
sfrs_node:
  ros__parameters:
    method: psrs-5beta            # hsrs | psrs | psrs-3beta | psrs-5beta
    alert_threshold: 0.05         # alert = P_col >= threshold
    prediction_max_age_s: 0.6     # older (or missing) prediction -> HSRS fallback, DEGRADED
    plan_max_age_s: 1.0           # older (or missing) /ego_plan -> constant-velocity ego
    marker_min_probability: 0.01  # /risk_markers shows SFRS position cells above this
    device: cpu
    config_file: ""               # grid/constraints file; empty: this file (source or share)
    wait_for_inputs: true         # a frame waits for its own /predictions and /brs_gate
    expected_frame_id: road       # /tracks and /ego_plan frame_id (empty: any); /tracks in
                                  # another frame -> INVALID_INPUT, such a plan is not used
    prediction_wait: auto         # own: ... for its own /predictions; recent: not when every
                                  # vehicle has one from the previous frame or newer (used
                                  # aligned by its age); auto: own with use_sim_time (replays,
                                  # bit-identical), recent on the wall clock (live)
    input_wait_s: 0.2             # ... at most this long (wall clock), then runs with what came
    frame_policy: latest          # when behind: compute the newest frame, skip and count older
                                  # ones (frames_skipped); "all" computes every frame
    threads: 1                    # worker threads for the vehicles of a frame (the compiled
                                  # kernels release the GIL); outputs do not depend on it
    build_out_of_reach: false     # true: build the SFRS (and markers) also for vehicles that
                                  # cannot reach the ego's H(k) in the horizon (P_col 0 anyway)
    input_warn_after_s: 0.25      # /tracks (and /predictions, /brs_gate) older than this: late
                                  # (/diagnostics WARN); wall clock at arrival, read-only [s]
    input_stale_after_s: 0.5      # older than this: stale: /diagnostics ERROR, the input STALE,
                                  # and /collision_risk heartbeats (monitor_status INPUT_STALE)
    heartbeat_period_s: 0.2       # a heartbeat when no /collision_risk went out for this long
    # QoS of the inputs (read-only, rclpy QoS overrides; README "Running the system"):
    # a best-effort tracker needs the reader to be best effort too, e.g.
    #   qos_overrides:
    #     /tracks:    # also /predictions, /brs_gate, /ego_plan
    #       subscription:
    #         reliability: best_effort    # reliable (default) | best_effort
    #         depth: 50

    grid:
      # state (x, y, vx, vy) in a frame whose origin is the surrounding vehicle's current position,
      # axes parallel to the road frame; inclusive ranges; 43 x 9 x 51 x 26 = 513162 states
      x_m:    {min: -4.0, max: 80.0, step: 2.0}
      y_m:    {min: -4.0, max: 4.0,  step: 1.0}
      vx_mps: {min: 20.0, max: 40.0, step: 0.4}
      vy_mps: {min: -2.5, max: 2.5,  step: 0.2}
      # discrete inputs: 9 x 7 = 63; a * dt must be a whole number of velocity cells
      ax_mps2: {min: -5.0, max: 3.0, step: 1.0}
      ay_mps2: {min: -1.5, max: 1.5, step: 0.5}
      dt_s: 0.4
      steps: 5
      # How a step's continuous position lands on the grid (core/sfrs/moments.py, README
      # "Decisions"):
      #   mean_offset (shipped): each state carries the mean offset of its mass from the cell
      #     centre (x, y, vx, vy) and each input moves it by its cell's conditional mean
      #     acceleration; the mean is exact and no spread is invented (issue 13: against the
      #     continuous Monte Carlo, reach-risk sfrs reference).
      #   nearest (the paper's formulation): snap to the nearest cell; lateral motion below
      #     1.25 m/s freezes and the mean drifts.
      #   split: share the mass between the two neighbouring cells of each axis; the mean is
      #     exact but f (1 - f) cell^2 of variance is added per step (4.5 m std along x at 2 s).
      position_rounding: mean_offset
      # Input cells: bounded (shipped; the outer cells end half a step beyond the extreme
      # inputs, so beta -> infinity tends to uniform over the admissible inputs) | open (the
      # outer cells reach +-infinity; the tails pile onto the extreme inputs)
      input_cells: bounded

    # Input admissibility per state (paper: "maximal acceleration, strict forward motion, and
    # maximal steering angle", Mullakkal-Babu et al. 2020). Each can be switched off.
    constraints:
      next_velocity_in_grid:     # v' = v + a dt stays on the velocity axes
        enabled: true
      max_acceleration:          # friction circle |a| <= radius and engine power ax * vx <= P/m
        enabled: true
        friction_circle_mps2: 5.0
        power_per_mass_w_per_kg: 90.0    # 3 m/s^2 up to 30 m/s, 2.25 m/s^2 at 40 m/s
      forward_motion:            # vx' >= min speed (binds only on grids that reach below it)
        enabled: true
        min_speed_mps: 0.5
      max_steering_angle:        # heading atan(vy'/vx') within the bound, or turning back to it
        enabled: true
        max_heading_deg: 5.0

    betas:                       # hsrs uses none
      psrs: [1.0]
      psrs-3beta: [0.5, 1.0, 2.0]
      psrs-5beta: [0.3333333333333333, 0.5, 1.0, 2.0, 3.0]

    belief:
      window_steps: 2            # k' of eq. beta_update
      floor: 1.0e-4              # each belief kept >= floor (then renormalised) so it can recover
      time_tolerance_s: 0.1      # an observation or prediction counts for a step within this time

    # HSRS (Althoff et al. 2009): the input distribution evolves by a Markov chain Gamma;
    # Gamma[u' <- u] is proportional to
    #   keep_weight                                     if u' == u
    #   exp(-|u'|^2 / (2 s_mag^2)) * exp(-|u' - u|^2 / (2 s_change^2))   otherwise
    # with |.| measured in (ax / ax_scale, ay / ay_scale); columns normalised. Speed-dependent limits
    # come from the admissibility constraints above (power limit, heading), applied per state.
    hsrs:
      keep_probability: 0.6          # Gamma[u <- u]
      magnitude_scale: 1.0           # s_mag: small accelerations are preferred
      change_scale: 1.0              # s_change: small changes of input are preferred
      ax_scale_mps2: 1.0
      ay_scale_mps2: 0.5
