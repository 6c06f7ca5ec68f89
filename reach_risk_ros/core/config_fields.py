"""Typed configuration objects built from flat name -> value mappings."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, TypeVar

T = TypeVar("T")


def config_from(cls: type[T], values: Mapping[str, Any], **overrides: Any) -> T:
    """An instance of the dataclass ``cls`` from the ``values`` named like its fields (fields
    missing from ``values`` keep their defaults, other names are ignored); ``overrides`` win.
    Node parameters (``ros/parameters.py``) and the ``sfrs_node`` section of config/sfrs.yaml
    (``monitor_config_from``) both build their configs this way."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    names = {f.name for f in dataclasses.fields(cls)}
    picked = {k: v for k, v in {**values, **overrides}.items() if k in names}
    return cls(**picked)
