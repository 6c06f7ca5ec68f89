"""Cut-in experiments: four methods on 30/25 and 30/27 (Figs. col_compare, col_compare_added,
SFRS_sim, belief_update_sim) and the framework on 30/28 and 30/25 (Figs. frame_safe_cutin,
frame_risk_cutin) with the computation time per step."""

from __future__ import annotations

import statistics
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from reach_risk_ros.core.sfrs.config import SfrsConfig
from reach_risk_ros.core.sfrs.grid import SfrsGrid
from reach_risk_ros.core.types import RiskStatus
from reach_risk_ros.offline.reproduce.accuracy import accuracy_per_step, true_offsets
from reach_risk_ros.offline.reproduce.experiment_inputs import METHOD_NAMES, ExperimentInputs
from reach_risk_ros.offline.reproduce.framework import PipelineRun, run_pipeline
from reach_risk_ros.offline.reproduce.plots import (
    plot_beliefs,
    plot_collision_curves,
    plot_distributions,
)
from reach_risk_ros.offline.reproduce.report import Claim, Section, Table, fmt
from reach_risk_ros.offline.reproduce.scenario import Scenario, scenario_from_recording
from reach_risk_ros.offline.sim.cutin import CUT_IN_ID, EGO_ID, CutInConfig, simulate_cutin

THRESHOLD = 0.05
SNAPSHOT_S = 2.4
PAPER_P_AT_2_4 = {"hsrs": 0.05, "psrs": 0.10, "psrs-3beta": None, "psrs-5beta": 0.20}
PAPER_MAX_30_27 = {"hsrs": 0.40, "psrs": 0.16, "psrs-3beta": 0.07, "psrs-5beta": 0.03}
PAPER_ACC_SIM = {"hsrs": 31.81, "psrs": 33.40, "psrs-3beta": 36.73, "psrs-5beta": 37.39}


def cutin_scenario(ve: float, vs: float) -> tuple[Scenario, float | None]:
    """Simulated cut-in as frames every 0.2 s, and its crash time [s] (None: no crash)."""
    result = simulate_cutin(CutInConfig(ego_speed_mps=ve, cut_in_speed_mps=vs))
    return scenario_from_recording(result.recording, EGO_ID), result.crash_time_s


def first_time_at_or_above(run: PipelineRun, threshold: float) -> float | None:
    """First frame time [s] with P_col >= threshold."""
    return next((r.t_s for r in run.results
                 if r.risk.collision_probability >= threshold), None)


def _before(t_s: float | None, crash_s: float | None) -> bool:
    """True when both times exist and ``t_s`` < ``crash_s``."""
    return t_s is not None and crash_s is not None and t_s < crash_s


def footprint_collision_probabilities(run: PipelineRun, grid: SfrsGrid) -> list[float]:
    """Diagnostic P_col per frame with the boxes' overlap instead of H(k).

    Per step the SFRS mass on the cells whose centre is within |dx| < 4 m and |dy| < 2 m of the
    ego (two 4 m x 2 m boxes overlap), ego at constant velocity; combined over the steps like
    P_col. 0 where no SFRS was built.
    """
    import torch

    xs = torch.as_tensor(grid.x_values, dtype=torch.float64)
    ys = torch.as_tensor(grid.y_values, dtype=torch.float64)
    out = []
    for r in run.results:
        if r.estimate is None:
            out.append(0.0)
            continue
        target = next(o for o in r.frame.objects if o.id == run.target_id)
        ego = r.frame.ego
        survive = 1.0
        for k in range(r.estimate.positions.shape[0]):
            t = (k + 1) * grid.dt_s
            ex = ego.x + ego.vx * t - target.x
            ey = ego.y + ego.vy * t - target.y
            mask = ((xs[:, None] - ex).abs() < 4.0) & ((ys[None, :] - ey).abs() < 2.0)
            survive *= 1.0 - min(1.0, float((r.estimate.positions[k] * mask).sum()))
        out.append(1.0 - survive)
    return out


