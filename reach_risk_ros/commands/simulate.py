"""``reach-risk simulate cutin | sweep | traffic``: the project's own highD-format traffic.

Every recording written here is simulated (highD itself is licensed and not shipped); the
files follow the real highD format so that ``convert-highd`` and the predictor's trainer read
them exactly as they would read highD.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from reach_risk_ros.cli import print_json


def register(subparsers: Any) -> None:
    """Add ``simulate`` and its sub-subcommands to the ``reach-risk`` parser."""
    parser = subparsers.add_parser(
        "simulate", help="simulate highD-format traffic (cut-in, cut-in sweep, naturalistic)"
    )
    sub = parser.add_subparsers(dest="simulate_command", metavar="SCENARIO", required=True)

    cutin = sub.add_parser("cutin", help="the paper's cut-in scenario -> highD CSV files")
    cutin.add_argument("--ve", type=float, default=30.0, help="ego initial speed [m/s]")
    cutin.add_argument("--vs", type=float, default=25.0, help="cut-in vehicle initial speed [m/s]")
    cutin.add_argument("--out", type=Path, required=True, help="output directory")
    cutin.add_argument("--recording", type=int, default=1, help="highD recording id (XX_)")
    cutin.add_argument("--duration", type=float, default=10.0, help="simulated time [s]")
    cutin.add_argument(
        "--reaction-time", type=float, default=1.0, help="ego perception-reaction time [s]"
    )
    _bag_arguments(cutin, default_ego=None)
    cutin.add_argument("--json", action="store_true", help="print one JSON object")
    cutin.set_defaults(func=_run_cutin)

    sweep = sub.add_parser("sweep", help="cut-in over v_e, v_s in 20..35 m/s (16 x 16)")
    sweep.add_argument("--out", type=Path, required=True, help="output directory")
    sweep.add_argument("--min-speed", type=int, default=20, help="lowest speed [m/s]")
    sweep.add_argument("--max-speed", type=int, default=35, help="highest speed [m/s]")
    sweep.add_argument("--json", action="store_true", help="print one JSON object")
    sweep.set_defaults(func=_run_sweep)

    traffic = sub.add_parser("traffic", help="naturalistic 2 x 3-lane highway -> highD CSV")
    traffic.add_argument("--duration", type=float, required=True, help="simulated time [s]")
    traffic.add_argument("--seed", type=int, required=True, help="random seed")
    traffic.add_argument("--out", type=Path, required=True, help="output directory")
    traffic.add_argument("--recording", type=int, default=1, help="highD recording id (XX_)")
    traffic.add_argument("--noise", action="store_true",
                         help="add tracking noise N(0, sigma^2) to the positions (highD size)")
    traffic.add_argument("--noise-sigma", type=float, default=0.05,
                         help="sigma of --noise [m] (default 0.05: highD's typical error < 0.1 m)")
    traffic.add_argument(
        "--plot", type=Path, default=None, help="write kinematics histograms to this PNG"
    )
    traffic.add_argument(
        "--road-length", type=float, default=420.0, help="recorded section length [m]"
    )
    traffic.add_argument("--flow", type=float, default=1100.0, help="inflow per lane [vehicles/h]")
    traffic.add_argument("--offcentre-share", type=float, default=0.0,
                         help="share of vehicles that keep their lane with a persistent lateral "
                              "offset from its centre, up to 1.75 m (default 0: none)")
    _bag_arguments(traffic, default_ego="auto")
    traffic.add_argument("--json", action="store_true", help="print one JSON object")
    traffic.set_defaults(func=_run_traffic)


def _bag_arguments(parser: argparse.ArgumentParser, default_ego: str | None) -> None:
    group = parser.add_argument_group(
        "bag", "also convert the written files to a bag (same code as convert-highd)"
    )
    group.add_argument("--bag", type=Path, default=None, help="bag directory to write")
    if default_ego is not None:
        group.add_argument("--ego", default=default_ego, help="ego track id or 'auto'")
    group.add_argument("--bag-duration", type=float, default=None, help="bag length [s]")
    group.add_argument(
        "--max-distance", type=float, default=None, help="objects within this x distance [m]"
    )
    group.add_argument("--force", action="store_true", help="replace an existing bag")


def _write_bag(args: argparse.Namespace, ego: int | str) -> dict[str, Any]:
    """Read the files just written back (as convert-highd would) and convert them."""
    from reach_risk_ros.offline.bagio.highd_bag import (
        ConvertConfig,
        choose_ego,
        convert_recording,
    )
    from reach_risk_ros.offline.highd.reader import read_recording
    from reach_risk_ros.offline.highd.road_frame import road_frame_tracks

    recording = read_recording(args.out, args.recording)
    ego_id = choose_ego(road_frame_tracks(recording)) if ego == "auto" else int(ego)
    result = convert_recording(
        recording,
        ego_id,
        args.bag,
        ConvertConfig(
            duration_s=args.bag_duration, max_distance_m=args.max_distance, overwrite=args.force
        ),
    )
    return {
        "bag": str(args.bag),
        "bag_messages": result.messages,
        "bag_ego_id": result.ego_id,
        "bag_frames": [result.first_frame, result.last_frame],
    }


def _run_cutin(args: argparse.Namespace) -> int:
    from reach_risk_ros.offline.highd.reader import write_recording
    from reach_risk_ros.offline.sim.cutin import CUT_IN_ID, EGO_ID, CutInConfig, simulate_cutin

    config = CutInConfig(
        ego_speed_mps=args.ve,
        cut_in_speed_mps=args.vs,
        duration_s=args.duration,
        reaction_time_s=args.reaction_time,
        recording_id=args.recording,
    )
    result = simulate_cutin(config)
    write_recording(args.out, result.recording)
    payload = {
        "crash": result.crash,
        "crash_time_s": result.crash_time_s,
        "ego_id": EGO_ID,
        "cut_in_id": CUT_IN_ID,
        "recording": args.recording,
        "frames": result.recording.num_rows // 2,
        "min_centre_distance_m": round(result.min_centre_distance_m, 3),
        "out": str(args.out),
    }
    if args.bag is not None:
        payload.update(_write_bag(args, EGO_ID))
    if args.json:
        print_json(payload)
    else:
        outcome = f"crash at t = {result.crash_time_s:.2f} s" if result.crash else "no crash"
        print(
            f"cut-in v_e={args.ve:g} v_s={args.vs:g} m/s: {outcome}; "
            f"highD files in {args.out} (ego id {EGO_ID}, cut-in id {CUT_IN_ID})"
        )
    return 0


def _run_sweep(args: argparse.Namespace) -> int:
    import csv

    from reach_risk_ros.offline.sim.cutin import sweep_cutin

    speeds = range(args.min_speed, args.max_speed + 1)
    results = sweep_cutin(speeds, progress=not args.json)
    args.out.mkdir(parents=True, exist_ok=True)
    with (args.out / "sweep.csv").open("w", newline="\n", encoding="utf-8") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(["ve_mps", "vs_mps", "crash", "crash_time_s"])
        for ve, vs, crash, t in results:
            writer.writerow([f"{ve:g}", f"{vs:g}", int(crash), "" if t is None else f"{t:.2f}"])
    crashes = [[int(ve), int(vs)] for ve, vs, crash, _ in results if crash]
    _plot_sweep(results, args.out / "sweep.png")
    differences = sorted({ve - vs for ve, vs in crashes})
    paper = [[ve, vs] for ve in speeds for vs in speeds if 4 <= ve - vs <= 6]
    if args.json:
        print_json(
            {
                "crashes": crashes,
                "runs": len(results),
                "crash_speed_differences": differences,
                "paper_band_pairs": len(paper),
                "in_paper_band": sum(pair in paper for pair in crashes),
            }
        )
    else:
        print(
            f"{len(crashes)} of {len(results)} runs crash; v_e - v_s of crashes: {differences} "
            f"(paper: 4..6, {len(paper)} pairs); {args.out / 'sweep.csv'}"
        )
    return 0


def _plot_sweep(results: list[tuple[float, float, bool, float | None]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    speeds = sorted({r[0] for r in results})
    index = {s: i for i, s in enumerate(speeds)}
    grid = np.full((len(speeds), len(speeds)), np.nan)
    for ve, vs, crash, t in results:
        if crash and t is not None:
            grid[index[ve], index[vs]] = t
    fig, ax = plt.subplots(figsize=(6, 5))
    image = ax.imshow(
        grid,
        origin="lower",
        extent=(speeds[0] - 0.5, speeds[-1] + 0.5, speeds[0] - 0.5, speeds[-1] + 0.5),
    )
    ax.plot(speeds, [s + 4 for s in speeds], "k--", lw=0.8, label="paper: 4 <= v_e - v_s <= 6")
    ax.plot(speeds, [s + 6 for s in speeds], "k--", lw=0.8)
    ax.set_xlabel("cut-in vehicle initial speed v_s [m/s]")
    ax.set_ylabel("ego initial speed v_e [m/s]")
    ax.set_title("simulated cut-in: crash time [s] (blank = no crash)")
    ax.set_xlim(speeds[0] - 0.5, speeds[-1] + 0.5)
    ax.set_ylim(speeds[0] - 0.5, speeds[-1] + 0.5)
    ax.legend(loc="lower right", fontsize=8)
    fig.colorbar(image, ax=ax)
    fig.tight_layout()
    fig.savefig(path, dpi=100, metadata={"Software": None})
    plt.close(fig)


def _run_traffic(args: argparse.Namespace) -> int:
    from reach_risk_ros.offline.highd.reader import write_recording
    from reach_risk_ros.offline.sim.traffic import TrafficConfig, simulate_traffic

    config = TrafficConfig(
        duration_s=args.duration,
        seed=args.seed,
        recording_id=args.recording,
        measurement_noise=args.noise,
        position_noise_m=args.noise_sigma,
        section_length_m=args.road_length,
        flow_per_lane_vph=args.flow,
        offcentre_share=args.offcentre_share,
    )
    result = simulate_traffic(config, progress=not args.json)
    write_recording(args.out, result.recording)
    if args.plot is not None:
        from reach_risk_ros.offline.sim.traffic import plot_kinematics

        plot_kinematics(result.recording, args.plot)
    hours = args.duration / 3600.0
    payload = {
        "vehicles": len(result.recording.tracks_meta),
        "lane_changes": result.lane_changes,
        "lane_changes_per_hour": round(result.lane_changes / hours, 1) if hours > 0 else 0.0,
        "out": str(args.out),
        "collisions": result.collisions,
    }
    if args.bag is not None:
        payload.update(_write_bag(args, args.ego))
    if args.json:
        print_json(payload)
    else:
        print(
            f"{payload['vehicles']} vehicles, {result.lane_changes} lane changes "
            f"({payload['lane_changes_per_hour']}/h); highD files in {args.out}"
        )
    return 0
