"""Grid layout, displacement rule, named admissibility constraints and the config file."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from reach_risk_ros.core.sfrs.config import (
    DEFAULT_CONFIG_PATH,
    Axis,
    ConstraintConfig,
    GridConfig,
    SfrsConfig,
    load_sfrs_config,
)
from reach_risk_ros.core.sfrs.errors import OutOfGridError, SfrsConfigError
from reach_risk_ros.core.sfrs.grid import SfrsGrid


def test_paper_grid_sizes(paper_grid: SfrsGrid) -> None:
    g = paper_grid
    assert (g.nx, g.ny, g.nvx, g.nvy) == (43, 9, 51, 26)
    assert g.n_states == 513162  # "around half a million states"
    assert g.nu == 63
    # one velocity cell per acceleration step
    assert g.shift_vx.tolist()[:: g.nay] == list(range(-5, 4))
    assert g.shift_vy.tolist()[: g.nay] == list(range(-3, 4))


def test_displacement_is_the_snapped_trapezoid(paper_grid: SfrsGrid) -> None:
    g = paper_grid
    for ivx in (0, 13, 50):
        for u in range(g.nu):
            vx = g.vx_values[ivx]
            vxn = vx + g.input_ax[u] * g.dt_s
            want = math.floor((vx + vxn) * g.dt_s / 2 / 2.0 + 0.5)
            assert int(g.disp_x[ivx, u]) == want
    # 30 m/s constant: 12 m = 6 cells; vy = 2.5 constant: 1 m = 1 cell
    ivx30 = int(np.argmin(abs(g.vx_values - 30.0)))
    u0 = 5 * g.nay + 3  # ax = 0, ay = 0
    assert g.input_ax[u0] == 0.0
    assert g.input_ay[u0] == 0.0
    assert int(g.disp_x[ivx30, u0]) == 6
    assert int(g.disp_y[g.nvy - 1, u0]) == 1


def _masks(grid: SfrsGrid) -> dict[str, np.ndarray]:
    c = grid.config
    vx_next = grid.vx_values[:, None] + grid.input_ax[None, :] * c.dt_s
    vy_next = grid.vy_values[:, None] + grid.input_ay[None, :] * c.dt_s
    return grid.constraint_masks(vx_next, vy_next, grid.shift_vx.numpy(), grid.shift_vy.numpy())


def _u(grid: SfrsGrid, ax: float, ay: float) -> int:
    return int(np.flatnonzero((grid.input_ax == ax) & (grid.input_ay == ay))[0])


def test_named_constraints_bind_where_documented(paper_grid: SfrsGrid) -> None:
    g = paper_grid
    masks = _masks(g)
    assert set(masks) == {
        "next_velocity_in_grid", "max_acceleration", "forward_motion", "max_steering_angle"
    }
    ivx20, ivx40 = 0, g.nvx - 1
    iy_mid = 12  # vy = -0.1
    # velocity axes: braking at 20 m/s leaves them, accelerating at 40 m/s too
    assert not masks["next_velocity_in_grid"][ivx20, iy_mid, _u(g, -1.0, 0.0)]
    assert not masks["next_velocity_in_grid"][ivx40, iy_mid, _u(g, 1.0, 0.0)]
    assert masks["next_velocity_in_grid"][ivx20, iy_mid, _u(g, 1.0, 0.0)]
    # friction circle 5 m/s^2: full braking while steering is excluded
    assert not masks["max_acceleration"][25, iy_mid, _u(g, -5.0, 0.5)]
    assert masks["max_acceleration"][25, iy_mid, _u(g, -5.0, 0.0)]
    # power 90 W/kg: 3 m/s^2 allowed at 20 m/s and 30 m/s, not at 40 m/s
    assert masks["max_acceleration"][ivx20, iy_mid, _u(g, 3.0, 0.0)]
    assert not masks["max_acceleration"][ivx40, iy_mid, _u(g, 3.0, 0.0)]
    assert masks["max_acceleration"][ivx40, iy_mid, _u(g, 2.0, 0.0)]
    # heading 5 deg: at 20 m/s, vy' = 2.5 is 7.1 deg -> only allowed when turning back
    ivy_top = g.nvy - 1  # 2.5 m/s
    ivy_18 = 21  # vy = 1.7
    assert math.isclose(g.vy_values[ivy_18], 1.7)
    assert not masks["max_steering_angle"][ivx20, ivy_18, _u(g, 0.0, 1.0)]  # -> 2.1 m/s
    assert masks["max_steering_angle"][ivx20, ivy_top, _u(g, 0.0, -0.5)]  # turning back
    assert masks["max_steering_angle"][ivx40, ivy_18, _u(g, 0.0, 1.0)]  # 3.0 deg at 40 m/s
    # forward motion cannot bind on 20..40 m/s; on a slow grid it does
    assert masks["forward_motion"].all()
    slow = SfrsGrid(GridConfig(vx_mps=Axis(0.0, 4.0, 0.4)),
                    ConstraintConfig(power_per_mass_w_per_kg=1e9))
    slow_mask = _masks(slow)["forward_motion"]
    assert not slow_mask[2, iy_mid, _u(slow, -1.0, 0.0)]  # 0.8 -> 0.4 < 0.5 m/s
    assert slow_mask[3, iy_mid, _u(slow, -1.0, 0.0)]  # 1.2 -> 0.8 m/s
    # the combined table is the conjunction
    combined = np.ones_like(masks["forward_motion"])
    for m in masks.values():
        combined &= m
    assert (combined.reshape(g.nw, g.nu) == g.admissible_np).all()
    assert g.admissible_keeps_velocity


def test_constraints_that_leave_no_input_are_rejected() -> None:
    with pytest.raises(SfrsConfigError, match="no admissible input"):
        SfrsGrid(constraints=ConstraintConfig(friction_circle_mps2=0.1))


def test_input_steps_must_be_whole_velocity_cells() -> None:
    with pytest.raises(SfrsConfigError, match="whole velocity cells"):
        SfrsGrid(GridConfig(ax_mps2=Axis(-5.0, 3.0, 0.5)))


def test_initial_state_interpolates_velocity(paper_grid: SfrsGrid) -> None:
    state = paper_grid.initial_state(30.1, 0.0)
    assert len(state.indices) == 4
    assert sum(state.weights) == pytest.approx(1.0, abs=1e-15)
    decoded = [tuple(int(v) for v in paper_grid.decompose(torch.tensor(i)))
               for i in state.indices]
    assert all((paper_grid.x_values[d[0]], paper_grid.y_values[d[1]]) == (0.0, 0.0)
               for d in decoded)
    mean_vx = sum(w * paper_grid.vx_values[d[2]] for d, w in zip(decoded, state.weights,
                                                                 strict=True))
    mean_vy = sum(w * paper_grid.vy_values[d[3]] for d, w in zip(decoded, state.weights,
                                                                 strict=True))
    assert mean_vy == pytest.approx(0.0, abs=1e-12)
    assert mean_vx == pytest.approx(30.1, abs=1e-12)
    on_grid = paper_grid.initial_state(30.0, 0.1)
    assert on_grid.weights == (1.0,)
    with pytest.raises(OutOfGridError, match=r"vx = 15\.000"):
        paper_grid.initial_state(15.0, 0.0)
    with pytest.raises(OutOfGridError, match="vy"):
        paper_grid.initial_state(30.0, math.nan)


def test_config_file_gives_the_defaults() -> None:
    settings = load_sfrs_config(DEFAULT_CONFIG_PATH)
    # The shipped file deliberately uses mean-offset cells and bounded inputs (config/sfrs.yaml,
    # issue 13); the dataclass
    # default stays the paper's nearest-cell snapping, the paper's formulation.
    assert settings.grid == dataclasses.replace(GridConfig(), position_rounding="mean_offset",
                                                input_cells="bounded")
    assert settings.constraints == ConstraintConfig()
    assert settings.betas == SfrsConfig().betas
    assert settings.node["method"] == "psrs-5beta"
    assert settings.betas_for("psrs-3beta") == (0.5, 1.0, 2.0)
    with pytest.raises(SfrsConfigError, match="unknown SFRS method"):
        settings.betas_for("psrs-7beta")


def test_bad_config_files_are_named(tmp_path: object) -> None:
    from pathlib import Path

    path = Path(str(tmp_path)) / "broken.yaml"
    path.write_text("grid: [1, 2\n")
    with pytest.raises(SfrsConfigError, match="not valid YAML"):
        load_sfrs_config(path)
    text = DEFAULT_CONFIG_PATH.read_text().replace("step: 0.4}", "step: 0.0}")
    path.write_text(text)
    with pytest.raises(SfrsConfigError, match="vx_mps"):
        load_sfrs_config(path)
    with pytest.raises(SfrsConfigError, match="cannot read"):
        load_sfrs_config(Path(str(tmp_path)) / "missing.yaml")


def test_axis_validation() -> None:
    with pytest.raises(SfrsConfigError, match="multiple of step"):
        Axis(0.0, 1.0, 0.3).validate("x_m")
    assert dataclasses.replace(Axis(0.0, 1.0, 0.25)).size == 5


def test_position_rounding_is_validated(tmp_path: object) -> None:
    from pathlib import Path

    path = Path(str(tmp_path)) / "rounding.yaml"
    path.write_text(DEFAULT_CONFIG_PATH.read_text().replace(
        "position_rounding: mean_offset", "position_rounding: stochastic"))
    with pytest.raises(SfrsConfigError, match="position_rounding must be one of"):
        load_sfrs_config(path)
    split = SfrsGrid(dataclasses.replace(GridConfig(), position_rounding="split"))
    ivx30 = 25  # 30 m/s, ax = 0: 12 m = exactly 6 cells, nothing to share
    u0 = 5 * split.nay + 3
    assert (int(split.disp_x[ivx30, u0]), float(split.frac_x[ivx30, u0])) == (6, 0.0)
    # vy = 0.9 constant: 0.36 m -> 0 cells + 36 % one cell further
    ivy = 17
    assert math.isclose(split.vy_values[ivy], 0.9)
    assert int(split.disp_y[ivy, u0]) == 0
    assert float(split.frac_y[ivy, u0]) == pytest.approx(0.36, abs=1e-12)
