"""Where the package's files are: config, launch, bags (share/) and table, models (data/).

One lookup for the source tree, a pip install and a colcon install (merged or isolated):

- ``data/`` (the BRS value table, the predictor checkpoints) is package data, installed inside
  the Python package by setup.py's ``package_data`` and found next to this module.
- ``share/reach_risk_ros/`` (``config/*.yaml``, ``launch/``, ``bags/``, ``package.xml``) is
  installed by setup.py's ``data_files``. The source tree has the same layout at its root.
  Candidates, first match wins (``share_dirs``):

  1. the source tree, when the package is imported from a checkout (``package.xml`` of
     reach_risk_ros beside the package directory): a developer's edits are used;
  2. the install prefix the imported package lies in (``<prefix>/lib/python3.X/site-packages``
     -> ``<prefix>/share/reach_risk_ros``): the files installed with this very code, even when
     ``AMENT_PREFIX_PATH`` names other installs too or is unset;
  3. the ament index, each prefix of ``AMENT_PREFIX_PATH`` in order (what a sourced
     ``install/setup.bash`` sets, what ``get_package_share_directory`` reads);
  4. ``sys.prefix/share/reach_risk_ros`` (a plain ``pip install`` into an environment).

Only the standard library, PyYAML-free and ROS-free (``core/``): the ament index is read as
``ament_index_python`` does (a marker file per package), so no ROS package is imported.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from reach_risk_ros.core.errors import ReachRiskError

PACKAGE = "reach_risk_ros"
MSG_PACKAGE = "reach_risk_msgs"
#: ament index: <prefix>/share/ament_index/resource_index/packages/<package> marks a package
_MARKERS = Path("share") / "ament_index" / "resource_index" / "packages"
_PACKAGE_DIR = Path(__file__).resolve().parents[1]


class ResourceNotFoundError(ReachRiskError):
    """A file the package ships is in none of the places it is looked for."""


def package_dir() -> Path:
    """The imported ``reach_risk_ros`` package directory (source tree or install)."""
    return _PACKAGE_DIR


def source_root() -> Path | None:
    """The checkout root when the package is imported from a source tree, else None."""
    root = _PACKAGE_DIR.parent
    manifest = root / "package.xml"
    try:
        text = manifest.read_text(encoding="utf-8")
    except OSError:
        return None
    return root if f"<name>{PACKAGE}</name>" in text else None


def ament_prefixes(package: str) -> list[Path]:
    """Prefixes of ``AMENT_PREFIX_PATH`` (in order) whose ament index lists ``package``."""
    found = []
    for entry in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if entry and (Path(entry) / _MARKERS / package).is_file():
            found.append(Path(entry))
    return found


def _own_prefix() -> Path | None:
    """``<prefix>`` of an installed package at ``<prefix>/lib/pythonX.Y/site-packages/``."""
    parents = _PACKAGE_DIR.parents
    if len(parents) > 3 and parents[0].name in ("site-packages", "dist-packages"):
        return parents[3]
    return None


def share_dirs(package: str = PACKAGE) -> list[Path]:
    """Candidate share directories of ``package``, in lookup order (module docstring)."""
    candidates: list[Path] = []
    root = source_root()
    if package == PACKAGE and root is not None:
        candidates.append(root)
    elif package == MSG_PACKAGE and root is not None:
        candidates.append(root / "msg_defs")
    own = _own_prefix()
    if own is not None:
        candidates.append(own / "share" / package)
    candidates += [prefix / "share" / package for prefix in ament_prefixes(package)]
    candidates.append(Path(sys.prefix) / "share" / package)
    unique: list[Path] = []
    for path in candidates:
        if path not in unique:
            unique.append(path)
    return unique


def share_file(relative: str, package: str = PACKAGE) -> Path:
    """``share/<package>/<relative>`` from the first candidate that has it.

    Raises ``ResourceNotFoundError`` naming every place looked at and the fix.
    """
    searched = share_dirs(package)
    for directory in searched:
        path = directory / relative
        if path.exists():
            return path
    places = ", ".join(str(d / relative) for d in searched)
    raise ResourceNotFoundError(
        f"{package}: {relative} not found (looked in {places}); in a source tree run "
        f"`make setup`, in a colcon workspace rebuild ({package}'s setup.py installs it) and "
        "source install/setup.bash, or pass the file explicitly")


def config_file(name: str) -> Path:
    """``config/<name>`` (e.g. ``sfrs.yaml``) of the package."""
    return share_file(f"config/{name}")


def config_path(name: str) -> Path:
    """``config_file(name)``, or where it would be in the first candidate when it is missing
    (for defaults computed at import: reading the path later raises, naming it)."""
    try:
        return config_file(name)
    except ResourceNotFoundError:
        return share_dirs()[0] / "config" / name


def bag_dir(name: str) -> Path:
    """The shipped rosbag2 directory ``bags/<name>`` (metadata.yaml + .mcap)."""
    return share_file(f"bags/{name}/metadata.yaml").parent


def data_file(relative: str) -> Path:
    """``reach_risk_ros/data/<relative>``: package data installed with the code.

    Raises ``ResourceNotFoundError`` when it is not there (an install without package data).
    """
    path = _PACKAGE_DIR / "data" / relative
    if not path.exists():
        raise ResourceNotFoundError(
            f"{path}: not found; the package was installed without its data files "
            "(setup.py package_data); reinstall it or pass the file explicitly")
    return path


def models_dir() -> Path:
    """The predictor checkpoints shipped with the package (``data/models/``)."""
    return _PACKAGE_DIR / "data" / "models"


def model_path(kind: str = "tlstma") -> Path:
    """The shipped checkpoint ``data/models/<kind>.pt`` (not checked for existence: the
    checkpoint loader names a missing file)."""
    return models_dir() / f"{kind}.pt"


def value_table_path() -> Path:
    """The shipped BRS value table ``data/brs/brs_paper_grid.npz`` (not checked: the table
    loader names a missing file)."""
    return _PACKAGE_DIR / "data" / "brs" / "brs_paper_grid.npz"


def describe() -> dict[str, str]:
    """Where each kind of resource comes from now (``reach-risk run`` prints it)."""
    out = {"package": str(_PACKAGE_DIR)}
    for key in ("config", "bags"):
        try:
            out[key] = str(share_file(key))
        except ResourceNotFoundError as err:
            out[key] = f"missing ({err})"
    out["value_table"] = str(value_table_path())
    out["models"] = str(models_dir())
    return out
