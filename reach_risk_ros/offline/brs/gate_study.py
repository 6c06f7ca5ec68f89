"""What the BRS gate decides on recorded or synthetic traffic, per margin (issue 16 items 5, 6).

Offline and ROS-free: every frame goes through ``relative.gate_frame``, exactly what
brs_gate_node computes for /brs_gate (verified safe = in domain and V > margin [m]).

* ``exit_times``: per object, the time [s from the first frame] of the first frame in which it
  is not verified safe (None: verified safe in every frame), for several margins; e.g. the
  30/25 cut-in bag's vehicle 2 (paper Fig. of the cut-in: "leaves the BRS").
* ``safe_shares``: the share of object-frames verified safe, for several margins; e.g. the
  ``bench pipeline`` traffic (its ``synthetic_frame``).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from reach_risk_ros.core.brs.relative import gate_frame, size_excess_m
from reach_risk_ros.core.brs.table import ValueTable
from reach_risk_ros.core.types import Frame, GateStatus


def shipped_margin(config_file: Path) -> float:
    """``margin_m`` of ``brs_gate_node`` in a BRS parameter file (config/brs.yaml) [m];
    0 (the paper's rule V > 0) when the file or the key is absent."""
    import yaml

    if not config_file.exists():
        return 0.0
    raw = yaml.safe_load(config_file.read_text(encoding="utf-8")) or {}
    params = (raw.get("brs_gate_node") or {}).get("ros__parameters") or {}
    return float(params.get("margin_m", 0.0))


def margin_key(margin_m: float) -> str:
    """JSON key of a margin: '2.25' for 2.25 m."""
    return f"{margin_m:g}"


def exit_times(
    table: ValueTable, frames: Sequence[Frame], margins_m: Sequence[float], *,
    object_ids: Iterable[int] | None = None, relative_frame: str = "ego_body",
) -> dict[str, Any]:
    """First time [s after ``frames[0]``] each object is not verified safe, per margin.

    Returns ``{"objects": {id: {"first_seen_s", "last_seen_s", "frames",
    "first_unverified_s": {margin: t or None}, "value_at_first_unverified_m": {margin: V}}},
    "frames": n, "duration_s": t_last}``. An object absent from a frame is not judged there.
    """
    if not frames:
        return {"objects": {}, "frames": 0, "duration_s": 0.0}
    t0 = frames[0].stamp_ns
    wanted = None if object_ids is None else set(object_ids)
    objects: dict[int, dict[str, Any]] = {}
    for frame in frames:
        t_s = (frame.stamp_ns - t0) / 1e9
        gate = gate_frame(table, frame, 0.0, relative_frame)
        for result in gate.results:
            if wanted is not None and result.object_id not in wanted:
                continue
            row = objects.setdefault(result.object_id, {
                "first_seen_s": t_s, "frames": 0,
                "first_unverified_s": {margin_key(m): None for m in margins_m},
                "value_at_first_unverified_m": {margin_key(m): None for m in margins_m}})
            row["frames"] += 1
            row["last_seen_s"] = t_s
            for m in margins_m:
                key = margin_key(m)
                safe = result.status == GateStatus.IN_DOMAIN and result.value > m
                if not safe and row["first_unverified_s"][key] is None:
                    row["first_unverified_s"][key] = round(t_s, 6)
                    row["value_at_first_unverified_m"][key] = (
                        None if result.value != result.value else float(result.value))
    return {"objects": {str(k): v for k, v in sorted(objects.items())},
            "frames": len(frames), "duration_s": (frames[-1].stamp_ns - t0) / 1e9}


def safe_shares(
    table: ValueTable, frames: Iterable[Frame], margins_m: Sequence[float], *,
    relative_frame: str = "ego_body",
) -> dict[str, Any]:
    """Share of object-frames verified safe (in domain and V > margin + the vehicles' size
    excess, as the gate decides: ``core/brs/relative.size_excess_m``), per margin.

    Returns ``{"object_frames": n, "frames": k, "out_of_domain_share": s,
    "verified_safe_share": {margin: share}}`` (shares in [0, 1]).
    """
    total = frames_seen = outside = 0
    safe = {margin_key(m): 0 for m in margins_m}
    for frame in frames:
        frames_seen += 1
        gate = gate_frame(table, frame, 0.0, relative_frame)
        for other, result in zip(frame.objects, gate.results, strict=True):
            total += 1
            if result.status != GateStatus.IN_DOMAIN:
                outside += 1
                continue
            excess = size_excess_m(table, frame.ego, other)
            for m in margins_m:
                if result.value > m + excess:
                    safe[margin_key(m)] += 1
    return {
        "object_frames": total,
        "frames": frames_seen,
        "out_of_domain_share": outside / total if total else 0.0,
        "verified_safe_share": {k: (v / total if total else 0.0) for k, v in safe.items()},
    }
