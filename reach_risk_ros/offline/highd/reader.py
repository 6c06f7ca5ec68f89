"""Read and write recordings in the highD CSV format (``XX_tracks.csv``, ``XX_tracksMeta.csv``,
``XX_recordingMeta.csv``); conventions in :mod:`reach_risk_ros.offline.highd.columns`.

The same code reads the real highD dataset and the recordings of the project's own simulators
(``reach_risk_ros.offline.sim``), which write this exact format.

Reading validates everything it relies on and raises :class:`HighDFormatError` naming the file,
the 1-based line and the problem: missing or extra columns, a wrong number of cells, a
non-numeric or non-finite cell, a non-integral id or frame, rows of one track not contiguous or
frames not increasing by one, a track id missing from tracksMeta (and the reverse), tracksMeta
frame ranges that disagree with the rows, an unknown class or driving direction.

Writing validates the whole recording and formats all three files in memory before touching the
disk, writes them to temporary files in the target directory and renames them into place, so a
failure never leaves a half-written file.
"""

from __future__ import annotations

import csv
import io
import itertools
import math
import os
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros.offline.highd.columns import (
    DRIVING_DIRECTIONS,
    RECORDING_META_COLUMNS,
    RECORDING_META_INTEGER_COLUMNS,
    RECORDING_META_STRING_COLUMNS,
    TRACKS_COLUMNS,
    TRACKS_INTEGER_COLUMNS,
    TRACKS_META_COLUMNS,
    TRACKS_META_INTEGER_COLUMNS,
    TRACKS_META_STRING_COLUMNS,
    VEHICLE_CLASSES,
)
from reach_risk_ros.offline.highd.errors import HighDConsistencyError, HighDFormatError

FLOAT_DECIMALS = 3
"""Decimals written for non-integer cells (the real highD files use 2; 3 keeps millimetres)."""

KMH_PER_MPS = 3.6

MetaValue = float | str


def tracks_path(data_dir: Path, recording_id: int) -> Path:
    """``data_dir/XX_tracks.csv`` (two-digit, zero-padded id, as in highD)."""
    return Path(data_dir) / f"{recording_id:02d}_tracks.csv"


def tracks_meta_path(data_dir: Path, recording_id: int) -> Path:
    """``data_dir/XX_tracksMeta.csv``."""
    return Path(data_dir) / f"{recording_id:02d}_tracksMeta.csv"


def recording_meta_path(data_dir: Path, recording_id: int) -> Path:
    """``data_dir/XX_recordingMeta.csv``."""
    return Path(data_dir) / f"{recording_id:02d}_recordingMeta.csv"


@dataclass(frozen=True, eq=False)
class Recording:
    """One highD recording in memory, in highD's own image frame and column names.

    ``tracks`` maps every ``XX_tracks.csv`` column to a float64 array of shape (N,), rows
    sorted by (id, frame) with the frames of each track consecutive. ``tracks_meta`` maps each
    track id to its tracksMeta row, ``recording_meta`` is the recordingMeta row (strings for
    ``class``, ``month``, ``weekDay``, ``startTime`` and the lane-marking cells, floats else).
    The typed fields repeat what the metadata says, converted: ``speed_limit_mps`` is
    ``speedLimit / 3.6`` or -1 when the file says -1 (no limit).

    Construction validates the consistency of all parts (:class:`HighDConsistencyError`).
    """

    recording_id: int
    frame_rate_hz: float
    speed_limit_mps: float
    upper_lane_markings: tuple[float, ...]
    lower_lane_markings: tuple[float, ...]
    tracks_meta: dict[int, dict[str, MetaValue]]
    tracks: dict[str, NDArray[np.float64]]
    recording_meta: dict[str, MetaValue]
    _row_slices: dict[int, slice] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_row_slices", _validate_recording(self))

    def track_rows(self, track_id: int) -> slice:
        """Rows of track ``track_id`` in every ``tracks`` column (KeyError if unknown)."""
        try:
            return self._row_slices[track_id]
        except KeyError:
            raise KeyError(f"track {track_id} is not in recording {self.recording_id}") from None

    @property
    def track_ids(self) -> tuple[int, ...]:
        """All track ids, ascending."""
        return tuple(self._row_slices)

    @property
    def num_rows(self) -> int:
        """Number of rows of ``tracks``."""
        return int(self.tracks["frame"].shape[0])


