"""Reader/writer round trip and the documented format errors."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from reach_risk_ros.offline.highd.errors import HighDConsistencyError, HighDFormatError
from reach_risk_ros.offline.highd.reader import (
    Recording,
    read_recording,
    recording_meta_path,
    tracks_meta_path,
    tracks_path,
    write_recording,
)


def _assert_same(a: Recording, b: Recording) -> None:
    assert a.recording_id == b.recording_id
    assert a.frame_rate_hz == b.frame_rate_hz
    assert a.speed_limit_mps == pytest.approx(b.speed_limit_mps, abs=1e-12)
    assert a.upper_lane_markings == b.upper_lane_markings
    assert a.lower_lane_markings == b.lower_lane_markings
    assert a.tracks_meta == b.tracks_meta
    assert a.recording_meta == b.recording_meta
    assert list(a.tracks) == list(b.tracks) or set(a.tracks) == set(b.tracks)
    for name in a.tracks:
        np.testing.assert_array_equal(a.tracks[name], b.tracks[name], err_msg=name)


def test_round_trip_is_exact_and_bytes_are_stable(recording: Recording, tmp_path: Path) -> None:
    write_recording(tmp_path, recording)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["07_recordingMeta.csv", "07_tracks.csv", "07_tracksMeta.csv"]
    back = read_recording(tmp_path, 7)
    _assert_same(recording, back)
    assert back.track_rows(2) == slice(3, 6)
    assert back.speed_limit_mps == pytest.approx(120 / 3.6)
    first = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    write_recording(tmp_path / "again", back)
    second = {p.name: p.read_bytes() for p in (tmp_path / "again").iterdir()}
    assert first == second
    header = tracks_path(tmp_path, 7).read_text().splitlines()[0]
    assert header.startswith("frame,id,x,y,width,height,xVelocity,yVelocity,")
    assert "8.500;12.250;16.000" in recording_meta_path(tmp_path, 7).read_text()


def test_round_trip_rounds_to_written_decimals(recording: Recording, tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    tracks = dict(recording.tracks)
    tracks["x"] = tracks["x"] + rng.uniform(-0.01, 0.01, tracks["x"].shape)
    noisy = dataclasses.replace(recording, tracks=tracks)
    write_recording(tmp_path, noisy)
    back = read_recording(tmp_path, 7)
    np.testing.assert_allclose(back.tracks["x"], tracks["x"], atol=5e-4 + 1e-12, rtol=0)
    assert not np.array_equal(back.tracks["x"], tracks["x"])


def test_no_speed_limit_is_minus_one(recording: Recording, tmp_path: Path) -> None:
    meta = dict(recording.recording_meta, speedLimit=-1.0)
    rec = dataclasses.replace(recording, recording_meta=meta, speed_limit_mps=-1.0)
    write_recording(tmp_path, rec)
    assert read_recording(tmp_path, 7).speed_limit_mps == -1.0


def _write_then_edit(recording: Recording, tmp_path: Path, which: str, edit) -> None:  # type: ignore[no-untyped-def]
    write_recording(tmp_path, recording)
    path = {
        "tracks": tracks_path(tmp_path, 7),
        "tracksMeta": tracks_meta_path(tmp_path, 7),
        "recordingMeta": recording_meta_path(tmp_path, 7),
    }[which]
    lines = path.read_text().splitlines()
    edit(lines)
    path.write_text("\n".join(lines) + "\n")


def _replace_cell(lines: list[str], line_no: int, column: str, value: str) -> None:
    header = lines[0].split(",")
    cells = lines[line_no - 1].split(",")
    cells[header.index(column)] = value
    lines[line_no - 1] = ",".join(cells)


@pytest.mark.parametrize(
    ("which", "edit", "match"),
    [
        (
            "tracks",
            lambda lines: lines.__setitem__(0, lines[0].replace(",laneId", "")),
            r"07_tracks\.csv: line 1: header has missing columns \['laneId'\]",
        ),
        (
            "tracks",
            lambda lines: lines.__setitem__(0, lines[0] + ",extra"),
            r"07_tracks\.csv: line 1: .*unexpected columns \['extra'\]",
        ),
        (
            "tracks",
            lambda lines: _replace_cell(lines, 3, "xVelocity", "fast"),
            r"07_tracks\.csv: line 3: column 'xVelocity': non-numeric cell 'fast'",
        ),
        (
            "tracks",
            lambda lines: _replace_cell(lines, 4, "laneId", "6.5"),
            r"07_tracks\.csv: line 4: column 'laneId': '6\.5' is not an integer",
        ),
        (
            "tracks",
            lambda lines: lines.__setitem__(5, lines[5] + ",1"),
            r"07_tracks\.csv: line 6: 26 cells, the header has 25",
        ),
        (
            "tracks",
            lambda lines: _replace_cell(lines, 3, "frame", "5"),
            r"07_tracks\.csv: line 3: frame 5 of track 1 follows frame 1",
        ),
        (
            "tracks",
            lambda lines: lines.insert(4, lines.pop(2)),  # row of track 1 after track 2's rows
            r"07_tracks\.csv: line (4|5): (rows of track|frame)",
        ),
        (
            "tracks",
            lambda lines: [_replace_cell(lines, i, "id", "9") for i in (5, 6, 7)],
            r"07_tracks\.csv: line 5: track id 9 is missing from 07_tracksMeta\.csv",
        ),
        (
            "tracksMeta",
            lambda lines: _replace_cell(lines, 2, "numFrames", "4"),
            r"07_tracksMeta\.csv: line 2: initialFrame/finalFrame/numFrames",
        ),
        (
            "tracksMeta",
            lambda lines: _replace_cell(lines, 3, "class", "Bicycle"),
            r"07_tracksMeta\.csv: line 3: class 'Bicycle'",
        ),
        (
            "tracksMeta",
            lambda lines: _replace_cell(lines, 3, "drivingDirection", "3"),
            r"07_tracksMeta\.csv: line 3: drivingDirection 3",
        ),
        (
            "recordingMeta",
            lambda lines: _replace_cell(lines, 2, "upperLaneMarkings", "8.5;x"),
            r"07_recordingMeta\.csv: line 2: column 'upperLaneMarkings'",
        ),
        (
            "recordingMeta",
            lambda lines: _replace_cell(lines, 2, "frameRate", "abc"),
            r"07_recordingMeta\.csv: line 2: column 'frameRate': non-numeric cell 'abc'",
        ),
    ],
)
def test_bad_files_name_file_line_and_problem(
    recording: Recording,
    tmp_path: Path,
    which: str,
    edit,  # type: ignore[no-untyped-def]
    match: str,
) -> None:
    _write_then_edit(recording, tmp_path, which, edit)
    with pytest.raises(HighDFormatError, match=match):
        read_recording(tmp_path, 7)


def test_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(HighDFormatError, match=r"07_recordingMeta\.csv: file not found"):
        read_recording(tmp_path, 7)


def test_meta_row_without_track_rows(recording: Recording, tmp_path: Path) -> None:
    def drop_track_2(lines: list[str]) -> None:
        del lines[4:]

    _write_then_edit(recording, tmp_path, "tracks", drop_track_2)
    with pytest.raises(HighDFormatError, match=r"07_tracksMeta\.csv: line 3: track id 2 has no"):
        read_recording(tmp_path, 7)


def test_inconsistent_recording_is_rejected_and_nothing_is_written(
    recording: Recording, tmp_path: Path
) -> None:
    with pytest.raises(HighDConsistencyError, match=r"speedLimit=120\.0 km/h"):
        dataclasses.replace(recording, speed_limit_mps=30.0)
    write_recording(tmp_path, recording)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    bad = dataclasses.replace(
        recording, recording_meta=dict(recording.recording_meta, weekDay="Mon,Tue")
    )
    with pytest.raises(HighDConsistencyError, match="cannot go into a CSV cell"):
        write_recording(tmp_path / "out", bad)
    assert not (tmp_path / "out").exists()
    tracks = dict(bad.tracks, x=bad.tracks["x"] + 1.0)  # would change the tracks file
    with pytest.raises(HighDConsistencyError, match="cannot go into a CSV cell"):
        write_recording(tmp_path, dataclasses.replace(bad, tracks=tracks))
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


def test_unsorted_rows_are_rejected(recording: Recording) -> None:
    order = np.r_[3:6, 0:3]
    tracks = {k: v[order] for k, v in recording.tracks.items()}
    with pytest.raises(HighDConsistencyError, match=r"sorted by \(id, frame\)"):
        dataclasses.replace(recording, tracks=tracks)
