"""The effective SFRS settings as read-only ROS parameters (issue 15, item 6).

sfrs_node reads the grid, constraints, beta sets, belief and HSRS settings from its
``config_file`` (``reach_risk_ros.core.sfrs.config``), not from parameters. So that
``ros2 param dump`` / the parameter services show what the node really computes with, it
declares each effective value under the dotted name of its place in config/sfrs.yaml
(``grid.x_m.step``, ``constraints.max_acceleration.friction_circle_mps2``, ``betas.psrs-5beta``,
...), read-only, always with the value the core uses (``ignore_override``). A parameter
file that sets one of these names to another value is never used silently:

- with ``config_file`` empty (the settings come from the package's config/sfrs.yaml), it stops
  the node at start with both values (someone edited a parameter file expecting an effect);
- with ``config_file`` set, the file wins as documented and each differing parameter is
  logged once at start (``reach-risk run`` passes the shipped config/sfrs.yaml as the node's
  parameter file, whose values a deployment's own ``config_file`` overrides).
"""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from reach_risk_ros.core.errors import ReachRiskError
from reach_risk_ros.core.sfrs.config import METHODS, SfrsConfig

_AXES = ("x_m", "y_m", "vx_mps", "vy_mps", "ax_mps2", "ay_mps2")


def settings_parameters(settings: SfrsConfig) -> dict[str, Any]:
    """Dotted config/sfrs.yaml name -> effective value, for every setting the core uses
    (``betas.hsrs`` is always empty and has no parameter: an empty array has no type)."""
    g, c, b, h = settings.grid, settings.constraints, settings.belief, settings.hsrs
    params: dict[str, Any] = {}
    for axis in _AXES:
        spec = getattr(g, axis)
        params.update({f"grid.{axis}.min": spec.min, f"grid.{axis}.max": spec.max,
                       f"grid.{axis}.step": spec.step})
    params.update({
        "grid.dt_s": g.dt_s, "grid.steps": g.steps,
        "grid.position_rounding": g.position_rounding, "grid.input_cells": g.input_cells,
        "constraints.next_velocity_in_grid.enabled": c.next_velocity_in_grid,
        "constraints.max_acceleration.enabled": c.max_acceleration,
        "constraints.max_acceleration.friction_circle_mps2": c.friction_circle_mps2,
        "constraints.max_acceleration.power_per_mass_w_per_kg": c.power_per_mass_w_per_kg,
        "constraints.forward_motion.enabled": c.forward_motion,
        "constraints.forward_motion.min_speed_mps": c.min_speed_mps,
        "constraints.max_steering_angle.enabled": c.max_steering_angle,
        "constraints.max_steering_angle.max_heading_deg": c.max_heading_deg,
        "belief.window_steps": b.window_steps, "belief.floor": b.floor,
        "belief.time_tolerance_s": b.time_tolerance_s,
    })
    params.update({f"betas.{m}": [float(x) for x in settings.betas[m]]
                   for m in METHODS if settings.betas[m]})
    params.update({f"hsrs.{k}": getattr(h, k) for k in h.__dataclass_fields__})
    return params


def declare_settings(node: Node, settings: SfrsConfig, source: str,
                     explicit_file: bool) -> dict[str, Any]:
    """Declare every effective setting read-only with its effective value; a differing
    parameter override (a parameter file, ``-p``) raises ReachRiskError unless
    ``explicit_file`` (``config_file`` was set), then it is logged. Returns name -> value."""
    declared = settings_parameters(settings)
    # rclpy has no public accessor of the overrides a node was started with
    overrides = getattr(node, "_parameter_overrides", {})
    for name, value in declared.items():
        node.declare_parameter(name, value, ParameterDescriptor(
            description=f"effective SFRS setting from {source} (config_file); read-only",
            read_only=True), ignore_override=True)
        if name not in overrides:
            continue
        given = overrides[name].value
        if (given if isinstance(given, str) or not hasattr(given, "__iter__")
                else list(given)) == value:
            continue
        why = (f"parameter {name} is {given!r} but the SFRS settings come from {source} "
               f"(config_file), where it is {value!r}")
        if not explicit_file:
            raise ReachRiskError(f"{why}: edit that file or set config_file to yours (a "
                                 "parameter of this name is not read on its own)")
        node.get_logger().warning(f"{why}; not used (config_file wins)")
    return declared
