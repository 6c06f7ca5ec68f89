"""SFRS settings: frozen dataclasses loaded from ``config/sfrs.yaml``."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from reach_risk_ros.core import resources
from reach_risk_ros.core.sfrs.errors import SfrsConfigError

#: config/sfrs.yaml of the package (core/resources.py: source tree, install prefix, ament index)
DEFAULT_CONFIG_PATH = resources.config_path("sfrs.yaml")
METHODS = ("hsrs", "psrs", "psrs-3beta", "psrs-5beta")
ROUNDINGS = ("nearest", "split", "mean_offset")
#: ``grid.input_cells`` values
INPUT_CELLS = ("open", "bounded")


@dataclass(frozen=True)
class Axis:
    """One grid axis: values min, min + step, ..., max (inclusive)."""

    min: float
    max: float
    step: float

    @property
    def size(self) -> int:
        """Number of values."""
        return round((self.max - self.min) / self.step) + 1

    def value(self, index: int) -> float:
        """Value at an index."""
        return self.min + index * self.step

    def validate(self, name: str) -> None:
        """Raise SfrsConfigError unless the axis is a proper ascending range."""
        if not (math.isfinite(self.min) and math.isfinite(self.max) and self.step > 0):
            raise SfrsConfigError(f"grid axis {name}: need finite min/max and step > 0")
        span = (self.max - self.min) / self.step
        if span < 0 or abs(span - round(span)) > 1e-9:
            raise SfrsConfigError(f"grid axis {name}: (max - min) must be a multiple of step")


@dataclass(frozen=True)
class GridConfig:
    """State and input discretisation (docs/design.md, "Grids and numbers")."""

    x_m: Axis = Axis(-4.0, 80.0, 2.0)
    y_m: Axis = Axis(-4.0, 4.0, 1.0)
    vx_mps: Axis = Axis(20.0, 40.0, 0.4)
    vy_mps: Axis = Axis(-2.5, 2.5, 0.2)
    ax_mps2: Axis = Axis(-5.0, 3.0, 1.0)
    ay_mps2: Axis = Axis(-1.5, 1.5, 0.5)
    dt_s: float = 0.4
    steps: int = 5
    #: "nearest" (the paper's formulation: snap to the nearest cell) or "split" (share the
    #: mass between the two neighbouring cells of each axis with linear weights, which keeps
    #: the mean position)
    position_rounding: str = "nearest"
    #: "open" (outer input cells to +-inf) or "bounded" (half a step beyond the extreme inputs)
    input_cells: str = "open"


@dataclass(frozen=True)
class ConstraintConfig:
    """Named admissibility constraints and their values (see config/sfrs.yaml)."""

    next_velocity_in_grid: bool = True
    max_acceleration: bool = True
    friction_circle_mps2: float = 5.0
    power_per_mass_w_per_kg: float = 90.0
    forward_motion: bool = True
    min_speed_mps: float = 0.5
    max_steering_angle: bool = True
    max_heading_deg: float = 5.0


@dataclass(frozen=True)
class BeliefConfig:
    """Confidence belief settings (eq. beta_update)."""

    window_steps: int = 2
    floor: float = 1e-4
    time_tolerance_s: float = 0.1


@dataclass(frozen=True)
class HsrsConfig:
    """Heuristics of the HSRS input transition matrix Gamma (see config/sfrs.yaml)."""

    keep_probability: float = 0.6
    magnitude_scale: float = 1.0
    change_scale: float = 1.0
    ax_scale_mps2: float = 1.0
    ay_scale_mps2: float = 0.5


def _default_betas() -> dict[str, tuple[float, ...]]:
    return {
        "hsrs": (),
        "psrs": (1.0,),
        "psrs-3beta": (0.5, 1.0, 2.0),
        "psrs-5beta": (1.0 / 3.0, 0.5, 1.0, 2.0, 3.0),
    }


@dataclass(frozen=True)
class SfrsConfig:
    """Everything the SFRS core needs, plus the node's scalar parameters."""

    grid: GridConfig = GridConfig()
    constraints: ConstraintConfig = ConstraintConfig()
    betas: dict[str, tuple[float, ...]] = field(default_factory=_default_betas)
    belief: BeliefConfig = BeliefConfig()
    hsrs: HsrsConfig = HsrsConfig()
    node: dict[str, Any] = field(default_factory=dict)

    def betas_for(self, method: str) -> tuple[float, ...]:
        """The beta set of a method (empty for hsrs)."""
        if method not in METHODS:
            raise SfrsConfigError(f"unknown SFRS method {method!r}; expected one of {METHODS}")
        return self.betas[method]


def _axis(raw: dict[str, Any], name: str) -> Axis:
    try:
        axis = Axis(float(raw[name]["min"]), float(raw[name]["max"]), float(raw[name]["step"]))
    except (KeyError, TypeError, ValueError) as err:
        raise SfrsConfigError(f"grid.{name}: need min, max, step numbers ({err})") from err
    axis.validate(name)
    return axis


