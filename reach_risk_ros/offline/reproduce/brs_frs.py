"""BRS vs FRS unsafe areas at v_ego = 30, v_sur = 28 m/s (Fig. BRSvsFRS).

(a) lateral speed 0, relative heading 0; (b) lateral speed -1 m/s, relative heading 9..45 deg
(the paper's two settings, taken literally: in (b) the BRS unsafe set is the union over the
table's headings 9, 18, ..., 45 deg; the FRS uses v_y = -1 m/s). A heading of +9..45 deg points
to the left while v_y = -1 m/s moves right, so (c) adds the consistent sign, -9..-45 deg.
BRS unsafe: V <= 0 of the shipped value table; FRS unsafe:
:func:`reach_risk_ros.offline.brs.frs_overlay.frs_unsafe_mask`
(uniform inputs over the SFRS grid, constant-velocity ego). As in the paper both are limited
to 0 <= x_rel and |y_rel| <= 3.75 m. Areas are mesh-cell counts times the cell area.
Headings beyond the table's psi_rel range (the shipped table stores +-27 deg, issue 16) have no
BRS value (OUT_OF_DOMAIN): they are left out of the union and the table's note says which.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from reach_risk_ros.offline.reproduce.experiment_inputs import ExperimentInputs
from reach_risk_ros.offline.reproduce.plots import pyplot, save
from reach_risk_ros.offline.reproduce.report import Claim, Section, Table, fmt

if TYPE_CHECKING:
    from reach_risk_ros.offline.reproduce.runner import ReproduceConfig

V_EGO, V_SUR = 30.0, 28.0


def brs_frs_section(res: ExperimentInputs, out: Path, options: ReproduceConfig) -> Section:
    """Areas [m^2] of both unsafe sets in both settings, and whether BRS is inside FRS."""
    from reach_risk_ros.offline.brs.frs_overlay import LATERAL_LIMIT_M, frs_unsafe_mask

    start = time.perf_counter()
    section = Section("BRS vs FRS unsafe areas at 30/28 m/s (Fig. BRSvsFRS)")
    if res.table is None:
        section.intro = f"Not run: no BRS value table ({res.missing.get('brs_table')})."
        section.claims.append(Claim("brs_inside_frs", "the BRS unsafe area lies inside the FRS "
                                    "unsafe area", False, {}, "not run: no BRS table"))
        return section
    dx, dy = (1.0, 0.5) if options.quick else (0.5, 0.25)
    xs = np.arange(0.0, 40.0 + 1e-9, dx)
    ys = np.arange(-LATERAL_LIMIT_M, LATERAL_LIMIT_M + 1e-9, dy)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    cell = dx * dy
    settings = {"a": (0.0, [0.0]), "b": (-1.0, [9.0, 18.0, 27.0, 36.0, 45.0]),
                "c": (-1.0, [-9.0, -18.0, -27.0, -36.0, -45.0])}
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.4), sharey=True)
    rows = []
    inside_ab = True
    numbers: dict[str, float | int | str | None] = {}
    psi_max_deg = math.degrees(max(-res.table.grid.lo[2], res.table.grid.hi[2])) + 1e-6
    left_out: dict[str, list[float]] = {}
    for ax, (name, (vy, paper_psis)) in zip(axes, settings.items(), strict=True):
        # a heading beyond the table's psi_rel range is OUT_OF_DOMAIN for the gate (never
        # verified safe, the SFRS decides): it has no BRS value, so it is left out, and said
        psis = [p for p in paper_psis if abs(p) <= psi_max_deg]
        if len(psis) < len(paper_psis):
            left_out[name] = [p for p in paper_psis if abs(p) > psi_max_deg]
            numbers[f"headings_outside_table_deg_{name}"] = ", ".join(
                f"{p:g}" for p in left_out[name])
        brs = np.zeros(X.shape, dtype=bool)
        brs_margin = np.zeros(X.shape, dtype=bool)
        for psi in psis:
            states = np.stack([X.ravel(), Y.ravel(), np.full(X.size, math.radians(psi)),
                               np.full(X.size, V_EGO), np.full(X.size, V_SUR)], axis=1)
            result = res.table.lookup(states)
            brs |= (~result.verified_safe).reshape(X.shape)
            brs_margin |= (~res.table.lookup(states, res.gate_margin_m).verified_safe).reshape(
                X.shape)
        frs = frs_unsafe_mask(xs, ys, V_EGO, V_SUR, vy)
        a_brs, a_frs = float(brs.sum() * cell), float(frs.sum() * cell)
        outside = int((brs & ~frs).sum())
        fraction = float((brs & frs).sum() / brs.sum()) if brs.any() else float("nan")
        if name in ("a", "b"):
            inside_ab &= outside == 0 and bool(brs.any())
        rows.append((f"({name}) BRS unsafe area [m^2]", "smaller than FRS", fmt(a_brs, 1)))
        rows.append((f"({name}) FRS unsafe area [m^2]", "larger", fmt(a_frs, 1)))
        rows.append((f"({name}) BRS cells inside FRS [%]", "100", fmt(100 * fraction, 1)))
        if res.gate_margin_m:
            m_inside = (float((brs_margin & frs).sum() / brs_margin.sum()) if brs_margin.any()
                        else float("nan"))
            rows.append((f"({name}) BRS unsafe with the gate margin V <= "
                         f"{res.gate_margin_m:g} m [m^2] / inside FRS [%]", "n/a",
                         f"{brs_margin.sum() * cell:.1f} / {100 * m_inside:.1f}"))
        numbers[f"brs_area_m2_{name}"] = a_brs
        numbers[f"frs_area_m2_{name}"] = a_frs
        numbers[f"brs_inside_frs_pct_{name}"] = 100 * fraction
        ax.contourf(X, Y, frs.astype(float), levels=[0.5, 1.5], colors=["#9ecae1"], alpha=0.8)
        ax.contour(X, Y, frs.astype(float), levels=[0.5], colors=["#1f77b4"])
        ax.contourf(X, Y, brs.astype(float), levels=[0.5, 1.5], colors=["#fc9272"], alpha=0.8)
        ax.contour(X, Y, brs.astype(float), levels=[0.5], colors=["#d62728"])
        ax.plot(0, 0, "ks")
        label = {"a": "v_y = 0, psi = 0", "b": f"v_y = -1 m/s, psi 9..{max(psis):g} deg",
                 "c": f"v_y = -1 m/s, psi -9..{min(psis):g} deg"}[name]
        ax.set(xlabel="x_rel [m]", ylabel="y_rel [m]",
               title=f"({name}) {label}: BRS red {a_brs:.0f} m², FRS blue {a_frs:.0f} m²")
        ax.title.set_fontsize(8)
    save(fig, out / "brs_vs_frs.png")
    section.figures.append(("brs_vs_frs.png", "Fig. BRSvsFRS: BRS (red) and FRS (blue) unsafe "
                            "areas, ego at the origin, 30/28 m/s"))
    left_out_note = "".join(
        f" ({k}) leaves out psi_rel {', '.join(f'{p:g}' for p in v)} deg: beyond the table's "
        f"+-{psi_max_deg:.0f} deg (OUT_OF_DOMAIN, never verified safe)." for k, v in
        left_out.items())
    section.tables.append(Table("Unsafe areas, paper vs ours", ("quantity", "paper", "ours"),
                                tuple(rows), note=f"Mesh {dx} m x {dy} m; the paper gives the "
                                "areas only as a figure." + left_out_note))
    section.claims.append(Claim(
        "brs_inside_frs", "the BRS unsafe area lies inside the FRS unsafe area (the paper's "
        "settings (a) and (b))", inside_ab, numbers))
    smaller = all(float(numbers[f"brs_area_m2_{n}"] or 0) < float(numbers[f"frs_area_m2_{n}"]
                                                                   or 0) for n in ("a", "b"))
    section.claims.append(Claim(
        "brs_smaller_than_frs", "the BRS is less conservative: smaller unsafe area than the FRS",
        smaller, {k: v for k, v in numbers.items() if "area" in k}))
    section.text = (
        "Reading the numbers. The FRS here is the SFRS engine's support with uniform inputs and "
        "a constant-velocity ego (the paper's construction); the BRS lets the ego react. In (b), "
        "taken literally, the BRS state has the surrounding heading 9..45 deg to the left while "
        "the FRS's surrounding moves right (v_y = -1 m/s), so the two sets describe different "
        "motions and BRS cells outside the FRS are expected; (c) uses the consistent sign. The "
        "paper gives the areas only as a figure, so the comparison is qualitative.")
    section.seconds = time.perf_counter() - start
    return section
