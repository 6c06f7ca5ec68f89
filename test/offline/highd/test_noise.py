"""Tracking noise (offline/highd/noise.py) and the converter's --position-noise option."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from reach_risk_ros.cli import main
from reach_risk_ros.offline.highd.noise import add_position_noise
from reach_risk_ros.offline.highd.reader import read_recording, write_recording
from reach_risk_ros.offline.sim.cutin import CutInConfig, simulate_cutin


def test_noise_has_the_asked_size_on_positions_only() -> None:
    rec = simulate_cutin(CutInConfig()).recording
    noisy = add_position_noise(rec, 0.05, np.random.default_rng(3))
    for column in ("x", "y"):
        err = noisy.tracks[column] - rec.tracks[column]
        assert abs(float(err.mean())) < 0.02
        assert float(err.std()) == pytest.approx(0.05, rel=0.15)
    for column in ("xVelocity", "yVelocity", "xAcceleration", "laneId"):
        np.testing.assert_array_equal(noisy.tracks[column], rec.tracks[column])
    again = add_position_noise(rec, 0.05, np.random.default_rng(3))
    np.testing.assert_array_equal(again.tracks["x"], noisy.tracks["x"])
    np.testing.assert_array_equal(add_position_noise(rec, 0.0, np.random.default_rng(0))
                                  .tracks["x"], rec.tracks["x"])
    with pytest.raises(ValueError, match="sigma"):
        add_position_noise(rec, -1.0, np.random.default_rng(0))


def test_convert_highd_position_noise_moves_the_published_tracks(tmp_path: Path) -> None:
    from rosbags.rosbag2 import Reader

    from reach_risk_ros.offline.bagio.msgdefs import build_typestore

    write_recording(tmp_path / "csv", simulate_cutin(CutInConfig()).recording)
    rec = read_recording(tmp_path / "csv", 1)
    xs = {}
    for name, extra in (("clean", []), ("noisy", ["--position-noise", "0.1", "--noise-seed",
                                                  "1"])):
        assert main(["convert-highd", "--data-dir", str(tmp_path / "csv"), "--recording", "1",
                     "--ego", "1", "--out", str(tmp_path / name), *extra]) == 0
        store = build_typestore()
        with Reader(tmp_path / name) as reader:
            cons = [c for c in reader.connections if c.topic == "/tracks"]
            xs[name] = np.array([store.deserialize_cdr(raw, c.msgtype).ego.x
                                 for c, _, raw in reader.messages(connections=cons)])
    diff = xs["noisy"] - xs["clean"]
    assert diff.shape[0] > 50
    assert float(diff.std()) == pytest.approx(0.1, rel=0.25)
    assert rec.frame_rate_hz == 25.0
