"""The cached value table: file format, integrity checks and the multilinear lookup.

File format (``.npz``, zip-deflate compressed, written by ``save_table``), format version 1:

* ``values``: V on the stored grid, shape (n_x, n_y, n_psi, n_ve, n_vs), float16 or float32,
  metres (signed distance-like; > 0 outside the backward reachable tube);
* ``metadata``: UTF-8 JSON (uint8 array) with ``format``, ``format_version``,
  ``package_version``, the config metadata (grid, dynamics, Appendix ranges, derived bounds,
  horizon, solver settings) and ``solve`` (steps, dt, seconds);
* ``checksum``: sha256 hex (uint8 array) over the metadata bytes followed by the values bytes.

``load_table`` refuses a missing, truncated or corrupt file, a wrong format version, a checksum
mismatch, a values array that does not match the metadata's grid, non-finite values, and (with
``expect``) metadata that differs from what the caller requires, always naming the file.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reach_risk_ros import __version__
from reach_risk_ros.core.brs.errors import ValueTableError
from reach_risk_ros.core.brs.grid import Grid
from reach_risk_ros.core.brs.lookup_kernel import table_values
from reach_risk_ros.core.types import GateStatus

FORMAT_NAME = "reach_risk_ros.brs_value_table"
FORMAT_VERSION = 1
DOMAIN_TOLERANCE = 1e-9  # relative to one cell: states this close to a face count as inside


@dataclass(frozen=True)
class LookupRule:
    """How the gate's lookup treats each axis (0 x, 1 y, 2 psi_rel, 3 v_ego, 4 v_sur).

    ``smallest_face``: a state between two nodes gets the smaller of the values on the cell's
    two faces that it touches. ``curvature_bounded`` (at most one axis): the linear value
    between the faces minus the largest error a linear interpolant can have there given the
    second differences of the face values, t (1 - t) (max(0, d_k) + max(0, d_k+1)) with
    d_k = V[k-1] - 2 V[k] + V[k+1] and t the fraction in the cell; in the first and last cell
    (no second difference on one side) the smaller face. Every other axis is multilinear.
    Why that bound: a kink of slope change D at s in [0, 1] of the cell gives d_k + d_k+1 = D
    and a linear error D min(t (1 - s), s (1 - t)) <= D t (1 - t); a parabola of second
    derivative f'' (cells of 1) gives d = f'' and an error t (1 - t) f'' / 2. A dip narrower
    than a cell that no node sees is not bounded by either rule: the closed loop measures
    that (docs/brs/shipped_table.md).
    """

    smallest_face: tuple[int, ...] = ()
    curvature_bounded: tuple[int, ...] = ()
    #: the curvature bound only for a surrounding ahead of the ego's centre (x_rel >= 0);
    #: behind it the smaller face along that axis too
    curvature_ahead_only: bool = False


#: The gate's lookups, by name. V falls steeply within a few degrees of psi_rel (a lateral
#: closing speed v_sur sin(psi)), so the linear value between two psi nodes can be
#: optimistic; along v_sur V changes by about 2 m per m/s, mostly smoothly, where the smaller
#: face loses up to the whole difference of the two nodes and the curvature bound only what
#: the second differences show. But off the exact slices some of the table's nodes are
#: optimistic by more than 0.5 m (a car closing from behind, a fast-closing car ahead; not an
#: effect of the y faces), and the smaller v_sur face hides that by reading the car as up to
#: 1 m/s faster: the curvature bound lost starts up to 0.579 m on both sides and 0.639 m ahead
#: only, so the gate keeps the smaller face ("min_psi_vsur"). "linear" is the plain
#: multilinear value. The shipped margin was measured with DEFAULT_LOOKUP
#: (docs/brs/shipped_table.md, "Margin 0.45 -> 0.5 m; curvature-bounded lookups tried").
LOOKUPS: dict[str, LookupRule] = {
    "min_psi_curv_ahead": LookupRule(smallest_face=(2,), curvature_bounded=(4,),
                                     curvature_ahead_only=True),
    "min_psi_curv_vsur": LookupRule(smallest_face=(2,), curvature_bounded=(4,)),
    "min_psi_vsur": LookupRule(smallest_face=(2, 4)),
    "min_psi": LookupRule(smallest_face=(2,)),
    "linear": LookupRule(),
}
DEFAULT_LOOKUP = "min_psi_vsur"
#: along a conservative axis a state within this fraction of a cell of a node counts as on the
#: node (one face), so that psi_rel = 0 computed with rounding gets V(0), not min(V(-3), V(0))
NODE_SNAP = 1e-6
FloatArray = NDArray[np.float64]


def default_table_path() -> Path:
    """The table shipped with the package (reach_risk_ros/data/brs/brs_paper_grid.npz)."""
    from reach_risk_ros.core.resources import value_table_path

    return value_table_path()


def _checksum(meta_bytes: bytes, values: NDArray[Any]) -> str:
    digest = hashlib.sha256()
    digest.update(meta_bytes)
    digest.update(np.ascontiguousarray(values).tobytes())
    return digest.hexdigest()


def save_table(path: Path, values: NDArray[Any], metadata: dict[str, Any]) -> None:
    """Write a table atomically (``path`` gets the ``.npz`` content; a .tmp is renamed)."""
    meta = {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "package_version": __version__,
        **metadata,
    }
    meta_bytes = json.dumps(meta, sort_keys=True).encode()
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("wb") as handle:
        np.savez_compressed(
            handle,
            values=values,
            metadata=np.frombuffer(meta_bytes, dtype=np.uint8),
            checksum=np.frombuffer(_checksum(meta_bytes, values).encode(), dtype=np.uint8),
        )
    tmp.replace(path)


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for key, item in value.items():
            _flatten(f"{prefix}.{key}" if prefix else key, item, out)
    else:
        out[prefix] = value


def _check_expected(path: Path, meta: dict[str, Any], expect: dict[str, Any]) -> None:
    flat: dict[str, Any] = {}
    _flatten("", meta, flat)
    wanted: dict[str, Any] = {}
    _flatten("", expect, wanted)
    for key, value in wanted.items():
        if key not in flat:
            raise ValueTableError(f"value table {path}: metadata lacks {key!r}")
        have = flat[key]
        same = (
            np.allclose(np.asarray(have, dtype=float), np.asarray(value, dtype=float))
            if isinstance(value, (int, float, list)) and not isinstance(value, bool)
            else have == value
        )
        if not same:
            raise ValueTableError(
                f"value table {path} does not match: {key} is {have!r}, expected {value!r}; "
                "recompute it with `reach-risk brs compute`"
            )


@dataclass(frozen=True)
class LookupResult:
    """Batch lookup: ``values`` (N,) [m] (NaN unless IN_DOMAIN), ``status`` (N,) GateStatus
    codes, ``verified_safe`` (N,) bool = IN_DOMAIN and value > margin."""

    values: FloatArray
    status: NDArray[np.uint8]
    verified_safe: NDArray[np.bool_]


#: the boxes of a table whose metadata does not say (the paper's 4 m x 2 m vehicles)
DEFAULT_BOX_M = (4.0, 2.0)


class ValueTable:
    """A loaded value table with vectorised multilinear interpolation (``interpolate``) and the
    gate's lookup (``lookup``, ``lookup_one``: conservative along the axes of ``lookup_mode``,
    see LOOKUPS)."""

    def __init__(self, values: NDArray[Any], grid: Grid, metadata: dict[str, Any], path: str,
                 *, lookup: str = DEFAULT_LOOKUP):
        if values.ndim != 5 or tuple(values.shape) != grid.shape:
            raise ValueTableError(f"value table {path}: shape {values.shape} != grid {grid.n}")
        if lookup not in LOOKUPS:
            raise ValueTableError(f"lookup must be one of {sorted(LOOKUPS)}, got {lookup!r}")
        #: the gate's lookup (a key of LOOKUPS)
        self.lookup_mode = lookup
        rule = LOOKUPS[lookup]
        if len(rule.curvature_bounded) > 1 or set(rule.curvature_bounded) & set(
                rule.smallest_face):
            raise ValueTableError(f"lookup {lookup!r}: at most one curvature-bounded axis, "
                                  "not also a smallest-face one")
        self._conservative = rule.smallest_face
        self._curvature = rule.curvature_bounded
        self._curvature_ahead_only = rule.curvature_ahead_only
        self._others = tuple(a for a in range(5)
                             if a not in self._conservative and a not in self._curvature)
        # the corner indices of the axes other than the curvature one (axis 0 the most
        # significant bit) as a (2,)*k cube, its axes reordered to (conservative, others):
        # row f is one face of the conservative axes, column j a corner of the other axes in
        # the order of their weights
        sub_axes = tuple(a for a in range(5) if a not in self._curvature)
        cube = np.arange(2 ** len(sub_axes)).reshape((2,) * len(sub_axes)).transpose(
            *[sub_axes.index(a) for a in (*self._conservative, *self._others)])
        self._face_index = cube.reshape(2 ** len(self._conservative), -1)  # (faces, others)
        self._face_bits = np.array(  # (faces, conservative axes): 0 lower, 1 upper face
            list(itertools.product((0, 1), repeat=len(self._conservative))), dtype=bool
        ).reshape(len(self._face_index), len(self._conservative))
        self.grid = grid
        self.metadata = metadata
        self.path = path
        dynamics = metadata.get("dynamics", {})
        #: (length, width) [m] of the two boxes whose overlap the table's target encodes
        #: (metadata ``dynamics.vehicle_length_m`` / ``vehicle_width_m``; else DEFAULT_BOX_M)
        self.box_size_m = (float(dynamics.get("vehicle_length_m", DEFAULT_BOX_M[0])),
                           float(dynamics.get("vehicle_width_m", DEFAULT_BOX_M[1])))
        #: largest |psi_rel| [rad] in the table's domain (at most pi / 2)
        self.psi_max_rad = min(max(abs(grid.lo[2]), abs(grid.hi[2])), math.pi / 2)
        self._flat = np.ascontiguousarray(values, dtype=np.float32).reshape(-1)
        self._lo = np.asarray(grid.lo, dtype=np.float64)
        self._inv_step = 1.0 / np.asarray(grid.steps, dtype=np.float64)
        self._last_cell = np.asarray(grid.n, dtype=np.int64) - 2
        self._upper = np.asarray(grid.n, dtype=np.float64) - 1.0
        strides = np.cumprod((1, *grid.n[::-1][:-1]))[::-1].astype(np.int64)
        self._strides = strides
        bits = ((np.arange(32)[:, None] >> np.arange(4, -1, -1)[None, :]) & 1).astype(bool)
        self._corner_offsets = (bits.astype(np.int64) * strides[None, :]).sum(axis=1)  # (32,)
        self._n = np.asarray(grid.n, dtype=np.int64)
        axes = np.asarray  # (linear axes, smallest-face axes, curvature axis, ahead only)
        self._kernel_linear = (axes(range(5), dtype=np.int64), axes([], dtype=np.int64), -1,
                               False)
        self._kernel_rule = (axes(self._others, dtype=np.int64),
                             axes(self._conservative, dtype=np.int64),
                             self._curvature[0] if self._curvature else -1,
                             bool(self._curvature_ahead_only))
        if self._curvature:  # offsets of the corners of the other four axes, (faces, others)
            sub_bits = ((np.arange(16)[:, None] >> np.arange(3, -1, -1)[None, :]) & 1)
            sub_offsets = (sub_bits * strides[list(sub_axes)][None, :]).sum(axis=1)
            self._curv_stencil = (sub_offsets[self._face_index][:, :, None]
                                  + np.arange(-1, 3)[None, None, :] * strides[self._curvature[0]])

    @property
    def values(self) -> NDArray[np.float32]:
        """V on the grid, shape grid.shape (float32 copy-free view)."""
        return self._flat.reshape(self.grid.shape)

    def interpolate(self, states: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Multilinear V at ``states`` (N, 5) and an (N,) in-domain mask (non-finite: False).

        Outside the domain the value is extrapolated from the nearest cell (callers must use
        the mask). Each value is sum_c w_c V[corner c] with w_c = prod_i (f_i or 1 - f_i); the
        weights are built as successive outer products (axis 0 is the most significant bit of
        the corner index, as in ``_corner_offsets``).
        """
        return self._values_at(states, conservative=False)

    def gate_values(self, states: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        """The gate's V at ``states`` (N, 5) [m] and the in-domain mask, as ``interpolate``.
        Along each smallest-face axis of ``lookup_mode`` a state between two nodes takes the
        smaller face (each face multilinear in the other axes), along a curvature-bounded one
        the linear value less the second-difference bound (LookupRule); on a node that node's
        value: never more than the multilinear value."""
        return self._values_at(states, conservative=bool(self._conservative or self._curvature))

    def _values_at(
        self, states: FloatArray, *, conservative: bool
    ) -> tuple[FloatArray, NDArray[np.bool_]]:
        """The compiled path (core/brs/lookup_kernel.py; ``_values_numpy`` is its reference)."""
        states = np.ascontiguousarray(states, dtype=np.float64).reshape(-1, 5)
        return self._compiled(states, self._kernel_rule if conservative else self._kernel_linear)

    def _compiled(self, states: FloatArray,
                  rule: tuple[NDArray[np.int64], NDArray[np.int64], int, bool]
                  ) -> tuple[FloatArray, NDArray[np.bool_]]:
        """``lookup_kernel.table_values`` of C-contiguous ``states`` (N, 5) under ``rule``
        (``_kernel_rule`` or ``_kernel_linear``): (values (N,) [m], inside (N,))."""
        values = np.empty(states.shape[0], dtype=np.float64)
        inside = np.empty(states.shape[0], dtype=np.bool_)
        table_values(self._flat, self._lo, self._inv_step, self._n, self._strides, states,
                     *rule, NODE_SNAP, DOMAIN_TOLERANCE, values, inside)
        return values, inside

    def _values_numpy(
        self, states: FloatArray, *, conservative: bool
    ) -> tuple[FloatArray, NDArray[np.bool_]]:
        """``_values_at`` in numpy operations over all states (the reference of the compiled
        path; the tests compare the two)."""
        states = np.asarray(states, dtype=np.float64).reshape(-1, 5)
        u = (states - self._lo) * self._inv_step
        inside = ((u >= -DOMAIN_TOLERANCE) & (u <= self._upper + DOMAIN_TOLERANCE)).all(axis=1)
        if not inside.all():  # (masked out; kept finite and small so the cast cannot overflow)
            u = np.clip(np.where(np.isfinite(u), u, 0.0), -1.0, self._upper + 1.0)
        cell = u.astype(np.int64)  # truncation; equals floor wherever the state is inside
        np.clip(cell, 0, self._last_cell, out=cell)
        frac = u - cell
        np.clip(frac, 0.0, 1.0, out=frac)
        pairs = np.stack((1.0 - frac, frac), axis=2)  # (N, 5, 2)
        if conservative and self._curvature:
            faces = self._curvature_faces(cell, frac, pairs, states[:, 0] < 0.0)
        else:
            corners = self._flat[(cell @ self._strides)[:, None] + self._corner_offsets]
            if not conservative:  # corners (N, 32)
                value = (corners * self._weights(pairs)).sum(axis=1)
                return np.asarray(value, dtype=np.float64), np.asarray(inside, dtype=np.bool_)
            weights = self._weights(pairs[:, list(self._others)])  # (N, 2^others)
            # each face of the conservative axes, multilinear in the other axes: (N, faces)
            faces = np.einsum("nfj,nj->nf", corners[:, self._face_index], weights)
        along = frac[:, list(self._conservative)]  # (N, conservative axes)
        touched = np.where(self._face_bits[None], along[:, None, :] > NODE_SNAP,
                           along[:, None, :] < 1.0 - NODE_SNAP).all(axis=2)  # (N, faces)
        value = np.where(touched, faces, np.inf).min(axis=1)
        return np.asarray(value, dtype=np.float64), np.asarray(inside, dtype=np.bool_)

    def _curvature_faces(self, cell: NDArray[np.int64], frac: FloatArray, pairs: FloatArray,
                         behind: NDArray[np.bool_]) -> FloatArray:
        """(N, faces) values of the smallest-face axes' faces, each curvature-bounded along
        the curvature axis c (LookupRule) and multilinear in the others: the four nodes
        k-1..k+2 along c (clipped at the faces), the other axes reduced first."""
        c = self._curvature[0]
        n_c = self.grid.n[c]
        k = cell[:, c]
        # (N, faces, others, 4); in the first and last cell along c one of the outer nodes
        # lies beyond the face: its index is clipped into the table and its value unused
        index = (cell @ self._strides)[:, None, None, None] + self._curv_stencil[None]
        weights = self._weights(pairs[:, list(self._others)])  # (N, 2^others)
        line = np.einsum("nfjs,nj->nfs", self._flat.take(index, mode="clip"), weights)
        below, lower, upper, above = line[..., 0], line[..., 1], line[..., 2], line[..., 3]
        t = frac[:, c, None]
        bound = ((1.0 - t) * lower + t * upper - t * (1.0 - t) * (
            np.maximum(below - 2.0 * lower + upper, 0.0)
            + np.maximum(lower - 2.0 * upper + above, 0.0)))
        edge = (k == 0) | (k == n_c - 2)
        if self._curvature_ahead_only:
            edge |= behind
        edge = edge[:, None]
        bound = np.where(edge, np.minimum(lower, upper), bound)
        faces: FloatArray = np.where(t <= NODE_SNAP, lower,
                                     np.where(t >= 1.0 - NODE_SNAP, upper, bound))
        return faces

    @staticmethod
    def _weights(pairs: FloatArray) -> FloatArray:
        """Corner weights (N, 2^k) from per-axis (1 - f, f) ``pairs`` (N, k, 2): successive outer
        products, the first axis the most significant bit of the corner index."""
        n = pairs.shape[0]
        weights = pairs[:, 0]
        for axis in range(1, pairs.shape[1]):
            weights = (weights[:, :, None] * pairs[:, axis, None, :]).reshape(n, -1)
        return weights

    def gradient(self, states: FloatArray) -> FloatArray:
        """grad of the multilinear interpolant at ``states`` (N, 5), (N, 5) [m per unit].

        Inside a cell the derivative along axis i is the difference of the cell's two faces
        along i over h_i, interpolated in the other four axes (the interpolant is linear along
        each axis); at a node it is the one-sided derivative of the cell ``interpolate`` uses.
        Outside the domain the nearest cell's.
        """
        states = np.asarray(states, dtype=np.float64).reshape(-1, 5)
        u = (states - self._lo) * self._inv_step
        u = np.where(np.isfinite(u), u, 0.0)
        cell = u.astype(np.int64)
        np.clip(cell, 0, self._last_cell, out=cell)
        frac = np.clip(u - cell, 0.0, 1.0)
        pairs = np.stack((1.0 - frac, frac), axis=2)  # (N, 5, 2)
        n = states.shape[0]
        corners = self._flat[(cell @ self._strides)[:, None] + self._corner_offsets]
        cube = corners.astype(np.float64).reshape(n, 2, 2, 2, 2, 2)  # axis 0 first, as above
        out = np.empty((n, 5), dtype=np.float64)
        letters = "abcde"
        for axis in range(5):
            diff = np.take(cube, 1, axis=axis + 1) - np.take(cube, 0, axis=axis + 1)
            others = [j for j in range(5) if j != axis]
            spec = ("n" + "".join(letters[j] for j in others) + ","
                    + ",".join("n" + letters[j] for j in others) + "->n")
            out[:, axis] = np.einsum(spec, diff, *[pairs[:, j] for j in others])
            out[:, axis] *= self._inv_step[axis]
        return out

    def lookup_one(
        self, state: tuple[float, ...] | list[float], margin_m: float = 0.0
    ) -> tuple[float, int, bool]:
        """Fast path for one state (5 floats): (value [m] or NaN, GateStatus code, V > margin).

        The compiled lookup of one row, without ``lookup``'s array bookkeeping.
        """
        value, inside = self._compiled(np.array(state, dtype=np.float64).reshape(1, 5),
                                       self._kernel_rule)
        if not inside[0]:
            finite = all(math.isfinite(float(v)) for v in state)
            status = GateStatus.OUT_OF_DOMAIN if finite else GateStatus.INVALID_INPUT
            return math.nan, int(status), False
        gate = float(value[0])
        return gate, int(GateStatus.IN_DOMAIN), gate > margin_m

    def lookup(self, states: FloatArray, margin_m: float | FloatArray = 0.0) -> LookupResult:
        """Gate lookup of ``states`` (N, 5): value, status and verified_safe (V > margin;
        ``margin_m`` one value or one per state)."""
        states = np.asarray(states, dtype=np.float64).reshape(-1, 5)
        value, inside = self.gate_values(states)
        if inside.all():
            status = np.zeros(states.shape[0], dtype=np.uint8)
            return LookupResult(value, status, value > margin_m)
        finite = np.isfinite(states).all(axis=1)
        status = np.where(
            finite,
            np.where(inside, GateStatus.IN_DOMAIN, GateStatus.OUT_OF_DOMAIN),
            GateStatus.INVALID_INPUT,
        ).astype(np.uint8)
        value = np.where(inside, value, np.nan)
        return LookupResult(value, status, inside & (np.nan_to_num(value, nan=-1.0) > margin_m))


def load_table(
    path: Path | str, expect: dict[str, Any] | None = None, *, lookup: str = DEFAULT_LOOKUP
) -> ValueTable:
    """Load and verify a table (module doc); ``expect``: nested metadata that must match;
    ``lookup``: the gate's lookup (LOOKUPS)."""
    path = Path(path)
    if not path.is_file():
        raise ValueTableError(
            f"value table {path} not found; compute one with `reach-risk brs compute --config "
            "config/brs.yaml --out TABLE` or point table_path at an existing table"
        )
    try:
        with np.load(path, allow_pickle=False) as archive:
            missing = {"values", "metadata", "checksum"} - set(archive.files)
            if missing:
                raise ValueTableError(f"value table {path} is corrupt: missing {sorted(missing)}")
            values = archive["values"]
            meta_bytes = archive["metadata"].tobytes()
            checksum = archive["checksum"].tobytes().decode()
    except ValueTableError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, KeyError) as err:
        raise ValueTableError(
            f"value table {path} is corrupt or truncated ({err}); recompute or re-install it"
        ) from err
    try:
        meta = json.loads(meta_bytes)
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueTableError(f"value table {path}: metadata is not valid JSON ({err})") from err
    if meta.get("format") != FORMAT_NAME or meta.get("format_version") != FORMAT_VERSION:
        raise ValueTableError(
            f"value table {path}: format {meta.get('format')!r} version "
            f"{meta.get('format_version')!r}, expected {FORMAT_NAME!r} version {FORMAT_VERSION}"
        )
    if _checksum(meta_bytes, values) != checksum:
        raise ValueTableError(f"value table {path}: checksum mismatch (the file is corrupt)")
    try:
        grid = Grid(
            tuple(float(v) for v in meta["grid"]["lo"]),
            tuple(float(v) for v in meta["grid"]["hi"]),
            tuple(int(v) for v in meta["grid"]["n"]),
        )
    except (KeyError, TypeError, ValueError) as err:
        raise ValueTableError(f"value table {path}: metadata has no valid grid ({err})") from err
    if tuple(values.shape) != grid.shape:
        raise ValueTableError(
            f"value table {path}: values shape {values.shape} does not match grid {grid.n}"
        )
    if not np.isfinite(values).all():
        raise ValueTableError(f"value table {path}: values contain NaN or inf")
    if expect:
        _check_expected(path, meta, expect)
    return ValueTable(values, grid, meta, str(path), lookup=lookup)
