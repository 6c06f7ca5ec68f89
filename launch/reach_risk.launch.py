"""Start the three reach_risk_ros nodes in a full ROS 2 Jazzy install.

Each node loads its own parameter file (config/brs.yaml, predictor.yaml, sfrs.yaml), then the
system file (config/reach_risk.yaml or params_file:=...), exactly as `reach-risk run` does.

    ros2 launch reach_risk_ros reach_risk.launch.py [use_sim_time:=true] [params_file:=...]

The `launch` packages are not available as wheels on the development platform, so this file is
not run there (`reach-risk run` does the same job); it is installed by setup.py and its node
list is checked against the launcher's by test/test_launch_file.py.
"""

from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

NODES = ("brs_gate_node", "predictor_node", "sfrs_node")
NODE_PARAM_FILES = {
    "brs_gate_node": "brs.yaml", "predictor_node": "predictor.yaml", "sfrs_node": "sfrs.yaml",
}


def generate_launch_description() -> LaunchDescription:
    """The three nodes with config/reach_risk.yaml, optionally on simulated time."""
    config_dir = os.path.join(get_package_share_directory("reach_risk_ros"), "config")
    default_params = os.path.join(config_dir, "reach_risk.yaml")
    params_file = LaunchConfiguration("params_file")
    use_sim_time = LaunchConfiguration("use_sim_time")
    actions = [
        DeclareLaunchArgument("params_file", default_value=default_params,
                              description="ROS parameter file of the three nodes"),
        DeclareLaunchArgument("use_sim_time", default_value="false",
                              description="follow /clock (bag replays)"),
    ]
    for name in NODES:
        actions.append(Node(package="reach_risk_ros", executable=name, name=name, output="screen",
                            parameters=[os.path.join(config_dir, NODE_PARAM_FILES[name]),
                                        params_file, {"use_sim_time": use_sim_time}]))
    return LaunchDescription(actions)