def _max(run: PipelineRun) -> tuple[float, float]:
    best = max(run.results, key=lambda r: r.risk.collision_probability)
    return best.risk.collision_probability, best.t_s


def _accuracy_at(run: PipelineRun, scenario: Scenario, res: ExperimentInputs, t_s: float) -> float:
    result = run.at(t_s)
    grid_cfg = res.settings.grid
    track = scenario.tracks[CUT_IN_ID]
    frame_no = round(t_s * 25.0) + 1
    offsets = true_offsets(track, track.index_of_frame(frame_no), grid_cfg.steps, grid_cfg.dt_s,
                           25.0)
    if result.estimate is None or offsets is None:
        return float("nan")
    grid = SfrsGrid(grid_cfg, res.settings.constraints)
    return 100.0 * statistics.fmean(accuracy_per_step(grid, result.estimate, offsets))


def other_rounding(res: ExperimentInputs) -> tuple[str, SfrsConfig]:
    """The rounding compared with the shipped one (mean_offset or nearest -> split, split ->
    nearest), and its settings."""
    other = "nearest" if res.rounding == "split" else "split"
    return other, replace(res.settings, grid=replace(res.settings.grid, position_rounding=other))


def rounding_label(name: str) -> str:
    """Human label of a rounding option."""
    return {"nearest": "nearest-cell rounding (the paper's formulation)",
            "split": "split rounding (mean-preserving)",
            "mean_offset": "mean-offset cells (mean exact, no invented spread)"}[name]


