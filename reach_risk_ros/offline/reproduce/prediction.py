"""Prediction Tables 2 and 3 (T-LSTMa, S-LSTMa, T-LSTM, S-LSTM) on held-out simulated
recordings, with the shipped checkpoints (``reach_risk_ros.offline.predict.pipeline``)."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import TYPE_CHECKING

from reach_risk_ros.offline.reproduce.data import write_test_recordings
from reach_risk_ros.offline.reproduce.experiment_inputs import ExperimentInputs
from reach_risk_ros.offline.reproduce.report import Claim, Section, Table, fmt

if TYPE_CHECKING:
    from reach_risk_ros.offline.reproduce.runner import ReproduceConfig

KINDS = ("tlstma", "slstma", "tlstm", "slstm")
NAMES = ("T-LSTMa", "S-LSTMa", "T-LSTM", "S-LSTM")
METRICS = (("rmse_m", "RMSE (m)"), ("ade_m", "ADE (m)"), ("fde_m", "FDE (m)"), ("nll", "NLL"),
           ("lc_f1_pct", "LC-F1 (%)"))
GROUPS = (("keep", "Lane-keeping"), ("left", "Turning-left"), ("right", "Turning-right"),
          ("overall", "Overall"))
# paper Table 2 (2 s): group -> metric -> (T-LSTMa, S-LSTMa, T-LSTM, S-LSTM)
PAPER_T2 = {
    "keep": {"rmse_m": (0.17, 0.42, 0.46, 0.59), "ade_m": (0.10, 0.31, 0.26, 0.27),
             "fde_m": (0.26, 0.81, 0.61, 0.72), "nll": (-3.47, 0.91, -1.59, -1.38),
             "lc_f1_pct": (98.70, 0.00, 98.70, 96.94)},
    "left": {"rmse_m": (0.24, 0.56, 0.52, 0.62), "ade_m": (0.14, 0.38, 0.35, 0.36),
             "fde_m": (0.37, 0.96, 0.83, 0.89), "nll": (-2.80, -0.33, -0.63, -0.66),
             "lc_f1_pct": (99.64, 87.04, 99.64, 97.85)},
    "right": {"rmse_m": (0.23, 0.29, 0.49, 0.58), "ade_m": (0.14, 0.17, 0.33, 0.37),
              "fde_m": (0.37, 0.45, 0.74, 0.86), "nll": (-2.97, -2.25, -0.74, -0.46),
              "lc_f1_pct": (99.80, 99.95, 99.80, 99.34)},
    "overall": {"rmse_m": (0.22, 0.44, 0.49, 0.60), "ade_m": (0.13, 0.29, 0.32, 0.33),
                "fde_m": (0.34, 0.74, 0.73, 0.86), "nll": (-3.07, -0.58, -0.97, -0.82),
                "lc_f1_pct": (98.79, 59.20, 98.79, 96.18)},
}
PAPER_T3 = {  # horizon -> metric -> overall values
    1.0: {"rmse_m": (0.06, 0.13, 0.15, 0.19), "ade_m": (0.04, 0.09, 0.14, 0.15),
          "fde_m": (0.08, 0.20, 0.25, 0.28), "nll": (-4.79, -2.46, -2.31, -2.17),
          "lc_f1_pct": (98.90, 65.98, 98.90, 97.86)},
    3.0: {"rmse_m": (0.47, 0.86, 0.79, 0.85), "ade_m": (0.26, 0.56, 0.48, 0.53),
          "fde_m": (0.77, 1.52, 1.32, 1.48), "nll": (-1.90, 1.11, -0.26, -0.02),
          "lc_f1_pct": (94.71, 52.18, 94.71, 91.00)},
}


def _train_samples(path: Path) -> str:
    """Training-sample count recorded in a checkpoint ('an unknown number of' if absent)."""
    import ast

    from reach_risk_ros.core.predict.checkpoint import load_checkpoint

    train = load_checkpoint(path).info.get("train")
    if isinstance(train, str):
        try:
            train = ast.literal_eval(train)
        except (ValueError, SyntaxError):
            train = None
    if isinstance(train, dict) and "samples" in train:
        return f"{int(train['samples']):,}"
    return "an unknown number of"


def prediction_section(res: ExperimentInputs, out: Path, options: ReproduceConfig) -> Section:
    """Tables 2 and 3 with paper / ours in every cell."""
    from reach_risk_ros.core.errors import ReachRiskError
    from reach_risk_ros.core.predict.checkpoint import load_checkpoint
    from reach_risk_ros.offline.predict.dataset import build_samples
    from reach_risk_ros.offline.predict.metrics import metric_key
    from reach_risk_ros.offline.predict.pipeline import default_model_paths, evaluate_models

    start = time.perf_counter()
    section = Section("Prediction: Tables 2 and 3")
    paths = default_model_paths(res.models_dir, KINDS)
    missing = [k for k, p in paths.items() if not p.exists()]
    if missing:
        section.intro = f"Not run: checkpoints missing in {res.models_dir}: {missing}."
        section.claims.append(Claim("tlstma_best_overall", "T-LSTMa has the best overall RMSE, "
                                    "ADE, FDE and NLL at 2 s", False, {}, "not run"))
        return section
    count, duration = (1, 60.0) if options.quick else (4, 120.0)
    import tempfile

    with tempfile.TemporaryDirectory(prefix="reproduce_predict_") as tmp:
        data_dir = Path(tmp)
        ids = write_test_recordings(data_dir, count, duration)
        try:
            config = load_checkpoint(paths["tlstma"]).config
            samples = build_samples(data_dir, ids, config, balance=True, seed=options.seed,
                                    max_samples_per_recording=300 if options.quick else 1500)
            results = evaluate_models(paths, samples)
        except ReachRiskError as err:
            section.intro = f"Not run: {err}"
            section.claims.append(Claim(
                "tlstma_best_overall", "T-LSTMa has the best overall RMSE, ADE, FDE and NLL at "
                "2 s", False, {}, f"not run: {err}"))
            return section
    names = list(results)

    def ours(kind_index: int, metric: str, horizon: float, group: str) -> float:
        value = results[names[kind_index]].get(metric_key(metric, horizon, group), math.nan)
        return float(value) if value is not None else math.nan

    rows = []
    for group, title in GROUPS:
        for metric, label in METRICS:
            rows.append((title, label, *(
                f"{PAPER_T2[group][metric][i]:.2f} / {fmt(ours(i, metric, 2.0, group))}"
                for i in range(len(KINDS)))))
    header = ("", "indicator", *(f"{n} (paper / ours)" for n in NAMES))
    counts = samples.counts()
    section.tables.append(Table("Table 2: horizon 2 s, paper (highD) / ours (simulated)", header,
                                tuple(rows), note=f"Our test samples: {counts} (balanced) from "
                                f"{count} held-out simulated recordings of {duration:.0f} s "
                                "(paper: 19,482 highD samples)."))
    rows3 = []
    for h in (1.0, 3.0):
        for metric, label in METRICS:
            rows3.append((f"{h:g} s", label, *(
                f"{PAPER_T3[h][metric][i]:.2f} / {fmt(ours(i, metric, h, 'overall'))}"
                for i in range(len(KINDS)))))
    section.tables.append(Table("Table 3: horizons 1 s and 3 s, overall, paper / ours", header,
                                tuple(rows3)))
    best = {}
    for metric in ("rmse_m", "ade_m", "fde_m", "nll"):
        values = [ours(i, metric, 2.0, "overall") for i in range(len(KINDS))]
        best[metric] = values[0] <= min(values)
    section.claims.append(Claim(
        "tlstma_best_overall", "T-LSTMa has the best overall RMSE, ADE, FDE and NLL at 2 s",
        all(best.values()),
        {f"{m}_{NAMES[i]}": ours(i, m, 2.0, "overall") for m in ("ade_m", "nll")
         for i in range(len(KINDS))}))
    accel_better = (ours(0, "ade_m", 2.0, "overall") < ours(2, "ade_m", 2.0, "overall")
                    and ours(1, "ade_m", 2.0, "overall") < ours(3, "ade_m", 2.0, "overall"))
    section.claims.append(Claim(
        "acceleration_output_improves_ade", "predicting accelerations improves ADE "
        "(T-LSTMa < T-LSTM and S-LSTMa < S-LSTM, 2 s overall)", accel_better,
        {f"ade_2s_{NAMES[i]}": ours(i, "ade_m", 2.0, "overall") for i in range(len(KINDS))}))
    shorter = all(ours(0, "ade_m", 1.0, "overall") < ours(0, "ade_m", 2.0, "overall")
                  < ours(0, "ade_m", 3.0, "overall") for _ in (0,))
    section.claims.append(Claim(
        "shorter_horizon_more_accurate", "T-LSTMa is more accurate at shorter horizons (ADE 1 s "
        "< 2 s < 3 s)", shorter, {f"ade_{h:g}s": ours(0, "ade_m", h, "overall")
                                  for h in (1.0, 2.0, 3.0)}))
    section.text = (
        "Why ours differ. Ours are simulated test recordings (IDM + MOBIL, quintic lane "
        "changes, optional 5 cm position noise off), not highD: trajectories are smoother, so "
        "the acceleration models reach smaller errors and much lower NLL than on highD, and "
        "S-LSTMa, which the paper found poor (LC-F1 0 % in lane keeping), is as good as T-LSTMa "
        f"here. The T-LSTMa was trained on {_train_samples(paths['tlstma'])} balanced samples "
        "of simulated recordings (docs/predict/README.md; paper: 135,531 highD samples); the "
        "lane-change labels follow our "
        "own definition (offline/predict/dataset.py). T-LSTM / S-LSTM (trajectory outputs) are "
        "worse than the acceleration models, as in the paper.")
    section.seconds = time.perf_counter() - start
    return section
