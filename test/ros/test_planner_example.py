"""The README's planner example works against a real publisher process."""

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
    lines = out.stdout.strip().splitlines()
    assert len(lines) == 2
    for line in lines:
        assert "alert=True max=0.125 [10:SAFE_BY_BRS:0.000, 11:ESTIMATED:0.125]" in line
