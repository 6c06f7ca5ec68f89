"""Shared fixtures: an isolated DDS environment per test and the repository paths."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
VENV_BIN = Path(sys.executable).parent

_domain_counter = iter(range(os.getpid() % 50, 10_000))


def next_domain_id() -> int:
    """A ROS_DOMAIN_ID in 101..200 that no other test of this pytest run uses."""
    return 101 + next(_domain_counter) % 100


@pytest.fixture
def ros_env() -> dict[str, str]:
    """Environment for child processes: own ROS_DOMAIN_ID, localhost-only discovery."""
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(next_domain_id())
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["AMENT_PREFIX_PATH"] = str(VENV_BIN.parent)
    env["PYTHONUNBUFFERED"] = "1"
    env["PATH"] = f"{VENV_BIN}{os.pathsep}{env.get('PATH', '')}"
    return env
