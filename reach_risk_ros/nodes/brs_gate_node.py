"""BRS gate node: /tracks (ObjectTrackArray) -> /brs_gate (BrsGateArray).

For every object of a frame it looks the relative state up in the cached value table
(``reach_risk_ros.core.brs``) and publishes one BrsGate per object, in input order, with the
input's header stamp. A missing or corrupt table stops the node at start (exit code 1, the
message names the file and the fix); a bad track is reported as INVALID_INPUT and logged
(throttled), and the node goes on.

Parameters (config/brs.yaml, section brs_gate_node):
  table_path (string, read-only): value table; empty = the table shipped with the package
  tracks_topic, gate_topic (string, read-only): topic names
  margin_m (double, read-only): verified safe needs V > margin_m [m] (default 0.5, above
    the table's measured error with the gate's lookup, core/brs/table.py DEFAULT_LOOKUP:
    0.459 m on the exact slice behind the ego, 0.41 m in the closed loop; 0 is the paper's
    rule)
  relative_frame (string, read-only): ego_body | road (core/brs/relative.py)
  warn_throttle_s (double, writable: takes effect at once): minimum seconds between two
    bad-input warnings; every other parameter is read-only (a set is refused)
  input_warn_after_s, input_stale_after_s (double, read-only): /tracks older than this (wall
    clock at arrival) is late (WARN) / stale (ERROR, input status STALE) on /diagnostics
  qos_overrides./tracks.subscription.reliability|history|depth (read-only): input QoS
    (``reach_risk_ros.ros.qos``; best_effort for a best-effort tracker)
"""

from __future__ import annotations

import sys
from typing import Any

from rclpy.node import Node
from reach_risk_msgs.msg import BrsGateArray, ObjectTrackArray

from reach_risk_ros.core.brs.relative import FRAMES, gate_frame
from reach_risk_ros.core.brs.table import ValueTable, default_table_path, load_table
from reach_risk_ros.core.types import GateStatus
from reach_risk_ros.ros.conversions import frame_from_msg, gate_frame_to_msg
from reach_risk_ros.ros.diagnostics import DiagnosticsPublisher, declare_input_limits
from reach_risk_ros.ros.input_watch import InputWatch, Role
from reach_risk_ros.ros.node_main import run_node
from reach_risk_ros.ros.parameters import Param, declare_table
from reach_risk_ros.ros.qos import create_output_publisher, watched_input
from reach_risk_ros.ros.writable import WarnThrottle

#: The node's parameters (config/brs.yaml, brs_gate_node; all read-only but warn_throttle_s).
PARAMETERS = (
    Param("table_path", "", "value table (.npz); empty = the shipped table"),
    Param("tracks_topic", "/tracks", "input topic"),
    Param("gate_topic", "/brs_gate", "output topic"),
    Param("margin_m", 0.5, "verified safe needs V > margin_m [m] (0.5: above the shipped "
          "table's measured error, 0.459 m in `brs accuracy`, 0.41 m in `brs closed-loop "
          "--ego-portfolio`, docs/brs/shipped_table.md; 0: the paper's V > 0, not safe)",
          range=(0.0, 10.0)),
    Param("relative_frame", "ego_body", "relative-state frame", choices=FRAMES),
)


class BrsGateNode(Node):
    """Thin node: parameters -> value table -> subscription and publisher."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("brs_gate_node", **kwargs)
        p = declare_table(self, PARAMETERS)
        self._margin_m = float(p["margin_m"])
        self._relative_frame = str(p["relative_frame"])
        self._warn = WarnThrottle(self)  # the one writable parameter
        path = str(p["table_path"]) or str(default_table_path())
        self.table: ValueTable = load_table(path)
        self.get_logger().info(
            f"value table {path}: grid {self.table.grid.n}, horizon "
            f"{self.table.metadata.get('horizon_s')} s, lookup {self.table.lookup_mode}, "
            f"margin {self._margin_m} m"
        )
        self._publisher = create_output_publisher(self, BrsGateArray, str(p["gate_topic"]),
                                                  "/brs_gate")
        tracks_topic = str(p["tracks_topic"])
        self._tracks_watch = InputWatch(tracks_topic, declare_input_limits(self), Role.REQUIRED)
        self._tracks = watched_input(self, ObjectTrackArray, tracks_topic, self._on_tracks,
                                     "/tracks", watch=self._tracks_watch, warn=self._warn.warn)
        self._table_path = path
        self._frames = 0
        self._counts = {s.name: 0 for s in GateStatus}
        self._verified = 0
        self._invalid_in_period = 0
        self._diagnostics = DiagnosticsPublisher(
            self, f"{self.get_name()}: BRS gate", self._report, inputs=[self._tracks_watch])

    def _report(self) -> tuple[str, str, dict[str, object]]:
        """/diagnostics: WARN while invalid or out-of-domain inputs came in the last period."""
        bad = self._invalid_in_period
        self._invalid_in_period = 0
        level = "warn" if bad else "ok"
        message = f"{bad} objects INVALID_INPUT or OUT_OF_DOMAIN in the last period" if bad \
            else "ok"
        values: dict[str, object] = {"table": self._table_path, "margin_m": self._margin_m,
                                     "lookup": self.table.lookup_mode,
                                     "frames": self._frames, "verified_safe": self._verified}
        values.update({f"status_{k}": v for k, v in self._counts.items()})
        return level, message, values

    def _on_tracks(self, msg: ObjectTrackArray) -> None:
        frame = frame_from_msg(msg)
        result = gate_frame(self.table, frame, self._margin_m, self._relative_frame)
        self._tracks_watch.note()
        self._frames += 1
        for r in result.results:
            self._counts[r.status.name] += 1
            self._verified += int(r.verified_safe)
            self._invalid_in_period += int(r.status != GateStatus.IN_DOMAIN)
        bad = [r.object_id for r in result.results if r.status == GateStatus.INVALID_INPUT]
        if bad:
            self._warn.warn(
                "invalid", f"INVALID_INPUT for objects {bad} (non-finite or non-physical track "
                "or ego)")
        self._publisher.publish(gate_frame_to_msg(result))


def main(args: list[str] | None = None) -> int:
    """Console script ``brs_gate_node``; returns 1 when the table cannot be loaded."""
    return run_node("brs_gate_node", BrsGateNode, args)


if __name__ == "__main__":
    sys.exit(main())
