"""The regression bags of ``bags/``: how each is made, so tests can regenerate and compare them.

Each bag is a simulated recording in highD format (written to CSV, read back) converted by
:func:`reach_risk_ros.offline.bagio.highd_bag.convert_recording`, exactly what the CLI commands in
``bags/README.md`` do (``reach-risk simulate ... --bag``). Nothing here is real highD data.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from reach_risk_ros.offline.bagio.errors import BagError
from reach_risk_ros.offline.bagio.highd_bag import (
    ConvertConfig,
    ConvertResult,
    choose_ego,
    convert_recording,
)
from reach_risk_ros.offline.highd.reader import read_recording, write_recording
from reach_risk_ros.offline.highd.road_frame import road_frame_tracks


@dataclass(frozen=True)
class RegressionBag:
    """One bag of ``bags/`` and the CLI command that regenerates it byte for byte."""

    name: str
    command: str
    kind: str  # "cutin" or "traffic"
    ego_speed_mps: float = 30.0
    cut_in_speed_mps: float = 25.0
    duration_s: float = 80.0
    seed: int = 7
    road_length_m: float = 2200.0
    bag_duration_s: float | None = None
    max_distance_m: float | None = None


def _cutin(vs: float) -> RegressionBag:
    """The paper's cut-in at ego speed 30 m/s and cut-in speed ``vs`` [m/s] (25: the crash,
    25.2: a near miss, 27 and 28: critical and safe)."""
    return RegressionBag(
        name=f"cutin_30_{vs}",
        kind="cutin",
        cut_in_speed_mps=float(vs),
        command=(
            f"reach-risk simulate cutin --ve 30 --vs {vs} --out /tmp/rr_cutin_30_{vs} "
            f"--bag bags/cutin_30_{vs} --force"
        ),
    )


REGRESSION_BAGS: dict[str, RegressionBag] = {
    b.name: b
    for b in (
        _cutin(25),
        _cutin(25.2),
        _cutin(27),
        _cutin(28),
        RegressionBag(
            name="highway_60s",
            kind="traffic",
            duration_s=80.0,
            seed=7,
            road_length_m=2200.0,
            bag_duration_s=60.0,
            max_distance_m=100.0,
            command=(
                "reach-risk simulate traffic --duration 80 --seed 7 --road-length 2200 "
                "--out /tmp/rr_highway_60s --bag bags/highway_60s --bag-duration 60 "
                "--max-distance 100 --force"
            ),
        ),
    )
}


def regenerate(name: str, bag_dir: Path, work_dir: Path, overwrite: bool = False) -> ConvertResult:
    """Regenerate regression bag ``name`` into ``bag_dir`` (CSV files go to ``work_dir``)."""
    from reach_risk_ros.offline.sim.cutin import EGO_ID, CutInConfig, simulate_cutin
    from reach_risk_ros.offline.sim.traffic import TrafficConfig, simulate_traffic

    spec = REGRESSION_BAGS.get(name)
    if spec is None:
        raise BagError(f"unknown regression bag {name!r}; known: {sorted(REGRESSION_BAGS)}")
    if spec.kind == "cutin":
        config = CutInConfig(
            ego_speed_mps=spec.ego_speed_mps, cut_in_speed_mps=spec.cut_in_speed_mps
        )
        write_recording(work_dir, simulate_cutin(config).recording)
        recording = read_recording(work_dir, config.recording_id)
        ego = EGO_ID
    elif spec.kind == "traffic":
        traffic = TrafficConfig(
            duration_s=spec.duration_s, seed=spec.seed, section_length_m=spec.road_length_m
        )
        write_recording(work_dir, simulate_traffic(traffic).recording)
        recording = read_recording(work_dir, traffic.recording_id)
        ego = choose_ego(road_frame_tracks(recording))
    else:
        raise BagError(f"unknown regression bag kind {spec.kind!r}")
    options = ConvertConfig(
        duration_s=spec.bag_duration_s, max_distance_m=spec.max_distance_m, overwrite=overwrite
    )
    return convert_recording(recording, ego, bag_dir, options)
