"""core/resources: the package's files in the source tree, an install prefix and the ament
index (the colcon install itself: test/test_colcon_build.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from reach_risk_ros.core import resources
from reach_risk_ros.offline.bagio.msgdefs import msg_dir

REPO = Path(__file__).resolve().parents[2]


def test_source_tree_resources() -> None:
    assert resources.source_root() == REPO
    assert resources.share_dirs()[0] == REPO
    assert resources.config_file("sfrs.yaml") == REPO / "config" / "sfrs.yaml"
    assert resources.bag_dir("cutin_30_25") == REPO / "bags" / "cutin_30_25"
    assert resources.value_table_path().is_file()
    assert resources.model_path("tlstma").is_file()
    assert resources.data_file("models/tlstma.pt") == resources.model_path("tlstma")
    assert msg_dir() == REPO / "msg_defs" / "msg"


def test_missing_resource_names_every_place_and_the_fix() -> None:
    with pytest.raises(resources.ResourceNotFoundError) as err:
        resources.config_file("no_such.yaml")
    text = str(err.value)
    assert str(REPO / "config" / "no_such.yaml") in text
    assert "make setup" in text
    assert "install/setup.bash" in text
    # defaults computed at import do not raise; reading them names the file
    assert resources.config_path("no_such.yaml") == REPO / "config" / "no_such.yaml"
    with pytest.raises(resources.ResourceNotFoundError):
        resources.bag_dir("no_such_bag")
    with pytest.raises(resources.ResourceNotFoundError):
        resources.data_file("brs/no_such.npz")


def _prefix(root: Path, package: str, files: dict[str, str]) -> Path:
    marker = root / "share/ament_index/resource_index/packages" / package
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.write_text("")
    for relative, text in files.items():
        path = root / "share" / package / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root


def test_ament_index_prefixes_in_order(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from ament_index_python.packages import get_package_prefix

    first = _prefix(tmp_path / "a", "reach_risk_ros", {"config/only_here.yaml": "a"})
    second = _prefix(tmp_path / "b", "reach_risk_ros", {"config/only_here.yaml": "b",
                                                        "config/only_b.yaml": "b"})
    monkeypatch.setenv("AMENT_PREFIX_PATH", f"{first}:{tmp_path / 'none'}:{second}")
    assert resources.ament_prefixes("reach_risk_ros") == [first, second]
    assert Path(get_package_prefix("reach_risk_ros")) == first  # what ROS itself finds
    assert resources.config_file("only_here.yaml").read_text() == "a"
    assert resources.config_file("only_b.yaml").read_text() == "b"
    assert resources.config_file("sfrs.yaml") == REPO / "config" / "sfrs.yaml"  # source first


def test_installed_package_uses_its_own_prefix_first(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """A package imported from <prefix>/lib/python3.11/site-packages uses <prefix>/share, even
    when AMENT_PREFIX_PATH names another install first (or nothing)."""
    own = _prefix(tmp_path / "own", "reach_risk_ros", {"config/sfrs.yaml": "own"})
    other = _prefix(tmp_path / "other", "reach_risk_ros", {"config/sfrs.yaml": "other",
                                                           "bags/x/metadata.yaml": "x"})
    package = own / "lib/python3.11/site-packages/reach_risk_ros"
    package.mkdir(parents=True)
    monkeypatch.setattr(resources, "_PACKAGE_DIR", package)
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(other))
    assert resources.source_root() is None
    assert resources.share_dirs()[:2] == [own / "share/reach_risk_ros",
                                          other / "share/reach_risk_ros"]
    assert resources.config_file("sfrs.yaml").read_text() == "own"
    assert resources.bag_dir("x") == other / "share/reach_risk_ros/bags/x"
    assert resources.model_path("tlstma") == package / "data/models/tlstma.pt"
    monkeypatch.delenv("AMENT_PREFIX_PATH")
    assert resources.config_file("sfrs.yaml").read_text() == "own"
    with pytest.raises(resources.ResourceNotFoundError, match="own/share/reach_risk_ros/bags"):
        resources.bag_dir("x")
