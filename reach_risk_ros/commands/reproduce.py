"""``reach-risk reproduce``: the paper's section-5 experiments -> REPORT.md + PNGs."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def register(subparsers: Any) -> None:
    """Add the ``reproduce`` subcommand."""
    parser = subparsers.add_parser(
        "reproduce", help="run the paper's experiments on simulated data, write REPORT.md")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--quick", action="store_true",
                        help="smaller data sets, same code paths (about 2 minutes)")
    parser.add_argument("--brs-table", type=Path, default=None,
                        help="value table (default: the one shipped in the package)")
    parser.add_argument("--models-dir", type=Path, default=None,
                        help="predictor checkpoints (default: the ones shipped)")
    parser.add_argument("--previous", type=Path, default=None, metavar="CLAIMS_JSON",
                        help="claims.json of an earlier run: REPORT.md gets a section "
                        "'Changes against the previous report'")
    parser.add_argument("--seed", type=int, default=0, help="seed of the data selection")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=_reproduce)


def _reproduce(args: argparse.Namespace) -> int:
    from reach_risk_ros.cli import print_json
    from reach_risk_ros.offline.reproduce.runner import ReproduceConfig, run_all

    path, claims = run_all(ReproduceConfig(
        out_dir=args.out, quick=args.quick, table_path=args.brs_table,
        models_dir=args.models_dir, seed=args.seed, previous=args.previous,
        progress=not args.no_progress and not args.json))
    if args.json:
        print_json({"claims": claims, "report": str(path)})
    else:
        print(f"wrote {path}")
        for name, claim in claims.items():
            print(f"  {'holds        ' if claim['holds'] else 'does not hold'}  {name}")
    return 0
