"""``reach-risk bench AREA``: the performance figures quoted in the README.

Each module ``reach_risk_ros.bench.<area>`` provides ``add_arguments(parser)`` and
``run(args) -> dict[str, float]`` (keys carry their unit: ``_ms``, ``_us``, ``_s``, ``ratio``).
Benchmarks are not timed tests: the machine is shared and noisy, so every area reports its
figures next to a baseline measured in the same run.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
from typing import Any

from reach_risk_ros import bench as bench_pkg


def _areas() -> list[str]:
    return sorted(info.name for info in pkgutil.iter_modules(bench_pkg.__path__))


def register(subparsers: Any) -> None:
    """Add ``bench`` with one sub-subcommand per module of ``reach_risk_ros.bench``."""
    parser = subparsers.add_parser("bench", help="measure the performance figures")
    areas = parser.add_subparsers(dest="area", metavar="AREA", required=True)
    for area in _areas():
        module = importlib.import_module(f"{bench_pkg.__name__}.{area}")
        if not (hasattr(module, "run") and hasattr(module, "add_arguments")):
            continue  # a helper module (e.g. the echo node), not a benchmark
        sub = areas.add_parser(area, help=(module.__doc__ or area).strip().splitlines()[0])
        sub.add_argument("--json", action="store_true", help="print one JSON object")
        module.add_arguments(sub)
        sub.set_defaults(func=_run, bench_module=module)


def _run(args: argparse.Namespace) -> int:
    from reach_risk_ros.cli import print_json

    figures: dict[str, float] = args.bench_module.run(args)
    if args.json:
        print_json(figures)
    else:
        width = max((len(k) for k in figures), default=0)
        for key, value in figures.items():
            print(f"{key:<{width}}  {value:.6g}")
    return 0
