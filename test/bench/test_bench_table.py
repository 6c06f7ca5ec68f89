"""``reach-risk bench table``: the README block between the markers is rewritten, nothing else."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from reach_risk_ros.bench.table import BEGIN, END, render, replace_block

README = f"""# title

text before, with a table of its own:

| a | b |
|---|---|
| 1 | 2 |

{BEGIN}
| old | table |
|---|---|
| stale | 1.0 ms |
{END}

text after
"""


def test_replace_block_touches_only_what_lies_between_the_markers() -> None:
    new = replace_block(README, "| new | table |\n|---|---|\n| fresh | 2.0 ms |\n")
    before, after = README.split(BEGIN, maxsplit=1)[0], README.split(END)[1]
    assert new.startswith(before + BEGIN + "\n| new | table |")
    assert new.endswith(END + after)
    assert "stale" not in new
    assert new.count(BEGIN) == new.count(END) == 1
    # rewriting again with the same block gives the same text (idempotent)
    assert replace_block(new, "| new | table |\n|---|---|\n| fresh | 2.0 ms |\n") == new


@pytest.mark.parametrize("text", [
    "no markers at all",
    f"{BEGIN}\nonly the start",
    f"only the end\n{END}",
    f"{END}\nreversed\n{BEGIN}\n",
    f"{BEGIN}\none\n{END}\n{BEGIN}\ntwo\n{END}\n",
])
def test_replace_block_refuses_missing_duplicated_or_reversed_markers(text: str) -> None:
    with pytest.raises(ValueError, match=r"expected one|comes before"):
        replace_block(text, "x")


def test_render_says_which_targets_are_missed() -> None:
    header = {"date": "2026-12-17 18:00 UTC", "mode": "test", "seconds": 1.0,
              "load_start": 0.5, "load_end": 0.75, "calib_numpy_start": 6.5,
              "calib_numpy_end": 7.25, "calib_python_start": 17.0, "calib_python_end": 18.0}
    figures = {"pipeline.pipeline_10_p50_ms": 17.0, "pipeline.pipeline_10_p99_ms": 30.0,
               "pipeline.ratio_10_p50_vs_echo": 9.0, "pipeline.echo_p50_ms": 1.9,
               "pipeline.pipeline_10_skipped_frames": 0.0,
               "pipeline.pipeline_10_lost_reported_frames": 0.0,
               "pipeline.pipeline_10_dropped_frames": 0.0, "pipeline.pipeline_10_frames": 300.0,
               "pipeline.pipeline_30_p99_ms": 39.0, "pipeline.pipeline_30_skipped_frames": 0.0,
               "pipeline.pipeline_30_lost_reported_frames": 0.0,
               "pipeline.pipeline_30_dropped_frames": 0.0}
    block = render(figures, header)
    assert "2026-12-17 18:00 UTC" in block
    assert "`calib_numpy_ms` 6.5 / 7.25" in block
    assert "`calib_python_ms` 17 / 18" in block
    assert "0.5 at the start, 0.75 at the end" in block
    rows = {line.split(" | ")[0].lstrip("| "): line for line in block.splitlines()
            if line.startswith("| pipeline")}
    # 10 vehicles: p99 30 > 25 ms -> missed; 30 vehicles: 39 <= 40 and clean -> met
    assert "| **no** |" in rows["pipeline, 10 vehicles at 25 Hz"]
    assert "p99 30 ms" in rows["pipeline, 10 vehicles at 25 Hz"]
    assert "| yes |" in rows["pipeline, 30 vehicles at 25 Hz"]
    # areas that did not run get no row (no made-up figures)
    assert "BRS" not in block
    assert "burner" not in block


def test_the_command_rewrites_the_block_from_a_fresh_run(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text(README, encoding="utf-8")
    subprocess.run([sys.executable, "-m", "reach_risk_ros.cli", "bench", "table", "--quick",
                    "--areas", "brs", "--write", str(readme)], check=True, timeout=300,
                   capture_output=True)
    text = readme.read_text(encoding="utf-8")
    assert "stale" not in text
    assert text.split(BEGIN)[0] == README.split(BEGIN, maxsplit=1)[0]
    assert text.split(END)[1] == README.split(END)[1]
    block = text.split(BEGIN)[1].split(END)[0]
    assert "`calib_numpy_ms`" in block
    assert "Load average" in block
    row = next(line for line in block.splitlines() if line.startswith("| BRS lookup, one"))
    measured = float(row.split(" | ")[1].split()[0])
    assert 0.0 < measured < 10_000.0  # a real timing in us, not a placeholder


def test_the_command_refuses_a_file_without_markers_before_measuring(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text("# no markers\n", encoding="utf-8")
    out = subprocess.run([sys.executable, "-m", "reach_risk_ros.cli", "bench", "table",
                          "--quick", "--areas", "brs", "--write", str(readme)],
                         check=False, timeout=300, capture_output=True, text=True)
    assert out.returncode != 0
    assert "expected one" in out.stderr
    assert readme.read_text(encoding="utf-8") == "# no markers\n"
