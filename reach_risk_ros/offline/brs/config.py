"""The offline-solve configuration (``brs_compute`` section of config/brs.yaml)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import yaml

from reach_risk_ros.core.brs.errors import BrsConfigError
from reach_risk_ros.core.brs.grid import Grid
from reach_risk_ros.offline.brs.bounds import AppendixRanges, InputBounds, derive_input_bounds
from reach_risk_ros.offline.brs.dynamics import SPEED_BOUNDARIES, RelativeProblem
from reach_risk_ros.offline.brs.solver import SolverConfig

STORAGE_DTYPES: tuple[str, ...] = ("float16", "float32")
SCHEME_TEXT: dict[str, str] = {
    "lf": "ENO2 + Lax-Friedrichs, TVD-RK, min with target (BRT)",
    "sl_speed": "Strang split: ENO2 + Lax-Friedrichs on x, y, psi; semi-Lagrangian speed step; "
    "min with target (BRT)",
}
GRID_KEYS: tuple[str, ...] = ("x_rel_m", "y_rel_m", "psi_rel_deg", "v_ego_mps", "v_sur_mps")


@dataclass(frozen=True)
class BrsConfig:
    """Everything that determines a value table (metadata of the table file)."""

    grid: Grid  # stored grid, psi in rad
    pad_cells: tuple[tuple[int, int], ...]  # (below, above) extra nodes per axis
    l_r_m: float
    l_f_m: float
    vehicle_length_m: float
    vehicle_width_m: float
    speed_boundary: str
    ranges: AppendixRanges
    horizon_s: float
    solver: SolverConfig
    storage_dtype: str = "float16"

    def __post_init__(self) -> None:
        if self.speed_boundary not in SPEED_BOUNDARIES:
            raise BrsConfigError(f"speed_boundary must be one of {SPEED_BOUNDARIES}")
        if self.storage_dtype not in STORAGE_DTYPES:
            raise BrsConfigError(f"storage_dtype must be one of {STORAGE_DTYPES}")
        if len(self.pad_cells) != 5 or any(min(p) < 0 or len(p) != 2 for p in self.pad_cells):
            raise BrsConfigError(f"pad_cells must be 5 pairs of ints >= 0, got {self.pad_cells}")
        if not (self.horizon_s > 0 and self.vehicle_length_m > 0 and self.vehicle_width_m > 0):
            raise BrsConfigError("horizon and vehicle size must be > 0")

    @property
    def bounds(self) -> InputBounds:
        """Input bounds derived from the Appendix ranges."""
        return derive_input_bounds(self.ranges, self.l_r_m)

    @property
    def compute_grid(self) -> Grid:
        """The grid actually solved on (stored grid plus padding)."""
        return self.grid.pad_axes(self.pad_cells)

    def problem(self) -> RelativeProblem:
        """The HJI problem on the compute grid."""
        return RelativeProblem(self.bounds, self.compute_grid, self.speed_boundary)

    def metadata(self) -> dict[str, Any]:
        """JSON-serialisable description (stored in the table, used for fingerprints)."""
        b = self.bounds
        return {
            "grid": self.grid.as_dict(),
            "axes": ["x_rel [m]", "y_rel [m]", "psi_rel [rad]", "v_ego [m/s]", "v_sur [m/s]"],
            "pad_cells": [list(p) for p in self.pad_cells],
            "dynamics": {
                "model": "paper section 4.2: ego bicycle (beta, a_ego), surrounding unicycle",
                "l_r_m": self.l_r_m,
                "l_f_m": self.l_f_m,
                "vehicle_length_m": self.vehicle_length_m,
                "vehicle_width_m": self.vehicle_width_m,
                "speed_boundary": self.speed_boundary,
                "target": "ego-axis separating-axis overlap of two boxes (conservative)",
            },
            "appendix_ranges": asdict(self.ranges),
            "bounds": {
                **b.as_dict(),
                "beta_max_rule": "asin(min(1, a_lat_max * l_r / v_ego^2))",
                "omega_max_rule": "a_lat_max / v_sur",
                "beta_max_at_v_min_rad": b.beta_max(self.grid.lo[3]),
                "beta_max_at_v_max_rad": b.beta_max(self.grid.hi[3]),
                "omega_max_at_v_min_radps": b.omega_max(self.grid.lo[4]),
                "omega_max_at_v_max_radps": b.omega_max(self.grid.hi[4]),
            },
            "horizon_s": self.horizon_s,
            "solver": {
                **self.solver.as_dict(),
                "scheme_text": SCHEME_TEXT[self.solver.scheme],
            },
            "storage_dtype": self.storage_dtype,
        }


def _triple(section: dict[str, Any], key: str) -> tuple[float, float, float]:
    value = section.get(key)
    if not (isinstance(value, list) and len(value) == 3):
        raise BrsConfigError(f"grid.{key} must be [lo, hi, step], got {value!r}")
    return float(value[0]), float(value[1]), float(value[2])


def _pads(grid_raw: dict[str, Any]) -> tuple[tuple[int, int], ...]:
    """(below, above) padding per axis from ``pad_cells_below`` / ``pad_cells_above``."""
    below = grid_raw.get("pad_cells_below", [0] * 5)
    above = grid_raw.get("pad_cells_above", [0] * 5)
    if not (isinstance(below, list) and isinstance(above, list)):
        raise BrsConfigError("grid.pad_cells_below / _above must be lists of 5 integers")
    if len(below) != 5 or len(above) != 5:
        raise BrsConfigError(f"grid.pad_cells_below / _above need 5 entries: {below}, {above}")
    return tuple((int(b), int(a)) for b, a in zip(below, above, strict=True))


def _godunov_axis(value: Any) -> int | None:
    """``solver.godunov_axis`` of the YAML: -1 (none; ROS parameter files have no null) or an
    axis index."""
    axis = int(value)
    return None if axis < 0 else axis


def config_from_dict(raw: dict[str, Any]) -> BrsConfig:
    """Build a ``BrsConfig`` from the ``brs_compute.ros__parameters`` mapping."""
    try:
        grid_raw = raw["grid"]
        dyn = raw["dynamics"]
        rng = raw["appendix_ranges"]
        sol = raw["solver"]
        triples = [_triple(grid_raw, k) for k in GRID_KEYS]
        scale = [1.0, 1.0, math.pi / 180.0, 1.0, 1.0]
        grid = Grid.from_steps(
            tuple(t[0] * s for t, s in zip(triples, scale, strict=True)),
            tuple(t[1] * s for t, s in zip(triples, scale, strict=True)),
            tuple(t[2] * s for t, s in zip(triples, scale, strict=True)),
        )
        return BrsConfig(
            grid=grid,
            pad_cells=_pads(grid_raw),
            l_r_m=float(dyn["l_r_m"]),
            l_f_m=float(dyn["l_f_m"]),
            vehicle_length_m=float(dyn["vehicle_length_m"]),
            vehicle_width_m=float(dyn["vehicle_width_m"]),
            speed_boundary=str(dyn["speed_boundary"]),
            ranges=AppendixRanges(
                ax_min=float(rng["ax_min_mps2"]),
                ax_max=float(rng["ax_max_mps2"]),
                ay_max=float(rng["ay_max_mps2"]),
                vx_min=float(rng["vx_min_mps"]),
                vx_max=float(rng["vx_max_mps"]),
                vy_max=float(rng["vy_max_mps"]),
            ),
            horizon_s=float(raw["horizon_s"]),
            solver=SolverConfig(
                cfl=float(sol["cfl"]),
                integrator=str(sol["integrator"]),
                dtype=str(sol["dtype"]),
                device=str(sol["device"]),
                compile=bool(sol.get("compile", False)),
                checkpoint_every_steps=int(sol.get("checkpoint_every_steps", 0)),
                scheme=str(sol.get("scheme", "lf")),
                godunov_axis=_godunov_axis(sol.get("godunov_axis", -1)),
            ),
            storage_dtype=str(raw.get("storage_dtype", "float16")),
        )
    except KeyError as err:
        raise BrsConfigError(f"missing BRS setting {err}") from err
    except (TypeError, ValueError) as err:
        raise BrsConfigError(f"bad BRS setting: {err}") from err


def load_config(path: Path) -> BrsConfig:
    """Read ``brs_compute.ros__parameters`` of a YAML file (config/brs.yaml)."""
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as err:
        raise BrsConfigError(f"cannot read BRS config {path}: {err}") from err
    try:
        raw = doc["brs_compute"]["ros__parameters"]
    except (KeyError, TypeError) as err:
        raise BrsConfigError(
            f"{path} has no brs_compute.ros__parameters section (see config/brs.yaml)"
        ) from err
    return config_from_dict(raw)
