"""Checkpoints: weights + config + metrics + training info in one ``torch.save`` file.

Layout: ``{"format": FORMAT, "version": VERSION, "kind": str, "config": dict,
"state_dict": dict, "metrics": dict, "info": dict}`` and optionally ``"calibration": dict``
(a :class:`~reach_risk_ros.core.predict.calibration.SigmaCalibration`, added after training by
``reach-risk predict calibrate``) and ``"history_smoothing": {"window": int, "degree": int}``
(the causal history smoothing the model was trained with, window 0 = raw positions; written by
``predict train`` since issue 18, absent in older checkpoints), loaded with
``weights_only=True``.
Every load problem raises :class:`CheckpointError` naming the file and the fix.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import nn

from reach_risk_ros.core.predict.calibration import SigmaCalibration
from reach_risk_ros.core.predict.config import PredictorConfig
from reach_risk_ros.core.predict.errors import CheckpointError, PredictError
from reach_risk_ros.core.predict.kinematic import KINEMATIC_KINDS, KinematicPredictor
from reach_risk_ros.core.predict.models import MODEL_SPECS, Predictor

FORMAT = "reach_risk_ros.predictor"
VERSION = 1
RETRAIN_HINT = "retrain with `reach-risk predict train` (docs/predict/README.md)"


@dataclass
class LoadedModel:
    """A model in eval mode with what its checkpoint recorded."""

    kind: str
    model: nn.Module
    config: PredictorConfig
    metrics: dict[str, Any] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None
    calibration: SigmaCalibration | None = None
    #: (window, degree) of the history smoothing it was trained with, window 0 = none;
    #: None = not recorded (checkpoints older than issue 18)
    trained_smoothing: tuple[int, int] | None = None


def build_model(kind: str, config: PredictorConfig) -> nn.Module:
    """Fresh model of ``kind`` (learned or kinematic)."""
    if kind in MODEL_SPECS:
        return Predictor(kind, config)
    if kind in KINEMATIC_KINDS:
        return KinematicPredictor(kind, config)
    known = sorted(MODEL_SPECS) + sorted(KINEMATIC_KINDS)
    raise PredictError(f"unknown model kind {kind!r}; known: {known}")


def save_checkpoint(
    path: Path,
    kind: str,
    model: nn.Module,
    config: PredictorConfig,
    *,
    metrics: dict[str, Any] | None = None,
    info: dict[str, Any] | None = None,
    calibration: SigmaCalibration | None = None,
    trained_smoothing: tuple[int, int] | None = None,
) -> None:
    """Write ``model`` to ``path`` atomically (temporary file, then rename);
    ``trained_smoothing`` (window, degree), window 0 = raw histories, None = not recorded."""
    payload: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "kind": kind,
        "config": config.to_dict(),
        "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        "metrics": dict(metrics or {}),
        "info": dict(info or {}),
    }
    if calibration is not None:
        payload["calibration"] = calibration.to_dict()
    if trained_smoothing is not None:
        window, degree = trained_smoothing
        payload["history_smoothing"] = {"window": int(window), "degree": int(degree)}
    _write(path, payload)


def _write(path: Path, payload: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)


def write_calibration(path: Path, calibration: SigmaCalibration | None) -> None:
    """Store ``calibration`` in the checkpoint at ``path`` (None removes it); weights, config,
    metrics and info are kept as they are."""
    load_checkpoint(path)  # validates the file first
    payload = torch.load(path, map_location="cpu", weights_only=True)
    payload.pop("calibration", None)
    if calibration is not None:
        payload["calibration"] = calibration.to_dict()
    _write(path, payload)


def load_checkpoint(path: Path, device: str = "cpu", kind: str | None = None) -> LoadedModel:
    """Load a checkpoint; ``kind`` (if given) must match the stored one."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"model checkpoint {path} does not exist; {RETRAIN_HINT}")
    try:
        payload = torch.load(path, map_location=device, weights_only=True)
    except Exception as err:  # torch raises many types for corrupt files
        raise CheckpointError(
            f"model checkpoint {path} is unreadable ({err}); {RETRAIN_HINT}"
        ) from err
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(
            f"{path} is not a reach_risk_ros predictor checkpoint; {RETRAIN_HINT}"
        )
    if payload.get("version") != VERSION:
        raise CheckpointError(
            f"{path} has checkpoint version {payload.get('version')}, this code reads {VERSION}; "
            f"{RETRAIN_HINT}"
        )
    stored_kind = str(payload.get("kind"))
    if kind is not None and stored_kind != kind:
        raise CheckpointError(f"{path} holds a {stored_kind!r} model, expected {kind!r}")
    try:
        config = PredictorConfig.from_dict(dict(payload["config"]))
        model = build_model(stored_kind, config)
        model.load_state_dict(payload["state_dict"], strict=True)
        calibration = (SigmaCalibration.from_dict(dict(payload["calibration"]))
                       if payload.get("calibration") is not None else None)
        recorded = payload.get("history_smoothing")
        trained_smoothing = (None if recorded is None
                             else (int(recorded["window"]), int(recorded["degree"])))
    except (KeyError, RuntimeError, PredictError, TypeError, ValueError) as err:
        raise CheckpointError(
            f"model checkpoint {path} is incompatible with this code ({err}); {RETRAIN_HINT}"
        ) from err
    model.to(device)
    model.eval()
    return LoadedModel(
        kind=stored_kind,
        model=model,
        config=config,
        metrics=dict(payload.get("metrics", {})),
        info=dict(payload.get("info", {})),
        path=path,
        calibration=calibration,
        trained_smoothing=trained_smoothing,
    )
