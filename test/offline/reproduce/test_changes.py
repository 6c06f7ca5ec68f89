"""reach-risk reproduce --previous: the section "Changes against the previous report"."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from reach_risk_ros.offline.reproduce.errors import ReproduceError
from reach_risk_ros.offline.reproduce.report import (
    Claim,
    Section,
    changed_numbers,
    changes_section,
    load_claims,
    write_report,
)

PREVIOUS = {
    "kept": {"holds": True, "x": 1.0, "band": "5,6", "t_s": None},
    "flips": {"holds": False, "y": 0.12345, "n": 3},
    "gone": {"holds": True, "z": 2.0},
}
CURRENT = {
    "kept": {"holds": True, "x": 1.0004, "band": "5,6,7", "t_s": 2.0, "extra": 7},
    "flips": {"holds": True, "y": 0.2, "n": 3},
    "new": {"holds": False, "w": None},
}


def test_changed_numbers_at_three_significant_digits() -> None:
    assert changed_numbers(PREVIOUS["kept"], CURRENT["kept"]) == [
        ("band", "5,6", "5,6,7"), ("extra", "absent", "7"), ("t_s", "n/a", "2")]
    assert changed_numbers(PREVIOUS["flips"], CURRENT["flips"]) == [("y", "0.123", "0.2")]
    assert changed_numbers({"holds": True, "a": 1.23449}, {"holds": False, "a": 1.2346}) == []


def test_changes_section_rows_and_lists() -> None:
    section = changes_section(PREVIOUS, CURRENT, "old/claims.json")
    assert section.title == "Changes against the previous report"
    (table,) = section.tables
    rows = {r[0]: r[1:] for r in table.rows}
    assert list(rows) == ["`kept`", "`flips`", "`new`", "`gone`"]  # current order, then gone
    assert rows["`kept`"] == ("yes", "yes", "band: 5,6 -> 5,6,7; extra: absent -> 7; "
                              "t_s: n/a -> 2")
    assert rows["`flips`"] == ("no", "**yes** (changed)", "y: 0.123 -> 0.2")
    assert rows["`new`"] == ("absent", "no", "new claim")
    assert rows["`gone`"] == ("yes", "absent", "no longer reported")
    assert "Verdicts that changed: `flips`." in section.text
    assert "appear (not in the previous report): `new`." in section.text
    assert "disappear (only in the previous report): `gone`." in section.text
    assert "`old/claims.json` (3 claims)" in section.intro
    same = changes_section(CURRENT, CURRENT, "x")
    assert all(r[3] == "none" for r in same.tables[0].rows)
    assert "Verdicts that changed: none." in same.text


def test_previous_claims_round_trip_through_a_report(tmp_path: Path) -> None:
    sections = [Section("S", claims=[Claim("c1", "a claim", True, {"v": 1.5, "n": 2})])]
    write_report(tmp_path / "old", sections, "# old")
    previous = load_claims(tmp_path / "old" / "claims.json")
    assert previous == {"c1": {"holds": True, "v": 1.5, "n": 2}}
    now = [Section("S", claims=[Claim("c1", "a claim", False, {"v": 2.5, "n": 2})])]
    from reach_risk_ros.offline.reproduce.report import claims_json

    path = write_report(tmp_path / "new",
                        [changes_section(previous, claims_json(now), "old"), *now], "# new")
    text = path.read_text()
    assert "## Changes against the previous report" in text
    assert "| `c1` | yes | **no** (changed) | v: 1.5 -> 2.5 |" in text
    assert "| paper's claim | previous holds | ours: holds now |" in text
    # a flat {name: claim} dict is accepted as well
    (tmp_path / "flat.json").write_text(json.dumps({"c1": {"holds": False}}))
    assert load_claims(tmp_path / "flat.json") == {"c1": {"holds": False}}


@pytest.mark.parametrize("content", ["not json", "[1, 2]", '{"claims": {"a": {"x": 1}}}'])
def test_unreadable_previous_claims_are_reported(tmp_path: Path, content: str) -> None:
    path = tmp_path / "claims.json"
    path.write_text(content)
    with pytest.raises(ReproduceError, match="previous claims"):
        load_claims(path)
    with pytest.raises(ReproduceError, match="previous claims"):
        load_claims(tmp_path / "missing.json")
