"""colcon builds both packages into the layout `ros2 run reach_risk_ros <exe>` uses.

In a full ROS install `ros2 run` looks the package up in the ament index
(share/ament_index/resource_index/packages/reach_risk_ros) and executes
<prefix>/lib/reach_risk_ros/<exe>. This test builds a copy of the sources with colcon and checks
exactly that, then runs the installed executable with only the install tree on the path.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SOURCES = ["package.xml", "setup.py", "setup.cfg", "resource", "reach_risk_ros", "config",
           "launch", "msg_defs", "README.md"]


@pytest.mark.slow
def test_colcon_build_gives_ament_layout(tmp_path: Path) -> None:
    colcon = Path(sys.executable).with_name("colcon")
    assert colcon.exists(), "colcon is a test dependency (requirements.txt)"
    src = tmp_path / "src" / "reach_risk_ros"
    src.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info")
    for name in SOURCES:
        path = REPO / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=ignore)
        elif path.exists():
            shutil.copy2(path, src / name)
    venv = Path(sys.executable).parents[1]
    env = dict(os.environ, AMENT_PREFIX_PATH=str(venv),
               PATH=f"{venv / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}")
    result = subprocess.run(
        # colcon stops crawling at the first package.xml (the repo root), so the nested
        # interface package is named explicitly, as the README tells users to do.
        [str(colcon), "build", "--base-paths", "src/reach_risk_ros", "src/reach_risk_ros/msg_defs",
         "--event-handlers", "console_direct-",
         "--cmake-args", f"-DPython3_EXECUTABLE={sys.executable}", "-DBUILD_TESTING=OFF"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600, check=False,
    )
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]

    install = tmp_path / "install"
    marker = install / "reach_risk_ros/share/ament_index/resource_index/packages/reach_risk_ros"
    assert marker.is_file()
    assert (install / "reach_risk_ros/share/reach_risk_ros/package.xml").is_file()
    assert (install / "reach_risk_msgs/share/ament_index/resource_index/packages/"
            "reach_risk_msgs").is_file()
    lib = install / "reach_risk_ros/lib/reach_risk_ros"
    executables = sorted(p.name for p in lib.iterdir() if os.access(p, os.X_OK))
    assert "reach-risk" in executables
    config = install / "reach_risk_ros/share/reach_risk_ros/config"
    assert sorted(p.name for p in config.glob("*.yaml")) == sorted(
        p.name for p in (REPO / "config").glob("*.yaml"))

    # Run the installed CLI the way `ros2 run` would, with only the install tree on the path.
    site = [str(p) for p in install.glob("*/lib/python3.11/site-packages")]
    run_env = dict(env, PYTHONPATH=os.pathsep.join(site))
    version = subprocess.run([str(lib / "reach-risk"), "--version"], env=run_env, cwd=tmp_path,
                             capture_output=True, text=True, timeout=60, check=False)
    assert version.returncode == 0, version.stderr
    assert version.stdout.strip() == "reach-risk 0.1.0"
    probe = ("import reach_risk_ros, reach_risk_msgs.msg as m; print(reach_risk_ros.__file__); "
             "print(m.CollisionRisk.__module__)")
    where = subprocess.run([sys.executable, "-c", probe], env=run_env, cwd=tmp_path,
                           capture_output=True, text=True, timeout=60, check=False)
    assert where.returncode == 0, where.stderr
    assert str(install) in where.stdout.splitlines()[0]
