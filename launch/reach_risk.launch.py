"""Start the three reach_risk_ros nodes in a full ROS 2 Jazzy install.

Each node loads its own parameter file (config/brs.yaml, predictor.yaml, sfrs.yaml), then the
system file (config/reach_risk.yaml or params_file:=...), exactly as `reach-risk run` does.

    ros2 launch reach_risk_ros reach_risk.launch.py [use_sim_time:=true] [params_file:=...]
        [namespace:=...] [log_level:=debug] [respawn:=false] [respawn_delay:=1.0]
        [respawn_max_retries:=3]

Supervision, as far as `launch` offers it: a node that exits is respawned after respawn_delay
seconds, at most respawn_max_retries times over the whole run (`launch` has no time window and
no growing backoff, unlike `reach-risk run`); one more exit (or any exit with respawn:=false)
stops every node and `ros2 launch` exits 1. Ctrl-C / SIGTERM: `launch` sends SIGINT to the
nodes, SIGTERM after sigterm_timeout (5 s), SIGKILL after sigkill_timeout (5 s more). Where
`setpriv --pdeathsig` exists (util-linux, Ubuntu 24.04), each node is started through it so
that the kernel kills it if `ros2 launch` itself is killed (die_with_launch:=false: not).

The `launch` packages are not available as wheels on the development platform, so this file is
not run there (`reach-risk run` does the same job); it is installed by setup.py and its node
list and arguments are checked against the launcher's by test/test_launch_file.py.
"""

from __future__ import annotations

import os
import shutil
from typing import Any

import yaml
from ament_index_python.packages import get_package_share_directory
from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

NODES = ("brs_gate_node", "predictor_node", "sfrs_node")
NODE_PARAM_FILES = {
    "brs_gate_node": "brs.yaml", "predictor_node": "predictor.yaml", "sfrs_node": "sfrs.yaml",
}
#: launch argument -> (default, description); the same defaults as `reach-risk run`
ARGUMENTS = {
    "params_file": ("", "ROS parameter file of the three nodes (default: config/reach_risk.yaml)"),
    "use_sim_time": ("false", "follow /clock (bag replays)"),
    "namespace": ("", "namespace of the three nodes (the topics are absolute: /tracks, ...)"),
    "log_level": ("info", "ROS log level of the nodes: debug, info, warn, error, fatal"),
    "respawn": ("true", "respawn a node that exits"),
    "respawn_delay": ("1.0", "seconds before a respawn"),
    "respawn_max_retries": ("3", "respawns per node over the run; one more exit stops all"),
    "die_with_launch": ("true", "start the nodes through `setpriv --pdeathsig KILL` if present"),
}


def node_parameters(files: list[str], name: str, namespace: str) -> dict[str, Any]:
    """The ``ros__parameters`` of node ``name`` from ``files`` (later ones win).

    Entries under ``/**``, ``name``, ``/name`` and ``/namespace/name`` apply. They are passed
    to the node as one dict, which launch_ros keys by the node's full name, so that
    ``namespace:=...`` does not silently drop the name-keyed files.
    """
    fqn = "/".join(p for p in (namespace.strip("/"), name) if p)
    keys = ("/**", name, f"/{name}", f"/{fqn}")
    merged: dict[str, Any] = {}
    for path in files:
        with open(path, encoding="utf-8") as handle:
            data = yaml.safe_load(handle) or {}
        for key in keys:
            entry = data.get(key)
            if isinstance(entry, dict):
                merged.update(entry.get("ros__parameters") or {})
    return merged


def _true(value: str) -> bool:
    return value.strip().lower() in ("true", "1", "yes", "on")


def _give_up_after(name: str, exits_allowed: int) -> Any:
    """OnProcessExit callback: the exit after the last respawn stops the launch, exit code 1
    (``exits_allowed`` < 0: never)."""
    exits = [0]

    def on_exit(event: Any, context: LaunchContext) -> None:
        if context.is_shutdown:
            return  # stopped by launch (Ctrl-C, SIGTERM, another node giving up)
        exits[0] += 1
        if 0 <= exits_allowed < exits[0]:  # respawn_max_retries < 0: respawned forever
            # an exception in an event handler makes `launch` shut everything down, exit 1
            raise RuntimeError(
                f"{name} exited with code {event.returncode} ({exits[0]} exit(s), "
                f"respawn_max_retries {exits_allowed}): giving up, stopping all nodes")

    return on_exit


def _nodes(context: LaunchContext) -> list[Any]:
    def arg(key: str) -> str:
        return str(LaunchConfiguration(key).perform(context))

    config_dir = os.path.join(get_package_share_directory("reach_risk_ros"), "config")
    params_file = arg("params_file") or os.path.join(config_dir, "reach_risk.yaml")
    namespace = arg("namespace")
    respawn = _true(arg("respawn"))
    delay = float(arg("respawn_delay"))
    retries = int(arg("respawn_max_retries"))
    setpriv = shutil.which("setpriv") if _true(arg("die_with_launch")) else None
    actions: list[Any] = []
    for name in NODES:
        files = [os.path.join(config_dir, NODE_PARAM_FILES[name]), params_file]
        parameters = node_parameters(files, name, namespace)
        parameters["use_sim_time"] = _true(arg("use_sim_time"))
        node = Node(package="reach_risk_ros", executable=name, name=name, namespace=namespace,
                    output="screen", parameters=[parameters],
                    ros_arguments=["--log-level", arg("log_level")],
                    respawn=respawn, respawn_delay=delay, respawn_max_retries=retries,
                    prefix=f"{setpriv} --pdeathsig KILL --" if setpriv else None)
        actions.append(node)
        actions.append(RegisterEventHandler(OnProcessExit(
            target_action=node, on_exit=_give_up_after(name, retries if respawn else 0))))
    return actions


def generate_launch_description() -> LaunchDescription:
    """The three nodes, supervised (see the module docstring for the arguments)."""
    actions: list[Any] = [DeclareLaunchArgument(key, default_value=default,
                                                description=description)
                          for key, (default, description) in ARGUMENTS.items()]
    actions.append(OpaqueFunction(function=_nodes))
    return LaunchDescription(actions)
