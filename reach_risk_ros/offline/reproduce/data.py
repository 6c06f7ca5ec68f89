"""Held-out simulated traffic recordings (the predictor's test seeds, never used in training).

docs/predict/README.md: the shipped checkpoints were trained on seeds 1..12 (ids 1..12); the
held-out test recordings are seeds 1001.. with ids 51.. (120 s each). Simulated once per run.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from reach_risk_ros.offline.highd.reader import Recording, write_recording
from reach_risk_ros.offline.sim.traffic import traffic_recording

TEST_SEED_BASE = 1000
TEST_ID_BASE = 50


@lru_cache(maxsize=8)
def held_out_recording(index: int, duration_s: float, noise_sigma_m: float = 0.0) -> Recording:
    """Held-out recording ``index`` (1-based): seed 1000 + index, id 50 + index; tracking
    noise N(0, ``noise_sigma_m``^2) [m] on the positions when > 0."""
    return traffic_recording(duration_s, TEST_SEED_BASE + index, TEST_ID_BASE + index,
                             noise_sigma_m)


def test_recording(index: int, duration_s: float) -> Recording:
    """Held-out recording ``index`` (1-based) without tracking noise."""
    return held_out_recording(index, duration_s)


def write_test_recordings(data_dir: Path, count: int, duration_s: float) -> list[int]:
    """Write ``count`` held-out recordings to ``data_dir``; their ids."""
    data_dir.mkdir(parents=True, exist_ok=True)
    ids = []
    for i in range(1, count + 1):
        rec = test_recording(i, duration_s)
        write_recording(data_dir, rec)
        ids.append(rec.recording_id)
    return ids
