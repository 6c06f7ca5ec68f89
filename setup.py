"""ament_python package definition of reach_risk_ros (built by colcon or pip)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "reach_risk_ros"

# Console scripts: the three nodes (what `ros2 run reach_risk_ros <node>` executes in a full ROS
# install, from lib/reach_risk_ros/) and the one CLI, `reach-risk`.
CONSOLE_SCRIPTS = [
    "reach-risk = reach_risk_ros.cli:main",
    "brs_gate_node = reach_risk_ros.nodes.brs_gate_node:main",
    "predictor_node = reach_risk_ros.nodes.predictor_node:main",
    "sfrs_node = reach_risk_ros.nodes.sfrs_node:main",
]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={PACKAGE: ["py.typed", "data/**/*"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        # the regression bags, reach-risk demo's among them (share/reach_risk_ros/bags/<bag>/)
        (f"share/{PACKAGE}/bags", ["bags/README.md"]),
        *[(f"share/{PACKAGE}/{bag}", sorted(glob(f"{bag}/*.mcap") + glob(f"{bag}/metadata.yaml")))
          for bag in sorted(p.rstrip("/") for p in glob("bags/*/"))],
    ],
    install_requires=["setuptools"],
    # Optional, never needed at run time: `reach-risk brs crosscheck` solves a coarse grid of the
    # BRS model with hj_reachability (issue 16 item 5). `pip install -e .[crosscheck] -c
    # constraints.txt` or `make crosscheck`; jax's CPU wheels come from the package registry.
    # The versions are the ones the cross-check in docs/brs/crosscheck.md ran with.
    extras_require={
        "crosscheck": ["hj-reachability==0.7.0", "jax==0.10.2", "jaxlib==0.10.2",
                       "flax==0.12.8"],
    },
    zip_safe=False,
    maintainer="reach_risk_ros maintainers",
    maintainer_email="maintainers@reach-risk.invalid",
    description="Reachability-based confidence-aware collision-risk monitoring for highways.",
    license="Apache-2.0",
    python_requires=">=3.11",
    entry_points={"console_scripts": CONSOLE_SCRIPTS},
)
