"""The two layers (docs/design.md "Package layout"): the online core imports neither the offline
tools nor the plotting and progress-bar libraries, nor anything above it (ROS glue, nodes,
commands, benchmarks); the offline tools never import ROS."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "reach_risk_ros"
#: What the online core may not import (top-level names or reach_risk_ros subpackages).
CORE_FORBIDDEN = ("matplotlib", "tqdm", "reach_risk_ros.offline", "reach_risk_ros.bench",
                  "reach_risk_ros.commands", "reach_risk_ros.cli", "reach_risk_ros.ros",
                  "reach_risk_ros.nodes")


def _imports(path: Path) -> list[tuple[int, str]]:
    """Every absolute module name an ``import`` or ``from ... import`` of ``path`` names."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.lineno, node.module))
    return found


def _offenders(root: Path, forbidden: tuple[str, ...]) -> list[str]:
    return [f"{path.relative_to(root.parent)}:{line}: {name}"
            for path in sorted(root.rglob("*.py")) for line, name in _imports(path)
            if any(name == f or name.startswith(f + ".") for f in forbidden)]


def test_core_imports_nothing_offline_or_above_it() -> None:
    assert _offenders(PACKAGE / "core", CORE_FORBIDDEN) == []


def test_offline_tools_import_no_ros() -> None:
    assert _offenders(PACKAGE / "offline", ("rclpy", "reach_risk_ros.ros",
                                            "reach_risk_ros.nodes")) == []


def test_forbidden_import_is_detected(tmp_path: Path) -> None:
    """The check itself can fail: a module that imports tqdm lazily is reported."""
    (tmp_path / "m.py").write_text("def f():\n    from tqdm import tqdm\n    return tqdm\n")
    assert _offenders(tmp_path, CORE_FORBIDDEN) == [f"{tmp_path.name}/m.py:2: tqdm"]


_PROBE = r"""
import importlib, pkgutil, sys
import reach_risk_ros.core as core
for info in pkgutil.walk_packages(core.__path__, core.__name__ + "."):
    importlib.import_module(info.name)
loaded = sorted(m for m in sys.modules if m.split(".")[0] == "matplotlib"
                or m.startswith("reach_risk_ros.") and not m.startswith("reach_risk_ros.core"))
print(loaded)
"""


def test_importing_the_whole_core_loads_nothing_offline() -> None:
    """At run time too (indirect imports). tqdm is not checked here: torch.hub imports it
    whenever it is installed; the static check above covers the package's own imports."""
    result = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True,
                            timeout=300, check=False)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"
