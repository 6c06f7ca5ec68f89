"""The 256-event cut-in sweep: crash map and timeliness against the threshold (Fig.
col_statistic). Timeliness = crash time - first time P_col >= threshold (0 when it never does),
averaged over the crash events, for each method without the BRS gate."""

from __future__ import annotations

import statistics
import time
from pathlib import Path
from typing import TYPE_CHECKING

from reach_risk_ros.offline.reproduce.cutin import (
    cutin_scenario,
    first_time_at_or_above,
    other_rounding,
)
from reach_risk_ros.offline.reproduce.experiment_inputs import METHOD_NAMES, ExperimentInputs
from reach_risk_ros.offline.reproduce.framework import run_pipeline
from reach_risk_ros.offline.reproduce.plots import METHOD_COLOURS, pyplot, save
from reach_risk_ros.offline.reproduce.report import Claim, Section, Table, fmt
from reach_risk_ros.offline.sim.cutin import CUT_IN_ID, sweep_cutin

if TYPE_CHECKING:
    from reach_risk_ros.offline.reproduce.runner import ReproduceConfig

THRESHOLDS = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5)
SPEEDS = range(20, 36)


def _crash_map(sweep: list[tuple[float, float, bool, float | None]], path: Path) -> None:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5, 4.2))
    crash = [(ve, vs) for ve, vs, c, _ in sweep if c]
    safe = [(ve, vs) for ve, vs, c, _ in sweep if not c]
    ax.scatter([p[0] for p in safe], [p[1] for p in safe], s=10, c="#2ca02c", label="no crash")
    ax.scatter([p[0] for p in crash], [p[1] for p in crash], s=18, c="#d62728", marker="s",
               label=f"crash ({len(crash)})")
    lo, hi = min(SPEEDS), max(SPEEDS)
    for d in (4, 6):
        ax.plot([lo + d, hi], [lo, hi - d], "k--", lw=0.8)
    ax.plot([], [], "k--", lw=0.8, label="paper band 4 <= ve - vs <= 6")
    ax.set(xlabel="v_e [m/s]", ylabel="v_s [m/s]", title="cut-in sweep: crashes")
    ax.legend(fontsize=7)
    save(fig, path)


