"""Calibration of the shipped acceleration predictor's uncertainty (no paper counterpart).

The SFRS's belief over beta (the factor on the predicted sigmas) exists to correct a
miscalibrated predictor, so this section measures how miscalibrated the shipped T-LSTMa is.

Data: held-out simulated traffic (the predictor's test seeds of :mod:`.data`, both driving
directions; frames every 0.2 s, the lowest track id present is the frame's ego and is not
predicted in that frame) and the simulated cut-in 30/25 (with the framework's 2 s
constant-velocity warm-up; predictions from t = 0 on). The online predictor
(:class:`~reach_risk_ros.core.predict.online.OnlinePredictor`) runs frame by frame as in
:func:`~reach_risk_ros.offline.reproduce.framework.run_pipeline`.

The measures (coverage of the most probable maneuver's ellipses and per-axis intervals, the
mixture's PIT coverage, NLL, sigma factors) are those of
:mod:`reach_risk_ros.offline.predict.coverage`.

Both sigma schemes are measured: the paper's rule (the model's raw sigmas; the section's first
two tables) and the checkpoint's fitted calibration
(:mod:`reach_risk_ros.core.predict.calibration`, two modes per maneuver, so only the mixture
measures apply). The claim is on the scheme
predictor_node ships (config/predictor.yaml ``sigma_calibration``). A last table composes the
per-step distributions independently, as the SFRS does, and measures the coverage of the
observed displacement (:func:`~reach_risk_ros.offline.predict.calibration_report.
independent_position_coverage`).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from reach_risk_ros.core.predict.calibration import SigmaCalibration
from reach_risk_ros.core.types import Frame, RoadGeometry
from reach_risk_ros.offline.highd.road_frame import (
    NS_PER_S,
    road_frame_tracks,
    road_lane_markings,
)
from reach_risk_ros.offline.predict.calibration_report import coverage_by_step
from reach_risk_ros.offline.predict.coverage import (
    NOMINAL_1,
    NOMINAL_2,
    STEP_S,
    CalibrationData,
    StepCalibration,
    collect,
    summarize,
    traffic_frames,
)
from reach_risk_ros.offline.reproduce.experiment_inputs import ExperimentInputs
from reach_risk_ros.offline.reproduce.report import Claim, Section, Table
from reach_risk_ros.offline.reproduce.scenario import FRAME_ID

if TYPE_CHECKING:
    from reach_risk_ros.offline.reproduce.runner import ReproduceConfig

TOLERANCE_PP = 5.0  # the claim's tolerance [percentage points]
PAPER_NONE = "n/a (paper reports none)"


def traffic_calibration(res: ExperimentInputs, recordings: int, duration_s: float,
                        calibration: SigmaCalibration | None = None) -> CalibrationData:
    """Held-out recordings 1..``recordings`` of ``duration_s`` [s], both directions, with the
    predictor's sigmas calibrated by ``calibration`` (None: the paper's rule)."""
    from reach_risk_ros.core.predict.online import OnlinePredictor
    from reach_risk_ros.offline.reproduce.data import test_recording

    assert res.model is not None
    data = CalibrationData("held-out traffic")
    for index in range(1, recordings + 1):
        rec = test_recording(index, duration_s)
        tracks = road_frame_tracks(rec)
        for direction in (1, 2):
            mine = [t for t in tracks.values() if t.driving_direction == direction]
            if not mine:
                continue
            predictor = OnlinePredictor(res.model, calibration=calibration)
            predictor.set_road(RoadGeometry(0, FRAME_ID, road_lane_markings(rec, direction),
                                            float(rec.speed_limit_mps)))
            collect(predictor, list(traffic_frames(mine, rec.frame_rate_hz)),
                    {t.track_id: t for t in mine}, rec.frame_rate_hz, data)
    return data


def cutin_calibration(res: ExperimentInputs, ve: float = 30.0, vs: float = 25.0,
                      warmup_s: float = 2.0,
                      calibration: SigmaCalibration | None = None) -> CalibrationData:
    """The simulated cut-in ``ve``/``vs`` [m/s] with the framework's warm-up frames."""
    from reach_risk_ros.core.predict.online import OnlinePredictor
    from reach_risk_ros.offline.reproduce.cutin import cutin_scenario
    from reach_risk_ros.offline.reproduce.framework import warmup_frames
    from reach_risk_ros.offline.sim.cutin import CutInConfig

    assert res.model is not None
    scenario, _ = cutin_scenario(ve, vs)
    rate = CutInConfig().frame_rate_hz
    offset = round(warmup_s * NS_PER_S) - scenario.frames[0].stamp_ns
    frames: list[tuple[Frame, int | None]] = [
        (replace(f, stamp_ns=f.stamp_ns + offset), None)
        for f in warmup_frames(scenario.frames[0], warmup_s, STEP_S)]
    frames += [(replace(f, stamp_ns=f.stamp_ns + offset),
                round(f.stamp_ns * rate / NS_PER_S) + 1) for f in scenario.frames]
    predictor = OnlinePredictor(res.model, calibration=calibration)
    predictor.set_road(scenario.road)
    data = CalibrationData(f"cut-in {ve:g}/{vs:g}")
    collect(predictor, frames, scenario.tracks, rate, data)
    return data


