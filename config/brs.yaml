# BRS settings. A valid ROS 2 parameter file: `brs_gate_node` holds the node's parameters,
# `brs_compute` the offline HJI solve read by `reach-risk brs compute --config config/brs.yaml`
# (no node of that name exists; the section is kept here so that one file describes the BRS).
brs_gate_node:
  ros__parameters:
    # Value table (.npz written by `reach-risk brs compute`); empty = the table shipped in the
    # package (reach_risk_ros/data/brs/). Read-only: restart the node to change it.
    table_path: ""
    # Topics
    tracks_topic: /tracks
    gate_topic: /brs_gate
    # Minimum seconds between two warnings about bad tracks
    warn_throttle_s: 5.0
    # Verified safe needs V > margin_m [m]. The paper's rule is V > 0 (not safe). 0.5 m lies
    # above every measured error of the table with the gate's lookup (core/brs/table.py
    # DEFAULT_LOOKUP "min_psi_vsur": between two nodes of psi_rel or of v_sur the smaller of
    # the touched faces; docs/brs/shipped_table.md): the exact slice of a car behind (`brs
    # accuracy`) needs 0.459 m, the car ahead 0.23 m, the crossing case 0.19 m; `reach-risk
    # brs closed-loop --ego-portfolio` (the table's worst case and 5 fixed strategies against
    # 12 ego policies, from sampled off-node starts) loses starts up to V = 0.411 m, and none
    # of 136,500 starts in 13 runs with 0.45 < V <= 3 m (seeds 7, 8, 30-40;
    # docs/brs/closed_loop/psi3_psivsur*). Before (2026-12-22):
    # 0.45 m (below the behind slice's 0.459 m: a mistake), 0.8 m, 1.05 m, 1.3 m. A lookup
    # that is linear less a curvature bound along v_sur would verify 1 point more traffic but
    # lost starts up to 0.64 m: not shipped. Read-only.
    # Vehicles larger than the table's 4 m x 2 m boxes need more: the gate requires
    # V > margin_m + their size excess (core/brs/relative.py size_excess_m; 0.27 m for a
    # 4.5 m x 2 m car beside a 4 m ego, 7.9 m for an 18 m truck).
    margin_m: 0.5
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
    #         depth: 50

brs_compute:
  ros__parameters:
    # Stored grid (paper section 5.1, except psi_rel): [lo, hi, step]; psi in degrees, speeds
    # in m/s. psi_rel: 3 deg steps on +-27 deg (19 nodes; the paper: 9 deg on +-45, 11 nodes).
    # V has minima inside 9 deg cells (a cut-in at 4-5 deg) that a lookup of 9 deg nodes
    # overestimates: the closed loop needed a 2.24 m margin with them, 1.3 m with 3 deg
    # (docs/brs/shipped_table.md). +-27 deg keeps the table under 25 MB (16 MB); a vehicle
    # beyond it is OUT_OF_DOMAIN (never verified safe: the SFRS decides); none of the bench
    # traffic or the bags exceeds 2.2 deg.
    grid:
      x_rel_m: [-10.0, 40.0, 0.5]
      y_rel_m: [-4.0, 4.0, 0.4]
      psi_rel_deg: [-27.0, 27.0, 3.0]
      v_ego_mps: [20.0, 40.0, 1.0]
      v_sur_mps: [20.0, 40.0, 1.0]
      # Extra nodes solved below / above each axis and cut off before storing
      # (order x, y, psi, v_ego, v_sur). The surrounding (the minimiser) must not be stopped by
      # the speed faces: within 2 s it can brake 10 m/s and speed up 6 m/s, so v_sur is solved
      # on 10..46 m/s and stored on 20..40. The ego's speed stays saturated at 20..40 (that only
      # restricts the avoider: conservative). See offline/brs/dynamics.py and docs/brs/.
      # sl_speed solves a padded v_sur node only while a stored one still depends on it (one
      # node less a side per 0.2 s step, offline/brs/split.py speed_windows; same values).
      pad_cells_below: [0, 0, 0, 0, 10]
      pad_cells_above: [0, 0, 0, 0, 6]
    dynamics:
      l_r_m: 1.738
      l_f_m: 1.058
      vehicle_length_m: 4.0
      vehicle_width_m: 2.0
      # saturate | extrapolate (see offline/brs/dynamics.py)
      speed_boundary: saturate
    # The Appendix's point-mass ranges the input bounds are derived from (offline/brs/bounds.py)
    appendix_ranges:
      ax_min_mps2: -5.0
      ax_max_mps2: 3.0
      ay_max_mps2: 1.5
      vx_min_mps: 20.0
      vx_max_mps: 40.0
      vy_max_mps: 1.5
    horizon_s: 2.0
    solver:
      cfl: 0.75
      integrator: rk2
      dtype: float32
      device: cpu
      compile: true
      checkpoint_every_steps: 20
      # lf: ENO2 + Lax-Friedrichs on every axis (the table shipped before issue 16) |
      # sl_speed: exact semi-Lagrangian step along the speed axes (offline/brs/split.py; the
      # shipped table, docs/brs/refinement.md)
      scheme: sl_speed
      # Godunov's flux along this axis instead of Lax-Friedrichs: -1 none (lf table before
      # issue 16), 2 = psi_rel (both players steer psi_rel; the shipped table)
      godunov_axis: 2
    # How the table is stored: float16 | float32
    storage_dtype: float16
