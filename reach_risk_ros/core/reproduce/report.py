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
        parts.append(f"_Section run time: {section.seconds:.1f} s._\n")
    path = out_dir / "REPORT.md"
    path.write_text("\n".join(parts), encoding="utf-8")
    (out_dir / "claims.json").write_text(
        json.dumps({"claims": claims_json(sections)}, indent=2, sort_keys=True) + "\n",
        encoding="utf-8")
    return path
