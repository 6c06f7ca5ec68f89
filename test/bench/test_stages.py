"""``reach-risk bench stages``: every node step is timed on frames the nodes really compute."""

from __future__ import annotations

from reach_risk_ros.bench.table import run_area


def test_stages_times_each_step_of_real_frames() -> None:
    figures = run_area("stages", ["--frames", "4", "--warmup", "52", "--vehicles", "4"])
    # the predictor had its 2 s of history: every vehicle was predicted in every timed frame
    assert figures["predicted_vehicles_per_frame"] == 4.0
    # the monitor computed one output per timed frame
    assert figures["sfrs_frames_computed"] == 4.0
    for step in ("tracks_deserialize", "tracks_from_msg", "gate_compute", "predictor_features",
                 "predictor_update", "predictions_to_msg", "predictions_serialize",
                 "predictions_from_msg", "sfrs_add_predictions", "sfrs_compute", "risk_to_msg"):
        assert figures[f"{step}_median_ms"] > 0.0, step
        assert figures[f"{step}_p99_ms"] >= figures[f"{step}_median_ms"], step
    # a node's total is the sum of its steps, so more than its largest one
    assert figures["node_predictor_total_median_ms"] > figures["predictor_update_median_ms"]
    assert figures["node_sfrs_total_median_ms"] > figures["sfrs_compute_median_ms"]
