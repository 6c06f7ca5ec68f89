"""Two separate processes exchange ObjectTrackArray and CollisionRiskArray over real DDS."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

PEER = Path(__file__).with_name("dds_peer.py")
WAIT_S = 30.0  # discovery takes ~0.3 s here; the bound only guards against a hang


def _load_peer():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("dds_peer", PEER)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("kind", ["tracks", "risk"])
def test_two_processes_exchange(kind: str, ros_env: dict[str, str]) -> None:
    count = 3
    sub = subprocess.Popen([sys.executable, str(PEER), "sub", kind, str(count)], env=ros_env,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    pub = subprocess.Popen([sys.executable, str(PEER), "pub", kind], env=ros_env,
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    start = time.monotonic()
    try:
        out, err = sub.communicate(timeout=WAIT_S)
    except subprocess.TimeoutExpired:
        sub.kill()
        out, err = sub.communicate()
        pytest.fail(f"no {count} {kind} messages within {WAIT_S} s; subscriber stderr: {err}")
    finally:
        pub.terminate()
        pub.wait(timeout=10)
    elapsed = time.monotonic() - start
    assert sub.returncode == 0, err
    lines = [json.loads(line) for line in out.splitlines() if line.strip()]
    assert len(lines) == count
    peer = _load_peer()
    # The subscriber may join after the first frames; what arrives must be consecutive frames,
    # each exactly equal (all fields, every object) to what the publisher built.
    first = lines[0]["stamp_ns"] // 40_000_000
    for offset, received in enumerate(lines):
        expected = json.loads(peer.as_json(peer.sample(kind, first + offset)))
        assert received == expected
    assert elapsed < WAIT_S
