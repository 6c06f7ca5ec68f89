"""offline/accounting: every frame is answered, skipped, lost or dropped, and they add up."""

from __future__ import annotations

from reach_risk_ros.offline.accounting import FrameAccount, account_frames

STAMPS = list(range(10))


def test_all_answered() -> None:
    assert account_frames(STAMPS, set(STAMPS), {}) == FrameAccount(10, 10, 0, 0, 0)


def test_skipped_and_lost_are_read_from_the_next_answer() -> None:
    # 1, 2 skipped (reported by 3), 5 lost (reported by 6), 8 skipped (reported by 9)
    answered = {0, 3, 4, 6, 7, 9}
    reported = {3: (2, 0), 6: (0, 1), 9: (1, 0)}
    assert account_frames(STAMPS, answered, reported) == FrameAccount(10, 6, 3, 1, 0)


def test_unreported_gaps_and_the_tail_are_dropped() -> None:
    # a restarted node counts afresh: 2..5 sent while it was down, its first answer reports 0;
    # 8, 9 come after the last answer
    answered = {0, 1, 6, 7}
    reported = {6: (0, 0), 7: (0, 0)}
    assert account_frames(STAMPS, answered, reported) == FrameAccount(10, 4, 0, 0, 6)


def test_counts_beyond_the_gap_are_not_credited() -> None:
    # an answer that reports more than the frames in front of it (another sender's frames, an
    # earlier run): only the gap is accounted for, skipped first
    answered = {0, 2}
    reported = {2: (3, 5)}
    account = account_frames([0, 1, 2], answered, reported)
    assert account == FrameAccount(3, 2, 1, 0, 0)
    mixed = account_frames([0, 1, 2, 3], {0, 3}, {3: (1, 4)})
    assert mixed == FrameAccount(4, 2, 1, 1, 0)
    assert mixed.answered + mixed.skipped + mixed.lost + mixed.dropped == mixed.frames


def test_nothing_answered() -> None:
    assert account_frames(STAMPS, set(), {}) == FrameAccount(10, 0, 0, 0, 10)
    assert account_frames([], set(), {}) == FrameAccount(0, 0, 0, 0, 0)