def _pct(value: float) -> str:
    return "n/a" if not math.isfinite(value) else f"{100.0 * value:.1f}"


def _num(value: float, digits: int = 2) -> str:
    return "n/a" if not math.isfinite(value) else f"{value:.{digits}f}"


def _step_label(j: int | None, dt_s: float = 0.4) -> str:
    if j is None:
        return "all steps"
    return f"j = {j} ({j * dt_s:.1f}-{(j + 1) * dt_s:.1f} s)"


def plot_calibration(summaries: dict[str, list[StepCalibration]], path: Path) -> None:
    """Coverage [%] per step (and pooled, last group) vs the nominal 68.27 / 95.45 %: per data
    set the most probable maneuver's 2-D ellipses, its per-axis |z| and the mixture's PIT."""
    from reach_risk_ros.offline.reproduce.plots import pyplot, save

    plt = pyplot()
    panels: tuple[tuple[str, tuple[tuple[str, str, str], ...]], ...] = (
        ("most probable maneuver, 2-D ellipse",
         (("ellipse_1", "1σ (d² ≤ 2.30)", "#1f77b4"), ("ellipse_2", "2σ (d² ≤ 6.18)", "#aec7e8"))),
        ("most probable maneuver, per axis",
         (("ax_1", "a_x |z| ≤ 1", "#d62728"), ("ay_1", "a_y |z| ≤ 1", "#ff7f0e"),
          ("ax_2", "a_x |z| ≤ 2", "#ff9896"), ("ay_2", "a_y |z| ≤ 2", "#ffbb78"))),
        ("maneuver mixture, per-axis PIT",
         (("mix_ax_1", "a_x 68 %", "#2ca02c"), ("mix_ay_1", "a_y 68 %", "#9467bd"),
          ("mix_ax_2", "a_x 95 %", "#98df8a"), ("mix_ay_2", "a_y 95 %", "#c5b0d5"))),
    )
    fig, axes = plt.subplots(len(summaries), len(panels),
                             figsize=(4.6 * len(panels), 2.9 * len(summaries)), squeeze=False)
    for row, (name, stats) in enumerate(summaries.items()):
        labels = [f"{0.4 * (j + 1):.1f}" for j in range(len(stats) - 1)] + ["all"]
        x = np.arange(len(stats))
        for ax, (title, bars) in zip(axes[row], panels, strict=True):
            width = 0.8 / len(bars)
            for b, (attr, label, colour) in enumerate(bars):
                values = [100.0 * float(getattr(s, attr)) for s in stats]
                ax.bar(x + (b - (len(bars) - 1) / 2) * width, values, width, color=colour,
                       label=label)
            for nominal in (NOMINAL_1, NOMINAL_2):
                ax.axhline(100.0 * nominal, color="k", ls="--", lw=0.8)
            ax.set_xticks(x, labels)
            ax.set(xlabel="end of step [s]", ylabel="coverage [%]", ylim=(0, 105),
                   title=f"{name} (n = {stats[0].n}): {title}")
            ax.title.set_fontsize(8)
            ax.legend(fontsize=6, loc="lower left")
    fig.suptitle("predictor calibration: coverage of the observed accelerations vs nominal "
                 "(dashed: 68.27 % and 95.45 %)", fontsize=9)
    save(fig, path)


