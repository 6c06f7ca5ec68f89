"""Network sizes other than the paper's (``predict train --network``, ``bench predictor
--compare-sizes``)."""

from __future__ import annotations

import pytest

from reach_risk_ros.core.predict.config import PredictorConfig, with_network_sizes
from reach_risk_ros.core.predict.errors import PredictError


def test_network_sizes_from_text() -> None:
    assert with_network_sizes("") == PredictorConfig()
    small = with_network_sizes("decoder_size=64, encoder_size=32")
    assert (small.decoder_size, small.encoder_size) == (64, 32)
    assert small.fc_size == PredictorConfig().fc_size  # the rest unchanged
    assert PredictorConfig.from_dict(small.to_dict()) == small  # a checkpoint keeps them
    for bad in ("history_steps=3", "decoder_size", "decoder_size=x", "decoder_size=0"):
        with pytest.raises(PredictError, match="network size"):
            with_network_sizes(bad)
