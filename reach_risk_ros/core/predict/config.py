"""Settings of the predictor's data layout and network sizes (one frozen dataclass).

Defaults follow the paper (section 5.1): 25 Hz data downsampled by 5 (0.2 s history steps),
2 s of history (10 steps + the current one), predictions in steps of 0.4 s aligned with the SFRS,
encoder 64, decoder 128, FC 32, convolutional social pooling 3x3x64, 3x1x16, maxpool 2x1 on a
13 x 3 grid (Deo & Trivedi 2018). The model predicts 8 steps (3.2 s) so that the 3 s horizon of
Table 3 can be evaluated; the node publishes the first ``published_steps`` = 5 (2.0 s).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from reach_risk_ros.core.predict.errors import PredictError


@dataclass(frozen=True)
class PredictorConfig:
    """Data layout and network sizes shared by the dataset, the models and the node."""

    history_steps: int = 10
    history_dt_s: float = 0.2
    step_dt_s: float = 0.4
    horizon_steps: int = 8
    published_steps: int = 5
    grid_rows: int = 13
    grid_cols: int = 3
    grid_cell_length_m: float = 4.6
    maneuver_neighbour_range_m: float = 100.0
    position_scale_m: tuple[float, float] = (10.0, 2.0)
    accel_scale_mps2: tuple[float, float] = (1.0, 0.5)
    embedding_size: int = 32
    encoder_size: int = 64
    decoder_size: int = 128
    fc_size: int = 32
    conv1_filters: int = 64
    conv2_filters: int = 16
    min_log_sigma: float = -6.0
    max_log_sigma: float = 4.0

    def __post_init__(self) -> None:
        """Check the values that the layout depends on."""
        if self.history_steps < 1 or self.horizon_steps < 1:
            raise PredictError("history_steps and horizon_steps must be >= 1")
        if not 1 <= self.published_steps <= self.horizon_steps:
            raise PredictError("published_steps must lie in 1..horizon_steps")
        if self.grid_rows < 5 or self.grid_cols != 3:
            raise PredictError("the social grid needs grid_cols == 3 and grid_rows >= 5")
        ratio = self.step_dt_s / self.history_dt_s
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise PredictError("step_dt_s must be an integer multiple of history_dt_s")
        if self.history_dt_s <= 0.0 or self.grid_cell_length_m <= 0.0:
            raise PredictError("history_dt_s and grid_cell_length_m must be positive")

    @property
    def history_points(self) -> int:
        """Number of history samples including the current one (11)."""
        return self.history_steps + 1

    @property
    def grid_cells(self) -> int:
        """Cells of the social grid (13 x 3 = 39)."""
        return self.grid_rows * self.grid_cols

    @property
    def maneuver_feature_size(self) -> int:
        """Per-step input of the stage-1 model: target (2) + 6 neighbours x 3 + 2 flags + 1."""
        return 2 + 6 * 3 + 2 + 1

    def horizon_step_count(self, horizon_s: float) -> int:
        """Number of model steps that cover ``horizon_s`` (ceil: 1 s -> 3, 2 s -> 5, 3 s -> 8)."""
        count = math.ceil(horizon_s / self.step_dt_s - 1e-9)
        if not 1 <= count <= self.horizon_steps:
            raise PredictError(
                f"horizon {horizon_s} s needs {count} steps; the model predicts "
                f"{self.horizon_steps} steps of {self.step_dt_s} s"
            )
        return count

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form stored in checkpoints."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> PredictorConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(values) - names
        if unknown:
            raise PredictError(f"unknown predictor config keys: {sorted(unknown)}")
        fixed = dict(values)
        for key in ("position_scale_m", "accel_scale_mps2"):
            if key in fixed:
                fixed[key] = tuple(float(v) for v in fixed[key])
        return cls(**fixed)


#: Fields of :class:`PredictorConfig` that size the network (``with_network_sizes``).
NETWORK_SIZE_FIELDS = ("embedding_size", "encoder_size", "decoder_size", "fc_size",
                       "conv1_filters", "conv2_filters")


def with_network_sizes(text: str) -> PredictorConfig:
    """The paper's :class:`PredictorConfig` with the network sizes of ``text``, e.g.
    ``"decoder_size=64,encoder_size=32"`` (empty: unchanged); other fields, unknown names and
    values below 1 raise :class:`PredictError`."""
    config = PredictorConfig()
    if not text.strip():
        return config
    sizes: dict[str, Any] = {}
    for item in text.split(","):
        name, sep, value = (part.strip() for part in item.partition("="))
        if name not in NETWORK_SIZE_FIELDS or not sep:
            raise PredictError(f"network size {item!r}: expected FIELD=N with FIELD one of "
                               f"{', '.join(NETWORK_SIZE_FIELDS)}")
        try:
            sizes[name] = int(value)
        except ValueError:
            raise PredictError(f"network size {item!r}: {value!r} is not an integer") from None
        if sizes[name] < 1:
            raise PredictError(f"network size {item!r}: must be >= 1")
    return dataclasses.replace(config, **sizes)
