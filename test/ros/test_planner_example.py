"""The README's planner example works against a real publisher process: computed frames,
heartbeats (risk UNKNOWN: /tracks stale) and silence (risk UNKNOWN: the monitor is down)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
EXAMPLE = REPO / "examples" / "planner_listener.py"
PEER = Path(__file__).with_name("dds_peer.py")


def test_planner_example_prints_risks(ros_env: dict[str, str]) -> None:
    pub = subprocess.Popen([sys.executable, str(PEER), "pub", "risk"], env=ros_env,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        out = subprocess.run([sys.executable, str(EXAMPLE), "--count", "2"], env=ros_env,
                             capture_output=True, text=True, timeout=60, check=True)
    finally:
        pub.terminate()
        pub.wait(timeout=10)
    # (a "no /collision_risk" line may come first if discovery takes more than 0.5 s)
    lines = [line for line in out.stdout.strip().splitlines()
             if not line.startswith("risk UNKNOWN: no /collision_risk")]
    assert len(lines) == 2
    for line in lines:
        assert "alert=True max=0.125 [10:SAFE_BY_BRS:0.000, 11:ESTIMATED:0.125]" in line


def test_planner_example_says_unknown_on_heartbeats(ros_env: dict[str, str]) -> None:
    pub = subprocess.Popen([sys.executable, str(PEER), "pub", "heartbeat"], env=ros_env,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        out = subprocess.run([sys.executable, str(EXAMPLE), "--count", "2"], env=ros_env,
                             capture_output=True, text=True, timeout=60, check=True)
    finally:
        pub.terminate()
        pub.wait(timeout=10)
    lines = [line for line in out.stdout.strip().splitlines() if "monitor_status" in line]
    assert lines == ["risk UNKNOWN: monitor_status INPUT_STALE, /tracks silent for 0.75 s"] * 2


def test_planner_example_says_unknown_on_silence(ros_env: dict[str, str]) -> None:
    listener = subprocess.Popen([sys.executable, str(EXAMPLE)], env=ros_env,
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert listener.stdout is not None
        line = listener.stdout.readline()  # nothing publishes /collision_risk here
    finally:
        listener.terminate()
        listener.wait(timeout=10)
    assert line.startswith("risk UNKNOWN: no /collision_risk for 0.")
    assert "(monitor down?)" in line
