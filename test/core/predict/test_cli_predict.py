"""``reach-risk predict train`` then ``predict evaluate`` on toy recordings (tiny budget)."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest

from reach_risk_ros.cli import main
from reach_risk_ros.core.highd.reader import Recording, write_recording


def test_train_then_evaluate(
    tmp_path: Path, toy_factory: Callable[..., Recording], capsys: pytest.CaptureFixture[str]
) -> None:
    data = tmp_path / "data"
    for rid in (1, 2, 3):
        write_recording(data, toy_factory(rid, seed=10 + rid, vehicles=12))
    models = tmp_path / "models"
    code = main(
        ["predict", "train", "--data", str(data), "--out", str(models), "--models",
         "tlstma,ca", "--val-fraction", "0.34", "--max-epochs", "3", "--no-progress", "--json"]
    )  # fmt: skip
    assert code == 0
    trained = json.loads(capsys.readouterr().out)
    assert set(trained["models"]) == {"T-LSTMa", "CA"}
    assert (models / "tlstma.pt").is_file()
    assert (models / "ca.pt").is_file()
    code = main(
        ["predict", "evaluate", "--data", str(data), "--models-dir", str(models), "--models",
         "tlstma,ca", "--recordings", "1,2,3", "--json"]
    )  # fmt: skip
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["balanced"] is True
    assert set(out["models"]) == {"T-LSTMa", "CA"}
    for name in ("T-LSTMa", "CA"):
        for horizon in ("1s", "2s", "3s"):
            assert out["models"][name][f"ade_m_{horizon}_overall"] > 0.0
    assert out["models"]["CA"]["lc_f1_pct_2s_overall"] is None  # CA predicts no maneuver
    assert 0.0 <= out["models"]["T-LSTMa"]["lc_f1_pct_2s_overall"] <= 100.0
    code = main(
        ["predict", "evaluate", "--data", str(data), "--models-dir", str(models), "--models",
         "tlstma,ca"]
    )  # fmt: skip
    table = capsys.readouterr().out
    assert code == 0
    assert "| Overall | ADE (m) |" in table
    assert "Table 3" in table


def test_missing_checkpoint_is_an_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["predict", "evaluate", "--data", str(tmp_path), "--models-dir", str(tmp_path)])
    assert code == 1
    assert "tlstma.pt does not exist" in capsys.readouterr().err
