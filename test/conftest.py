"""Shared fixtures: an isolated DDS environment per test and the repository paths."""

from __future__ import annotations

import fcntl
import os
import sys
import tempfile
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
VENV_BIN = Path(sys.executable).parent

_domain_counter = iter(range(os.getpid() % 50, 10_000))
#: domain id -> lock file held by this process (so that two pytest runs on one machine, e.g. in
#: two checkouts, never share a DDS domain and see each other's nodes)
_domain_locks: dict[int, int] = {}


def next_domain_id() -> int:
    """A ROS_DOMAIN_ID in 101..200 that no other test of this pytest run uses and that no other
    process on this machine holds (an flock on a file in the temp directory, held until exit)."""
    for _ in range(100):
        domain = 101 + next(_domain_counter) % 100
        if domain in _domain_locks:  # ours (after a wrap-around of the counter)
            return domain
        fd = os.open(os.path.join(tempfile.gettempdir(), f"reach_risk_ros_domain_{domain}.lock"),
                     os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:  # another process's domain
            os.close(fd)
            continue
        _domain_locks[domain] = fd
        return domain
    raise RuntimeError("all ROS_DOMAIN_IDs 101..200 are held by other test runs on this machine")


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
