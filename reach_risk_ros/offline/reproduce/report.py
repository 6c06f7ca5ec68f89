"""Report pieces (tables with paper and ours side by side, claims, figures) and REPORT.md."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

PAPER = "paper"
OURS = "ours"


@dataclass(frozen=True)
class Table:
    """A markdown table; ``columns`` must contain a paper and an ours column (by name)."""

    title: str
    columns: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    note: str = ""

    def __post_init__(self) -> None:
        names = [c.lower() for c in self.columns]
        if not any(PAPER in c for c in names) or not any(OURS in c for c in names):
            raise ValueError(f"table {self.title!r} needs a paper and an ours column")
        for row in self.rows:
            if len(row) != len(self.columns):
                raise ValueError(f"table {self.title!r}: row {row} has the wrong length")

    def markdown(self) -> str:
        """The table in GitHub markdown."""
        lines = [f"**{self.title}**", "", "| " + " | ".join(self.columns) + " |",
                 "|" + "---|" * len(self.columns)]
        lines += ["| " + " | ".join(r) + " |" for r in self.rows]
        if self.note:
            lines += ["", self.note]
        return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class Claim:
    """A claim of the paper, whether it holds on our data, and the numbers it rests on."""

    name: str
    text: str
    holds: bool
    numbers: dict[str, float | int | str | None]
    why: str = ""


@dataclass
class Section:
    """One experiment of the report."""

    title: str
    intro: str = ""
    tables: list[Table] = field(default_factory=list)
    claims: list[Claim] = field(default_factory=list)
    figures: list[tuple[str, str]] = field(default_factory=list)  # (file name, caption)
    text: str = ""
    seconds: float = 0.0


def fmt(value: float | None, digits: int = 2) -> str:
    """Number for a table cell (``n/a`` for None / NaN)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    return f"{value:.{digits}f}"


def _number(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def claims_json(sections: list[Section]) -> dict[str, dict[str, Any]]:
    """name -> {"holds": bool, ...numbers} over every section."""
    out: dict[str, dict[str, Any]] = {}
    for section in sections:
        for claim in section.claims:
            out[claim.name] = {"holds": bool(claim.holds),
                               **{k: _number(v) for k, v in claim.numbers.items()}}
    return out


def load_claims(path: Path) -> dict[str, dict[str, Any]]:
    """The claims of a previous run's claims.json ({"claims": {name: {...}}}, or the inner
    dict itself); ReproduceError when the file cannot be read or has another shape."""
    from reach_risk_ros.offline.reproduce.errors import ReproduceError

    try:
        raw = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise ReproduceError(f"previous claims {path}: {err}") from err
    claims = raw.get("claims", raw) if isinstance(raw, dict) else None
    if not isinstance(claims, dict) or not all(
            isinstance(v, dict) and isinstance(v.get("holds"), bool) for v in claims.values()):
        raise ReproduceError(f"previous claims {path}: expected {{'claims': {{name: "
                             "{'holds': bool, ...}}}}")
    return {str(k): dict(v) for k, v in claims.items()}


def _sig3(value: Any) -> str:
    """A claim number as 3 significant digits (``n/a`` for None, strings as they are)."""
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int | float):
        return f"{value:.3g}" if math.isfinite(value) else "n/a"
    return str(value)


def _holds(claim: dict[str, Any] | None) -> str:
    if claim is None:
        return "absent"
    return "yes" if claim.get("holds") else "no"


def changed_numbers(previous: dict[str, Any] | None,
                    current: dict[str, Any] | None) -> list[tuple[str, str, str]]:
    """(number, previous, now) of every number of one claim that differs at 3 significant
    digits (a number only on one side shows ``absent`` on the other); ``holds`` is left out."""
    before = {k: v for k, v in (previous or {}).items() if k != "holds"}
    after = {k: v for k, v in (current or {}).items() if k != "holds"}
    out = []
    for key in sorted(set(before) | set(after)):
        a = _sig3(before[key]) if key in before else "absent"
        b = _sig3(after[key]) if key in after else "absent"
        if a != b:
            out.append((key, a, b))
    return out


def changes_section(previous: dict[str, dict[str, Any]], current: dict[str, dict[str, Any]],
                    previous_name: str) -> Section:
    """Section "Changes against the previous report": one row per claim of either run."""
    names = list(current) + sorted(set(previous) - set(current))
    rows = []
    for name in names:
        before, after = previous.get(name), current.get(name)
        now = _holds(after)
        if before is not None and after is not None and before["holds"] != after["holds"]:
            now = f"**{now}** (changed)"
        numbers = changed_numbers(before, after) if before is not None and after is not None \
            else []
        cell = "; ".join(f"{k}: {a} -> {b}" for k, a, b in numbers)
        if before is None:
            cell = "new claim"
        elif after is None:
            cell = "no longer reported"
        rows.append((f"`{name}`", _holds(before), now, cell or "none"))
    added = [n for n in current if n not in previous]
    removed = sorted(n for n in previous if n not in current)
    flipped = [n for n in current if n in previous
               and previous[n]["holds"] != current[n]["holds"]]

    def listing(items: list[str]) -> str:
        return ", ".join(f"`{n}`" for n in items) if items else "none"

    return Section(
        "Changes against the previous report",
        intro=f"Previous claims: `{previous_name}` ({len(previous)} claims); this run: "
        f"{len(current)} claims. Numbers are compared at 3 significant digits.",
        tables=[Table("Claims, previous report -> this run",
                      ("paper's claim", "previous holds", "ours: holds now",
                       "numbers that changed (previous -> now)"), tuple(rows))],
        text=f"Verdicts that changed: {listing(flipped)}.\n\nClaims that appear (not in the "
        f"previous report): {listing(added)}.\n\nClaims that disappear (only in the previous "
        f"report): {listing(removed)}.")


def _claim_line(claim: Claim) -> str:
    verdict = "**holds**" if claim.holds else "**does not hold**"
    numbers = ", ".join(f"{k} = {v:.3g}" if isinstance(v, float) else f"{k} = {v}"
                        for k, v in claim.numbers.items())
    why = f" {claim.why}" if claim.why else ""
    return f"- `{claim.name}`: {claim.text} — {verdict} ({numbers}).{why}"


def write_report(out_dir: Path, sections: list[Section], header: str) -> Path:
    """Write ``out_dir/REPORT.md`` and ``out_dir/claims.json``; returns the report path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    parts = [header.rstrip() + "\n", "## Claims at a glance\n"]
    parts += [_claim_line(c) for s in sections for c in s.claims]
    parts.append("")
    for section in sections:
        parts.append(f"## {section.title}\n")
        if section.intro:
            parts.append(section.intro.rstrip() + "\n")
        for table in section.tables:
            parts.append(table.markdown())
        for name, caption in section.figures:
            parts.append(f"![{caption}]({name})\n\n*{caption}*\n")
        if section.text:
            parts.append(section.text.rstrip() + "\n")
        if section.claims:
            parts.append("Claims:\n")
            parts += [_claim_line(c) for c in section.claims]
            parts.append("")
        if section.seconds > 0.0:
            parts.append(f"_Section run time: {section.seconds:.1f} s._\n")
    path = out_dir / "REPORT.md"
    path.write_text("\n".join(parts), encoding="utf-8")
    (out_dir / "claims.json").write_text(
        json.dumps({"claims": claims_json(sections)}, indent=2, sort_keys=True) + "\n",
        encoding="utf-8")
    return path