def speed_limit_from_kmh(speed_limit_kmh: float) -> float:
    """highD ``speedLimit`` [km/h, -1 none] -> m/s (-1 none)."""
    return -1.0 if speed_limit_kmh < 0 else speed_limit_kmh / KMH_PER_MPS


def format_lane_markings(markings: Sequence[float]) -> str:
    """Lane markings as highD writes them: ``;``-separated y values [m]."""
    return ";".join(_format_float(m) for m in markings)


def parse_lane_markings(text: str) -> tuple[float, ...]:
    """Parse a ``;``-separated lane-marking cell (ValueError when malformed)."""
    values = tuple(float(part) for part in text.split(";"))
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"non-finite lane marking in {text!r}")
    if any(b <= a for a, b in itertools.pairwise(values)):
        raise ValueError(f"lane markings {text!r} are not strictly ascending")
    return values


def _validate_recording(rec: Recording) -> dict[int, slice]:
    """Check every consistency rule; returns track id -> row slice."""
    missing = [c for c in TRACKS_COLUMNS if c not in rec.tracks]
    extra = [c for c in rec.tracks if c not in TRACKS_COLUMNS]
    if missing or extra:
        raise HighDConsistencyError(f"tracks columns: missing {missing}, unexpected {extra}")
    n = rec.tracks["frame"].shape[0]
    for name in TRACKS_COLUMNS:
        column = rec.tracks[name]
        if column.shape != (n,) or column.dtype != np.float64:
            raise HighDConsistencyError(
                f"tracks column {name!r} must be float64 of shape ({n},), "
                f"got {column.dtype} {column.shape}"
            )
        if not np.all(np.isfinite(column)):
            raise HighDConsistencyError(f"tracks column {name!r} has non-finite values")
        if name in TRACKS_INTEGER_COLUMNS and not np.all(column == np.round(column)):
            raise HighDConsistencyError(f"tracks column {name!r} has non-integral values")
    ids = rec.tracks["id"].astype(np.int64)
    frames = rec.tracks["frame"].astype(np.int64)
    if n > 1:
        id_step = np.diff(ids)
        same = id_step == 0
        if np.any(id_step < 0) or np.any(np.diff(frames)[same] != 1):
            raise HighDConsistencyError(
                "tracks rows must be sorted by (id, frame) with consecutive frames per track"
            )
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]]) if n else np.zeros(0, np.int64)
    ends = np.r_[starts[1:], n]
    slices = {int(ids[s]): slice(int(s), int(e)) for s, e in zip(starts, ends, strict=True)}
    if set(slices) != set(rec.tracks_meta):
        only_tracks = sorted(set(slices) - set(rec.tracks_meta))
        only_meta = sorted(set(rec.tracks_meta) - set(slices))
        raise HighDConsistencyError(
            f"track ids missing from tracksMeta: {only_tracks}; "
            f"tracksMeta ids without rows: {only_meta}"
        )
    for track_id, rows in slices.items():
        meta = rec.tracks_meta[track_id]
        first, last = int(frames[rows.start]), int(frames[rows.stop - 1])
        problem = _meta_problem(meta, track_id, first, last)
        if problem:
            raise HighDConsistencyError(f"tracksMeta of track {track_id}: {problem}")
    if rec.frame_rate_hz <= 0 or not math.isfinite(rec.frame_rate_hz):
        raise HighDConsistencyError(f"frame rate must be positive, got {rec.frame_rate_hz}")
    meta = rec.recording_meta
    if set(meta) != set(RECORDING_META_COLUMNS):
        raise HighDConsistencyError(
            f"recordingMeta keys must be exactly {list(RECORDING_META_COLUMNS)}, got {list(meta)}"
        )
    expected = {
        "id": float(rec.recording_id),
        "frameRate": rec.frame_rate_hz,
        "upperLaneMarkings": format_lane_markings(rec.upper_lane_markings),
        "lowerLaneMarkings": format_lane_markings(rec.lower_lane_markings),
    }
    for key, value in expected.items():
        stored = meta[key]
        same_value = (
            parse_lane_markings(str(stored)) == parse_lane_markings(str(value))
            if key.endswith("LaneMarkings")
            else stored == value
        )
        if not same_value:
            raise HighDConsistencyError(
                f"recordingMeta {key}={stored!r} but the recording has {value!r}"
            )
    limit = speed_limit_from_kmh(float(meta["speedLimit"]))
    if not math.isclose(limit, rec.speed_limit_mps, rel_tol=1e-9, abs_tol=1e-9):
        raise HighDConsistencyError(
            f"recordingMeta speedLimit={meta['speedLimit']} km/h but speed_limit_mps="
            f"{rec.speed_limit_mps}"
        )
    for markings in (rec.upper_lane_markings, rec.lower_lane_markings):
        parse_lane_markings(format_lane_markings(markings))
    return slices


