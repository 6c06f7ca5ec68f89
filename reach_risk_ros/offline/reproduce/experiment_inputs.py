"""The inputs the experiments load: SFRS settings, the BRS value table, the predictor
checkpoints (found through :mod:`reach_risk_ros.core.resources`, the one lookup of package
files).

A missing table or checkpoint is not an error of the reproduction: the experiments that need
it are reported as not run, with the reason, and their claims as not holding.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from reach_risk_ros.core.brs.table import ValueTable, default_table_path, load_table
from reach_risk_ros.core.predict.calibration import SigmaCalibration, resolve
from reach_risk_ros.core.predict.models import Predictor
from reach_risk_ros.core.sfrs.config import SfrsConfig, load_sfrs_config

METHODS = ("hsrs", "psrs", "psrs-3beta", "psrs-5beta")
METHOD_NAMES = {"hsrs": "HSRS", "psrs": "PSRS", "psrs-3beta": "PSRS-3β", "psrs-5beta": "PSRS-5β"}


def default_models_dir() -> Path:
    """The checkpoints shipped with the package (reach_risk_ros/data/models/)."""
    from reach_risk_ros.core.resources import models_dir

    return models_dir()


@dataclass
class ExperimentInputs:
    """Loaded inputs and, for each missing one, why."""

    settings: SfrsConfig
    table: ValueTable | None
    model: Predictor | None
    models_dir: Path
    missing: dict[str, str] = field(default_factory=dict)
    gate_margin_m: float = 0.0
    #: the T-LSTMa's sigma calibration as predictor_node uses it by default (config/
    #: predictor.yaml ``sigma_calibration``); None: the paper's rule (raw sigmas)
    calibration: SigmaCalibration | None = None
    #: the checkpoint's calibration whatever the node default (for the side-by-side section)
    fitted_calibration: SigmaCalibration | None = None
    sigma_scheme: str = "paper"

    @property
    def rounding(self) -> str:
        """The shipped SFRS position rounding (config/sfrs.yaml)."""
        return self.settings.grid.position_rounding

    @property
    def methods(self) -> tuple[str, ...]:
        """Methods that can run (psrs* need the T-LSTMa checkpoint)."""
        return METHODS if self.model is not None else ("hsrs",)


def load_experiment_inputs(table_path: Path | None = None,
                           models_dir: Path | None = None) -> ExperimentInputs:
    """Load the SFRS settings, value table and T-LSTMa; record what is missing."""
    from reach_risk_ros.core.errors import ReachRiskError
    from reach_risk_ros.core.predict.checkpoint import load_checkpoint

    missing: dict[str, str] = {}
    path = table_path or default_table_path()
    table = None
    try:
        table = load_table(path)
    except (ReachRiskError, OSError) as err:
        missing["brs_table"] = f"{path}: {err}"
    models_dir = models_dir or default_models_dir()
    model = None
    fitted = None
    ckpt = models_dir / "tlstma.pt"
    try:
        loaded = load_checkpoint(ckpt, kind="tlstma")
        if isinstance(loaded.model, Predictor):
            model = loaded.model
            fitted = loaded.calibration
        else:
            missing["tlstma"] = f"{ckpt}: not a learned predictor"
    except (ReachRiskError, OSError) as err:
        missing["tlstma"] = f"{ckpt}: {err}"
    scheme = sigma_scheme()
    calibration = resolve(scheme, fitted, str(ckpt)) if model is not None else None
    return ExperimentInputs(load_sfrs_config(), table, model, models_dir, missing,
                     gate_margin_m=gate_margin(), calibration=calibration,
                     fitted_calibration=fitted, sigma_scheme=scheme)


def sigma_scheme() -> str:
    """``sigma_calibration`` of ``predictor_node`` in config/predictor.yaml (``paper`` when
    absent)."""
    import yaml

    from reach_risk_ros.core.resources import config_path

    path = config_path("predictor.yaml")
    if not path.exists():
        return "paper"
    raw = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    params = raw.get("predictor_node", {}).get("ros__parameters", {})
    return str(params.get("sigma_calibration", "paper"))


def gate_margin() -> float:
    """``margin_m`` of ``brs_gate_node`` in config/brs.yaml (0, the paper's, when absent)."""
    from reach_risk_ros.core.resources import config_path
    from reach_risk_ros.offline.brs.gate_study import shipped_margin

    return shipped_margin(config_path("brs.yaml"))
