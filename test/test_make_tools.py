"""`make` stops at once, naming the tool and how to install it, when a system tool is missing."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
MAKE = shutil.which("make")


def _bin_with(tmp_path: Path, tools: list[str]) -> Path:
    """A directory holding links to exactly ``tools`` (plus what make's recipes need)."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for tool in [*tools, "bash", "sh", "env"]:
        found = _real_python() if tool == "python3.11" else shutil.which(tool)
        if found:
            (bin_dir / tool).symlink_to(found)
    return bin_dir


def _real_python() -> str:
    """The python3.11 binary itself (not a pyenv shim, which needs pyenv on PATH)."""
    shim = shutil.which("python3.11")
    assert shim is not None
    out = subprocess.run([shim, "-c", "import sys, os; print(os.path.realpath(sys.executable))"],
                         capture_output=True, text=True, check=True)
    return out.stdout.strip()


def _check_tools(bin_dir: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    assert MAKE is not None
    env = {"PATH": str(bin_dir), "HOME": os.environ.get("HOME", "/tmp")}
    return subprocess.run([MAKE, "-C", str(REPO), "check-tools", *extra], env=env,
                          capture_output=True, text=True, timeout=60, check=False)


@pytest.mark.parametrize(
    ("missing", "needle"),
    [("cmake", "sudo apt install cmake"), ("g++", "sudo apt install g++"),
     ("python3.11", "sudo apt install python3.11")],
)
def test_missing_tool_is_named(tmp_path: Path, missing: str, needle: str) -> None:
    tools = [t for t in ["cmake", "g++", "python3.11"] if t != missing]
    result = _check_tools(_bin_with(tmp_path, tools))
    assert result.returncode != 0
    assert f"'{missing}' not found" in result.stderr
    assert needle in result.stderr


def test_wrong_python_version_is_named(tmp_path: Path) -> None:
    other = shutil.which("python3")
    assert other is not None
    bin_dir = _bin_with(tmp_path, ["cmake", "g++"])
    fake = bin_dir / "python3.11"  # answers every `-c` probe like a Python 3.9 would
    fake.write_text(f"#!/bin/sh\nexec {other} -c \"print('3.9.0'); raise SystemExit(1)\"\n")
    fake.chmod(0o755)
    result = _check_tools(bin_dir)
    assert result.returncode != 0
    assert "not 3.11" in result.stderr


def test_all_tools_present_passes(tmp_path: Path) -> None:
    result = _check_tools(_bin_with(tmp_path, ["cmake", "g++", "python3.11"]))
    assert result.returncode == 0, result.stderr
