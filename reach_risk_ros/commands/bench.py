"""``reach-risk bench AREA [options]``: the performance figures quoted in the README.

Each module ``reach_risk_ros.bench.<area>`` provides ``add_arguments(parser)`` and
``run(args) -> dict[str, float]`` (keys carry their unit: ``_ms``, ``_us``, ``_s``, ``ratio``).
A module is imported only when its area is run, so the CLI starts fast whatever the benchmarks
import. Benchmarks are not timed tests: the machine is shared and noisy, so every area reports
its figures next to a baseline measured in the same run, and every run starts with a fixed
numpy and pure-Python workload (``bench/machine.py``: ``calib_*`` keys) to compare days.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
from typing import Any

from reach_risk_ros import bench as bench_pkg

#: Modules of reach_risk_ros.bench that are helpers, not benchmarks.
_NOT_AREAS = frozenset({"echo_node", "machine"})


def areas() -> list[str]:
    """Benchmark areas (module names), without importing them."""
    return sorted(i.name for i in pkgutil.iter_modules(bench_pkg.__path__)
                  if i.name not in _NOT_AREAS)


def register(subparsers: Any) -> None:
    """Add ``bench AREA ...``; the area's own options are parsed when it runs."""
    parser = subparsers.add_parser(
        "bench", help="measure the performance figures",
        description=f"areas: {', '.join(areas())}; `reach-risk bench AREA --help` for options")
    parser.add_argument("area", choices=areas(), metavar="AREA", help=", ".join(areas()))
    parser.add_argument("options", nargs=argparse.REMAINDER, help="options of the area")
    parser.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from reach_risk_ros.cli import print_json

    module = importlib.import_module(f"{bench_pkg.__name__}.{args.area}")
    parser = argparse.ArgumentParser(
        prog=f"reach-risk bench {args.area}",
        description=(module.__doc__ or args.area).strip().splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    module.add_arguments(parser)
    options = parser.parse_args(args.options)
    from reach_risk_ros.bench.machine import calibration

    # the machine's speed in this run, so figures can be compared across days
    figures: dict[str, Any] = calibration()
    figures.update(module.run(options))
    if options.json:
        print_json(figures)
    else:
        width = max((len(k) for k in figures), default=0)
        for key, value in figures.items():
            shown = f"{value:.6g}" if isinstance(value, float) else str(value)
            print(f"{key:<{width}}  {shown}")
    return 0
