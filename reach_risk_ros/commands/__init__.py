"""Subcommands of the ``reach-risk`` CLI.

Every module in this package that defines ``register(subparsers)`` adds its subcommand(s);
``reach_risk_ros.cli`` discovers them, so adding a subcommand never edits a shared file. A
registered subcommand sets ``func`` (called with the parsed namespace, returns the exit code).
"""
