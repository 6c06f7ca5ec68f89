"""The ``--json`` contract of simulate cutin / sweep / traffic, convert-highd (docs/design.md)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from reach_risk_ros.cli import main


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> dict[str, Any]:
    assert main(list(argv)) == 0
    out: dict[str, Any] = json.loads(capsys.readouterr().out)
    return out


def test_cutin_then_convert(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = _run(capsys, "simulate", "cutin", "--ve", "30", "--vs", "25", "--out",
               str(tmp_path / "csv"), "--json")  # fmt: skip
    assert out["crash"] is True
    assert 4.5 <= out["crash_time_s"] <= 5.5
    out = _run(capsys, "simulate", "cutin", "--ve", "30", "--vs", "28", "--out",
               str(tmp_path / "csv28"), "--json")  # fmt: skip
    assert out["crash"] is False
    assert out["crash_time_s"] is None
    out = _run(capsys, "convert-highd", "--data-dir", str(tmp_path / "csv"), "--recording", "1",
               "--ego", "auto", "--out", str(tmp_path / "bag"), "--json")  # fmt: skip
    assert out["topics"] == ["/ego_plan", "/road", "/tracks"]
    assert out["messages"] == 2 * 122 + 1
    assert out["ego_id"] in {1, 2}
    # an existing bag is not replaced without --force
    assert main(["convert-highd", "--data-dir", str(tmp_path / "csv"), "--recording", "1",
                 "--ego", "1", "--out", str(tmp_path / "bag")]) == 1  # fmt: skip
    assert "exists" in capsys.readouterr().err


def test_sweep_and_traffic(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = _run(capsys, "simulate", "sweep", "--out", str(tmp_path / "sweep"), "--min-speed",
               "24", "--max-speed", "31", "--json")  # fmt: skip
    assert out["crashes"] == [[30, 24], [30, 25], [31, 24], [31, 25], [31, 26]]
    assert out["runs"] == 64
    assert (tmp_path / "sweep" / "sweep.csv").read_text().count("\n") == 65
    assert (tmp_path / "sweep" / "sweep.png").stat().st_size > 1000
    out = _run(capsys, "simulate", "traffic", "--duration", "10", "--seed", "2", "--out",
               str(tmp_path / "traffic"), "--json")  # fmt: skip
    assert out["vehicles"] > 20
    assert isinstance(out["lane_changes"], int)
    assert out["collisions"] == 0
    assert (tmp_path / "traffic" / "01_tracks.csv").is_file()


def test_bad_ego_argument(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["convert-highd", "--data-dir", ".", "--recording", "1", "--ego", "me", "--out", "x"])
    assert "--ego must be a track id or 'auto'" in capsys.readouterr().err
