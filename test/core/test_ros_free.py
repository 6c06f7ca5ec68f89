"""The numerical core imports with rclpy and every *_msgs package made unimportable."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from .test_layers import _imports

CORE = Path(__file__).resolve().parents[2] / "reach_risk_ros" / "core"

_PROBE = r"""
import importlib, importlib.abc, pkgutil, sys

class Blocker(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        top = name.split(".")[0]
        ros = {"rclpy", "rosidl_runtime_py", "rosidl_parser", "rpyutils", "builtin_interfaces"}
        if top in ros or top.endswith("_msgs"):
            raise ImportError(f"blocked ROS import: {name}")
        return None

sys.modules["rclpy"] = None
sys.meta_path.insert(0, Blocker())
import reach_risk_ros.core as core
names = [m.name for m in pkgutil.walk_packages(core.__path__, core.__name__ + ".")]
for name in names:
    importlib.import_module(name)
leaked = sorted(m for m in sys.modules
                if m.split(".")[0].endswith("_msgs") or m.startswith("rclpy."))
assert not leaked, leaked
print(len(names))
"""


def test_every_core_module_imports_without_ros() -> None:
    result = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True,
                            timeout=300, check=False)
    assert result.returncode == 0, result.stderr
    expected = sum(1 for _ in CORE.rglob("*.py")) - 1  # every module but core/__init__.py
    assert int(result.stdout.strip()) == expected


def test_no_ros_import_statement_in_core() -> None:
    """Static check too: no `import rclpy` / `from x_msgs ...` anywhere below core/ (the
    import walker of test_layers.py)."""
    offenders = [f"{path}:{line}: {name}" for path in sorted(CORE.rglob("*.py"))
                 for line, name in _imports(path)
                 if name.split(".")[0] == "rclpy" or name.split(".")[0].endswith("_msgs")]
    assert not offenders
