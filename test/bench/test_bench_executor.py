"""``reach-risk bench executor``: wake-up cost of the three real nodes vs rclpy's defaults."""

from __future__ import annotations

from reach_risk_ros.bench.table import run_area


def test_executor_bench_counts_fewer_handlers_than_rclpy_defaults() -> None:
    figures = run_area("executor", ["--spins", "20", "--repeats", "1"])
    for node in ("brs_gate_node", "predictor_node", "sfrs_node"):
        assert figures[f"{node}_spin_us"] > 0.0
        assert figures[f"{node}_spin_rclpy_defaults_us"] > 0.0
        # one handler per watched input and output instead of two per publisher/subscription
        assert figures[f"{node}_waitables"] < figures[f"{node}_waitables_rclpy_defaults"]
    assert figures["sfrs_node_waitables"] == 8  # 4 inputs, 2 outputs, /parameter_events' 2
    assert figures["sfrs_node_waitables_rclpy_defaults"] == 18
