"""``reach-risk bench predictor`` runs end to end and predicts every vehicle of the frame."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from reach_risk_ros.bench import predictor


def test_bench_runs_and_predicts_all_vehicles(tmp_path: Path) -> None:
    parser = argparse.ArgumentParser()
    predictor.add_arguments(parser)
    args = parser.parse_args(["--vehicles", "6", "--frames", "3", "--model", str(tmp_path / "x")])
    figures = predictor.run(args)
    assert figures["predicted_vehicles"] == 6.0
    assert figures["trained_checkpoint"] == 0.0  # no file at --model: untrained, same cost
    for key in (
        "frame_mean_ms",
        "frame_cpu_mean_ms",
        "forward_only_ms",
        "baseline_ca_forward_ms",
        "reference_frame_cpu_mean_ms",
        "reference_forward_only_ms",
    ):
        assert figures[key] > 0.0
    assert figures["reference_max_abs_diff"] < 1e-4  # fast and reference paths agree
    # where the fused forward's time goes: every part timed, the same run's sgemm rate
    for part in ("target_encoder", "neighbour_encoder", "social_pooling", "decoder",
                 "maneuver_net", "whole_forward"):
        assert figures[f"forward_part_{part}_cpu_ms"] > 0.0
        assert figures[f"forward_part_{part}_gflops"] > 0.0
    assert figures["forward_mflop"] > 0.0
    assert figures["forward_product_floor_ms"] > 0.0


def test_compare_sizes_times_a_smaller_network_in_the_same_frames(tmp_path: Path) -> None:
    parser = argparse.ArgumentParser()
    predictor.add_arguments(parser)
    args = parser.parse_args(["--vehicles", "6", "--frames", "6", "--model", str(tmp_path / "x"),
                              "--compare-sizes", "decoder_size=16,encoder_size=16"])
    figures = predictor.run(args)
    assert figures["compare_sizes"] == "decoder_size=16,encoder_size=16"
    assert figures["sizes_frame_cpu_mean_ms"] > 0.0  # timed (no timing asserted: a bench)
    assert figures["sizes_over_model_cpu_ratio"] > 0.0
    bad = parser.parse_args(["--frames", "1", "--compare-sizes", "no_such_field=3"])
    with pytest.raises(SystemExit, match="no_such_field"):
        predictor.run(bad)