def _meta_problem(meta: dict[str, MetaValue], track_id: int, first: int, last: int) -> str:
    """Why a tracksMeta row disagrees with its track's rows ('' when it does not)."""
    missing = [c for c in TRACKS_META_COLUMNS if c not in meta]
    if missing:
        return f"missing keys {missing}"
    if meta["id"] != track_id:
        return f"id {meta['id']} != {track_id}"
    if meta["class"] not in VEHICLE_CLASSES:
        return f"class {meta['class']!r} is not one of {sorted(VEHICLE_CLASSES)}"
    if meta["drivingDirection"] not in DRIVING_DIRECTIONS:
        return f"drivingDirection {meta['drivingDirection']} is not 1 or 2"
    if (meta["initialFrame"], meta["finalFrame"], meta["numFrames"]) != (
        first,
        last,
        last - first + 1,
    ):
        return (
            f"initialFrame/finalFrame/numFrames = {meta['initialFrame']}/{meta['finalFrame']}/"
            f"{meta['numFrames']} but the rows span frames {first}..{last}"
        )
    return ""


# --------------------------------------------------------------------------------- reading


def _check_header(path: Path, header: list[str], expected: Sequence[str]) -> None:
    missing = [c for c in expected if c not in header]
    extra = [c for c in header if c not in expected]
    duplicated = sorted({c for c in header if header.count(c) > 1})
    if missing or extra or duplicated:
        raise HighDFormatError(
            f"{path}: line 1: header has missing columns {missing}, unexpected columns {extra}"
            + (f", duplicated columns {duplicated}" if duplicated else "")
        )


def _read_lines(path: Path) -> list[str]:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise HighDFormatError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError) as err:
        raise HighDFormatError(f"{path}: cannot read: {err}") from err
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise HighDFormatError(f"{path}: line 1: file is empty (no header)")
    return lines


def _parse_number(path: Path, line_no: int, column: str, cell: str, integer: bool) -> float:
    try:
        value = float(cell)
    except ValueError:
        raise HighDFormatError(
            f"{path}: line {line_no}: column {column!r}: non-numeric cell {cell!r}"
        ) from None
    if not math.isfinite(value):
        raise HighDFormatError(f"{path}: line {line_no}: column {column!r}: non-finite {cell!r}")
    if integer and value != round(value):
        raise HighDFormatError(
            f"{path}: line {line_no}: column {column!r}: {cell!r} is not an integer"
        )
    return value


