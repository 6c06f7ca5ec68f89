"""Executor wake-up cost of each node: CPU per ``spin_once`` with nothing ready (issue 14, item 3).

rclpy's executor rebuilds its wait set from every subscription, timer, service, guard condition
and waitable (QoS event handler) of its nodes on each wake-up, in Python, before any callback
runs; a node woken four or more times per /tracks frame pays it each time. This bench builds
each of the three nodes in this process (shipped table, model and parameters), spins its own
``SingleThreadedExecutor`` with ``timeout_sec=0`` (nothing is published, so nothing is ready:
the figure is the wake-up alone) and reports, per node:

* ``<node>_spin_us``: CPU per wake-up [us] (process time, median of ``--repeats`` blocks);
* ``<node>_spin_rclpy_defaults_us``: the same node built with rclpy's default QoS event
  handlers on its publishers and input subscriptions (two each, as before issue 14; same run);
* ``<node>_waitables``, ``_subscriptions``, ``_timers``, ``_services``: what the wait set holds;
* ``<node>_spin_ratio``: shipped / defaults.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from typing import Any


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``reach-risk bench executor``."""
    parser.add_argument("--spins", type=int, default=400, help="wake-ups per timed block")
    parser.add_argument("--repeats", type=int, default=5, help="timed blocks (median)")


def _spin_cost_us(node: Any, spins: int, repeats: int) -> float:
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        for _ in range(50):
            executor.spin_once(timeout_sec=0.0)
        blocks = []
        for _ in range(repeats):
            start = time.process_time()
            for _ in range(spins):
                executor.spin_once(timeout_sec=0.0)
            blocks.append((time.process_time() - start) / spins * 1e6)
        return statistics.median(blocks)
    finally:
        executor.remove_node(node)
        executor.shutdown(timeout_sec=0.0)


def _factories() -> dict[str, Callable[..., Any]]:
    from reach_risk_ros.nodes.brs_gate_node import BrsGateNode
    from reach_risk_ros.nodes.predictor_node import PredictorNode
    from reach_risk_ros.nodes.sfrs_node import SfrsNode

    return {"brs_gate_node": BrsGateNode, "predictor_node": PredictorNode,
            "sfrs_node": SfrsNode}


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Per node: wake-up CPU with the shipped handlers and with rclpy's defaults."""
    import rclpy
    from rclpy.context import Context

    from reach_risk_ros.ros import qos

    figures: dict[str, Any] = {}
    for name, factory in _factories().items():
        for label, defaults in (("", False), ("_rclpy_defaults", True)):
            context = Context()
            rclpy.init(context=context, args=["--ros-args", "--log-level", "warn"])
            qos.RCLPY_DEFAULT_EVENT_HANDLERS = defaults
            try:
                node = factory(context=context)
                try:
                    if not defaults:
                        figures[f"{name}_waitables"] = len(list(node.waitables))
                        figures[f"{name}_subscriptions"] = len(list(node.subscriptions))
                        figures[f"{name}_timers"] = len(list(node.timers))
                        figures[f"{name}_services"] = len(list(node.services))
                    else:
                        figures[f"{name}_waitables_rclpy_defaults"] = len(list(node.waitables))
                    figures[f"{name}_spin{label}_us"] = _spin_cost_us(
                        node, args.spins, args.repeats)
                finally:
                    node.destroy_node()
            finally:
                qos.RCLPY_DEFAULT_EVENT_HANDLERS = False
                rclpy.shutdown(context=context)
        figures[f"{name}_spin_ratio"] = (
            figures[f"{name}_spin_us"] / figures[f"{name}_spin_rclpy_defaults_us"])
    return figures
