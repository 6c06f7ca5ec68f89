"""Declarative node parameters: one table per node, declared in one call (issue 17, item 4).

A node lists its parameters as :class:`Param` rows (name, default, description, range,
choices, read-only) and calls :func:`declare_table`, which declares each with a
``ParameterDescriptor`` and returns the values by name; :func:`config_from` builds a typed
config dataclass from the values whose names are its fields. The type of a parameter is the
type of its default (rclpy refuses a value of another type at start). Every parameter is
read-only except ``warn_throttle_s`` (:mod:`reach_risk_ros.ros.writable`).

The rows every node shares are built by :func:`topic_params`, :data:`EXPECTED_FRAME_ID`
(default ``road``) and :data:`DEVICE`; the staleness limits by
:func:`reach_risk_ros.ros.diagnostics.declare_input_limits`.
``test/nodes/test_parameter_defaults.py`` checks every default against the shipped YAML files.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node

from reach_risk_ros.core.config_fields import config_from
from reach_risk_ros.core.errors import ConfigError

Value = bool | int | float | str
__all__ = ["DEVICE", "EXPECTED_FRAME_ID", "Param", "config_from", "declare_table",
           "topic_params"]


@dataclass(frozen=True)
class Param:
    """One parameter: ``range`` (inclusive, for int and float defaults) and ``choices`` (for
    str defaults) are checked at start; a value outside stops the node with a ConfigError."""

    name: str
    default: Value
    description: str
    range: tuple[float, float] | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = True

    def descriptor(self) -> ParameterDescriptor:
        """The ROS descriptor: description (with the choices), read-only flag, range."""
        text = self.description
        if self.choices:
            text += f" (one of {', '.join(self.choices)})"
        descriptor = ParameterDescriptor(description=text, read_only=self.read_only)
        if self.range is not None and isinstance(self.default, bool):
            raise ConfigError(f"parameter {self.name}: a range needs a number default")
        if self.range is not None and isinstance(self.default, int):
            descriptor.integer_range = [IntegerRange(
                from_value=int(self.range[0]), to_value=int(self.range[1]), step=1)]
        elif self.range is not None:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(self.range[0]), to_value=float(self.range[1]))]
        return descriptor


def declare_table(node: Node, table: Sequence[Param]) -> dict[str, Any]:
    """Declare every row of ``table`` on ``node``; the values by name.

    rclpy itself refuses an override outside a range ("not within" the descriptor's range);
    a str outside ``choices`` raises ConfigError here, naming the parameter and the choices.
    """
    values: dict[str, Any] = {}
    for param in table:
        value = node.declare_parameter(param.name, param.default, param.descriptor()).value
        if param.choices and value not in param.choices:
            raise ConfigError(f"parameter {param.name} = {value!r} is not one of "
                              f"{', '.join(param.choices)}")
        values[param.name] = value
    return values


def topic_params(*names: str, **described: str) -> list[Param]:
    """``<name>_topic`` rows, default ``/<name>``, read-only; ``described`` gives a row its
    own description (default: "topic /<name>")."""
    return [Param(f"{name}_topic", f"/{name}", described.get(name, f"topic /{name}"))
            for name in names]


#: The frame every input must carry (empty: any). What a node does with another frame is
#: in its own docstring; each counts it on /diagnostics and logs it, throttled.
EXPECTED_FRAME_ID = Param(
    "expected_frame_id", "road",
    "frame_id the inputs must carry (empty: any); an input in another frame is not used")
DEVICE = Param("device", "cpu", "torch device (cpu, cuda, cuda:N)")