def _scan_numeric_rows(path: Path, lines: list[str], header: list[str]) -> None:
    """Slow path: find and report the first malformed row of a numeric table."""
    for index, line in enumerate(lines[1:], start=2):
        cells = line.split(",")
        if len(cells) != len(header):
            raise HighDFormatError(
                f"{path}: line {index}: {len(cells)} cells, the header has {len(header)}"
            )
        for column, cell in zip(header, cells, strict=True):
            _parse_number(path, index, column, cell.strip(), column in TRACKS_INTEGER_COLUMNS)


def _read_tracks_table(path: Path) -> dict[str, NDArray[np.float64]]:
    """All columns of ``XX_tracks.csv`` in file order (no sorting yet)."""
    lines = _read_lines(path)
    header = [c.strip() for c in lines[0].split(",")]
    _check_header(path, header, TRACKS_COLUMNS)
    body = "\n".join(lines[1:])
    try:
        table = np.loadtxt(
            io.StringIO(body), delimiter=",", dtype=np.float64, ndmin=2, comments=None
        )
    except ValueError:
        _scan_numeric_rows(path, lines, header)
        raise HighDFormatError(f"{path}: malformed table") from None
    if table.size == 0:
        table = np.zeros((0, len(header)))
    if table.shape[1] != len(header):
        _scan_numeric_rows(path, lines, header)
    bad = ~np.isfinite(table)
    integer_idx = [i for i, c in enumerate(header) if c in TRACKS_INTEGER_COLUMNS]
    bad[:, integer_idx] |= table[:, integer_idx] != np.round(table[:, integer_idx])
    if np.any(bad):
        _scan_numeric_rows(path, lines, header)
    return {name: np.ascontiguousarray(table[:, i]) for i, name in enumerate(header)}


def _read_dict_rows(
    path: Path,
    expected: Sequence[str],
    string_columns: frozenset[str],
    integer_columns: frozenset[str],
) -> list[tuple[int, dict[str, MetaValue]]]:
    """Rows of a small CSV as (line number, {column: value})."""
    lines = _read_lines(path)
    reader = csv.reader(lines)
    header = [c.strip() for c in next(reader)]
    _check_header(path, header, expected)
    rows: list[tuple[int, dict[str, MetaValue]]] = []
    for line_no, cells in enumerate(reader, start=2):
        if len(cells) != len(header):
            raise HighDFormatError(
                f"{path}: line {line_no}: {len(cells)} cells, the header has {len(header)}"
            )
        row: dict[str, MetaValue] = {}
        for column, raw in zip(header, cells, strict=True):
            cell = raw.strip()
            if column in string_columns:
                row[column] = cell
            else:
                row[column] = _parse_number(path, line_no, column, cell, column in integer_columns)
        rows.append((line_no, row))
    return rows


