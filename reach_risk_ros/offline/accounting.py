"""Where each /tracks frame went: answered, skipped, lost, or dropped (never heard of again).

sfrs_node answers a frame with a ``/collision_risk`` of the frame's stamp, or accounts for it in
the next answer it publishes: ``frames_skipped`` (received, not computed: ``frame_policy:
latest`` while behind) and ``frames_lost`` (never received: a gap in the publisher's DDS
sequence numbers). The frames between two consecutive answers are exactly
``frames_skipped + frames_lost`` of the second (README "When the monitor is behind").

A consumer that sent the frames (``reach-risk replay``, ``reach-risk bench pipeline``) can
thus sort each of them into one class:

- ``answered``: its own /collision_risk arrived;
- ``skipped``: no answer of its own, counted in ``frames_skipped`` of the next answer (by
  policy: the monitor computed a newer frame instead);
- ``lost``: no answer, counted in ``frames_lost`` of the next answer (never reached the node);
- ``dropped``: no answer and accounted for by no later answer: sent while no sfrs_node ran
  (killed, restarting: a restarted node counts afresh), after the last answer that arrived, or
  not answered before the consumer stopped waiting. These are the frames a planner saw as
  silence; nothing else vanishes.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class FrameAccount:
    """Counts of the four classes (module docstring); they add up to ``frames``."""

    frames: int
    answered: int
    skipped: int
    lost: int
    dropped: int


def account_frames(stamps: Sequence[int], answered: Collection[int],
                   reported: Mapping[int, tuple[int, int]]) -> FrameAccount:
    """Sort the frames ``stamps`` (in publication order, ns) into the four classes.

    ``answered``: stamps that got their own /collision_risk; ``reported``: answer stamp ->
    (frames_skipped, frames_lost) of that answer. The unanswered frames just before an answer
    are its skipped ones first (the node skips older pending frames), then its lost ones; an
    answer's counts beyond the unanswered frames in front of it (frames of another sender, or
    of an earlier run) are ignored. O(len(stamps)).
    """
    skipped = lost = dropped = done = 0
    gap = 0
    for stamp in stamps:
        if stamp not in answered:
            gap += 1
            continue
        done += 1
        s, lo = reported.get(stamp, (0, 0))
        took_s = min(s, gap)
        took_l = min(lo, gap - took_s)
        skipped += took_s
        lost += took_l
        dropped += gap - took_s - took_l
        gap = 0
    dropped += gap  # after the last answer: no answer can account for them
    return FrameAccount(frames=len(stamps), answered=done, skipped=skipped, lost=lost,
                        dropped=dropped)
