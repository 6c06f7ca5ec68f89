"""The three real nodes as processes over DDS, and a client that talks to them."""

from __future__ import annotations

import contextlib
import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from reach_risk_ros.ros.launcher import NodeProcesses, isolated_env

REPO = Path(__file__).resolve().parents[2]
BAGS = REPO / "bags"
_domains = iter(range(201, 232))  # the module-scoped pipelines
_own_domains = iter(range(160, 180))  # domain_env: one per test


@contextlib.contextmanager
def own_domain(domain_id: int) -> Iterator[dict[str, str]]:
    """``isolated_env(domain_id)``, also set in this process's environment while inside (for
    a test's own subscribers); the previous values are restored on leaving."""
    env = isolated_env(domain_id)
    saved = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}
    os.environ.update({k: env[k] for k in saved})
    try:
        yield env
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


@pytest.fixture
def domain_env() -> Iterator[dict[str, str]]:
    """A ROS domain of its own for one test, also in this process."""
    with own_domain(next(_own_domains)) as env:
        yield env


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory: pytest.TempPathFactory) -> Iterator[NodeProcesses]:
    """brs_gate_node, predictor_node and sfrs_node on simulated time, own ROS_DOMAIN_ID."""
    yield from _pipeline(tmp_path_factory, use_sim_time=True)


@pytest.fixture(scope="module")
def live_pipeline(tmp_path_factory: pytest.TempPathFactory) -> Iterator[NodeProcesses]:
    """The three nodes on wall-clock time (as in a vehicle), own ROS_DOMAIN_ID."""
    yield from _pipeline(tmp_path_factory, use_sim_time=False)


def _pipeline(tmp_path_factory: pytest.TempPathFactory, use_sim_time: bool,
              extra_args: dict[str, list[str]] | None = None) -> Iterator[NodeProcesses]:
    with own_domain(next(_domains)) as env:
        logs = tmp_path_factory.mktemp("node_logs")
        nodes = NodeProcesses(use_sim_time=use_sim_time, env=env, log_dir=logs,
                              extra_args=extra_args or {})
        with nodes:
            yield nodes


@pytest.fixture(scope="module")
def smoothed_slstma_client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """A connected ``PipelineClient`` of a wall-clock pipeline whose predictor runs the
    shipped S-LSTMa with ``history_smoothing_window`` 7 (the noisy-track configuration of
    docs/predict/README.md)."""
    from reach_risk_ros.core import resources

    from .client import PipelineClient, connected

    args = {"predictor_node": ["-p", f"model_path:={resources.model_path('slstma')}",
                               "-p", "history_smoothing_window:=7"]}
    for _ in _pipeline(tmp_path_factory, use_sim_time=False, extra_args=args):
        yield from connected(PipelineClient)


@pytest.fixture(scope="module")
def client(live_pipeline: NodeProcesses) -> Iterator[Any]:
    """A ``PipelineClient`` of the wall-clock pipeline, connected (``/road`` published)."""
    from .client import PipelineClient, connected

    yield from connected(PipelineClient)


def wait_until(predicate: Any, timeout_s: float, step_s: float = 0.05) -> bool:
    """Poll ``predicate`` until true or ``timeout_s`` passes."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step_s)
    return bool(predicate())


@pytest.fixture
def launchers() -> Iterator[list[Any]]:
    """The `reach-risk run` launchers a test starts (supervised.Launcher): closed afterwards,
    and any node process still alive killed."""
    from .supervised import alive

    started: list[Any] = []
    yield started
    for launcher in started:
        launcher.close()
        for pid in launcher.pids().values():
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