def settings_from_dict(raw: dict[str, Any]) -> SfrsConfig:
    """Build and validate settings from ``sfrs_node.ros__parameters`` of the YAML document."""
    try:
        g = raw["grid"]
        grid = GridConfig(
            **{n: _axis(g, n) for n in ("x_m", "y_m", "vx_mps", "vy_mps", "ax_mps2", "ay_mps2")},
            dt_s=float(g["dt_s"]),
            steps=int(g["steps"]),
            position_rounding=str(g.get("position_rounding", "nearest")),
            input_cells=str(g.get("input_cells", "open")),
        )
        c = raw["constraints"]
        constraints = ConstraintConfig(
            next_velocity_in_grid=bool(c["next_velocity_in_grid"]["enabled"]),
            max_acceleration=bool(c["max_acceleration"]["enabled"]),
            friction_circle_mps2=float(c["max_acceleration"]["friction_circle_mps2"]),
            power_per_mass_w_per_kg=float(c["max_acceleration"]["power_per_mass_w_per_kg"]),
            forward_motion=bool(c["forward_motion"]["enabled"]),
            min_speed_mps=float(c["forward_motion"]["min_speed_mps"]),
            max_steering_angle=bool(c["max_steering_angle"]["enabled"]),
            max_heading_deg=float(c["max_steering_angle"]["max_heading_deg"]),
        )
        betas = {m: tuple(float(b) for b in raw["betas"].get(m, ())) for m in METHODS}
        b = raw["belief"]
        belief = BeliefConfig(
            window_steps=int(b["window_steps"]),
            floor=float(b["floor"]),
            time_tolerance_s=float(b["time_tolerance_s"]),
        )
        h = raw["hsrs"]
        hsrs = HsrsConfig(**{k: float(h[k]) for k in HsrsConfig.__dataclass_fields__})
    except (KeyError, TypeError, ValueError) as err:
        raise SfrsConfigError(f"SFRS config: missing or malformed entry {err}") from err
    scalars = (bool, int, float, str)
    node = {k: v for k, v in raw.items() if isinstance(v, scalars)}
    settings = SfrsConfig(grid, constraints, betas, belief, hsrs, node)
    validate_settings(settings)
    return settings


def validate_settings(settings: SfrsConfig) -> None:
    """Raise SfrsConfigError on values the SFRS cannot work with."""
    g = settings.grid
    if not (g.dt_s > 0 and g.steps >= 1):
        raise SfrsConfigError("grid: dt_s must be > 0 and steps >= 1")
    if g.position_rounding not in ROUNDINGS:
        raise SfrsConfigError(f"grid.position_rounding must be one of {ROUNDINGS}")
    if g.input_cells not in INPUT_CELLS:
        raise SfrsConfigError(f"grid.input_cells must be one of {INPUT_CELLS}")
    for name, m in (("psrs", "psrs"), ("psrs-3beta", "psrs-3beta"), ("psrs-5beta", "psrs-5beta")):
        betas = settings.betas[m]
        if not betas or any(not (b > 0 and math.isfinite(b)) for b in betas):
            raise SfrsConfigError(f"betas.{name}: need at least one finite beta > 0")
    if settings.betas["hsrs"]:
        raise SfrsConfigError("betas.hsrs must be empty: HSRS uses no predictor")
    b = settings.belief
    if b.window_steps < 1 or not (0.0 <= b.floor < 0.2) or b.time_tolerance_s <= 0:
        raise SfrsConfigError("belief: window_steps >= 1, 0 <= floor < 0.2, tolerance > 0")
    if not 0.0 <= settings.hsrs.keep_probability <= 1.0:
        raise SfrsConfigError("hsrs.keep_probability must lie in [0, 1]")
    if min(settings.hsrs.magnitude_scale, settings.hsrs.change_scale) <= 0:
        raise SfrsConfigError("hsrs: magnitude_scale and change_scale must be > 0")


def load_sfrs_config(path: str | Path | None = None) -> SfrsConfig:
    """Read ``path`` (default: the package's config/sfrs.yaml, ``core.resources``) into
    validated settings."""
    if path:
        file = Path(path)
    else:
        try:
            file = resources.config_file("sfrs.yaml")
        except resources.ResourceNotFoundError as err:
            raise SfrsConfigError(str(err)) from err
    try:
        raw = yaml.safe_load(file.read_text())
    except OSError as err:
        raise SfrsConfigError(f"cannot read SFRS config {file}: {err}") from err
    except yaml.YAMLError as err:
        raise SfrsConfigError(f"SFRS config {file} is not valid YAML: {err}") from err
    try:
        params = raw["sfrs_node"]["ros__parameters"]
    except (KeyError, TypeError) as err:
        raise SfrsConfigError(
            f"SFRS config {file}: expected sfrs_node: ros__parameters: ... at the top"
        ) from err
    if not isinstance(params, dict):
        raise SfrsConfigError(f"SFRS config {file}: ros__parameters must be a mapping")
    try:
        return settings_from_dict(params)
    except SfrsConfigError as err:
        raise SfrsConfigError(f"SFRS config {file}: {err} (compare config/sfrs.yaml)") from err
