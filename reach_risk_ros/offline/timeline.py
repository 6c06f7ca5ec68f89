"""Risk timelines of a replay: text for the terminal and the paper's Fig. frame_risk_cutin.

Colours follow the paper: green = verified safe by the BRS, blue = estimated below the alert
threshold, red = alert (P_col >= threshold). DEGRADED (heuristic fallback) is drawn blue or red
like an estimate and marked in the text; INVALID_INPUT and OUT_OF_GRID are grey.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from reach_risk_ros.core.types import Frame, RiskFrame, RiskResult, RiskStatus

COLOURS = {"green": "#2ca02c", "blue": "#1f77b4", "red": "#d62728", "grey": "#7f7f7f"}
_ANSI = {"green": "\033[32m", "blue": "\033[34m", "red": "\033[31m", "grey": "\033[90m"}


def risk_colour(risk: RiskResult) -> str:
    """Paper colour of one risk: green, blue, red or grey."""
    if risk.status == RiskStatus.SAFE_BY_BRS:
        return "green"
    if risk.status in (RiskStatus.ESTIMATED, RiskStatus.DEGRADED):
        return "red" if risk.alert else "blue"
    if risk.status in (RiskStatus.INVALID_INPUT, RiskStatus.OUT_OF_GRID):
        return "grey"
    raise ValueError(f"unknown status {risk.status!r}")


@dataclass(frozen=True)
class TimelineRow:
    """One frame of one object: time since the first frame [s], object state and risk."""

    t_s: float
    ego_x: float
    ego_y: float
    obj_x: float
    obj_y: float
    risk: RiskResult

    @property
    def colour(self) -> str:
        """Paper colour of this row."""
        return risk_colour(self.risk)


def timeline_rows(frames: Sequence[Frame], risks: Sequence[RiskFrame],
                  object_id: int) -> list[TimelineRow]:
    """Join input frames with risk frames by stamp, for one object (frames without it skipped)."""
    by_stamp = {r.stamp_ns: r for r in risks}
    t0 = frames[0].stamp_ns if frames else 0
    rows = []
    for frame in frames:
        risk_frame = by_stamp.get(frame.stamp_ns)
        if risk_frame is None:
            continue
        for obj, risk in zip(frame.objects, risk_frame.risks, strict=False):
            if obj.id == object_id and risk.object_id == object_id:
                rows.append(TimelineRow((frame.stamp_ns - t0) / 1e9, frame.ego.x, frame.ego.y,
                                        obj.x, obj.y, risk))
    return rows


def format_rows(rows: Sequence[TimelineRow], every_s: float = 0.2, colour: bool = True) -> str:
    """Text timeline, one line per ``every_s`` seconds and at every colour change."""
    lines = [f"{'t [s]':>6}  {'dx [m]':>7}  {'dy [m]':>6}  {'status':<13} {'P_col':>6}  "
             f"{'method':<11} colour"]
    last_t = -1e9
    last_colour = ""
    for row in rows:
        if row.t_s - last_t < every_s - 1e-9 and row.colour == last_colour:
            continue
        last_t, last_colour = row.t_s, row.colour
        name = row.risk.status.name
        paint = (_ANSI[row.colour], "\033[0m") if colour else ("", "")
        lines.append(
            f"{row.t_s:6.2f}  {row.obj_x - row.ego_x:7.2f}  {row.obj_y - row.ego_y:6.2f}  "
            f"{name:<13} {row.risk.collision_probability:6.3f}  {row.risk.method:<11} "
            f"{paint[0]}{row.colour}{paint[1]}"
        )
    return "\n".join(lines)


def first_time(rows: Sequence[TimelineRow], colour: str) -> float | None:
    """Time [s] of the first row of ``colour`` (None if there is none)."""
    return next((r.t_s for r in rows if r.colour == colour), None)


def plot_frame_risk(rows: Sequence[TimelineRow], path: Path, title: str,
                    crash_time_s: float | None = None) -> None:
    """PNG like the paper's Fig. frame_risk_cutin: positions, relative positions, P_col."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_pos, ax_rel, ax_p) = plt.subplots(3, 1, figsize=(9, 10))
    step = max(1, len(rows) // 40)
    for row in rows[::step]:
        c = COLOURS[row.colour]
        ax_pos.plot([row.ego_x, row.obj_x], [row.ego_y, row.obj_y], "--", color=c, lw=0.8)
        ax_pos.plot(row.ego_x, row.ego_y, "s", color=c, mfc="none", ms=6)
        ax_pos.plot(row.obj_x, row.obj_y, "s", color=c, ms=6)
    ax_pos.set(xlabel="x [m] (road frame)", ylabel="y [m]",
               title="ego (hollow) and surrounding (filled) every %.1f s"
               % (rows[step].t_s - rows[0].t_s if len(rows) > step else 0.0))
    ax_rel.scatter([r.obj_x - r.ego_x for r in rows], [r.obj_y - r.ego_y for r in rows],
                   c=[COLOURS[r.colour] for r in rows], s=10)
    ax_rel.set(xlabel="x_rel [m]", ylabel="y_rel [m]", title="relative position (time flows on)")
    ax_p.scatter([r.t_s for r in rows], [r.risk.collision_probability for r in rows],
                 c=[COLOURS[r.colour] for r in rows], s=12)
    if crash_time_s is not None:
        ax_p.axvline(crash_time_s, color="k", ls=":", label=f"crash {crash_time_s:.2f} s")
        ax_p.legend()
    ax_p.set(xlabel="t [s]", ylabel="P_col", ylim=(-0.02, 1.02),
             title="collision probability (green safe by BRS, blue below, red alert)")
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
