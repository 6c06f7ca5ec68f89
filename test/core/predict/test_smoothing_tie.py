"""The history smoothing a checkpoint was trained with, and the parameters that may follow or
contradict it (issue 18): recorded on save, kept by the calibration, resolved for the node."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from reach_risk_ros.core.predict.calibration import SigmaCalibration
from reach_risk_ros.core.predict.checkpoint import (
    load_checkpoint,
    save_checkpoint,
    write_calibration,
)
from reach_risk_ros.core.predict.config import PredictorConfig
from reach_risk_ros.core.predict.errors import PredictError
from reach_risk_ros.core.predict.models import Predictor
from reach_risk_ros.core.predict.smoothing import HistorySmoothing, resolve_smoothing

CALIBRATION = SigmaCalibration(weights=((0.8, 0.2),), scales=(((0.5, 0.5), (2.0, 2.0)),))


def _save(path: Path, trained: tuple[int, int] | None) -> Path:
    torch.manual_seed(0)
    save_checkpoint(path, "tlstma", Predictor("tlstma", PredictorConfig()), PredictorConfig(),
                    trained_smoothing=trained)
    return path


def test_checkpoint_records_the_smoothing_and_calibration_keeps_it(tmp_path: Path) -> None:
    assert load_checkpoint(_save(tmp_path / "old.pt", None)).trained_smoothing is None
    assert load_checkpoint(_save(tmp_path / "raw.pt", (0, 1))).trained_smoothing == (0, 1)
    path = _save(tmp_path / "k7.pt", (7, 2))
    write_calibration(path, CALIBRATION)
    loaded = load_checkpoint(path)
    assert loaded.trained_smoothing == (7, 2)
    assert loaded.calibration is not None


def test_the_shipped_checkpoints_record_what_their_docs_say() -> None:
    from reach_risk_ros.core import resources

    # S-LSTMa predates the record (None: runs raw unless the parameters say otherwise)
    assert load_checkpoint(resources.model_path("slstma")).trained_smoothing is None
    assert load_checkpoint(resources.model_path("tlstma")).trained_smoothing in (None, (0, 1))


@pytest.mark.parametrize(
    ("window", "degree", "trained", "expected"),
    [
        (-1, 0, None, None),  # old checkpoint: off
        (7, 0, None, HistorySmoothing(7, 1)),  # old checkpoint: the parameters decide
        (5, 2, None, HistorySmoothing(5, 2)),
        (0, 1, None, None),
        (-1, 0, (0, 1), None),  # trained raw
        (0, 0, (0, 1), None),
        (0, 2, (0, 1), None),  # degree means nothing without smoothing
        (-1, 0, (7, 1), HistorySmoothing(7, 1)),  # follows the checkpoint
        (7, 1, (7, 1), HistorySmoothing(7, 1)),
        (-1, 2, (9, 2), HistorySmoothing(9, 2)),
    ],
)
def test_parameters_follow_the_checkpoint(window: int, degree: int,
                                          trained: tuple[int, int] | None,
                                          expected: HistorySmoothing | None) -> None:
    assert resolve_smoothing(window, degree, trained, "m.pt") == expected


@pytest.mark.parametrize(
    ("window", "degree", "trained", "parameter"),
    [
        (7, 0, (0, 1), "history_smoothing_window 7"),  # smoothing a raw-trained model
        (0, 0, (7, 1), "history_smoothing_window 0"),  # raw input to a smoothed model
        (5, 1, (7, 1), "history_smoothing_window 5"),
        (-1, 2, (7, 1), "history_smoothing_degree 2"),
        (7, 2, (7, 1), "history_smoothing_degree 2"),
    ],
)
def test_a_contradiction_names_the_file_and_the_parameter(window: int, degree: int,
                                                          trained: tuple[int, int],
                                                          parameter: str) -> None:
    with pytest.raises(PredictError, match=r"contradicts /x/tlstma\.pt") as err:
        resolve_smoothing(window, degree, trained, "/x/tlstma.pt")
    assert parameter in str(err.value)
    assert "-1 (follow the checkpoint)" in str(err.value)


def test_bad_parameter_values_are_refused() -> None:
    with pytest.raises(PredictError, match="-1"):
        resolve_smoothing(-2, 0, None, "m.pt")
    with pytest.raises(PredictError, match=r">= degree \+ 2"):
        resolve_smoothing(2, 1, None, "m.pt")
