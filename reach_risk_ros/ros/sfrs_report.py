"""sfrs_node's own /diagnostics status: its counters and the report built from them.

Counters are written by the thread that sees the event, each by one thread only: the
executor's callbacks count /tracks messages that failed conversion or were unanswerable,
inputs in another frame and heartbeats; the worker counts published frames and the other
inputs it could not convert or the monitor refused. The report
(called once per /diagnostics period) reads them and the monitor's totals; counts "in the last
period" come from :class:`~reach_risk_ros.ros.diagnostics.PeriodCounts`.

WARN while the last frame had a DEGRADED, INVALID_INPUT or OUT_OF_GRID vehicle, or while in
the last period something was skipped, lost, rejected or in another frame
(:func:`diagnostic_reasons`); DiagnosticsPublisher raises it to ERROR while /tracks is stale.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from reach_risk_ros.core.sfrs.monitor import MonitorOutput, RiskMonitor, SequenceGaps
from reach_risk_ros.ros.diagnostics import PeriodCounts, Report
from reach_risk_ros.ros.input_watch import InputWatch

DEGRADED = ("DEGRADED", "INVALID_INPUT", "OUT_OF_GRID")


@dataclass
class SfrsCounters:
    """Running totals of sfrs_node (each field written by one thread, see the module)."""

    frames: int = 0  # computed frames published (worker)
    refused: int = 0  # other inputs not converted or refused by the monitor (worker)
    unreadable: int = 0  # /tracks that failed conversion or are unanswerable (executor)
    heartbeats: int = 0  # /collision_risk heartbeats (executor)
    #: /tracks and /ego_plan messages in another frame than expected_frame_id (executor)
    wrong_frame: dict[str, int] = field(default_factory=lambda: {"tracks": 0, "ego_plan": 0})
    #: the last published output (worker)
    last: MonitorOutput | None = None

    @property
    def bad_messages(self) -> int:
        """Input messages skipped as bad, both kinds."""
        return self.refused + self.unreadable


def diagnostic_reasons(
    last_counts: dict[str, int], skipped: int, lost: int, bad_messages: int
) -> list[str]:
    """Why /diagnostics says WARN (empty: OK). ``last_counts``: statuses of the last
    published frame; the others: counts in the last period, so one bad message or one
    skipped frame gives one WARN period, not a WARN forever."""
    reasons = []
    bad = {k: v for k, v in sorted(last_counts.items()) if k in DEGRADED}
    if bad:
        reasons.append(f"degraded: last frame {bad}")
    if bad_messages:
        reasons.append(f"{bad_messages} bad input message(s) skipped in the last period")
    if skipped:
        reasons.append(f"behind: skipped {skipped} /tracks frames in the last period")
    if lost:
        reasons.append(f"lost {lost} /tracks frames before the node in the last period")
    return reasons


class SfrsReport:
    """``report()`` -> (level, message, values) for DiagnosticsPublisher, once per period."""

    def __init__(self, monitor: RiskMonitor, counters: SfrsCounters, gaps: SequenceGaps,
                 tracks: InputWatch, expected_frame_id: str) -> None:
        self._monitor = monitor
        self._counters = counters
        self._gaps = gaps
        self._tracks = tracks
        self._expected = expected_frame_id
        self._period = PeriodCounts(5)  # skipped, lost, bad, wrong /tracks, wrong /ego_plan

    def __call__(self) -> Report:
        c, monitor = self._counters, self._monitor
        last = c.last
        counts = last.status_counts if last else {}
        skipped, lost = monitor.frames_skipped, monitor.frames_lost
        recent = self._period.advance((skipped, lost, c.bad_messages, c.wrong_frame["tracks"],
                                       c.wrong_frame["ego_plan"]))
        recent_skipped, recent_lost, recent_bad, wrong_tracks, wrong_plans = recent
        reasons = diagnostic_reasons(counts, recent_skipped, recent_lost, recent_bad)
        if wrong_tracks or wrong_plans:
            reasons.append(f"inputs in another frame than {self._expected!r} in the "
                           f"last period: /tracks {wrong_tracks}, /ego_plan {wrong_plans} "
                           "(expected_frame_id; not used)")
        age = self._tracks.age_s()
        values: dict[str, object] = {
            "method": monitor.config.method, "frames": c.frames,
            "bad_messages": c.bad_messages, "bad_messages_last_period": recent_bad,
            "last_compute_ms": f"{last.compute_ms:.3f}" if last else "",
            "frame_policy": monitor.config.frame_policy,
            "frames_skipped": skipped, "frames_skipped_last_period": recent_skipped,
            "frames_lost": lost, "frames_lost_last_period": recent_lost,
            "lost_frame_detection": self._gaps.detection,
            "pending_frames": monitor.pending_frames,
            "tracks_age_s": "never" if math.isinf(age) else f"{age:.3f}",
            "heartbeats": c.heartbeats,
            "expected_frame_id": self._expected,
            "tracks_wrong_frame_id": c.wrong_frame["tracks"],
            "ego_plan_wrong_frame_id": c.wrong_frame["ego_plan"],
        }
        values.update({f"status_{k}": v for k, v in sorted(counts.items())})
        return ("warn" if reasons else "ok"), "; ".join(reasons) or "ok", values