def calibration_section(res: ExperimentInputs, out: Path, options: ReproduceConfig) -> Section:
    """Coverage and NLL of the shipped predictor's acceleration distributions (module doc)."""
    start = time.perf_counter()
    section = Section("Predictor calibration (no paper counterpart)")
    claim_text = (f"the shipped predictor's per-axis central 1σ and 2σ intervals (full "
                  f"predictive mixture, sigma scheme {res.sigma_scheme!r}) cover the observed "
                  f"accelerations within {TOLERANCE_PP:g} pp of 68.27 % / 95.45 % at every step "
                  "j = 0..4 (held-out simulated traffic; not a claim of the paper)")
    if res.model is None:
        section.intro = f"Not run: no T-LSTMa checkpoint ({res.missing.get('tlstma')})."
        section.claims.append(Claim("predictor_calibrated_within_5pp", claim_text, False, {},
                                    "not run: no predictor"))
        return section
    recordings, duration = (1, 30.0) if options.quick else (2, 120.0)
    sets = [traffic_calibration(res, recordings, duration), cutin_calibration(res)]
    fitted_sets = ([traffic_calibration(res, recordings, duration, res.fitted_calibration),
                    cutin_calibration(res, calibration=res.fitted_calibration)]
                   if res.fitted_calibration is not None else [])
    summaries = {d.name: summarize(d) for d in sets}
    plot_calibration({name: [*steps, pooled] for name, (steps, pooled) in summaries.items()},
                     out / "calibration.png")
    section.figures.append(("calibration.png", "Predictor calibration: coverage per step vs "
                            "nominal (dashed lines)"))
    top_rows: list[tuple[str, ...]] = []
    mix_rows: list[tuple[str, ...]] = []
    for name, (steps, pooled) in summaries.items():
        for j, s in [*enumerate(steps), (None, pooled)]:
            label = _step_label(j)
            top_rows.append((name, label, PAPER_NONE, str(s.n), _pct(s.ellipse_1),
                             _pct(s.ellipse_2), f"{_pct(s.ax_1)} / {_pct(s.ax_2)}",
                             f"{_pct(s.ay_1)} / {_pct(s.ay_2)}", _num(s.nll),
                             f"{_num(s.sigma_scale_68)} / {_num(s.sigma_scale_95)}",
                             f"{_num(s.sigma_ax_median, 3)} / {_num(s.sigma_ay_median, 3)}"))
            mix_rows.append((name, label, PAPER_NONE, str(s.n),
                             f"{_pct(s.mix_ax_1)} / {_pct(s.mix_ax_2)}",
                             f"{_pct(s.mix_ay_1)} / {_pct(s.mix_ay_2)}", _num(s.mix_nll)))
    section.tables.append(Table(
        "Paper's rule (raw sigmas), most probable maneuver: coverage [%] of the observed "
        "accelerations (nominal 68.3 / 95.4) and NLL",
        ("data", "step", "paper", "n", "ours: 2-D 1σ [%]", "ours: 2-D 2σ [%]",
         "ours: a_x |z| ≤ 1 / ≤ 2 [%]", "ours: a_y |z| ≤ 1 / ≤ 2 [%]", "ours: NLL [nats]",
         "ours: σ factor for 68 / 95 % [-]", "ours: median σ_ax / σ_ay [m/s²]"),
        tuple(top_rows),
        note="n: predictions (pooled row: predictions x steps). 2-D 1σ / 2σ: Mahalanobis d² <= "
        "2.2958 / 6.1801 under the most probable maneuver's correlated normal of that step. "
        "σ factor: the factor on both sigmas (= the β of the SFRS) that would make the 1σ "
        "(2σ) ellipse cover 68.27 % (95.45 %); > 1: over-confident, < 1: under-confident; "
        "a 68 % factor < 1 with a 95 % factor > 1 means a too wide core with heavy tails. "
        "NLL: density of (a_x, a_y) in (m/s²)⁻²."))
    section.tables.append(Table(
        "Paper's rule (raw sigmas), maneuver mixture: per-axis PIT coverage [%] (nominal "
        "68.3 / 95.4) and NLL",
        ("data", "step", "paper", "n", "ours: a_x 68 / 95 % [%]", "ours: a_y 68 / 95 % [%]",
         "ours: mixture NLL [nats]"),
        tuple(mix_rows),
        note="Coverage = share of observations with |2 F(a) - 1| <= 0.6827 / 0.9545, F the "
        "mixture's own marginal CDF of that axis (weights: the maneuver probabilities of the "
        "step)."))
    traffic_steps, traffic_all = summaries[sets[0].name]
    cut_steps, cut_all = summaries[sets[1].name]

    shipped = fitted_sets if res.sigma_scheme == "fitted" and fitted_sets else sets
    shipped_steps, shipped_all = coverage_by_step(shipped[0])
    numbers: dict[str, float | int | str | None] = {"predictions_traffic": len(sets[0]),
                                                    "predictions_cutin": len(sets[1]),
                                                    "sigma_scheme": res.sigma_scheme}
    for j, c in enumerate(shipped_steps):
        numbers[f"ax_central_68_pct_j{j}"] = 100.0 * c.central[0][0]
        numbers[f"ax_central_95_pct_j{j}"] = 100.0 * c.central[0][1]
        numbers[f"ay_central_68_pct_j{j}"] = 100.0 * c.central[1][0]
        numbers[f"ay_central_95_pct_j{j}"] = 100.0 * c.central[1][1]
    numbers.update({
        "worst_miss_pp": max(c.worst_miss_pp() for c in shipped_steps),
        "mixture_nll_all": shipped_all.nll,
        "paper_rule_ellipse_1sigma_pct_all": 100.0 * traffic_all.ellipse_1,
        "paper_rule_ellipse_2sigma_pct_all": 100.0 * traffic_all.ellipse_2,
        "paper_rule_sigma_factor_68_all": traffic_all.sigma_scale_68,
        "paper_rule_sigma_factor_95_all": traffic_all.sigma_scale_95,
        "cutin_ellipse_1sigma_pct_all": 100.0 * cut_all.ellipse_1,
        "cutin_ellipse_2sigma_pct_all": 100.0 * cut_all.ellipse_2,
    })
    section.claims.append(Claim(
        "predictor_calibrated_within_5pp", claim_text,
        bool(shipped_steps) and all(c.n > 0 and c.worst_miss_pp() <= TOLERANCE_PP
                                    for c in shipped_steps), numbers))
    betas = res.settings.betas_for("psrs-5beta")
    factors = [s.sigma_scale_68 for s in traffic_steps if math.isfinite(s.sigma_scale_68)]
    grid = res.settings.grid
    window = res.settings.belief.window_steps
    section.intro = (
        f"Held-out simulated traffic: {recordings} recording(s) of {duration:.0f} s (seeds "
        f"1001..), both directions, {len(sets[0])} predictions; cut-in 30/25: {len(sets[1])} "
        "predictions whose 2 s future lies inside the recording (it ends at the crash). "
        "Observed a_j from the tracked velocities 0.4 s apart, as the belief update does. "
        "The paper reports no calibration numbers.")
    over = traffic_all.ellipse_1 < NOMINAL_1
    lo = _num(min(factors)) if factors else "n/a"
    hi = _num(max(factors)) if factors else "n/a"
    section.text = (
        "Reading, paper's rule (raw sigmas). On held-out traffic the most probable maneuver's "
        "1σ ellipse covers "
        f"{_pct(traffic_all.ellipse_1)} % (nominal 68.3 %) and the 2σ ellipse "
        f"{_pct(traffic_all.ellipse_2)} % (95.4 %) of the observed accelerations, pooled over "
        f"the steps: the predictor is {'over' if over else 'under'}-confident. The factor on "
        f"both sigmas that would calibrate the 1σ ellipse is {lo} .. {hi} over the steps "
        f"(pooled {_num(traffic_all.sigma_scale_68)}; for the 2σ ellipse pooled "
        f"{_num(traffic_all.sigma_scale_95)}, at j = 0 {_num(traffic_steps[0].sigma_scale_68)}"
        f" for 1σ but {_num(traffic_steps[0].sigma_scale_95)} for 2σ); the PSRS-5β belief can "
        "scale the sigmas "
        f"by β in [{min(betas):.3g}, {max(betas):.3g}]. In the cut-in 30/25 the 1σ / 2σ "
        f"coverage is {_pct(cut_all.ellipse_1)} / {_pct(cut_all.ellipse_2)} % "
        f"(n = {cut_all.n} step observations; step j = 0: {_pct(cut_steps[0].ellipse_1)} / "
        f"{_pct(cut_steps[0].ellipse_2)} %). The belief update does not use this continuous "
        f"likelihood: over the steps j = 0..{window - 1} (window_steps {window}) it takes each "
        "β's probability of the SFRS input cell that contains the observed acceleration "
        f"({grid.ax_mps2.step:g} x {grid.ay_mps2.step:g} m/s² cells), while the median "
        f"predicted sigma at j = 0 is {_num(traffic_steps[0].sigma_ax_median, 3)} (a_x) / "
        f"{_num(traffic_steps[0].sigma_ay_median, 3)} (a_y) m/s²: an observation in the cell of "
        "the predicted mean has nearly the same probability under every β, and mainly the "
        f"tail ({_pct(1.0 - traffic_steps[0].ellipse_2)} % outside the 2σ ellipse at j = 0) "
        "moves the belief, towards the larger β. Why the sigmas grow with j (median σ_ax "
        f"{_num(traffic_steps[0].sigma_ax_median, 3)} at j = 0, "
        f"{_num(traffic_steps[-1].sigma_ax_median, 3)} m/s² at j = {len(traffic_steps) - 1}): "
        "the T-LSTMa is trained on the NLL of positions whose spread is σ~ = σ dt²/2 of the "
        "current step only (the paper's section 3.1, core/predict/gaussian.py), so the "
        "acceleration sigma of step j has to absorb the position error accumulated over steps "
        "0..j; read as the distribution of that step's acceleration, as the SFRS and the "
        "belief do, it becomes ever wider than the observed accelerations.")
    _scheme_tables(section, sets, fitted_sets)
    section.seconds = time.perf_counter() - start
    return section