def four_methods_section(res: ExperimentInputs, out: Path) -> Section:
    """30/25 crash and 30/27 near-miss: P_col of the four methods, distributions, beliefs."""
    start = time.perf_counter()
    section = Section("Cut-in 30/25 and 30/27: collision probability of the four methods")
    runs: dict[float, dict[str, PipelineRun]] = {}
    split: dict[float, dict[str, PipelineRun]] = {}
    crashes: dict[float, float | None] = {}
    scenarios: dict[float, Scenario] = {}
    other_name, split_settings = other_rounding(res)
    for vs in (25.0, 27.0):
        scenario, crash = cutin_scenario(30.0, vs)
        scenarios[vs], crashes[vs] = scenario, crash
        runs[vs] = {m: run_pipeline(scenario, res.settings, m, CUT_IN_ID, model=res.model,
                                    calibration=res.calibration)
                    for m in res.methods}
        split[vs] = {m: run_pipeline(scenario, split_settings, m, CUT_IN_ID, model=res.model,
                                     calibration=res.calibration)
                     for m in res.methods}
    for vs, name in ((25.0, "col_compare.png"), (27.0, "col_compare_added.png")):
        plot_collision_curves(
            [(runs[vs], f"shipped: {rounding_label(res.rounding)}"),
             (split[vs], f"sensitivity: {rounding_label(other_name)}")],
            out / name, f"cut-in 30/{vs:g} m/s, no BRS gate", crashes[vs], THRESHOLD)
    grid = SfrsGrid(res.settings.grid, res.settings.constraints)
    snap = {m: r.at(SNAPSHOT_S) for m, r in runs[25.0].items()}
    target = next(o for o in snap[res.methods[0]].frame.objects if o.id == CUT_IN_ID)
    ego_now = snap[res.methods[0]].frame.ego
    plot_distributions({m: r.estimate for m, r in snap.items()}, (target.x, target.y),
                       ego_xy=(ego_now.x, ego_now.y), path=out / "sfrs_sim.png",
                       title=
                       f"30/25: SFRS position cells > 0.01 at t = {SNAPSHOT_S} s, all 5 steps",
                       grid=grid)
    panels = {}
    for vs in (25.0, 27.0):
        for m in ("psrs-3beta", "psrs-5beta"):
            if m in runs[vs]:
                run = runs[vs][m]
                panels[f"30/{vs:g} {METHOD_NAMES[m]}"] = (
                    run.times(), [r.belief for r in run.results], res.settings.betas_for(m))
    if panels:
        plot_beliefs(panels, out / "belief_update_sim.png",
                     "belief over β, simulated cut-ins (paper Figs. belief_update_sim/_added)")
    section.figures += [
        ("col_compare.png", "Fig. col_compare: P_col, cut-in 30/25 (crash), four methods"),
        ("col_compare_added.png", "Fig. col_compare_added: P_col, cut-in 30/27 (no crash)"),
        ("sfrs_sim.png", "Fig. SFRS_sim: state distributions at t = 2.4 s, 30/25"),
    ]
    if panels:
        section.figures.append(("belief_update_sim.png",
                                "Figs. belief_update_sim(_added): belief dynamics"))
    rows = []
    p24 = {m: r.at(SNAPSHOT_S).risk.collision_probability for m, r in runs[25.0].items()}
    mx = {m: _max(r) for m, r in runs[27.0].items()}
    first = {m: first_time_at_or_above(r, THRESHOLD) for m, r in runs[25.0].items()}
    acc = {m: _accuracy_at(r, scenarios[25.0], res, SNAPSHOT_S) for m, r in runs[25.0].items()}
    p24_s = {m: r.at(SNAPSHOT_S).risk.collision_probability for m, r in split[25.0].items()}
    mx_s = {m: _max(r) for m, r in split[27.0].items()}
    first_s = {m: first_time_at_or_above(r, THRESHOLD) for m, r in split[25.0].items()}
    acc_s = {m: _accuracy_at(r, scenarios[25.0], res, SNAPSHOT_S)
             for m, r in split[25.0].items()}
    for m in res.methods:
        rows.append(("30/25: P_col at t = 2.4 s", METHOD_NAMES[m], fmt(PAPER_P_AT_2_4[m]),
                     fmt(p24[m], 3), fmt(p24_s[m], 3)))
    for m in res.methods:
        rows.append(("30/25: first t with P_col >= 0.05 [s]", METHOD_NAMES[m],
                     "< 5.0 (all detect)", fmt(first[m]), fmt(first_s[m])))
    for m in res.methods:
        rows.append(("30/25: max P_col", METHOD_NAMES[m], "~1 at the crash",
                     fmt(_max(runs[25.0][m])[0], 3), fmt(_max(split[25.0][m])[0], 3)))
    for m in res.methods:
        rows.append(("30/25: max P_col, 4 m x 2 m box overlap instead of H(k) (diagnostic)",
                     METHOD_NAMES[m], "n/a",
                     fmt(max(footprint_collision_probabilities(runs[25.0][m], grid)), 3),
                     fmt(max(footprint_collision_probabilities(split[25.0][m], grid)), 3)))
    for m in res.methods:
        rows.append(("30/27: max P_col, box overlap instead of H(k) (diagnostic)",
                     METHOD_NAMES[m], "n/a",
                     fmt(max(footprint_collision_probabilities(runs[27.0][m], grid)), 3),
                     fmt(max(footprint_collision_probabilities(split[27.0][m], grid)), 3)))
    for m in res.methods:
        rows.append(("30/25: position accuracy at t = 2.4 s [%]", METHOD_NAMES[m],
                     fmt(PAPER_ACC_SIM[m]), fmt(acc[m], 1), fmt(acc_s[m], 1)))
    for m in res.methods:
        rows.append(("30/27: max P_col (at t [s])", METHOD_NAMES[m],
                     f"{PAPER_MAX_30_27[m]:.2f} (4.0)", f"{mx[m][0]:.3f} ({mx[m][1]:.1f})",
                     f"{mx_s[m][0]:.3f} ({mx_s[m][1]:.1f})"))
    rows.append(("30/25 crash time [s]", "simulator", "5.0", fmt(crashes[25.0]),
                 fmt(crashes[25.0])))
    none27 = "none" if crashes[27.0] is None else fmt(crashes[27.0])
    rows.append(("30/27 crash", "simulator", "none", none27, none27))
    section.tables.append(Table("Cut-in numbers, paper vs ours",
                                ("quantity", "method", "paper",
                                 f"ours (shipped, {res.rounding} rounding)",
                                 f"ours ({other_name} rounding)"), tuple(rows),
                                note="Position accuracy: mean over the 5 SFRS steps of the mass "
                                "on the 5 cells the vehicle really occupies (paper: 'future "
                                "position prediction accuracy at the current time')."))
    crash25 = crashes[25.0]
    m_ref = res.methods[-1]

    def lateral_mass(run: PipelineRun) -> float:
        est = run.at(SNAPSHOT_S).estimate
        if est is None:
            return float("nan")
        iy0 = int(np.argmin(np.abs(grid.y_values)))
        last = est.positions[-1]
        return float(last.sum() - last[:, iy0].sum())

    target_vy = next(o.vy for o in runs[25.0][m_ref].at(SNAPSHOT_S).frame.objects
                     if o.id == CUT_IN_ID)
    lat = {res.rounding: lateral_mass(runs[25.0][m_ref]),
           other_name: lateral_mass(split[25.0][m_ref])}
    pmax = {res.rounding: max(_max(runs[25.0][m])[0] for m in res.methods),
            other_name: max(_max(split[25.0][m])[0] for m in res.methods)}
    section.text = (
        "Why ours differ from the paper. (1) Position rounding: with nearest-cell rounding "
        "(the paper's formulation) a lateral displacement below half a cell per step (0.5 m "
        "per 0.4 s, i.e. "
        "|v_y| < 1.25 m/s) is rounded away at every step. At t = 2.4 s the cut-in vehicle moves "
        f"left at {target_vy:.2f} m/s; the share of the {METHOD_NAMES[m_ref]} SFRS mass of "
        f"step 5 outside its lateral cell is {lat[res.rounding]:.3f} with {res.rounding} and "
        f"{lat[other_name]:.3f} with {other_name} rounding, and the largest P_col of the 30/25 "
        f"crash is {pmax[res.rounding]:.3f} with {res.rounding} and {pmax[other_name]:.3f} "
        f"with {other_name} rounding (the shipped setting is {res.rounding}). (2) H(k) (the "
        "ego's cell and its 4 neighbours, +-2 m x +-1 m) is smaller than the region in which "
        "two 4 m x 2 m boxes overlap (+-4 m x +-2 m); the diagnostic rows show P_col with the "
        "box overlap. (3) The four methods hardly "
        "differ: the T-LSTMa was trained on small simulated data whose lane changes are all "
        "smooth quintic profiles, its sigmas are narrow and the belief has little to correct; "
        "the paper's highD-trained predictor is less certain. (4) Our simulated crash happens "
        f"at {fmt(crash25)} s instead of about 5.0 s (the paper gives no ego reaction rule)."
    )
    if res.model is not None:
        others = [p24[m] for m in res.methods if m != "psrs-5beta"]
        section.claims.append(Claim(
            "psrs5_highest_early_30_25",
            "PSRS-5β gives the highest collision probability early (t = 2.4 s) in the 30/25 crash",
            p24["psrs-5beta"] > 0 and p24["psrs-5beta"] >= max(others),
            {f"p_2_4_{m}": p24[m] for m in res.methods}))
        section.claims.append(Claim(
            "psrs5_below_threshold_30_27_hsrs_above",
            "PSRS-5β stays below 0.05 in the 30/27 event while HSRS exceeds it",
            mx["psrs-5beta"][0] < THRESHOLD and mx["hsrs"][0] > THRESHOLD,
            {"max_psrs_5beta": mx["psrs-5beta"][0], "max_hsrs": mx["hsrs"][0]}))
        section.claims.append(Claim(
            "cutin_accuracy_rises_with_confidence",
            "position accuracy at t = 2.4 s rises HSRS < PSRS < PSRS-3β < PSRS-5β (30/25)",
            acc["hsrs"] < acc["psrs"] < acc["psrs-3beta"] < acc["psrs-5beta"],
            {f"acc_pct_{m}": acc[m] for m in res.methods}))
    detected = {m: _before(first[m], crash25) for m in res.methods}
    section.claims.append(Claim(
        "all_methods_detect_30_25_crash",
        "every method reaches P_col >= 0.05 before the 30/25 crash",
        crash25 is not None and all(detected.values()),
        {"crash_time_s": crash25, **{f"first_alert_s_{m}": first[m] for m in res.methods}}))
    section.seconds = time.perf_counter() - start
    return section


