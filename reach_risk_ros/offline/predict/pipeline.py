"""Train every predictor and compare them: the work behind ``reach-risk predict``.

:func:`train_all` builds the balanced samples of the training and validation recordings,
trains stage 1 once (shared by T-LSTMa and T-LSTM), the motion networks of the four learned
models and fits the CV / CA sigmas, and writes one checkpoint per model (``<kind>.pt``).
:func:`evaluate_models` loads checkpoints and computes :mod:`metrics` on a sample set;
:func:`format_tables` prints them in the layout of the paper's Tables 2 and 3.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import torch

from reach_risk_ros.core.predict.checkpoint import build_model, load_checkpoint, save_checkpoint
from reach_risk_ros.core.predict.config import PredictorConfig
from reach_risk_ros.core.predict.errors import PredictError
from reach_risk_ros.core.predict.kinematic import KINEMATIC_KINDS, KinematicPredictor
from reach_risk_ros.core.predict.models import (
    MODEL_SPECS,
    ManeuverNet,
    Predictor,
    PredictorOutput,
)
from reach_risk_ros.core.predict.smoothing import HistorySmoothing
from reach_risk_ros.offline.predict.dataset import SampleSet
from reach_risk_ros.offline.predict.metrics import HORIZONS_S, evaluate_output, metric_key
from reach_risk_ros.offline.predict.train import (
    TensorSamples,
    TrainConfig,
    fit_kinematic,
    sample_summary,
    train_maneuver_net,
    train_motion,
)

ALL_KINDS = ("tlstma", "slstma", "tlstm", "slstm", "ca", "cv")
DEFAULT_NODE_KIND = "tlstma"


def display_name(kind: str) -> str:
    """Paper name of a model kind (T-LSTMa, ..., CV, CA)."""
    if kind in MODEL_SPECS:
        return MODEL_SPECS[kind].display_name
    if kind in KINEMATIC_KINDS:
        return KINEMATIC_KINDS[kind]
    raise PredictError(f"unknown model kind {kind!r}")


@dataclass(frozen=True)
class TrainJob:
    """What :func:`train_all` trains and where it writes."""

    kinds: tuple[str, ...]
    out_dir: Path
    settings: TrainConfig
    #: wall-clock budget of all models together [s]; <= 0: none (training then stops only on
    #: patience / max epochs, so a rerun gives bit-identical weights on the same machine)
    time_budget_s: float
    data_description: str
    #: per training stage ("stage1" or a model kind), at most this many epochs (else
    #: ``settings.max_epochs``): with the epochs a checkpoint records, it retrains that
    #: checkpoint exactly
    epoch_caps: Mapping[str, int] = field(default_factory=dict)
    #: history smoothing of the samples (None: raw); recorded in every checkpoint
    smoothing: HistorySmoothing | None = None


def _predict(model: torch.nn.Module, samples: TensorSamples, chunk: int = 2048) -> PredictorOutput:
    """Model output on all samples (concatenated chunks) under inference mode."""
    outs = []
    with torch.inference_mode():
        for part in samples.chunks(chunk):
            outs.append(model(part.batch))
    fields = ("log_maneuver", "mu_pos", "sigma_pos", "rho_pos")
    return PredictorOutput(**{f: torch.cat([getattr(o, f) for o in outs]) for f in fields})


def model_metrics(kind: str, model: torch.nn.Module, samples: TensorSamples) -> dict[str, float]:
    """Every metric of ``model`` on ``samples``."""
    config: PredictorConfig = model.config  # type: ignore[assignment]
    output = _predict(model, samples)
    return evaluate_output(
        output, samples.future, samples.label, config, predicts_maneuvers=kind in MODEL_SPECS
    )


def train_all(
    job: TrainJob,
    config: PredictorConfig,
    train: SampleSet,
    val: SampleSet,
    test: SampleSet | None = None,
) -> dict[str, dict[str, Any]]:
    """Train ``job.kinds`` and write their checkpoints; returns kind -> summary.

    The time budget is shared: stage 1 gets one ninth, each learned motion network two ninths
    of what is left when it starts (scaled to the number of learned models).
    """
    start = time.monotonic()
    device = job.settings.device
    train_t = TensorSamples.from_samples(train, device)
    val_t = TensorSamples.from_samples(val, device)
    test_t = TensorSamples.from_samples(test, device) if test is not None and test.size else None
    learned = [k for k in job.kinds if k in MODEL_SPECS]
    unknown = [k for k in job.kinds if k not in MODEL_SPECS and k not in KINEMATIC_KINDS]
    if unknown:
        raise PredictError(f"unknown model kinds {unknown}")
    shares = {"stage1": 1.0 if any(MODEL_SPECS[k].two_stage for k in learned) else 0.0}
    shares.update(dict.fromkeys(learned, 2.0))
    data_info = {
        "data": job.data_description,
        "train": sample_summary(train),
        "val": sample_summary(val),
        "test": sample_summary(test) if test_t is not None and test is not None else None,
    }
    summaries: dict[str, dict[str, Any]] = {}
    stage1: ManeuverNet | None = None
    stage1_report: dict[str, object] | None = None

    unknown_caps = set(job.epoch_caps) - {"stage1", *learned}
    if unknown_caps:
        raise PredictError(f"epoch caps for stages that are not trained: {sorted(unknown_caps)}")

    def budget(share_key: str) -> float:
        if job.time_budget_s <= 0:
            return math.inf
        remaining = job.time_budget_s - (time.monotonic() - start)
        left = sum(v for k, v in shares.items() if k not in summaries)
        return max(remaining * shares[share_key] / max(left, 1e-9), 1.0)

    def stage_settings(share_key: str) -> TrainConfig:
        """The job's settings with this stage's time share and epoch cap."""
        epochs = min(job.settings.max_epochs, job.epoch_caps.get(share_key,
                                                                  job.settings.max_epochs))
        return replace(job.settings, time_budget_s=budget(share_key), max_epochs=epochs)

    if shares["stage1"] > 0:
        torch.manual_seed(job.settings.seed)
        stage1 = ManeuverNet(config).to(device)
        stage1_report = train_maneuver_net(stage1, train_t, val_t,
                                           stage_settings("stage1")).as_dict()
        shares["stage1"] = 0.0
    for kind in job.kinds:
        torch.manual_seed(job.settings.seed)
        model = build_model(kind, config).to(device)
        info: dict[str, Any] = dict(data_info)
        if isinstance(model, Predictor):
            if model.maneuver_net is not None:
                if stage1 is None:
                    raise PredictError("stage 1 was not trained")
                model.maneuver_net.load_state_dict(stage1.state_dict())
                info["stage1_training"] = stage1_report
            info["training"] = train_motion(model, train_t, val_t,
                                            stage_settings(kind)).as_dict()
        elif isinstance(model, KinematicPredictor):
            info["training"] = fit_kinematic(model, train_t).as_dict()
        else:
            raise PredictError(f"unexpected model type for {kind!r}")
        model.eval()
        metrics = {"val": model_metrics(kind, model, val_t)}
        if test_t is not None:
            metrics["test"] = model_metrics(kind, model, test_t)
        info["settings"] = dict(job.settings.__dict__)
        path = job.out_dir / f"{kind}.pt"
        recorded = (0, 1) if job.smoothing is None else (job.smoothing.window,
                                                         job.smoothing.degree)
        save_checkpoint(path, kind, model, config, metrics=metrics, info=info,
                        trained_smoothing=recorded)
        summaries[kind] = {"path": str(path), "metrics": metrics, "info": info}
    return summaries


def evaluate_models(
    model_paths: dict[str, Path], samples: SampleSet, device: str = "cpu"
) -> dict[str, dict[str, float]]:
    """Display name -> metrics of each checkpoint on ``samples``."""
    if samples.size == 0:
        raise PredictError("no samples to evaluate on")
    tensors = TensorSamples.from_samples(samples, device)
    results: dict[str, dict[str, float]] = {}
    for kind, path in model_paths.items():
        loaded = load_checkpoint(path, device=device, kind=kind)
        results[display_name(kind)] = model_metrics(kind, loaded.model, tensors)
    return results


def _cell(value: float, metric: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return f"{value:.2f}"


INDICATORS = (
    ("rmse_m", "RMSE (m)"),
    ("ade_m", "ADE (m)"),
    ("fde_m", "FDE (m)"),
    ("nll", "NLL"),
    ("lc_f1_pct", "LC-F1 (%)"),
)
GROUP_TITLES = (
    ("keep", "Lane-keeping"),
    ("left", "Turning-left"),
    ("right", "Turning-right"),
    ("overall", "Overall"),
)


def format_tables(
    results: dict[str, dict[str, float]], config: PredictorConfig, counts: dict[str, int]
) -> str:
    """Markdown: Table 2 (2 s, per maneuver and overall) and Table 3 (1 s and 3 s, overall)."""
    names = list(results)
    header = "| | Indicator | " + " | ".join(names) + " |\n"
    rule = "|---|---|" + "---:|" * len(names) + "\n"

    def end_time(h: float) -> str:
        return f"{config.horizon_step_count(h) * config.step_dt_s:.1f}"

    lines = [
        f"Samples: {counts}. Steps of {config.step_dt_s} s; horizon H uses "
        f"ceil(H / {config.step_dt_s}) steps.\n\n",
        f"**Table 2: horizon 2 s (steps to {end_time(2.0)} s)**\n\n",
        header,
        rule,
    ]
    for group, title in GROUP_TITLES:
        for metric, label in INDICATORS:
            vals = [
                _cell(results[n].get(metric_key(metric, 2.0, group), math.nan), metric)
                for n in names
            ]
            lines.append(f"| {title} | {label} | " + " | ".join(vals) + " |\n")
    others = [h for h in HORIZONS_S if h != 2.0]
    lines += [
        "\n**Table 3: other horizons, overall ("
        + ", ".join(f"{h:g} s: steps to {end_time(h)} s" for h in others)
        + ")**\n\n",
        header,
        rule,
    ]
    for h in others:
        for metric, label in INDICATORS:
            vals = [
                _cell(results[n].get(metric_key(metric, h, "overall"), math.nan), metric)
                for n in names
            ]
            lines.append(f"| {h:g} s | {label} | " + " | ".join(vals) + " |\n")
    return "".join(lines)


def default_model_paths(models_dir: Path, kinds: Sequence[str] = ALL_KINDS) -> dict[str, Path]:
    """kind -> ``models_dir/<kind>.pt``."""
    return {k: models_dir / f"{k}.pt" for k in kinds}


SPREAD_METRICS = (("ade_m", "ADE (m)", 3), ("fde_m", "FDE (m)", 3), ("nll", "NLL", 2),
                  ("lc_f1_pct", "LC-F1 (%)", 1))


@dataclass(frozen=True)
class SpreadSummary:
    """One metric of one model over the recordings (each a simulator seed) at 2 s, overall.

    ``values``: per recording; ``diff_*``: paired difference to the reference model per
    recording (this model minus the reference), its mean, sample standard deviation and the
    95 % Student-t half-width of the mean (``nan`` with fewer than 2 recordings).
    """

    values: tuple[float, ...]
    diff_mean: float
    diff_sd: float
    diff_half_width_95: float

    @property
    def mean(self) -> float:
        """Mean over the recordings."""
        return float(sum(self.values) / len(self.values)) if self.values else math.nan

    @property
    def sd(self) -> float:
        """Sample standard deviation over the recordings (nan with fewer than 2)."""
        n = len(self.values)
        if n < 2:
            return math.nan
        m = self.mean
        return math.sqrt(sum((v - m) ** 2 for v in self.values) / (n - 1))

    def difference_resolved(self) -> bool:
        """True when the 95 % interval of the paired mean difference excludes 0."""
        return math.isfinite(self.diff_half_width_95) and abs(self.diff_mean) > \
            self.diff_half_width_95


def spread_summaries(per_recording: Mapping[str, Sequence[Mapping[str, float]]],
                     reference: str) -> dict[str, dict[str, SpreadSummary]]:
    """Model display name -> metric -> :class:`SpreadSummary` (2 s, overall) from the metrics
    of each recording (same recording order for every model)."""
    from scipy.stats import t as student_t

    if reference not in per_recording:
        raise PredictError(f"reference model {reference!r} was not evaluated")
    out: dict[str, dict[str, SpreadSummary]] = {}
    for name, rows in per_recording.items():
        out[name] = {}
        for metric, _, _ in SPREAD_METRICS:
            key = metric_key(metric, 2.0, "overall")
            values = tuple(float(r.get(key, math.nan)) for r in rows)
            ref = tuple(float(r.get(key, math.nan)) for r in per_recording[reference])
            diffs = [a - b for a, b in zip(values, ref, strict=True)]
            n = len(diffs)
            mean = sum(diffs) / n if n else math.nan
            sd = (math.sqrt(sum((d - mean) ** 2 for d in diffs) / (n - 1)) if n > 1
                  else math.nan)
            half = (float(student_t.ppf(0.975, n - 1)) * sd / math.sqrt(n) if n > 1
                    else math.nan)
            out[name][metric] = SpreadSummary(values, mean, sd, half)
    return out


def format_spread_table(summaries: Mapping[str, Mapping[str, SpreadSummary]], reference: str,
                        recordings: Sequence[int]) -> str:
    """Markdown: mean +- sd over the recordings, and the paired difference to ``reference``
    with its 95 % interval (marked when the interval excludes 0)."""
    head = "| model | " + " | ".join(label for _, label, _ in SPREAD_METRICS) + " |"
    lines = [f"2 s, overall, over {len(recordings)} held-out recordings (simulator seeds; ids "
             f"{list(recordings)}): mean ± sd across recordings; below it the paired difference "
             f"to {reference} (mean ± 95 % half-width; * = the interval excludes 0, i.e. the "
             "difference is larger than the seed-to-seed spread).", "", head,
             "|---|" + "---:|" * len(SPREAD_METRICS)]
    for name, per in summaries.items():
        cells = []
        for metric, _, digits in SPREAD_METRICS:
            s = per[metric]
            cells.append(f"{s.mean:.{digits}f} ± {s.sd:.{digits}f}" if math.isfinite(s.mean)
                         else "n/a")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", f"| model − {reference} | " + " | ".join(label for _, label, _ in
                                                          SPREAD_METRICS) + " |",
              "|---|" + "---:|" * len(SPREAD_METRICS)]
    for name, per in summaries.items():
        if name == reference:
            continue
        cells = []
        for metric, _, digits in SPREAD_METRICS:
            s = per[metric]
            mark = " *" if s.difference_resolved() else ""
            cells.append(f"{s.diff_mean:+.{digits}f} ± {s.diff_half_width_95:.{digits}f}{mark}"
                         if math.isfinite(s.diff_mean) else "n/a")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
