"""`reach-risk run` as a subprocess for the system tests (test_supervision, test_faults)."""

from __future__ import annotations

import re
import subprocess
import sys
import threading
from pathlib import Path

from reach_risk_ros.ros.launcher import NODES, _die_with_parent

from .conftest import wait_until

REACH_RISK = Path(sys.executable).parent / "reach-risk"


def alive(pid: int) -> bool:
    """The process exists and is not a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False
    return stat.rsplit(")", 1)[1].split()[0] not in ("Z", "X")


class Launcher:
    """`reach-risk run` in a subprocess of its own ROS domain; its output is collected."""

    def __init__(self, env: dict[str, str], log_dir: Path, *args: str) -> None:
        self.log_dir = log_dir
        self.proc = subprocess.Popen(
            [str(REACH_RISK), "run", "--log-dir", str(log_dir), *args], env=env,
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, preexec_fn=_die_with_parent())  # noqa: PLW1509
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def output(self) -> str:
        return "\n".join(self.lines)

    def pids(self) -> dict[str, int]:
        """The latest pid of each node, from the launcher's "started X (pid N)" lines."""
        found: dict[str, int] = {}
        for line in list(self.lines):
            match = re.search(r"started (\w+) \(pid (\d+)\)", line)
            if match:
                found[match.group(1)] = int(match.group(2))
        return found

    def wait_started(self, timeout_s: float = 30.0) -> dict[str, int]:
        assert wait_until(lambda: set(self.pids()) == set(NODES), timeout_s), self.output()
        return self.pids()

    def wait_constructed(self, timeout_s: float = 60.0) -> None:
        """Each node has logged its first line (built, spinning next)."""
        def ready() -> bool:
            logs = [self.log_dir / f"{n}.log" for n in NODES]
            return all(p.is_file() and "[INFO]" in p.read_text(errors="replace") for p in logs)
        assert wait_until(ready, timeout_s, step_s=0.2), self.output()

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=10)