def read_recording(data_dir: Path, recording_id: int) -> Recording:
    """Read recording ``recording_id`` from ``data_dir`` (highD's ``XX_*.csv`` files).

    Raises :class:`HighDFormatError` naming the file, line and problem for any malformed or
    inconsistent input.
    """
    data_dir = Path(data_dir)
    t_path = tracks_path(data_dir, recording_id)
    tm_path = tracks_meta_path(data_dir, recording_id)
    rm_path = recording_meta_path(data_dir, recording_id)

    rec_rows = _read_dict_rows(
        rm_path,
        RECORDING_META_COLUMNS,
        RECORDING_META_STRING_COLUMNS,
        RECORDING_META_INTEGER_COLUMNS,
    )
    if len(rec_rows) != 1:
        raise HighDFormatError(f"{rm_path}: expected exactly one data row, got {len(rec_rows)}")
    rm_line, recording_meta = rec_rows[0]
    if recording_meta["id"] != recording_id:
        raise HighDFormatError(
            f"{rm_path}: line {rm_line}: id {recording_meta['id']} but the file name says "
            f"{recording_id}"
        )
    markings: dict[str, tuple[float, ...]] = {}
    for key in ("upperLaneMarkings", "lowerLaneMarkings"):
        try:
            markings[key] = parse_lane_markings(str(recording_meta[key]))
        except ValueError as err:
            raise HighDFormatError(f"{rm_path}: line {rm_line}: column {key!r}: {err}") from err
    frame_rate = float(recording_meta["frameRate"])
    if frame_rate <= 0:
        raise HighDFormatError(f"{rm_path}: line {rm_line}: frameRate {frame_rate} must be > 0")

    meta_rows = _read_dict_rows(
        tm_path, TRACKS_META_COLUMNS, TRACKS_META_STRING_COLUMNS, TRACKS_META_INTEGER_COLUMNS
    )
    tracks_meta: dict[int, dict[str, MetaValue]] = {}
    meta_line: dict[int, int] = {}
    for line_no, row in meta_rows:
        track_id = int(row["id"])
        if track_id in tracks_meta:
            raise HighDFormatError(f"{tm_path}: line {line_no}: duplicate track id {track_id}")
        if row["class"] not in VEHICLE_CLASSES:
            raise HighDFormatError(
                f"{tm_path}: line {line_no}: class {row['class']!r} is not one of "
                f"{sorted(VEHICLE_CLASSES)}"
            )
        if row["drivingDirection"] not in DRIVING_DIRECTIONS:
            raise HighDFormatError(
                f"{tm_path}: line {line_no}: drivingDirection {row['drivingDirection']} "
                "is not 1 or 2"
            )
        tracks_meta[track_id] = row
        meta_line[track_id] = line_no

    tracks = _read_tracks_table(t_path)
    ids = tracks["id"].astype(np.int64)
    frames = tracks["frame"].astype(np.int64)
    n = ids.shape[0]
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]]) if n else np.zeros(0, np.int64)
    seen: set[int] = set()
    for start in starts:
        track_id = int(ids[start])
        line_no = int(start) + 2
        if track_id in seen:
            raise HighDFormatError(
                f"{t_path}: line {line_no}: rows of track {track_id} resume after other tracks "
                "(rows must be grouped by id)"
            )
        if track_id not in tracks_meta:
            raise HighDFormatError(
                f"{t_path}: line {line_no}: track id {track_id} is missing from {tm_path.name}"
            )
        seen.add(track_id)
    if n > 1:
        bad = np.flatnonzero((ids[1:] == ids[:-1]) & (frames[1:] != frames[:-1] + 1))
        if bad.size:
            bad_row = int(bad[0]) + 1
            raise HighDFormatError(
                f"{t_path}: line {bad_row + 2}: frame {frames[bad_row]} of track "
                f"{ids[bad_row]} follows frame {frames[bad_row - 1]} "
                "(frames of a track must increase by 1)"
            )
    for track_id in sorted(set(tracks_meta) - seen):
        raise HighDFormatError(
            f"{tm_path}: line {meta_line[track_id]}: track id {track_id} has no rows in "
            f"{t_path.name}"
        )
    ends = np.r_[starts[1:], n]
    for start, end in zip(starts, ends, strict=True):
        track_id = int(ids[start])
        problem = _meta_problem(
            tracks_meta[track_id], track_id, int(frames[start]), int(frames[end - 1])
        )
        if problem:
            raise HighDFormatError(f"{tm_path}: line {meta_line[track_id]}: {problem}")
    if n > 1 and np.any(np.diff(ids) < 0):  # grouped but not ascending: sort the blocks
        order = np.lexsort((frames, ids))
        tracks = {name: np.ascontiguousarray(col[order]) for name, col in tracks.items()}

    try:
        return Recording(
            recording_id=recording_id,
            frame_rate_hz=frame_rate,
            speed_limit_mps=speed_limit_from_kmh(float(recording_meta["speedLimit"])),
            upper_lane_markings=markings["upperLaneMarkings"],
            lower_lane_markings=markings["lowerLaneMarkings"],
            tracks_meta=dict(sorted(tracks_meta.items())),
            tracks=tracks,
            recording_meta=recording_meta,
        )
    except HighDConsistencyError as err:
        raise HighDFormatError(f"{data_dir}: recording {recording_id:02d}: {err}") from err


