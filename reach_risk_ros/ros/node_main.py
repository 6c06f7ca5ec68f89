"""The one ``main()`` of every node: init, build, spin, clean up, exit code on startup faults."""

from __future__ import annotations

import gc
import sys
from collections.abc import Callable, Sequence

import rclpy
import rclpy.utilities
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from reach_risk_ros.core.errors import ReachRiskError


def run_node(name: str, factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """Spin the node ``factory()`` builds until interrupted.

    A ``ReachRiskError`` while building it (missing or corrupt table, model or config; the
    message names the file and the fix) is printed as ``<name>: fatal: ...`` and gives exit
    code 1; so does a node whose ``fatal_error`` attribute is set when spinning ends (a worker
    thread that stopped on an unexpected error and shut the context down). Ctrl-C and an
    external shutdown end with 0.
    """
    rclpy.init(args=list(args) if args is not None else None)
    node: Node | None = None
    code = 0
    try:
        node = factory()
        # everything built so far (torch, numba, the tables, rclpy) lives as long as the
        # node: out of the collector's sight, a full collection scans only what frames
        # create. Without this a gen-2 collection stalled sfrs_node for 100-120 ms about
        # every 10 s (`bench pipeline`: 2 frames skipped per run).
        gc.collect()
        gc.freeze()
        if rclpy.utilities.ok():  # a stop signal may have come while the node was being built
            rclpy.spin(node)
    except ReachRiskError as err:
        print(f"{name}: fatal: {err}", file=sys.stderr)
        code = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # rclpy raises RCLError (a RuntimeError) from spin when SIGINT/SIGTERM shut the
        # context down between building the node and spinning it: that is a requested stop
        if rclpy.utilities.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.utilities.try_shutdown()
    failure = getattr(node, "fatal_error", None)
    if failure is not None:
        print(f"{name}: fatal: {type(failure).__name__}: {failure} (traceback in the log "
              "above)", file=sys.stderr)
        code = 1
    return code
