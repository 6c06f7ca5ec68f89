"""FusedForward.multiply_adds: the products of one forward pass, counted from the network
sizes of PredictorConfig (the paper's, DESIGN section 5), independently of the weight shapes
the method reads. ``reach-risk bench predictor`` divides these by the measured time and
by the same run's sgemm rate (issue 14: the product floor of the 2 ms target)."""

from __future__ import annotations

import pytest
import torch

from reach_risk_ros.core.predict.config import PredictorConfig, with_network_sizes
from reach_risk_ros.core.predict.fused import FusedForward
from reach_risk_ros.core.predict.models import Predictor


def _lstm_encoder(rows: int, steps: int, inputs: int, emb: int, hid: int) -> int:
    """Embedding (inputs -> emb) and LSTM input product at every step, recurrent product
    from the second step on (h = 0 before the first)."""
    return rows * steps * (inputs * emb + emb * 4 * hid) + rows * (steps - 1) * hid * 4 * hid


@pytest.mark.parametrize("sizes", ["", "decoder_size=64,encoder_size=32"])
def test_multiply_adds_follow_the_network_sizes(sizes: str) -> None:
    cfg = with_network_sizes(sizes) if sizes else PredictorConfig()
    torch.manual_seed(0)
    fused = FusedForward(Predictor("tlstma", cfg), steps=5)
    batch, pairs, steps, t = 16, 78, 5, cfg.history_points
    e, emb, d, fc = cfg.encoder_size, cfg.embedding_size, cfg.decoder_size, cfg.fc_size
    c1, c2 = cfg.conv1_filters, cfg.conv2_filters
    dyn = fused.dyn_w_t.shape[1]
    pooled = c2 * ((cfg.grid_rows - 4) // 2 + 1)  # conv 3x3, conv 3x1, max pool (2, 1)
    maneuvers = 3
    expected = {
        # target history (x, y, ax, ay) -> encoder -> dyn fully connected layer
        "target_encoder": _lstm_encoder(batch, t, 4, emb, e) + batch * e * dyn,
        "neighbour_encoder": _lstm_encoder(pairs, t, 2, emb, e),
        # conv 3x3 only over the occupied cells (3 kernel rows each), then conv 3x1
        "social_pooling": pairs * e * 3 * c1 + batch * (cfg.grid_rows - 4) * 3 * c1 * c2,
        # decoder input product once (constant input), recurrence from step 2, 5-output head
        "decoder": batch * (dyn + pooled) * 4 * d
        + batch * maneuvers * ((steps - 1) * d * 4 * d + steps * d * 5),
        # stage 1: its encoder over the maneuver features, fc, decoder, 3-way head
        "maneuver_net": _lstm_encoder(batch, t, cfg.maneuver_feature_size, emb, e)
        + batch * e * fc + batch * fc * 4 * d
        + batch * ((steps - 1) * d * 4 * d + steps * d * maneuvers),
    }
    assert fused.multiply_adds(batch, pairs) == expected
    if not sizes:  # the shipped sizes: about 95 MFLOP for the bench's 16-vehicle frame
        assert 2 * sum(expected.values()) == pytest.approx(95.5e6, rel=1e-3)