# --------------------------------------------------------------------------------- writing


def _format_float(value: float) -> str:
    """Fixed decimals; a value that rounds to zero is written without a minus sign."""
    return f"{round(float(value), FLOAT_DECIMALS) + 0.0:.{FLOAT_DECIMALS}f}"


def _format_meta_value(column: str, value: MetaValue, integer_columns: frozenset[str]) -> str:
    if isinstance(value, str):
        if any(ch in value for ch in ',\n\r"'):
            raise HighDConsistencyError(f"{column}: string {value!r} cannot go into a CSV cell")
        return value
    if column in integer_columns:
        return str(round(value))
    return _format_float(value)


def _format_rows(
    columns: Sequence[str],
    rows: Iterable[dict[str, MetaValue]],
    integer_columns: frozenset[str],
    string_columns: frozenset[str],
) -> str:
    out = [",".join(columns)]
    for row in rows:
        cells = []
        for column in columns:
            value = row[column]
            if (column in string_columns) != isinstance(value, str):
                raise HighDConsistencyError(f"{column}: value {value!r} has the wrong type")
            cells.append(_format_meta_value(column, value, integer_columns))
        out.append(",".join(cells))
    return "\n".join(out) + "\n"


def format_tracks_csv(tracks: dict[str, NDArray[np.float64]]) -> str:
    """The text of ``XX_tracks.csv`` (columns in highD order)."""
    n = tracks["frame"].shape[0]
    buffer = io.StringIO()
    buffer.write(",".join(TRACKS_COLUMNS) + "\n")
    if n:
        table = np.empty((n, len(TRACKS_COLUMNS)))
        fmt = []
        for i, name in enumerate(TRACKS_COLUMNS):
            if name in TRACKS_INTEGER_COLUMNS:
                table[:, i] = tracks[name]
                fmt.append("%d")
            else:  # round first so that -0.0004 is written as 0.000, not -0.000
                table[:, i] = np.round(tracks[name], FLOAT_DECIMALS) + 0.0
                fmt.append(f"%.{FLOAT_DECIMALS}f")
        np.savetxt(buffer, table, fmt=fmt, delimiter=",")
    return buffer.getvalue()


def write_recording(data_dir: Path, recording: Recording) -> None:
    """Write ``recording`` as the three highD CSV files in ``data_dir`` (created if needed).

    Float cells get :data:`FLOAT_DECIMALS` decimals, integers none; output is byte-for-byte
    deterministic. All text is built before anything is written; files are written to
    temporaries and renamed into place.
    """
    data_dir = Path(data_dir)
    texts = {
        recording_meta_path(data_dir, recording.recording_id): _format_rows(
            RECORDING_META_COLUMNS,
            [recording.recording_meta],
            RECORDING_META_INTEGER_COLUMNS,
            RECORDING_META_STRING_COLUMNS,
        ),
        tracks_meta_path(data_dir, recording.recording_id): _format_rows(
            TRACKS_META_COLUMNS,
            [recording.tracks_meta[i] for i in sorted(recording.tracks_meta)],
            TRACKS_META_INTEGER_COLUMNS,
            TRACKS_META_STRING_COLUMNS,
        ),
        tracks_path(data_dir, recording.recording_id): format_tracks_csv(recording.tracks),
    }
    data_dir.mkdir(parents=True, exist_ok=True)
    temporaries: list[tuple[Path, Path]] = []
    try:
        for final, text in texts.items():
            fd, tmp_name = tempfile.mkstemp(prefix=f".{final.name}.", dir=data_dir)
            temporaries.append((Path(tmp_name), final))
            with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as handle:
                handle.write(text)
            os.chmod(tmp_name, 0o644)
        for tmp, final in temporaries:
            os.replace(tmp, final)
    finally:
        for tmp, _ in temporaries:
            tmp.unlink(missing_ok=True)
