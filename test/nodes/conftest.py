"""Helpers shared by the node tests (real node processes)."""

from __future__ import annotations

import subprocess

import pytest

WAIT_S = 30.0  # guards against a hang only


def refused_at_start(process: subprocess.Popen[str], what: str) -> str:
    """The stderr of a node process that must stop at start with exit status 1; fails the test
    (after killing it) when the node keeps running with ``what``."""
    try:
        _, err = process.communicate(timeout=WAIT_S)
    except subprocess.TimeoutExpired:
        process.kill()
        pytest.fail(f"the node kept running with {what}")
    assert process.returncode == 1
    return err
