"""The one command-line entry point: ``reach-risk <subcommand> ...`` (docs/design.md)."""

from __future__ import annotations

import argparse
import importlib
import json
import pkgutil
import sys
from collections.abc import Sequence
from typing import Any

from reach_risk_ros import __version__, commands
from reach_risk_ros.core.errors import ReachRiskError


def build_parser() -> argparse.ArgumentParser:
    """Parser with every subcommand found in ``reach_risk_ros.commands``."""
    parser = argparse.ArgumentParser(
        prog="reach-risk",
        description="Reachability-based collision-risk monitoring for highway driving.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name):
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(subparsers)
    return parser


def print_json(payload: dict[str, Any]) -> None:
    """Print one JSON object on stdout (the ``--json`` contract of every subcommand)."""
    json.dump(payload, sys.stdout, sort_keys=True)
    sys.stdout.write("\n")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    try:
        return int(func(args) or 0)
    except ReachRiskError as err:
        print(f"reach-risk {args.command}: error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"reach-risk {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
