"""The launch file (not runnable here: no `launch` wheels) starts the launcher's nodes."""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Any

import yaml

from reach_risk_ros.ros.launcher import NODE_PARAM_FILES, NODES, RestartPolicy, config_file

LAUNCH = Path(__file__).resolve().parents[1] / "launch" / "reach_risk.launch.py"
TREE = ast.parse(LAUNCH.read_text(encoding="utf-8"))


def _assigned(name: str) -> Any:
    found = [n for n in TREE.body if isinstance(n, ast.Assign)
             and any(isinstance(t, ast.Name) and t.id == name for t in n.targets)]
    assert len(found) == 1, name
    return ast.literal_eval(found[0].value)


def _node_call() -> ast.Call:
    calls = [n for n in ast.walk(TREE) if isinstance(n, ast.Call)
             and isinstance(n.func, ast.Name) and n.func.id == "Node"]
    assert len(calls) == 1
    return calls[0]


def test_launch_file_names_the_same_nodes_and_parses() -> None:
    assert _assigned("NODES") == NODES
    assert _assigned("NODE_PARAM_FILES") == NODE_PARAM_FILES
    functions = {n.name for n in TREE.body if isinstance(n, ast.FunctionDef)}
    assert "generate_launch_description" in functions


def test_launch_arguments_are_declared_used_and_match_the_launcher_defaults() -> None:
    arguments = _assigned("ARGUMENTS")
    assert {"params_file", "use_sim_time", "namespace", "log_level", "respawn", "respawn_delay",
            "respawn_max_retries"} <= set(arguments)
    assert all(description for _, description in arguments.values())
    policy = RestartPolicy()  # `reach-risk run` defaults
    assert int(arguments["respawn_max_retries"][0]) == policy.max_restarts
    assert float(arguments["respawn_delay"][0]) == policy.backoff_s
    assert arguments["respawn"][0] == "true"
    # every arg("...") the nodes are built from is declared, and every declared one is used
    used = {n.args[0].value for n in ast.walk(TREE) if isinstance(n, ast.Call)
            and isinstance(n.func, ast.Name) and n.func.id == "arg"
            and isinstance(n.args[0], ast.Constant)}
    assert used == set(arguments)


def test_nodes_get_respawn_namespace_and_log_level() -> None:
    keywords = {k.arg: k.value for k in _node_call().keywords}
    assert {"respawn", "respawn_delay", "respawn_max_retries", "namespace",
            "ros_arguments", "parameters", "name", "executable"} <= set(keywords)
    assert "--log-level" in ast.unparse(keywords["ros_arguments"])
    handlers = [n for n in ast.walk(TREE) if isinstance(n, ast.Call)
                and isinstance(n.func, ast.Name) and n.func.id == "OnProcessExit"]
    assert len(handlers) == 1  # the exit after the last respawn stops everything


def test_node_parameters_merge_the_files_as_the_launcher_does(tmp_path: Path) -> None:
    function = next(n for n in TREE.body
                    if isinstance(n, ast.FunctionDef) and n.name == "node_parameters")
    namespace: dict[str, Any] = {"yaml": yaml, "Any": Any}
    exec(compile(ast.Module([function], []), str(LAUNCH), "exec"), namespace)
    node_parameters = namespace["node_parameters"]
    system = tmp_path / "system.yaml"
    system.write_text("sfrs_node:\n  ros__parameters:\n    alert_threshold: 0.1\n"
                      "/**:\n  ros__parameters:\n    shared: 1\n"
                      "/robot/sfrs_node:\n  ros__parameters:\n    method: hsrs\n"
                      "brs_gate_node:\n  ros__parameters:\n    margin_m: 9.0\n")
    node_file = str(config_file(NODE_PARAM_FILES["sfrs_node"]))
    defaults = yaml.safe_load(Path(node_file).read_text())["sfrs_node"]["ros__parameters"]
    merged = node_parameters([node_file, str(system)], "sfrs_node", "/robot")
    assert merged == {**defaults, "alert_threshold": 0.1, "shared": 1, "method": "hsrs"}
    assert "method" not in node_parameters([str(system)], "sfrs_node", "")
    assert node_parameters([str(system)], "sfrs_node", "")["alert_threshold"] == 0.1


def test_every_node_gets_its_files_parameters_staleness_and_frame_included() -> None:
    """What the launch file passes each node: every parameter of its own file (the staleness
    thresholds, sfrs_node's expected_frame_id, ...) with the system file's values on top."""
    function = next(n for n in TREE.body
                    if isinstance(n, ast.FunctionDef) and n.name == "node_parameters")
    namespace: dict[str, Any] = {"yaml": yaml, "Any": Any}
    exec(compile(ast.Module([function], []), str(LAUNCH), "exec"), namespace)
    system = config_file("reach_risk.yaml")
    for name in NODES:
        own = config_file(NODE_PARAM_FILES[name])
        merged = namespace["node_parameters"]([str(own), str(system)], name, "/robot")
        declared = yaml.safe_load(own.read_text())[name]["ros__parameters"]
        overrides = (yaml.safe_load(system.read_text()).get(name) or {}).get(
            "ros__parameters", {})
        assert merged == {**declared, **overrides}
        assert {"input_warn_after_s", "input_stale_after_s"} <= set(merged)
    sfrs = namespace["node_parameters"](
        [str(config_file("sfrs.yaml")), str(system)], "sfrs_node", "")
    assert sfrs["expected_frame_id"] == "road"