def sweep_section(res: ExperimentInputs, out: Path, options: ReproduceConfig) -> Section:
    """Crash map of 16 x 16 events and the timeliness of every method over the crashes."""
    start = time.perf_counter()
    section = Section("The 256-event sweep: crash map and timeliness (Fig. col_statistic)")
    sweep = sweep_cutin(SPEEDS)
    _crash_map(sweep, out / "crash_map.png")
    crashes = [(ve, vs, t) for ve, vs, c, t in sweep if c and t is not None]
    diffs = sorted({round(ve - vs) for ve, vs, _ in crashes})
    used = crashes[:: max(1, len(crashes) // 3)][:3] if options.quick else crashes
    other_name, other_settings = other_rounding(res)
    variants = {"shipped": res.settings, other_name: other_settings}
    timeliness: dict[str, dict[str, dict[float, list[float]]]] = {
        v: {m: {h: [] for h in THRESHOLDS} for m in res.methods} for v in variants}
    from tqdm import tqdm

    for ve, vs, crash_t in tqdm(used, desc="sweep crashes", unit="event",
                                disable=not options.progress):
        scenario, _ = cutin_scenario(ve, vs)
        for variant, settings in variants.items():
            for m in res.methods:
                run = run_pipeline(scenario, settings, m, CUT_IN_ID, model=res.model,
                                   calibration=res.calibration)
                for h in THRESHOLDS:
                    first = first_time_at_or_above(run, h)
                    timeliness[variant][m][h].append(
                        max(0.0, crash_t - first) if first is not None else 0.0)
    means = {v: {m: {h: statistics.fmean(x) if x else float("nan") for h, x in d.items()}
                 for m, d in tv.items()} for v, tv in timeliness.items()}
    detections = {v: {m: {h: sum(x > 0 for x in xs) for h, xs in d.items()}
                      for m, d in tv.items()} for v, tv in timeliness.items()}
    mean, detected = means["shipped"], detections["shipped"]
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    for ax, variant in zip(axes, variants, strict=True):
        for m in res.methods:
            ax.plot(THRESHOLDS, [means[variant][m][h] for h in THRESHOLDS], "-o",
                    color=METHOD_COLOURS[m], label=METHOD_NAMES[m])
        ax.set(xlabel="collision probability threshold", ylabel="mean timeliness [s]",
               title=f"{variant if variant != 'shipped' else res.rounding + ' (shipped)'} "
               f"rounding: {len(used)} crash events")
        ax.legend(fontsize=7)
    save(fig, out / "col_statistic.png")
    section.figures += [("crash_map.png", "Crash map of the 16 x 16 sweep (v_e, v_s in 20..35)"),
                        ("col_statistic.png", "Fig. col_statistic: mean timeliness vs "
                         "threshold")]
    section.tables.append(Table("Sweep outcome, paper vs ours", ("quantity", "paper", "ours"), (
        ("events", "256", str(len(sweep))),
        ("crashes", "33 (21 analysed)", f"{len(crashes)} ({len(used)} analysed)"),
        ("crash band v_e - v_s [m/s]", "4..6", ",".join(str(d) for d in diffs)),
    )))
    rows = []
    for h in THRESHOLDS:
        rows.append((f"{h:g}", "confidence-aware (3β/5β) largest",
                     *(f"{mean[m][h]:.2f} ({detected[m][h]}/{len(used)})"
                       for m in res.methods)))
    section.tables.append(Table(
        "Mean timeliness [s] (events detected) against the threshold",
        ("threshold", "paper", *(f"ours {METHOD_NAMES[m]}" for m in res.methods)), tuple(rows),
        note="Timeliness 0 for an event whose P_col never reaches the threshold before the crash."
        " The paper gives the curves only as a figure. Shipped SFRS settings "
        f"({res.rounding} rounding)."))
    rows_s = []
    for h in THRESHOLDS:
        rows_s.append((f"{h:g}", "confidence-aware (3β/5β) largest", *(
            f"{means[other_name][m][h]:.2f} ({detections[other_name][m][h]}/{len(used)})"
            for m in res.methods)))
    section.tables.append(Table(
        f"Sensitivity: mean timeliness [s] with {other_name} position rounding",
        ("threshold", "paper", *(f"ours {METHOD_NAMES[m]}" for m in res.methods)),
        tuple(rows_s)))
    section.claims.append(Claim(
        "sweep_crash_band", "crashes occur exactly for 4 <= v_e - v_s <= 6 m/s",
        diffs == [4, 5, 6], {"crashes": len(crashes), "paper_crashes": 33,
                             "band": ",".join(str(d) for d in diffs)},
        "" if diffs == [4, 5, 6] else "Our cut-in's crash band is shifted by 1 m/s (the ego "
        "reaction rule and IDM details of the paper are not given)."))
    if res.model is not None:
        aware = ("psrs-3beta", "psrs-5beta")
        plain = ("hsrs", "psrs")
        holds = all(min(mean[a][h] for a in aware) >= max(mean[p][h] for p in plain)
                    and max(mean[a][h] for a in aware) > max(mean[p][h] for p in plain)
                    for h in THRESHOLDS)
        section.claims.append(Claim(
            "confidence_aware_larger_timeliness",
            "PSRS-3β and PSRS-5β have the larger timeliness at every threshold", holds,
            {**{f"timeliness_0.05_{m}": mean[m][0.05] for m in res.methods},
             **{f"timeliness_0.3_{m}": mean[m][0.3] for m in res.methods}}))
    section.text = (
        f"Mean timeliness at 0.05, shipped ({res.rounding} rounding): " + ", ".join(
            f"{METHOD_NAMES[m]} {fmt(mean[m][0.05])} s" for m in res.methods)
        + f"; {other_name} rounding: " + ", ".join(
            f"{METHOD_NAMES[m]} {fmt(means[other_name][m][0.05])} s" for m in res.methods)
        + ". Why ours differ. Our simulator crashes in " + str(len(crashes)) + " events with "
        "v_e - v_s in {" + ",".join(str(d) for d in diffs) + "} m/s (paper: 33 crashes for "
        "4..6 m/s, of which it analyses 21); the ego's reaction rule is ours "
        "(offline/sim/cutin.py). With nearest-cell rounding the SFRS of the cut-in vehicle hardly "
        "moves laterally (see the cut-in section), so P_col rarely reaches a threshold. With "
        "either rounding the confidence-aware methods are not clearly earlier than PSRS: our "
        "predictor's sigmas are narrow (trained on smooth simulated lane changes), so scaling "
        "them by β changes the SFRS little.")
    section.seconds = time.perf_counter() - start
    return section
