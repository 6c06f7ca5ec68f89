"""The launch file (not runnable here: no `launch` wheels) starts the launcher's nodes."""

from __future__ import annotations

import ast
from pathlib import Path

from reach_risk_ros.ros.launcher import NODE_PARAM_FILES, NODES

LAUNCH = Path(__file__).resolve().parents[1] / "launch" / "reach_risk.launch.py"


def test_launch_file_names_the_same_nodes_and_parses() -> None:
    tree = ast.parse(LAUNCH.read_text(encoding="utf-8"))
    assigned = [n for n in tree.body if isinstance(n, ast.Assign)
                and any(isinstance(t, ast.Name) and t.id == "NODES" for t in n.targets)]
    assert len(assigned) == 1
    assert ast.literal_eval(assigned[0].value) == NODES
    files = [n for n in tree.body if isinstance(n, ast.Assign)
             and any(isinstance(t, ast.Name) and t.id == "NODE_PARAM_FILES" for t in n.targets)]
    assert ast.literal_eval(files[0].value) == NODE_PARAM_FILES
    functions = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert "generate_launch_description" in functions
