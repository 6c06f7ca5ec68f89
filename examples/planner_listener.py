"""How a planner consumes /collision_risk: the minimal rclpy subscriber (README example).

    python examples/planner_listener.py [--count N]

Prints one line per risk frame: the input stamp, the alert flag and, per object, the status and
collision probability. A planner would replan or brake on ``msg.alert`` and can look at the
per-object ``status`` to know how the number was obtained (see README "Statuses").

"No data" is never "no risk": a heartbeat (``monitor_status`` != MONITOR_OK: /tracks stale or
not yet received, no risks) and silence on /collision_risk itself (the monitor is down: no
heartbeat either) both print ``risk UNKNOWN``; a planner treats that as unknown risk, never
as zero (README "When the input stops").
"""

import argparse
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from reach_risk_msgs.msg import CollisionRisk, CollisionRiskArray

STATUS = {CollisionRisk.SAFE_BY_BRS: "SAFE_BY_BRS", CollisionRisk.ESTIMATED: "ESTIMATED",
          CollisionRisk.DEGRADED: "DEGRADED", CollisionRisk.INVALID_INPUT: "INVALID_INPUT",
          CollisionRisk.OUT_OF_GRID: "OUT_OF_GRID"}
MONITOR = {CollisionRiskArray.MONITOR_INPUT_STALE: "INPUT_STALE",
           CollisionRiskArray.MONITOR_NO_INPUT_YET: "NO_INPUT_YET"}
#: silence on /collision_risk longer than this: the monitor itself is gone (it sends
#: heartbeats every 0.2 s while its input is stale, frames at the /tracks rate otherwise)
SILENCE_S = 0.5


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--count", type=int, default=0, help="exit after N frames (0: never)")
    args, ros_args = parser.parse_known_args()
    rclpy.init(args=ros_args)
    node = Node("planner_listener")
    seen = 0
    last_message = time.monotonic()

    def on_risk(msg: CollisionRiskArray) -> None:
        nonlocal seen, last_message
        seen += 1
        last_message = time.monotonic()
        if msg.monitor_status != CollisionRiskArray.MONITOR_OK:  # a heartbeat: no risks
            print(f"risk UNKNOWN: monitor_status {MONITOR.get(msg.monitor_status, '?')}, "
                  f"/tracks silent for {msg.tracks_age_s:.2f} s", flush=True)
            return
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        objects = ", ".join(f"{r.object_id}:{STATUS[r.status]}:{r.collision_probability:.3f}"
                            for r in msg.risks)
        print(f"t={stamp:.2f} alert={msg.alert} max={msg.max_collision_probability:.3f} "
              f"[{objects}]", flush=True)

    qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(CollisionRiskArray, "/collision_risk", on_risk, qos)
    try:
        while rclpy.ok() and (args.count == 0 or seen < args.count):
            rclpy.spin_once(node, timeout_sec=0.1)
            silent = time.monotonic() - last_message
            if silent > SILENCE_S:
                print(f"risk UNKNOWN: no /collision_risk for {silent:.2f} s (monitor down?)",
                      flush=True)
                last_message = time.monotonic()  # say it again after another SILENCE_S
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