def _scheme_tables(section: Section, paper_sets: list[CalibrationData],
                   fitted_sets: list[CalibrationData]) -> None:
    """The side-by-side tables: per-axis mixture coverage per step, and the displacement
    coverage of independently composed steps (what the SFRS assumes)."""
    from reach_risk_ros.offline.predict.calibration_report import independent_position_coverage

    if not fitted_sets:
        section.text += " The checkpoint has no fitted sigma calibration: no side-by-side table."
        return
    rows: list[tuple[str, ...]] = []
    pos_rows: list[tuple[str, ...]] = []
    for paper, fitted in zip(paper_sets, fitted_sets, strict=True):
        p_steps, p_all = coverage_by_step(paper)
        f_steps, f_all = coverage_by_step(fitted)
        for j, (p, f) in enumerate([*zip(p_steps, f_steps, strict=True), (p_all, f_all)]):
            label = _step_label(None if j == len(p_steps) else j)
            rows.append((paper.name, label, PAPER_NONE, str(p.n),
                         *(f"{100 * c.central[a][0]:.1f} / {100 * c.central[a][1]:.1f}"
                           for c in (f, p) for a in (0, 1)),
                         f"{f.nll:.2f} / {p.nll:.2f}"))
        p_pos = independent_position_coverage(paper)
        f_pos = independent_position_coverage(fitted)
        if paper is paper_sets[0]:
            worst_f = max(c.worst_miss_pp() for c in f_steps)
            worst_p = max(c.worst_miss_pp() for c in p_steps)
            section.text += (
                f" Fitted calibration ({paper.name}): every step's per-axis 1σ / 2σ coverage "
                f"within {worst_f:.1f} pp of nominal (paper's rule: {worst_p:.1f} pp), mixture "
                f"NLL {f_all.nll:.2f} vs {p_all.nll:.2f} nats. Composed independently over the "
                f"steps as the SFRS does, the 2 s displacement's 68 / 95 % intervals cover "
                f"{100 * f_pos[-1][0][0]:.1f} / {100 * f_pos[-1][0][1]:.1f} % along x and "
                f"{100 * f_pos[-1][1][0]:.1f} / {100 * f_pos[-1][1][1]:.1f} % along y with the "
                f"fitted sigmas (too narrow), {100 * p_pos[-1][0][0]:.1f} / "
                f"{100 * p_pos[-1][0][1]:.1f} % and {100 * p_pos[-1][1][0]:.1f} / "
                f"{100 * p_pos[-1][1][1]:.1f} % with the paper's (far too wide): the SFRS "
                "ignores the strong correlation of the acceleration errors across steps.")
        for k, (pp, ff) in enumerate(zip(p_pos, f_pos, strict=True)):
            pos_rows.append((paper.name, f"end of step {k} ({0.4 * (k + 1):.1f} s)", PAPER_NONE,
                             *(f"{100 * c[a][0]:.1f} / {100 * c[a][1]:.1f}"
                               for c in (ff, pp) for a in (0, 1))))
    section.tables.append(Table(
        "Sigma schemes side by side: per-axis central 68.27 / 95.45 % coverage [%] of the "
        "observed accelerations under the full predictive mixture, and its NLL",
        ("data", "step", "paper", "n", "ours, fitted: a_x [%]", "ours, fitted: a_y [%]",
         "ours, paper's rule: a_x [%]", "ours, paper's rule: a_y [%]",
         "ours: NLL fitted / paper's rule [nats]"),
        tuple(rows),
        note="fitted: the checkpoint's scale-mixture calibration (reach-risk predict calibrate; "
        "fitted on simulator seeds 2001..2006, disjoint from training and from these test "
        "seeds); paper's rule: the model's raw sigmas. Nominal 68.3 / 95.4."))
    section.tables.append(Table(
        "Displacement coverage [%] when the per-step accelerations are composed independently "
        "(as the SFRS's Markov chain does), 68.27 / 95.45 % central intervals",
        ("data", "horizon", "paper", "ours, fitted: x [%]", "ours, fitted: y [%]",
         "ours, paper's rule: x [%]", "ours, paper's rule: y [%]"),
        tuple(pos_rows),
        note="Monte Carlo, 200 independent draws of the 5 steps per prediction (seeded). The "
        "observed per-step acceleration errors are strongly correlated across steps (0.5-0.95 "
        "between neighbouring steps on held-out traffic), which independent steps ignore: with "
        "calibrated per-step accelerations the composed displacement is too narrow at 2 s, with "
        "the paper's sigmas it is far too wide."))
