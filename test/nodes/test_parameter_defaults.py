"""Safe defaults: every node's code default equals its shipped parameter file (issue 15, item 3).

A node started without a parameter file (a bare ``ros2 run``) must behave as the shipped
configuration: before this test, ``brs_gate_node`` declared ``margin_m`` 0.0 while
config/brs.yaml ships 2.5 m, so a bare start ran the gate that README "Decisions" calls unsafe.
Each node is constructed in-process with no overrides, then every parameter of its YAML
section is compared with the declared value, nested keys (sfrs_node's SFRS settings, read by
the core from ``config_file`` and declared read-only) under their dotted names.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import rclpy
import yaml
from rclpy.context import Context

from reach_risk_ros.nodes.brs_gate_node import BrsGateNode
from reach_risk_ros.nodes.predictor_node import PredictorNode
from reach_risk_ros.nodes.sfrs_node import SfrsNode

REPO = Path(__file__).resolve().parents[2]


def _leaves(section: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"grid": {"x_m": {"min": -4.0}}}`` -> ``{"grid.x_m.min": -4.0}``."""
    out: dict[str, Any] = {}
    for key, value in section.items():
        if isinstance(value, dict):
            out.update(_leaves(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


@pytest.mark.parametrize(("node_class", "yaml_file"), [
    (BrsGateNode, "config/brs.yaml"),
    (PredictorNode, "config/predictor.yaml"),
    (SfrsNode, "config/sfrs.yaml"),
])
def test_code_defaults_equal_the_shipped_yaml(node_class: type, yaml_file: str) -> None:
    context = Context()
    rclpy.init(context=context)
    try:
        node = node_class(context=context)
        try:
            raw = yaml.safe_load((REPO / yaml_file).read_text())
            shipped = raw[node.get_name()]["ros__parameters"]
            scalars = {k: v for k, v in shipped.items() if not isinstance(v, dict | list)}
            assert scalars, yaml_file
            # nested keys (sfrs_node's grid, constraints, betas, belief, hsrs) are read from
            # config_file by the core and declared read-only with their effective values
            # (issue 15, item 6): the same walk covers them under their dotted names
            leaves = _leaves(shipped)
            assert len(leaves) >= len(scalars), yaml_file
            for name, value in leaves.items():
                assert node.has_parameter(name), f"{yaml_file}: {name} is not declared"
                declared = node.get_parameter(name).value
                assert declared == value, (f"{node.get_name()}.{name}: code default "
                                           f"{declared!r}, {yaml_file} {value!r}")
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


@pytest.mark.parametrize(("sim_time", "expected"), [(False, "recent"), (True, "own")])
def test_prediction_wait_auto_follows_the_clock(sim_time: bool, expected: str) -> None:
    """auto: replays (use_sim_time) wait for each frame's own prediction (bit-identical
    regressions); on the wall clock a one-frame-old prediction is used (issue 14, item 2)."""
    from rclpy.parameter import Parameter

    context = Context()
    rclpy.init(context=context)
    try:
        node = SfrsNode(context=context, parameter_overrides=[
            Parameter("use_sim_time", Parameter.Type.BOOL, sim_time)])
        try:
            assert node.monitor.config.prediction_wait == expected
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
