"""``reach-risk brs compute | query | plot | accuracy | refinement-study | closed-loop |
crosscheck | exit-time | safe-share``: the offline HJI solve, the value table and what the gate
decides with it."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from reach_risk_ros.core import resources

DEFAULT_CONFIG = resources.config_path("brs.yaml")


def register(subparsers: Any) -> None:
    """Add the ``brs`` subcommand with its own subcommands."""
    parser = subparsers.add_parser("brs", help="backward reachable set: compute, query, plot")
    sub = parser.add_subparsers(dest="brs_command", metavar="BRS_COMMAND", required=True)

    compute = sub.add_parser("compute", help="solve the HJI PDE and write a value table")
    compute.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help="config/brs.yaml")
    compute.add_argument("--out", type=Path, required=True, help="value table to write (.npz)")
    compute.add_argument(
        "--checkpoint",
        type=Path,
        default=None,
        help="checkpoint file (default OUT.ckpt); an interrupted run resumes from it",
    )
    compute.add_argument("--threads", type=int, default=0, help="torch threads (0 = default)")
    compute.add_argument(
        "--snapshots",
        type=Path,
        default=None,
        help="also write V at times-to-go 0, 0.2, ..., horizon s to this .npz (float32, ~40 MB "
        "each on the paper grid; for `brs closed-loop`, not for the package)",
    )
    compute.add_argument("--json", action="store_true", help="print one JSON object")
    compute.set_defaults(func=_compute)

    study = sub.add_parser(
        "boundary-study", help="effect of the speed-boundary choice (reduced grid, minutes)"
    )
    study.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help="config/brs.yaml")
    study.add_argument("--out", type=Path, required=True, help="folder for PNG and JSON")
    study.add_argument("--threads", type=int, default=0, help="torch threads (0 = default)")
    study.add_argument("--compile", action="store_true", help="torch.compile the time step")
    study.add_argument("--json", action="store_true", help="print one JSON object")
    study.set_defaults(func=_boundary_study)

    accuracy = sub.add_parser(
        "accuracy", help="table error on the exact aligned-following slice (y = psi = 0)"
    )
    accuracy.add_argument("--table", type=Path, default=None, help="default: the shipped table")
    accuracy.add_argument("--out", type=Path, default=None, help="PNG of V(x) table vs exact")
    accuracy.add_argument("--json", action="store_true", help="print one JSON object")
    accuracy.set_defaults(func=_accuracy)

    refine = sub.add_parser(
        "refinement-study",
        help="schemes x grid levels against the two exact cases (reduced domain, minutes each)",
    )
    refine.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help="config/brs.yaml")
    refine.add_argument("--levels", default="x1-v1,x1-v1-p3",
                        help="comma-separated level names of offline/brs/refinement.py LEVELS")
    refine.add_argument("--schemes", default="lf,sl_speed,sl_speed+gpsi",
                        help="comma-separated: lf, sl_speed, lf+gpsi, sl_speed+gpsi (+gpsi: "
                        "Godunov's flux along psi_rel)")
    refine.add_argument("--cases", default="aligned,crossing",
                        help="comma-separated: aligned, crossing")
    refine.add_argument("--out", type=Path, default=None, help="JSON lines file, one per run")
    refine.add_argument("--threads", type=int, default=0, help="torch threads (0 = default)")
    refine.add_argument("--compile", action="store_true", help="torch.compile the time step")
    refine.add_argument("--json", action="store_true", help="print one JSON object")
    refine.set_defaults(func=_refinement_study)

    loop = sub.add_parser(
        "closed-loop",
        help="safety check: closed loop from sampled off-node starts with V > margin against the "
        "table's worst-case surrounding and fixed aggressive ones (issue 16 item 4)",
    )
    loop.add_argument("--table", type=Path, default=None, help="default: the shipped table")
    loop.add_argument(
        "--snapshots", type=Path, default=None,
        help="V at times-to-go (`brs compute --snapshots`) for the ego's and the worst-case "
        "surrounding's control; default: the table's V at every time-to-go",
    )
    loop.add_argument("--starts", type=int, default=10_000, help="sampled starts (default 10000)")
    loop.add_argument("--seed", type=int, default=0, help="sampling seed (default 0)")
    loop.add_argument("--band", type=float, nargs=2, default=(0.0, 3.0), metavar=("LO", "HI"),
                      help="start values V in (LO, HI] [m] (default 0 3)")
    loop.add_argument("--dt", type=float, default=0.005, help="RK4 step [s] (default 0.005)")
    loop.add_argument(
        "--strategies", default="worst_case,brake_straight,brake_cut_in,close_gap_cut_in,"
        "cut_in_hold,random", help="comma-separated surrounding strategies",
    )
    loop.add_argument("--psi-on-nodes", action="store_true",
                      help="start with psi_rel on a grid node (the other coordinates off-node): "
                      "separates the lookup error between psi nodes")
    loop.add_argument("--list-hits-above", type=float, default=None, metavar="M",
                      help="also list every distinct hit start with V > M [m], its strategies "
                      "and its distance to the x/y faces of the stored domain")
    loop.add_argument("--ego-accel", default="value",
                      choices=("value", "brake", "accelerate", "lookahead"),
                      help="the ego's acceleration: V's optimal one from grad V (default), fixed "
                      "full braking / acceleration, or lookahead (brake / 0 / accelerate, "
                      "whichever keeps the worst V after --lookahead-s highest, decided every "
                      "0.05 s). Tells a controller's miss from a value error")
    loop.add_argument("--ego-steer", default="value", choices=("value", "straight", "away"),
                      help="the ego's steering: V's optimal one (default), none, or the largest "
                      "slip angle away from the surrounding's side")
    loop.add_argument("--ego-portfolio", action="store_true",
                      help="also try every --ego-accel x --ego-steer policy on the starts the "
                      "chosen ego loses: a start counts as lost only if every policy loses it "
                      "against some strategy (an ego strategy exists, tested over this set)")
    loop.add_argument("--lookahead-s", type=float, default=0.2,
                      help="look-ahead of --ego-accel lookahead [s] (default 0.2)")
    loop.add_argument("--lookup", default="min_psi_vsur",
                      choices=("min_psi_curv_ahead", "min_psi_curv_vsur", "min_psi_vsur",
                               "min_psi", "linear"),
                      help="the gate's lookup for the start values (core/brs/table.py LOOKUPS): "
                      "smallest psi_rel face with, along v_sur, the curvature bound ahead "
                      "of the ego and the smallest face behind, or the curvature bound "
                      "everywhere (both tried, not shipped); the smallest face of psi_rel "
                      "and v_sur (the shipped gate's, default); of psi_rel only; or plain "
                      "multilinear (before 2026-12-22)")
    loop.add_argument("--margins", default=None,
                      help="comma-separated margins [m] to count hits above (default 0, 0.25, "
                      "0.5, 0.75, 1, 1.5, 2.5 and the shipped margin_m)")
    loop.add_argument("--face-m", type=float, default=2.0,
                      help="a listed hit within this distance [m] of an x/y face counts for "
                      "that face (default 2)")
    loop.add_argument("--out", type=Path, default=None, help="JSON file of the results")
    loop.add_argument("--json", action="store_true", help="print one JSON object")
    loop.set_defaults(func=_closed_loop)

    cross = sub.add_parser(
        "crosscheck",
        help="solve a coarse grid of the same model with hj_reachability (optional extra) and "
        "compare it with a value table (issue 16 item 5)",
        description="Needs the optional extra: `pip install -e .[crosscheck] -c constraints.txt` "
        "or `make crosscheck`; exits 2 with that hint when hj_reachability is missing.",
    )
    cross.add_argument("--config", type=Path, default=DEFAULT_CONFIG,
                       help="model, domain, horizon and CFL (default config/brs.yaml)")
    cross.add_argument("--table", type=Path, action="append", default=None,
                       help="table to compare (repeatable: one solve, every table compared; "
                       "default: the shipped table)")
    cross.add_argument("--reference", type=Path, default=None,
                       help="compare with this saved reference (.npz of --save-reference) "
                       "instead of solving; its grid must be the one of --steps")
    cross.add_argument("--save-reference", type=Path, default=None,
                       help="also write the hj_reachability values and grid to this .npz")
    cross.add_argument(
        "--steps", type=float, nargs=5, default=None,
        metavar=("X_M", "Y_M", "PSI_DEG", "V_EGO_MPS", "V_SUR_MPS"),
        help="coarse grid steps on the config's computational domain (default 1 0.8 9 2 2)",
    )
    cross.add_argument("--far-m", type=float, default=1.0,
                       help="sign agreement is also reported where |V_reference| > this [m]")
    cross.add_argument("--threads", type=int, default=1,
                       help="XLA CPU threads (1 = one thread, the default; 0 = XLA's default)")
    cross.add_argument("--out", type=Path, default=None, help="JSON file of the results")
    cross.add_argument("--json", action="store_true", help="print one JSON object")
    cross.set_defaults(func=_crosscheck)

    exits = sub.add_parser(
        "exit-time",
        help="per margin, when each vehicle of a bag's /tracks first stops being verified safe "
        "(the 30/25 cut-in's BRS exit, issue 16 item 6)",
    )
    exits.add_argument("--bag", type=Path, default=None,
                       help="rosbag2 folder with /tracks (default: the shipped bags/cutin_30_25)")
    exits.add_argument("--object-id", type=int, action="append", default=None,
                       help="only this object id (repeatable; default: every object; the "
                       "cut-in bags' cut-in vehicle is 2)")
    exits.add_argument("--margins", default=None,
                       help="comma-separated margins [m] (default 0,0.25,0.5,0.75,1 and the "
                       "shipped margin_m of config/brs.yaml, and 2.5)")
    exits.add_argument("--table", type=Path, default=None, help="default: the shipped table")
    exits.add_argument("--json", action="store_true", help="print one JSON object")
    exits.set_defaults(func=_exit_time)

    share = sub.add_parser(
        "safe-share",
        help="per margin, the share of the `bench pipeline` traffic the gate verifies safe "
        "(offline, no DDS; issue 16 item 2)",
    )
    share.add_argument("--vehicles", default="10,30", help="comma-separated vehicle counts")
    share.add_argument("--seconds", type=float, default=12.0, help="measured seconds per count")
    share.add_argument("--warmup", type=float, default=3.0, help="seconds not measured first")
    share.add_argument("--rate-hz", type=float, default=25.0)
    share.add_argument("--seed", type=int, default=7)
    share.add_argument("--margins", default=None,
                       help="comma-separated margins [m] (default 0,0.5,1, the shipped "
                       "margin_m, 2.5)")
    share.add_argument("--table", type=Path, default=None, help="default: the shipped table")
    share.add_argument("--json", action="store_true", help="print one JSON object")
    share.set_defaults(func=_safe_share)

    query = sub.add_parser("query", help="look one relative state up in a value table")
    query.add_argument("x", type=float, help="x_rel [m]")
    query.add_argument("y", type=float, help="y_rel [m]")
    query.add_argument("psi_deg", type=float, help="psi_rel [deg]")
    query.add_argument("v_ego", type=float, help="ego speed [m/s]")
    query.add_argument("v_sur", type=float, help="surrounding speed [m/s]")
    query.add_argument("--table", type=Path, default=None, help="default: the shipped table")
    query.add_argument("--json", action="store_true", help="print one JSON object")
    query.set_defaults(func=_query)

    plot = sub.add_parser("plot", help="PNG slices of the unsafe area in (x_rel, y_rel)")
    plot.add_argument("--table", type=Path, default=None, help="default: the shipped table")
    plot.add_argument("--out", type=Path, required=True, help="PNG to write")
    plot.add_argument("--v-ego", type=float, default=30.0, help="ego speed [m/s]")
    plot.add_argument("--v-sur", type=float, default=28.0, help="surrounding speed [m/s]")
    plot.add_argument(
        "--psi-deg", type=float, nargs="+", default=[0.0], help="relative headings [deg]"
    )
    plot.add_argument(
        "--no-frs", action="store_true", help="do not overlay the FRS unsafe area (core/sfrs)"
    )
    plot.add_argument("--json", action="store_true", help="print one JSON object")
    plot.set_defaults(func=_plot)


def _boundary_study(args: argparse.Namespace) -> int:
    import json

    import torch

    from reach_risk_ros.cli import print_json
    from reach_risk_ros.offline.brs.boundary_study import run_study
    from reach_risk_ros.offline.brs.config import load_config

    if args.threads > 0:
        torch.set_num_threads(args.threads)
    figures = run_study(load_config(args.config), args.out, compile_step=args.compile)
    (args.out / "speed_boundary.json").write_text(json.dumps(figures, indent=1, sort_keys=True))
    if args.json:
        print_json(figures)
    else:
        for name, row in figures.items():
            print(name, row)
    return 0


def _refinement_study(args: argparse.Namespace) -> int:
    import json

    import torch

    from reach_risk_ros.cli import print_json
    from reach_risk_ros.core.brs.errors import BrsConfigError
    from reach_risk_ros.offline.brs.config import load_config
    from reach_risk_ros.offline.brs.refinement import CASES, LEVELS, STUDY_SCHEMES, run_refinement

    levels = [v for v in args.levels.split(",") if v]
    schemes = [v for v in args.schemes.split(",") if v]
    cases = [v for v in args.cases.split(",") if v]
    for kind, names, known in (("level", levels, LEVELS), ("scheme", schemes, STUDY_SCHEMES),
                               ("case", cases, CASES)):
        unknown = [n for n in names if n not in known]
        if unknown or not names:
            raise BrsConfigError(f"unknown {kind} {unknown} (known: {', '.join(known)})")
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text("")

    def on_row(row: dict[str, Any]) -> None:
        if args.out is not None:
            with args.out.open("a") as handle:
                handle.write(json.dumps(row, sort_keys=True) + "\n")
        if not args.json:
            print(_study_line(row), flush=True)

    rows = run_refinement(load_config(args.config), levels, schemes, cases, progress=True,
                          compile_step=args.compile, on_row=on_row)
    if args.json:
        print_json({"runs": rows})
    return 0


def _study_line(row: dict[str, Any]) -> str:
    return (
        f"{row['case']:8s} {row['scheme']:8s} {row['level']:11s} "
        f"max optimistic {row['max_optimistic_error_m']:6.3f} m "
        f"({row['max_optimistic_error_exact_above_-1m_m']:.3f} where V_exact >= -1 m), "
        f"margin needed {row['margin_needed_m']:.3f} m, "
        f"mean near boundary {row['mean_abs_error_near_boundary_m']:6.3f} m, false safe "
        + ", ".join(
            f"{row[f'false_safe_share_margin_{m}m']:.2%} "
            f"({int(row[f'false_safe_nodes_margin_{m}m'])}) @{m}"
            for m in ("0", "0.5", "1", "2.5")
        )
        + f" of {int(row['nodes'])}, solve {row['solve_s']:.0f} s"
    )


def _accuracy(args: argparse.Namespace) -> int:
    from reach_risk_ros.cli import print_json
    from reach_risk_ros.offline.brs.longitudinal import slice_accuracy

    figures = slice_accuracy(_load(args.table), args.out)
    if args.json:
        print_json(figures)
    else:
        for key, value in figures.items():
            print(f"{key}: {value:.6g}")
    return 0


def _closed_loop(args: argparse.Namespace) -> int:
    import json

    from reach_risk_ros.cli import print_json
    from reach_risk_ros.core.brs.errors import BrsConfigError
    from reach_risk_ros.core.brs.table import ValueTable
    from reach_risk_ros.offline.brs.bounds import InputBounds
    from reach_risk_ros.offline.brs.closed_loop import (
        EGO_PORTFOLIO,
        FIXED_STRATEGIES,
        InterpolantSnapshots,
        closed_loop_study,
    )
    from reach_risk_ros.offline.brs.compute import load_snapshots

    table = _load(args.table, args.lookup)
    meta = table.metadata
    known = ("worst_case", "random", *FIXED_STRATEGIES)
    strategies = [v for v in args.strategies.split(",") if v]
    unknown = [v for v in strategies if v not in known]
    if unknown or not strategies:
        raise BrsConfigError(f"unknown strategy {unknown} (known: {', '.join(known)})")
    b = meta["bounds"]
    bounds = InputBounds(
        l_r=float(b["l_r"]), a_lat_max=float(b["a_lat_max"]), a_ego_min=float(b["a_ego_min"]),
        a_ego_max=float(b["a_ego_max"]), a_sur_min=float(b["a_sur_min"]),
        a_sur_max=float(b["a_sur_max"]),
    )
    computed = meta.get("solve", {}).get("computed_grid", meta["grid"])
    sur_speed = (float(computed["lo"][4]), float(computed["hi"][4]))
    if args.snapshots is not None:
        taus, values, snap_meta = load_snapshots(args.snapshots)
        if snap_meta.get("grid") != meta.get("grid") or snap_meta.get("solver") != meta.get(
            "solver"
        ):
            raise BrsConfigError(
                f"snapshots {args.snapshots} were not solved with the table {table.path} "
                "(grid or solver differ); write both with one `brs compute --snapshots`"
            )
        horizon = float(meta["horizon_s"])
        if not taus or taus[0] > 1e-9 or taus[-1] < horizon - 1e-6:
            raise BrsConfigError(
                f"snapshots {args.snapshots} cover times-to-go {taus[:1]}..{taus[-1:]} s, "
                f"need 0..{horizon} s (a resumed solve keeps only its own snapshots: rerun it)"
            )
        source = InterpolantSnapshots(
            tuple(taus), tuple(ValueTable(v, table.grid, {}, "<snapshot>") for v in values)
        )
        controller = f"snapshots {args.snapshots} (times-to-go {len(taus)})"
    else:
        source = InterpolantSnapshots((float(meta["horizon_s"]),), (table,))
        controller = "the table's V at every time-to-go"
    dyn = meta["dynamics"]
    result = closed_loop_study(
        table, source, bounds, horizon_s=float(meta["horizon_s"]), sur_speed=sur_speed,
        starts=args.starts, seed=args.seed, band_m=(args.band[0], args.band[1]), dt_s=args.dt,
        strategies=strategies, length_m=float(dyn["vehicle_length_m"]),
        width_m=float(dyn["vehicle_width_m"]), psi_on_nodes=args.psi_on_nodes,
        list_hits_above_m=args.list_hits_above, face_m=args.face_m, ego_accel=args.ego_accel,
        ego_steer=args.ego_steer, lookahead_s=args.lookahead_s,
        margins=_margins(args.margins, (0.0, 0.25, 0.5, 0.75, 1.0, 1.5, 2.5)),
        ego_portfolio=EGO_PORTFOLIO if args.ego_portfolio else (),
    )
    result["table"] = str(table.path)
    result["controller"] = controller
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1, sort_keys=True))
    if args.json:
        print_json(result)
    else:
        print(f"{args.starts} starts with V in ({args.band[0]:g}, {args.band[1]:g}] m, "
              f"seed {args.seed}, control from {controller}, ego acceleration {args.ego_accel}"
              f", steering {args.ego_steer}")
        for name, row in [*result["strategies"].items(), ("all", result["all_strategies"])]:
            hits = ", ".join(
                f"{r['hits']}/{r['starts']} @{m}" for m, r in row["by_margin"].items()
            )
            print(f"{name:17s} hits (of starts with V > margin): {hits}; "
                  f"margin with no hit {row['margin_with_no_hit_m']:.3f} m")
        portfolio = result.get("portfolio")
        if portfolio is not None:
            lost = ", ".join(
                f"{r['hits']}/{r['starts']} @{m}" for m, r in portfolio["by_margin"].items()
            )
            print(f"ego portfolio ({len(portfolio['policies'])} policies) on the "
                  f"{portfolio['lost_by_primary']} starts lost: saved by {portfolio['saved_by']}"
                  f"; still lost: {lost}; margin with none lost "
                  f"{portfolio['margin_with_no_hit_m']:.3f} m")
        listed = result.get("hits_above")
        if listed is not None:
            print(f"{listed['starts']} distinct hit starts with V > {listed['above_m']:g} m; "
                  f"nearest face within {listed['face_m']:g} m: {listed['by_face']}")
            for row in listed["hits"]:
                x, y, _, ve, vs = row["state"]
                faces = " ".join(f"{k} {v:.2f}" for k, v in row["faces_m"].items())
                print(f"  V {row['start_value_m']:.3f} x {x:.2f} y {y:.2f} "
                      f"psi {row['psi_deg']:.1f} deg v {ve:.1f}/{vs:.1f}: {row['nearest_face']} "
                      f"({faces}); {','.join(row['strategies'])}")
    return 0


def _margins(text: str | None, defaults: tuple[float, ...]) -> list[float]:
    """Margins [m] from ``--margins`` or the defaults plus the shipped margin_m, sorted."""
    from reach_risk_ros.core.brs.errors import BrsConfigError
    from reach_risk_ros.offline.brs.gate_study import shipped_margin

    if text:
        try:
            return [float(v) for v in text.split(",") if v.strip()]
        except ValueError as err:
            raise BrsConfigError(f"--margins must be comma-separated numbers: {err}") from err
    return sorted({*defaults, shipped_margin(DEFAULT_CONFIG)})


def _exit_time(args: argparse.Namespace) -> int:
    from reach_risk_ros.cli import print_json
    from reach_risk_ros.commands.sfrs_reference import read_topics
    from reach_risk_ros.core.errors import ReachRiskError
    from reach_risk_ros.offline.brs.gate_study import exit_times, shipped_margin

    bag = args.bag if args.bag is not None else resources.bag_dir("cutin_30_25")
    if not (bag / "metadata.yaml").is_file():
        raise ReachRiskError(f"{bag} is not a rosbag2 folder (no metadata.yaml); pass --bag")
    margins = _margins(args.margins, (0.0, 0.25, 0.5, 0.75, 1.0, 2.5))
    table = _load(args.table)
    frames = read_topics(bag, ("/tracks",))["/tracks"]
    result = exit_times(table, frames, margins, object_ids=args.object_id)
    result.update({"bag": str(bag), "table": str(table.path), "margins_m": margins,
                   "shipped_margin_m": shipped_margin(DEFAULT_CONFIG)})
    if args.json:
        print_json(result)
    else:
        print(f"{bag}: {result['frames']} frames, {result['duration_s']:.2f} s; table "
              f"{table.path}; first time not verified safe [s] per margin [m]")
        for oid, row in result["objects"].items():
            cells = ", ".join(f"{'never' if t is None else f'{t:.2f}'} @{m}"
                              for m, t in row["first_unverified_s"].items())
            print(f"object {oid} (seen {row['first_seen_s']:.2f}..{row['last_seen_s']:.2f} s): "
                  f"{cells}")
    return 0


def _safe_share(args: argparse.Namespace) -> int:
    from reach_risk_ros.bench.pipeline import synthetic_frame
    from reach_risk_ros.cli import print_json
    from reach_risk_ros.offline.brs.gate_study import safe_shares, shipped_margin

    margins = _margins(args.margins, (0.0, 0.5, 1.0, 2.5))
    table = _load(args.table)
    warm = round(args.warmup * args.rate_hz)
    total = round((args.warmup + args.seconds) * args.rate_hz)
    counts = [int(v) for v in args.vehicles.split(",") if v.strip()]
    result: dict[str, Any] = {
        "table": str(table.path), "margins_m": margins, "seed": args.seed,
        "rate_hz": args.rate_hz, "warmup_s": args.warmup, "seconds": args.seconds,
        "shipped_margin_m": shipped_margin(DEFAULT_CONFIG), "vehicles": {},
    }
    for count in counts:
        frames = (synthetic_frame(i, count, args.rate_hz, args.seed)[0]
                  for i in range(warm, total))
        result["vehicles"][str(count)] = safe_shares(table, frames, margins)
    if args.json:
        print_json(result)
    else:
        print(f"`bench pipeline` traffic (seed {args.seed}, {args.rate_hz:g} Hz, {args.seconds:g}"
              f" s after {args.warmup:g} s), table {table.path}: verified safe per margin [m]")
        for count, row in result["vehicles"].items():
            cells = ", ".join(f"{v:.1%} @{m}" for m, v in row["verified_safe_share"].items())
            print(f"{count} vehicles ({row['object_frames']} object-frames, "
                  f"{row['out_of_domain_share']:.1%} out of domain): {cells}")
    return 0


def _crosscheck(args: argparse.Namespace) -> int:
    import json
    import sys

    from reach_risk_ros.cli import print_json
    from reach_risk_ros.offline.brs.config import load_config
    from reach_risk_ros.offline.brs.crosscheck import (
        DEFAULT_STEPS,
        coarse_grid,
        compare_with_table,
        describe_grid,
        exact_slice_figures,
        load_reference,
        missing_solver,
        save_reference,
    )

    config = load_config(args.config)
    grid = coarse_grid(config, tuple(args.steps) if args.steps else DEFAULT_STEPS)
    tables = [_load(t) for t in args.table] if args.table else [_load(None)]
    if args.reference is not None:
        reference, info = load_reference(args.reference, grid)
    else:
        hint = missing_solver()
        if hint is not None:
            print(f"reach-risk brs crosscheck: {hint}", file=sys.stderr)
            return 2
        from reach_risk_ros.offline.brs.crosscheck_hj import limit_threads, solve_reference

        limit_threads(args.threads)
        reference, info = solve_reference(config, grid, progress=True)  # on stderr
        if args.save_reference is not None:
            save_reference(args.save_reference, reference, grid, info)
    comparisons = [{"table": str(t.path),
                    **compare_with_table(reference, grid, t, far_m=args.far_m)} for t in tables]
    slices = [exact_slice_figures(reference, grid, t, config) for t in tables]
    for c, exact in zip(comparisons, slices, strict=True):
        c["exact_slice_table"] = exact["table"]
    result: dict[str, Any] = {
        "config": str(args.config),
        "grid": describe_grid(grid),
        "reference": info,
        "comparison": comparisons[0],
        "comparisons": comparisons,
        "exact_slice_reference": slices[0]["reference"],
    }
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1, sort_keys=True))
    if args.json:
        print_json(result)
    else:
        print(f"hj_reachability {info.get('hj_reachability_version')} (jax "
              f"{info.get('jax_version')}) on {grid.size} nodes {grid.shape}, "
              f"{float(info.get('solve_s', 0.0)):.0f} s")
        e = result["exact_slice_reference"]
        print(f"hj on the exact aligned slice ({int(e['nodes'])} coarse nodes): max optimistic "
              f"{e['max_optimistic_error_m']:.3f} m, margin needed {e['margin_needed_m']:.3f} m, "
              f"mean |error| near the boundary {e['mean_abs_error_near_boundary_m']:.3f} m")
        for c in comparisons:
            at = ", ".join(f"{k} {v:g}" for k, v in c["max_optimistic_at"].items())
            print(f"{c['table']}: {c['nodes']} nodes of its stored domain")
            print(f"  sign agreement {c['sign_agreement']:.2%}, where |V_hj| > {c['far_m']:g} m "
                  f"{c['sign_agreement_far']:.2%} ({c['nodes_far']} nodes; disagreeing: "
                  f"{c['far_disagreements_table_optimistic']} table optimistic, "
                  f"{c['far_disagreements_table_pessimistic']} table pessimistic)")
            print(f"  |table - hj| mean {c['mean_abs_difference_m']:.3f} m, max "
                  f"{c['max_abs_difference_m']:.3f} m; mean (table - hj) "
                  f"{c['mean_difference_m']:+.3f} m")
            print(f"  unsafe share (V <= 0): hj {c['unsafe_share_reference']:.2%}, table "
                  f"{c['unsafe_share_table']:.2%}")
            print(f"  largest optimistic difference of the table "
                  f"{c['max_optimistic_difference_m']:.3f} m at {at} (table "
                  f"{c['max_optimistic_table_value_m']:.3f}, hj "
                  f"{c['max_optimistic_reference_value_m']:.3f}); largest pessimistic "
                  f"{c['max_pessimistic_difference_m']:.3f} m")
            if "max_optimistic_difference_near_boundary_m" in c:
                near_at = ", ".join(f"{k} {v:g}"
                                    for k, v in c["max_optimistic_near_boundary_at"].items())
                print(f"  where |V_hj| < {c['near_m']:g} m ({c['nodes_near_boundary']} nodes): "
                      f"mean |table - hj| {c['mean_abs_difference_near_boundary_m']:.3f} m, "
                      f"largest optimistic {c['max_optimistic_difference_near_boundary_m']:.3f}"
                      f" m at {near_at}")
            needed = c["margin_needed_m"]
            print(f"  largest table V where hj says unsafe (margin needed against hj): "
                  f"{'none unsafe' if needed is None else f'{needed:.3f} m'}")
            e = c["exact_slice_table"]
            print(f"  exact aligned slice ({int(e['nodes'])} coarse nodes): table max "
                  f"optimistic {e['max_optimistic_error_m']:.3f} m, margin needed "
                  f"{e['margin_needed_m']:.3f} m, mean |error| near the boundary "
                  f"{e['mean_abs_error_near_boundary_m']:.3f} m")
            print("  hj unsafe but table V > margin: " + ", ".join(
                f"{v} @{k.removeprefix('table_safe_reference_unsafe_margin_')}"
                for k, v in c.items() if k.startswith("table_safe_reference_unsafe_margin_")))
    return 0


def _compute(args: argparse.Namespace) -> int:
    import torch

    from reach_risk_ros.cli import print_json
    from reach_risk_ros.offline.brs.compute import compute_table
    from reach_risk_ros.offline.brs.config import load_config

    if args.threads > 0:
        torch.set_num_threads(args.threads)
    config = load_config(args.config)
    checkpoint = args.checkpoint or args.out.with_name(args.out.name + ".ckpt")
    report = compute_table(
        config, args.out, checkpoint_path=checkpoint, progress=True,
        snapshots_path=args.snapshots,
    )
    payload = {
        "seconds": report.seconds,
        "cpu_seconds": report.cpu_seconds,
        "states": report.states,
        "computed_states": report.computed_states,
        "steps": report.steps,
        "dt_s": report.dt_s,
        "resumed_from_step": report.resumed_from_step,
        "timings": report.timings,
        "table": str(args.out),
    }
    if args.json:
        print_json(payload)
    else:
        print(
            f"wrote {args.out}: {report.states} states, {report.steps} steps of "
            f"{report.dt_s:.4f} s, {report.seconds:.1f} s"
        )
    return 0


def _load(table: Path | None, lookup: str = "min_psi_vsur") -> Any:
    from reach_risk_ros.core.brs.table import default_table_path, load_table

    return load_table(table if table is not None else default_table_path(), lookup=lookup)


def _query(args: argparse.Namespace) -> int:
    import numpy as np

    from reach_risk_ros.cli import print_json
    from reach_risk_ros.core.types import GateStatus

    table = _load(args.table)
    state = np.array([[args.x, args.y, math.radians(args.psi_deg), args.v_ego, args.v_sur]])
    result = table.lookup(state)
    value = float(result.values[0])
    status = GateStatus(int(result.status[0])).name
    payload = {
        "value": None if math.isnan(value) else value,
        "verified_safe": bool(result.verified_safe[0]),
        "status": status,
    }
    if args.json:
        print_json(payload)
    else:
        print(f"V = {value:.4f} m, verified_safe = {payload['verified_safe']}, status = {status}")
    return 0


def _plot(args: argparse.Namespace) -> int:
    from reach_risk_ros.cli import print_json
    from reach_risk_ros.offline.brs.plot import plot_unsafe_slices

    table = _load(args.table)
    areas = plot_unsafe_slices(
        table, args.out, args.v_ego, args.v_sur, args.psi_deg, frs=not args.no_frs
    )
    payload = {"png": str(args.out), "unsafe_area_m2": areas}
    if args.json:
        print_json(payload)
    else:
        print(f"wrote {args.out}; unsafe areas [m^2] per heading: {areas}")
    return 0
