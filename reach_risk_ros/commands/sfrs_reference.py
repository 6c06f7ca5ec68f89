"""``reach-risk sfrs-reference BAG --out DIR``: published P_col against the Monte Carlo reference.

Starts the three nodes with the shipped configuration (as ``reach-risk demo``), replays BAG in
lockstep recording /collision_risk, /brs_gate and /predictions to DIR/recording, reads the
recording and BAG's /tracks and /ego_plan back, and compares every ESTIMATED psrs* risk with
the continuous Monte Carlo of the same model (``offline/sfrs/reference_check.py``), optionally
recomputing it on the grid with other ``position_rounding`` schemes. Prints a table and the
summary (or one JSON object with ``--json``), writes DIR/reference.png and DIR/reference.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any


def register(subparsers: Any) -> None:
    """Add the ``sfrs-reference`` subcommand."""
    p = subparsers.add_parser(
        "sfrs-reference",
        help="replay a bag through the nodes and check the published P_col against the "
             "continuous Monte Carlo reference")
    p.add_argument("bag", type=Path, help="rosbag2 directory (metadata.yaml + .mcap)")
    p.add_argument("--out", type=Path, required=True,
                   help="output directory (recording/, reference.png, reference.json, logs/)")
    p.add_argument("--samples", type=int, default=20000, help="Monte Carlo samples per row")
    p.add_argument("--seed", type=int, default=0, help="seed of the first row (row i: seed + i)")
    p.add_argument("--schemes", type=str, default="",
                   help="comma-separated position_rounding schemes to recompute on the grid "
                        "(mean_offset, split, nearest); default none")
    p.add_argument("--step-correlation", type=float, default=None, metavar="R",
                   help="study a different model in the reference: each sample keeps its beta "
                        "and maneuver quantile and its acceleration errors follow an AR(1) "
                        "with coefficient R over the steps (offline/sfrs/reference.py); "
                        "default: independent steps, the model the grid propagates")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_sfrs_reference)


def _schemes(text: str) -> tuple[str, ...]:
    from reach_risk_ros.core.errors import ReachRiskError
    from reach_risk_ros.core.sfrs.config import ROUNDINGS

    schemes = tuple(s.strip() for s in text.split(",") if s.strip())
    unknown = [s for s in schemes if s not in ROUNDINGS]
    if unknown:
        raise ReachRiskError(f"--schemes: unknown {unknown}; choose from {', '.join(ROUNDINGS)}")
    return schemes


def _node_parameters() -> dict[str, Any]:
    """sfrs_node's scalar parameters as the nodes get them: config/sfrs.yaml, then the system
    file config/reach_risk.yaml (whose values win)."""
    import yaml

    from reach_risk_ros.core.sfrs.config import load_sfrs_config
    from reach_risk_ros.ros.launcher import default_params_file

    params = dict(load_sfrs_config().node)
    raw = yaml.safe_load(default_params_file().read_text()) or {}
    system = (raw.get("sfrs_node") or {}).get("ros__parameters") or {}
    params.update({k: v for k, v in system.items() if isinstance(v, bool | int | float | str)})
    return params


def read_topics(bag: Path, topics: tuple[str, ...]) -> dict[str, list[Any]]:
    """Core values of ``topics`` in a bag, in bag order: /tracks -> Frame, /road ->
    RoadGeometry, /ego_plan ->
    EgoPlan, /predictions -> PredictionFrame, /collision_risk -> RiskFrame. The conversions of
    ``ros/conversions.py`` read the rosbags-deserialised messages directly (same fields)."""
    from rosbags.rosbag2 import Reader

    from reach_risk_ros.offline.bagio.msgdefs import build_typestore
    from reach_risk_ros.ros import conversions as conv

    convert = {"/tracks": conv.frame_from_msg, "/road": conv.road_from_msg,
               "/ego_plan": conv.ego_plan_from_msg,
               "/predictions": conv.prediction_frame_from_msg,
               "/collision_risk": conv.risk_frame_from_msg}
    store = build_typestore()
    out: dict[str, list[Any]] = {t: [] for t in topics}
    with Reader(bag) as reader:
        connections = [c for c in reader.connections if c.topic in topics]
        for con, _, raw in reader.messages(connections=connections):
            out[con.topic].append(convert[con.topic](store.deserialize_cdr(raw, con.msgtype)))
    return out


def _replay(bag: Path, out: Path, recording: Path, quiet: bool) -> Any:
    """The demo's pipeline: the three nodes on simulated time in their own ROS domain, BAG
    replayed in lockstep and recorded to ``recording``."""
    from tqdm import tqdm

    from reach_risk_ros.commands.system import private_ros_env
    from reach_risk_ros.ros.launcher import NodeProcesses
    from reach_risk_ros.ros.replay import ReplayConfig, replay_bag

    domain, env = private_ros_env()
    if not quiet:
        print(f"sfrs-reference: starting the three nodes (ROS_DOMAIN_ID={domain}, logs in "
              f"{out}/logs)", file=sys.stderr)
    with NodeProcesses(use_sim_time=True, env=env, log_dir=out / "logs") as nodes, \
            tqdm(desc=f"replay {bag.name} (lockstep)", unit="frame", disable=quiet) as bar:
        def progress(done: int, total: int) -> None:
            bar.total = total
            bar.update(done - bar.n)
            nodes.check_alive()

        return replay_bag(bag, ReplayConfig(lockstep=True, wait_for_subscribers=3,
                                             connect_timeout_s=120.0, record=recording),
                          on_frame=progress)


def _sfrs_reference(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from reach_risk_ros.cli import print_json
    from reach_risk_ros.core.errors import ReachRiskError
    from reach_risk_ros.core.sfrs.config import load_sfrs_config
    from reach_risk_ros.core.sfrs.monitor import monitor_config_from
    from reach_risk_ros.offline.sfrs.reference_check import (
        check_reference,
        format_summary,
        format_table,
        plot_reference,
        rows_payload,
        summary_payload,
    )

    started = time.monotonic()
    schemes = _schemes(args.schemes)
    if args.samples < 1:
        raise ReachRiskError("--samples must be >= 1")
    if not (args.bag / "metadata.yaml").is_file():
        raise ReachRiskError(f"{args.bag}: not a rosbag2 directory (no metadata.yaml)")
    recording = args.out / "recording"
    if recording.exists():
        raise ReachRiskError(f"{recording} exists; remove it or choose another --out")
    args.out.mkdir(parents=True, exist_ok=True)
    settings = load_sfrs_config()
    config = monitor_config_from(settings, **_node_parameters())

    result = _replay(args.bag, args.out, recording, quiet=args.json)
    replay_s = time.monotonic() - started
    inputs = read_topics(args.bag, ("/tracks", "/ego_plan"))
    recorded = read_topics(recording, ("/predictions", "/collision_risk"))
    with tqdm(desc="Monte Carlo reference", unit="row", disable=args.json) as bar:
        def progress(done: int, total: int) -> None:
            bar.total = total
            bar.update(done - bar.n)

        check = check_reference(
            inputs["/tracks"], inputs["/ego_plan"], recorded["/predictions"],
            recorded["/collision_risk"], settings, schemes=schemes, samples=args.samples,
            seed=args.seed, plan_max_age_s=config.plan_max_age_s,
            expected_frame_id=config.expected_frame_id, on_progress=progress,
            step_correlation=args.step_correlation)
    payload = summary_payload(check.summary)
    png = args.out / "reference.png"
    plot_reference(check.rows, schemes, png,
                   f"{args.bag.name}: published P_col against the Monte Carlo reference "
                   f"({args.samples} samples)")
    report = {**payload, "bag": str(args.bag), "samples": args.samples, "seed": args.seed,
              "step_correlation": args.step_correlation,
              "dropped": result.dropped, "plan_max_age_s": config.plan_max_age_s,
              "skipped": [{"stamp_ns": s.stamp_ns, "object_id": s.object_id,
                           "reason": s.reason} for s in check.skipped],
              "row_details": rows_payload(check.rows)}
    (args.out / "reference.json").write_text(json.dumps(report, indent=1, sort_keys=True))
    elapsed = time.monotonic() - started
    if args.json:
        print_json(payload)
        return 0
    print(format_table(check.rows, schemes))
    print()
    print(format_summary(check.summary))
    if check.skipped:
        print(f"skipped {len(check.skipped)} risk(s): first: {check.skipped[0].reason}")
    if result.answered < result.frames:  # lockstep: each frame should answer itself
        print(f"warning: {result.frames - result.answered} frame(s) got no /collision_risk of "
              f"their own (skipped {result.skipped}, lost {result.lost}, dropped "
              f"{result.dropped}: offline/accounting)")
    print(f"figure: {png}, rows: {args.out / 'reference.json'}  "
          f"(replay {replay_s:.0f} s, total {elapsed:.0f} s)")
    return 0