def first_unverified(run: PipelineRun) -> float | None:
    """Time [s] of the first frame whose target is not SAFE_BY_BRS (None: verified safe in
    every frame)."""
    return next((r.t_s for r in run.results if r.risk.status != RiskStatus.SAFE_BY_BRS), None)


def unverified_frames(run: PipelineRun) -> int:
    """Frames in which the target is not SAFE_BY_BRS."""
    return sum(r.risk.status != RiskStatus.SAFE_BY_BRS for r in run.results)


def _timing_rows(run: PipelineRun) -> dict[str, str]:
    def stats(values: list[float]) -> str:
        if not values:
            return "n/a"
        values = sorted(values)
        p95 = values[min(len(values) - 1, int(0.95 * len(values)))]
        return f"{statistics.fmean(values):.2f} / {p95:.2f}"

    built = [r for r in run.results if r.estimate is not None]
    return {
        "brs": stats([r.brs_ms for r in run.results]),
        "predict": stats([r.predict_ms for r in run.results]),
        "sfrs_built": stats([r.sfrs_ms for r in built]),
        "sfrs_all": stats([r.sfrs_ms for r in run.results]),
    }


def framework_section(res: ExperimentInputs, out: Path) -> Section:
    """Framework (BRS gate + PSRS-5β) on the safe 30/28 and the risky 30/25 cut-in."""
    from reach_risk_ros.offline.timeline import TimelineRow, first_time, plot_frame_risk

    start = time.perf_counter()
    section = Section("The framework on the safe (30/28) and risky (30/25) cut-ins")
    if res.table is None:
        section.intro = f"Not run: no BRS value table ({res.missing.get('brs_table')})."
        section.claims.append(Claim("safe_cutin_never_builds_sfrs",
                                    "in the safe cut-in the framework never builds an SFRS",
                                    False, {"frames_with_sfrs": None}, "not run: no BRS table"))
        return section
    method = "psrs-5beta" if res.model is not None else "hsrs"
    runs: dict[float, PipelineRun] = {}
    crashes: dict[float, float | None] = {}
    for vs in (28.0, 25.0):
        scenario, crash = cutin_scenario(30.0, vs)
        crashes[vs] = crash
        runs[vs] = run_pipeline(scenario, res.settings, method, CUT_IN_ID, table=res.table,
                                model=res.model, calibration=res.calibration, gated=True,
                                gate_margin_m=res.gate_margin_m)
        rows = [TimelineRow(r.t_s, r.frame.ego.x, r.frame.ego.y,
                            *next((o.x, o.y) for o in r.frame.objects if o.id == CUT_IN_ID),
                            r.risk) for r in runs[vs].results]
        name = "frame_safe_cutin.png" if vs == 28.0 else "frame_risk_cutin.png"
        plot_frame_risk(rows, out / name, f"framework ({method}), cut-in 30/{vs:g} m/s", crash)
        if vs == 25.0:
            first_blue = first_time(rows, "blue")
            first_red = first_time(rows, "red")
            first_not_green = next((r.t_s for r in rows if r.colour != "green"), None)
    other_name, other_settings = other_rounding(res)
    split_risky = run_pipeline(cutin_scenario(30.0, 25.0)[0], other_settings, method,
                               CUT_IN_ID, table=res.table, model=res.model,
                               calibration=res.calibration, gated=True,
                               gate_margin_m=res.gate_margin_m)
    split_red = next((r.t_s for r in split_risky.results if r.risk.alert), None)
    # the same gated runs with the paper's rule V > 0 (margin 0) beside the shipped margin
    margins = {"shipped": res.gate_margin_m, "0": 0.0}
    by_margin: dict[str, dict[float, PipelineRun]] = {"shipped": runs}
    by_margin["0"] = runs if res.gate_margin_m == 0.0 else {
        vs: run_pipeline(cutin_scenario(30.0, vs)[0], res.settings, method, CUT_IN_ID,
                         table=res.table, model=res.model, calibration=res.calibration,
                         gated=True, gate_margin_m=0.0)
        for vs in (28.0, 25.0)}
    exit_s = {k: first_unverified(r[25.0]) for k, r in by_margin.items()}
    unverified_safe = {k: unverified_frames(r[28.0]) for k, r in by_margin.items()}
    red_by_margin = {k: next((x.t_s for x in r[25.0].results if x.risk.alert), None)
                     for k, r in by_margin.items()}
    n_safe = len(runs[28.0].results)

    def margin_label(key: str) -> str:
        return (f"margin {margins[key]:g} m (shipped)" if key == "shipped"
                else "margin 0 m (paper's rule V > 0)")

    def all_verified(key: str) -> str:
        n = unverified_safe[key]
        return f"{'yes' if n == 0 else 'no'} ({n_safe - n} of {n_safe} frames)"

    section.figures += [
        ("frame_safe_cutin.png", "Fig. frame_safe_cutin: framework on 30/28 (green = safe by "
         "BRS, blue = P_col < 0.05, red = alert)"),
        ("frame_risk_cutin.png", "Fig. frame_risk_cutin: framework on 30/25"),
    ]
    safe = runs[28.0]
    risky = runs[25.0]
    max_safe = max(safe.probabilities())
    section.tables.append(Table("Framework timeline, paper vs ours", ("quantity", "paper", "ours"),
        (
            ("30/28: frames with an SFRS built", "0", str(safe.sfrs_built())),
            ("30/28: max P_col", "0", fmt(max_safe, 3)),
            ("30/25: first time not verified safe by the BRS [s]", "2.0", fmt(first_not_green)),
            ("30/25: first blue (P_col < 0.05) [s]", "2.0", fmt(first_blue)),
            ("30/25: first red (alert) [s]", "after 2.0", fmt(first_red)),
            ("30/25: crash [s]", "5.0", fmt(crashes[25.0])),
            ("30/25: max P_col", "~1 at the crash", fmt(max(risky.probabilities()), 3)),
            (f"30/25, {other_name} rounding (sensitivity): first red [s]", "after 2.0",
             fmt(split_red)),
            (f"30/25, {other_name} rounding (sensitivity): max P_col", "~1 at the crash",
             fmt(max(split_risky.probabilities()), 3)),
            *((f"30/25: first frame not verified safe (not SAFE_BY_BRS), {margin_label(k)} "
               "[s]", "2.0 (V > 0)", fmt(exit_s[k])) for k in margins),
            *((f"30/28: verified safe in every frame, {margin_label(k)}", "yes (V > 0)",
               all_verified(k)) for k in margins),
            *((f"30/25: first red (alert), {margin_label(k)} [s]", "after 2.0",
               fmt(red_by_margin[k])) for k in margins),
        )))
    exit_0, crash_25 = exit_s["0"], crashes[25.0]
    lead_0 = (f", {crash_25 - exit_0:.2f} s before the crash" if exit_0 is not None
              and crash_25 is not None else "")
    margin_note = ("; the exit time depends on the margin" if exit_s["0"] != exit_s["shipped"]
                   else "")
    gate_values = [(r.t_s, r.risk.brs_value) for r in risky.results]
    v_at_2 = min(gate_values, key=lambda tv: abs(tv[0] - 2.0))[1]
    section.intro = (
        f"BRS gate: verified safe when V > {res.gate_margin_m:g} m (config/brs.yaml margin_m; "
        "the paper uses V > 0); SFRS method "
        f"{METHOD_NAMES[method]}, {rounding_label(res.rounding)} (shipped).")
    section.text = (
        "Why ours differ. The BRS gate verifies the 30/25 cut-in as safe until "
        f"{fmt(first_not_green)} s (paper: 2.0 s; our V at t = 2.0 s is {fmt(v_at_2)} m). Our "
        "value table solves the 5D game with the Appendix's input bounds derived in core/brs; "
        "how long the state stays outside the BRS depends on those bounds and on the gate "
        "margin. After that the SFRS decides: the alert comes at "
        f"{fmt(first_red)} s with the shipped rounding and at {fmt(split_red)} s with "
        f"{other_name} rounding, crash at {fmt(crashes[25.0])} s. With the paper's rule V > 0 "
        f"(margin 0) the 30/25 cut-in first leaves the verified-safe set at {fmt(exit_s['0'])} s"
        f"{lead_0} (shipped margin {res.gate_margin_m:g} m: {fmt(exit_s['shipped'])} s)"
        f"{margin_note}, and the 30/28 "
        f"cut-in is verified safe in {n_safe - unverified_safe['0']} of {n_safe} frames "
        f"(shipped margin: {n_safe - unverified_safe['shipped']}). Times are CPU times of this "
        "machine with one torch thread and other jobs running; the paper's SFRS times assume a "
        "GPU with 2048 x 28 parallel units."
    )
    t_safe, t_risky = _timing_rows(safe), _timing_rows(risky)
    section.tables.append(Table(
        "Computation time per frame [ms] (mean / p95; this machine's CPU, 1 thread)",
        ("step", "paper", "ours 30/28", "ours 30/25"),
        (
            ("BRS lookup (gate)", "a few ms", t_safe["brs"],
             t_risky["brs"]),
            ("prediction (T-LSTMa, online)", "n/a", t_safe["predict"],
             t_risky["predict"]),
            ("SFRS + P_col when built", "30-50 (GPU)", t_safe["sfrs_built"],
             t_risky["sfrs_built"]),
            ("monitor, every frame", "n/a", t_safe["sfrs_all"],
             t_risky["sfrs_all"]),
        ),
        note="n/a where the paper gives no number or no SFRS was built. Frames every 0.2 s."))
    section.claims.append(Claim(
        "safe_cutin_never_builds_sfrs", "in the safe cut-in (30/28) the framework never builds "
        "an SFRS", safe.sfrs_built() == 0,
        {"frames_with_sfrs": safe.sfrs_built(), "frames": len(safe.results),
         "max_p_col": max_safe, "gate_margin_shipped_m": res.gate_margin_m,
         "unverified_frames_margin_shipped": unverified_safe["shipped"],
         "unverified_frames_margin_0": unverified_safe["0"]}))
    crash = crashes[25.0]
    section.claims.append(Claim(
        "risky_cutin_alert_before_crash", "in the risky cut-in (30/25) the framework is green "
        "first and alerts (red) before the crash", first_not_green is not None
        and first_not_green > 0 and first_red is not None and crash is not None
        and first_red < crash,
        {"first_not_green_s": first_not_green, "first_red_s": first_red, "crash_s": crash,
         "gate_margin_shipped_m": res.gate_margin_m,
         "first_unverified_s_margin_shipped": exit_s["shipped"],
         "first_unverified_s_margin_0": exit_s["0"],
         "first_red_s_margin_0": red_by_margin["0"]}))
    section.seconds = time.perf_counter() - start
    return section
