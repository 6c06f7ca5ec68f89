"""``reach-risk predict train`` then ``predict evaluate`` on toy recordings (tiny budget)."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from reach_risk_ros.cli import main
from reach_risk_ros.offline.highd.reader import Recording, write_recording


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


def test_no_time_limit_and_epoch_caps_retrain_the_same_weights(
    tmp_path: Path, toy_factory: Callable[..., Recording], capsys: pytest.CaptureFixture[str]
) -> None:
    """``--time-budget-min 0`` with ``--epochs``: each stage runs exactly its cap (patience
    permitting), a second run gives identical weights, and ``predict compare`` says so (and
    fails on a model trained differently)."""
    from reach_risk_ros.core.predict.checkpoint import load_checkpoint

    data = tmp_path / "data"
    for rid in (1, 2, 3):
        write_recording(data, toy_factory(rid, seed=20 + rid, vehicles=10))
    base = ["predict", "train", "--data", str(data), "--models", "tlstma", "--val-fraction",
            "0.34", "--time-budget-min", "0", "--patience", "9", "--no-progress", "--json"]
    for run in ("a", "b"):
        assert main([*base, "--out", str(tmp_path / run), "--epochs", "stage1=2,tlstma=3"]) == 0
    assert main([*base, "--out", str(tmp_path / "c"), "--epochs", "stage1=2,tlstma=2"]) == 0
    capsys.readouterr()
    info = load_checkpoint(tmp_path / "a" / "tlstma.pt").info
    assert info["stage1_training"]["epochs"] == 2
    assert info["training"]["epochs"] == 3
    assert main(["predict", "compare", str(tmp_path / "b"), "--against", str(tmp_path / "a"),
                 "--models", "tlstma", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["identical"] is True
    assert main(["predict", "compare", str(tmp_path / "c"), "--against", str(tmp_path / "a"),
                 "--models", "tlstma", "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["identical"] is False
    assert out["max_abs_weight_difference"]["T-LSTMa"] > 0.0
    # a cap for a stage that is not trained is an error, not silently ignored
    assert main([*base, "--out", str(tmp_path / "d"), "--epochs", "slstm=3"]) == 1
    assert "not trained" in capsys.readouterr().err


def test_evaluate_with_smoothing_and_true_displacement(
    tmp_path: Path, toy_factory: Callable[..., Recording], capsys: pytest.CaptureFixture[str]
) -> None:
    # shipped checkpoints on a noisy toy recording: --truth-data scores against its clean
    # twin, --smoothing-window changes what T-LSTMa sees and nothing of CV (velocity only)
    import numpy as np

    from reach_risk_ros.offline.highd.noise import add_position_noise

    clean, noisy = tmp_path / "clean", tmp_path / "noisy"
    recording = toy_factory(5, seed=5, vehicles=16)
    write_recording(clean, recording)
    write_recording(noisy, add_position_noise(recording, 0.05, np.random.default_rng(1)))

    def run(*extra: str) -> dict[str, Any]:
        code = main(["predict", "evaluate", "--data", str(noisy), "--models", "tlstma,cv",
                     "--json", *extra])
        assert code == 0
        result: dict[str, Any] = json.loads(capsys.readouterr().out)
        return result

    raw = run()
    true = run("--truth-data", str(clean))
    smooth = run("--truth-data", str(clean), "--smoothing-window", "7")
    assert raw["smoothing"] == "off"
    assert smooth["smoothing"] == "line over 7 samples"
    assert smooth["truth_data"] == str(clean)
    key = "ade_m_2s_overall"
    # the truth's own noise is gone: CV's error drops, and smoothing leaves CV alone
    assert true["models"]["CV"][key] < raw["models"]["CV"][key]
    assert smooth["models"]["CV"][key] == true["models"]["CV"][key]
    assert smooth["models"]["T-LSTMa"][key] != true["models"]["T-LSTMa"][key]
    code = main(["predict", "evaluate", "--data", str(noisy), "--models", "cv",
                 "--smoothing-window", "2"])
    assert code == 1
    assert ">= degree + 2 = 3" in capsys.readouterr().err


def test_train_records_smoothing_and_takes_true_targets(
    tmp_path: Path, toy_factory: Callable[..., Recording], capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 18: a trained checkpoint records its history smoothing (window 0 = raw), and
    ``--truth-data`` trains on the clean twin's displacements (other targets, other loss)."""
    import numpy as np

    from reach_risk_ros.core.predict.checkpoint import load_checkpoint
    from reach_risk_ros.offline.highd.noise import add_position_noise

    clean, noisy = tmp_path / "clean", tmp_path / "noisy"
    for rid in (1, 2, 3):
        recording = toy_factory(rid, seed=30 + rid, vehicles=10)
        write_recording(clean, recording)
        write_recording(noisy, add_position_noise(recording, 0.05, np.random.default_rng(rid)))
    base = ["predict", "train", "--data", str(noisy), "--models", "tlstma", "--val-fraction",
            "0.34", "--time-budget-min", "0", "--epochs", "stage1=1,tlstma=1", "--no-progress",
            "--json"]
    assert main([*base, "--out", str(tmp_path / "raw")]) == 0
    assert main([*base, "--out", str(tmp_path / "true"), "--truth-data", str(clean)]) == 0
    assert main([*base, "--out", str(tmp_path / "smooth"), "--smoothing-window", "5",
                 "--smoothing-degree", "2"]) == 0
    capsys.readouterr()
    raw = load_checkpoint(tmp_path / "raw" / "tlstma.pt")
    true = load_checkpoint(tmp_path / "true" / "tlstma.pt")
    assert raw.trained_smoothing == (0, 1)
    assert true.trained_smoothing == (0, 1)
    assert load_checkpoint(tmp_path / "smooth" / "tlstma.pt").trained_smoothing == (5, 2)
    assert "targets: the future of" in true.info["data"]
    assert "targets" not in raw.info["data"]
    # same inputs and weights at the start, other targets: another loss from the first epoch
    assert raw.info["training"]["train_loss"][0] != true.info["training"]["train_loss"][0]
