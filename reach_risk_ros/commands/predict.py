"""``reach-risk predict train | evaluate | compare | calibrate | calibration``: the
acceleration predictor and its baselines.

Training and evaluation data are highD-format recordings (``XX_tracks.csv`` ...): real highD
or the project's traffic simulator (``reach-risk simulate traffic``). The shipped checkpoints
in ``reach_risk_ros/data/models`` were trained on simulated recordings; see
``docs/predict/README.md``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from reach_risk_ros.core import resources

DEFAULT_MODELS_DIR = resources.models_dir()
KIND_CHOICES = ("tlstma", "slstma", "tlstm", "slstm", "ca", "cv")


def register(subparsers: Any) -> None:
    """Add ``predict`` with ``train`` and ``evaluate``."""
    parser = subparsers.add_parser("predict", help="acceleration predictor: train, evaluate")
    sub = parser.add_subparsers(dest="predict_command", metavar="PREDICT_COMMAND", required=True)

    train = sub.add_parser("train", help="train T-LSTMa and the baselines, write checkpoints")
    train.add_argument("--data", type=Path, required=True, help="directory of highD recordings")
    train.add_argument("--out", type=Path, default=DEFAULT_MODELS_DIR, help="checkpoint dir")
    train.add_argument("--models", default=",".join(KIND_CHOICES), help="comma-separated kinds")
    train.add_argument("--val-fraction", type=float, default=0.2, help="recordings for val")
    train.add_argument("--test-fraction", type=float, default=0.0, help="recordings for test")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--time-budget-min", type=float, default=50.0,
                       help="for all models; 0 = no time limit: training stops only on "
                            "patience / epochs, so a rerun gives the same weights")
    train.add_argument("--max-epochs", type=int, default=40)
    train.add_argument("--epochs", default="",
                       help="per-stage epoch caps, e.g. stage1=22,tlstma=14 (the epochs a "
                            "checkpoint's info records retrain it exactly, with "
                            "--time-budget-min 0)")
    train.add_argument("--patience", type=int, default=5)
    train.add_argument("--network", default="", metavar="FIELD=N,...",
                       help="network sizes other than the paper's (DESIGN), e.g. "
                            "decoder_size=64,encoder_size=32; recorded in the checkpoint")
    train.add_argument("--batch-size", type=int, default=128)
    train.add_argument("--max-samples-per-recording", type=int, default=None)
    train.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    train.add_argument("--device", default="cpu")
    train.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    train.add_argument("--truth-data", type=Path, default=None,
                       help="train and validate on the future of these recordings (same ids and "
                            "traffic, e.g. the noise-free twins of noisy --data): noisy inputs, "
                            "true displacements as targets")
    _add_smoothing(train)
    train.add_argument("--json", action="store_true", help="print one JSON object")
    train.set_defaults(func=_train)

    cmp = sub.add_parser("compare", help="are two directories' checkpoints the same weights?")
    cmp.add_argument("models_dir", type=Path, help="checkpoints (e.g. a retrain)")
    cmp.add_argument("--against", type=Path, default=DEFAULT_MODELS_DIR,
                     help="reference checkpoints (default: the shipped ones)")
    cmp.add_argument("--models", default=",".join(KIND_CHOICES), help="comma-separated kinds")
    cmp.add_argument("--json", action="store_true", help="print one JSON object")
    cmp.set_defaults(func=_compare)

    ev = sub.add_parser("evaluate", help="metrics table (paper Tables 2 and 3) on recordings")
    ev.add_argument("--data", type=Path, required=True, help="directory of highD recordings")
    ev.add_argument("--models-dir", type=Path, default=DEFAULT_MODELS_DIR)
    ev.add_argument("--models", default=",".join(KIND_CHOICES), help="comma-separated kinds")
    ev.add_argument("--recordings", default="", help="comma-separated ids (default: all)")
    ev.add_argument(
        "--natural", action="store_true", help="all samples instead of maneuver-balanced"
    )
    ev.add_argument("--max-samples-per-recording", type=int, default=None)
    ev.add_argument("--seed", type=int, default=0, help="seed of the balanced subsampling")
    ev.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    ev.add_argument("--device", default="cpu")
    ev.add_argument("--per-recording", action="store_true",
                    help="evaluate each recording (simulator seed) on its own and report the "
                         "mean, spread and paired differences to --reference at 2 s")
    ev.add_argument("--reference", default="tlstma", help="model the differences are to")
    ev.add_argument("--truth-data", type=Path, default=None,
                    help="take the ground-truth future from these recordings instead (same "
                         "ids and traffic, e.g. the noise-free twins of noisy --data): "
                         "noisy inputs against the true displacement")
    _add_smoothing(ev)
    ev.add_argument("--json", action="store_true", help="print one JSON object")
    ev.set_defaults(func=_evaluate)

    cal = sub.add_parser("calibrate", help="fit the sigma calibration of acceleration models "
                         "on calibration recordings and store it in their checkpoints")
    cal.add_argument("--models-dir", type=Path, default=DEFAULT_MODELS_DIR)
    cal.add_argument("--models", default="tlstma,slstma", help="comma-separated kinds")
    cal.add_argument("--recordings", type=int, default=6, help="calibration recordings "
                     "(simulated, seeds 2001..)")
    cal.add_argument("--duration", type=float, default=120.0, help="seconds per recording")
    cal.add_argument("--max-rows", type=int, default=20000,
                     help="predictions per step used in the fit (seeded subsample)")
    cal.add_argument("--noise-sigma", type=float, default=0.0,
                     help="tracking noise on the calibration recordings' positions [m] "
                     "(as simulate traffic --noise; default 0: none)")
    cal.add_argument("--remove", action="store_true", help="remove the calibration instead")
    cal.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    cal.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    _add_smoothing(cal, follow_checkpoint=True)
    cal.add_argument("--json", action="store_true", help="print one JSON object")
    cal.set_defaults(func=_calibrate)

    rep = sub.add_parser("calibration", help="calibration report: coverage per step and "
                         "axis, PIT histograms (PNG), NLL, on held-out recordings and a bag")
    rep.add_argument("--models-dir", type=Path, default=DEFAULT_MODELS_DIR)
    rep.add_argument("--models", default="tlstma,slstma", help="comma-separated kinds")
    rep.add_argument("--schemes", default="fitted,paper",
                     help="fitted (the checkpoint's calibration), paper (raw sigmas)")
    rep.add_argument("--recordings", type=int, default=2,
                     help="held-out recordings (seeds 1001..)")
    rep.add_argument("--duration", type=float, default=60.0, help="seconds per recording")
    rep.add_argument("--noise-sigma", type=float, default=0.0,
                     help="tracking noise on the held-out recordings' positions [m] "
                     "(as simulate traffic --noise; default 0: none)")
    rep.add_argument("--bag", type=Path, action="append", default=None,
                     help="rosbag2 bag(s) to replay (default bags/highway_60s when present)")
    rep.add_argument("--out", type=Path, required=True, help="directory for PNG, JSON, table")
    rep.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    _add_smoothing(rep, follow_checkpoint=True)
    rep.add_argument("--json", action="store_true", help="print one JSON object")
    rep.set_defaults(func=_calibration_report)


def _add_smoothing(parser: Any, follow_checkpoint: bool = False) -> None:
    """``--smoothing-window K`` / ``--smoothing-degree D`` (core/predict/smoothing.py); with
    ``follow_checkpoint`` the defaults -1 / 0 take each checkpoint's recorded smoothing, as the
    node does (:func:`_model_smoothing`)."""
    parser.add_argument("--smoothing-window", type=int, default=-1 if follow_checkpoint else 0,
                        help="causal least-squares smoothing of the 5 Hz position histories "
                             "over the last K samples before the features (0: off, the raw "
                             "positions; docs/predict/README.md, 'Noisy tracks')"
                             + ("; default -1: what each checkpoint records it was trained "
                                "with (off if it records nothing); a contradiction is an error"
                                if follow_checkpoint else ""))
    parser.add_argument("--smoothing-degree", type=int, default=0 if follow_checkpoint else 1,
                        choices=(0, 1, 2) if follow_checkpoint else (1, 2),
                        help="polynomial degree of --smoothing-window (1 line, 2 quadratic"
                             + (", 0 the checkpoint's)" if follow_checkpoint else ")"))


def _model_smoothing(args: argparse.Namespace, loaded: Any) -> Any:
    """The smoothing to run ``loaded`` (a LoadedModel) with: the arguments resolved against its
    recorded training smoothing (core/predict/smoothing.resolve_smoothing)."""
    from reach_risk_ros.core.predict.smoothing import resolve_smoothing

    return resolve_smoothing(args.smoothing_window, args.smoothing_degree,
                             loaded.trained_smoothing, str(loaded.path))


def _smoothing(args: argparse.Namespace) -> Any:
    from reach_risk_ros.core.predict.smoothing import parse_smoothing

    return parse_smoothing(args.smoothing_window, args.smoothing_degree or 1)


def _describe_smoothing(args: argparse.Namespace) -> str:
    smoothing = _smoothing(args)
    return "off" if smoothing is None else smoothing.describe()


def _kinds(text: str) -> tuple[str, ...]:
    from reach_risk_ros.core.predict.errors import PredictError

    kinds = tuple(k.strip() for k in text.split(",") if k.strip())
    bad = [k for k in kinds if k not in KIND_CHOICES]
    if bad or not kinds:
        raise PredictError(f"--models: unknown kinds {bad}; choose from {list(KIND_CHOICES)}")
    return kinds


def _clean(value: Any) -> Any:
    """NaN -> None so that the JSON is standard."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value


def _epoch_caps(text: str) -> dict[str, int]:
    """``stage1=22,tlstma=14`` -> {"stage1": 22, "tlstma": 14}."""
    from reach_risk_ros.core.predict.errors import PredictError

    caps: dict[str, int] = {}
    for item in (t.strip() for t in text.split(",")):
        if not item:
            continue
        stage, _, value = item.partition("=")
        if not value.strip().isdigit() or int(value) < 1:
            raise PredictError(f"--epochs: {item!r} is not STAGE=N with N >= 1")
        caps[stage.strip()] = int(value)
    return caps


def _compare(args: argparse.Namespace) -> int:
    """Largest absolute weight difference per model; exit 1 unless all are 0 (identical)."""
    from reach_risk_ros.cli import print_json
    from reach_risk_ros.core.predict.checkpoint import load_checkpoint
    from reach_risk_ros.offline.predict.pipeline import display_name

    diffs: dict[str, float] = {}
    for kind in _kinds(args.models):
        mine = args.models_dir / f"{kind}.pt"
        if not mine.is_file():
            continue
        a = load_checkpoint(mine).model.state_dict()
        b = load_checkpoint(args.against / f"{kind}.pt").model.state_dict()
        if a.keys() != b.keys():
            diffs[kind] = math.inf
            continue
        diffs[kind] = max((float((a[k].double() - b[k].double()).abs().max())
                           for k in a if a[k].numel()), default=0.0)
    if not diffs:
        from reach_risk_ros.core.predict.errors import PredictError

        raise PredictError(f"no checkpoints of {args.models} in {args.models_dir}")
    identical = all(d == 0.0 for d in diffs.values())
    if args.json:
        print_json(_clean({"max_abs_weight_difference": {display_name(k): d
                                                         for k, d in diffs.items()},
                           "identical": identical}))
    else:
        for kind, d in diffs.items():
            print(f"{display_name(kind):10s} max |weight difference| {d:.3g}"
                  f"{'  identical' if d == 0.0 else ''}")
    return 0 if identical else 1


def _train(args: argparse.Namespace) -> int:
    import torch

    from reach_risk_ros.cli import print_json
    from reach_risk_ros.core.predict.config import with_network_sizes
    from reach_risk_ros.offline.predict.dataset import (
        build_samples,
        find_recording_ids,
        split_recordings,
    )
    from reach_risk_ros.offline.predict.pipeline import TrainJob, display_name, train_all
    from reach_risk_ros.offline.predict.train import TrainConfig

    torch.set_num_threads(max(args.threads, 1))
    kinds = _kinds(args.models)
    config = with_network_sizes(args.network)
    ids = find_recording_ids(args.data)
    train_ids, val_ids, test_ids = split_recordings(
        ids, args.val_fraction, args.test_fraction, args.seed
    )
    common = {"balance": True, "max_samples_per_recording": args.max_samples_per_recording,
              "smoothing": _smoothing(args)}
    train = build_samples(args.data, train_ids, config, seed=args.seed, **common)
    val = build_samples(args.data, val_ids, config, seed=args.seed + 1, **common)
    test = (
        build_samples(args.data, test_ids, config, seed=args.seed + 2, **common)
        if test_ids
        else None
    )
    if args.truth_data is not None:
        from reach_risk_ros.offline.predict.dataset import with_future_from

        train = with_future_from(train, args.truth_data, config)
        val = with_future_from(val, args.truth_data, config)
        test = None if test is None else with_future_from(test, args.truth_data, config)
    if not args.json:
        print(f"train recordings {train_ids}: {train.counts()}")
        print(f"val recordings {val_ids}: {val.counts()}")
        if test is not None:
            print(f"test recordings {test_ids}: {test.counts()}")
    job = TrainJob(
        kinds=kinds,
        out_dir=args.out,
        settings=TrainConfig(
            batch_size=args.batch_size,
            max_epochs=args.max_epochs,
            patience=args.patience,
            seed=args.seed,
            device=args.device,
            show_progress=not args.no_progress,
        ),
        time_budget_s=60.0 * args.time_budget_min,
        data_description=f"highD-format recordings {ids} in {args.data}"
        + ("" if _smoothing(args) is None
           else f"; position histories smoothed: {_describe_smoothing(args)}")
        + ("" if args.truth_data is None
           else f"; targets: the future of {args.truth_data}"),
        epoch_caps=_epoch_caps(args.epochs),
        smoothing=_smoothing(args),
    )
    summaries = train_all(job, config, train, val, test)
    split = "test" if test is not None else "val"
    models = {display_name(k): s["metrics"][split] for k, s in summaries.items()}
    if args.json:
        print_json(
            _clean(
                {
                    "models": models,
                    "split": split,
                    "checkpoints": {display_name(k): s["path"] for k, s in summaries.items()},
                }
            )
        )
    else:
        for kind, s in summaries.items():
            m = s["metrics"][split]
            print(
                f"{display_name(kind):8s} {split} 2 s: ADE {m['ade_m_2s_overall']:.3f} m  "
                f"FDE {m['fde_m_2s_overall']:.3f} m  NLL {m['nll_2s_overall']:.3f}  -> {s['path']}"
            )
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    import torch

    from reach_risk_ros.cli import print_json
    from reach_risk_ros.core.predict.checkpoint import load_checkpoint
    from reach_risk_ros.offline.predict.dataset import (
        build_samples,
        find_recording_ids,
        with_future_from,
    )
    from reach_risk_ros.offline.predict.pipeline import (
        default_model_paths,
        evaluate_models,
        format_tables,
    )

    torch.set_num_threads(max(args.threads, 1))
    kinds = _kinds(args.models)
    paths = default_model_paths(args.models_dir, kinds)
    config = load_checkpoint(paths[kinds[0]], device=args.device).config
    ids = (
        [int(r) for r in args.recordings.split(",") if r.strip()]
        if args.recordings
        else find_recording_ids(args.data)
    )
    if args.per_recording:
        return _evaluate_per_recording(args, paths, config, ids)
    samples = build_samples(
        args.data,
        ids,
        config,
        balance=not args.natural,
        seed=args.seed,
        max_samples_per_recording=args.max_samples_per_recording,
        smoothing=_smoothing(args),
    )
    if args.truth_data is not None:
        samples = with_future_from(samples, args.truth_data, config)
    results = evaluate_models(paths, samples, device=args.device)
    if args.json:
        print_json(
            _clean(
                {
                    "models": results,
                    "samples": samples.counts(),
                    "recordings": ids,
                    "balanced": not args.natural,
                    "smoothing": _describe_smoothing(args),
                    "truth_data": None if args.truth_data is None else str(args.truth_data),
                }
            )
        )
    else:
        print(format_tables(results, config, samples.counts()))
    return 0


def _evaluate_per_recording(args: argparse.Namespace, paths: dict[str, Path], config: Any,
                            ids: list[int]) -> int:
    """Each recording alone (balanced within it), then mean, spread and paired differences."""
    from tqdm import tqdm

    from reach_risk_ros.cli import print_json
    from reach_risk_ros.core.predict.errors import PredictError
    from reach_risk_ros.offline.predict.dataset import build_samples, with_future_from
    from reach_risk_ros.offline.predict.pipeline import (
        display_name,
        evaluate_models,
        format_spread_table,
        spread_summaries,
    )

    if len(ids) < 2:
        raise PredictError(f"--per-recording needs at least 2 recordings (got {ids})")
    if args.reference not in paths:
        raise PredictError(f"--reference {args.reference} is not among --models")
    per: dict[str, list[dict[str, float]]] = {}
    for rid in tqdm(ids, desc="evaluate per recording", disable=args.json):
        samples = build_samples(args.data, [rid], config, balance=not args.natural,
                                seed=args.seed,
                                max_samples_per_recording=args.max_samples_per_recording,
                                smoothing=_smoothing(args))
        if args.truth_data is not None:
            samples = with_future_from(samples, args.truth_data, config)
        for name, metrics in evaluate_models(paths, samples, device=args.device).items():
            per.setdefault(name, []).append(metrics)
    reference = display_name(args.reference)
    summaries = spread_summaries(per, reference)
    if args.json:
        print_json(_clean({
            "recordings": ids, "reference": reference, "smoothing": _describe_smoothing(args),
            "truth_data": None if args.truth_data is None else str(args.truth_data),
            "models": {name: {metric: {"values": list(s.values), "mean": s.mean, "sd": s.sd,
                                       "diff_mean": s.diff_mean,
                                       "diff_half_width_95": s.diff_half_width_95,
                                       "difference_resolved": s.difference_resolved()}
                              for metric, s in m.items()}
                       for name, m in summaries.items()}}))
    else:
        print(format_spread_table(summaries, reference, ids))
    return 0


def _calibrate(args: argparse.Namespace) -> int:
    """Fit (or remove) the sigma calibration of each acceleration model, in place."""
    import torch
    from tqdm import tqdm

    from reach_risk_ros.cli import print_json
    from reach_risk_ros.core.predict.calibration import describe
    from reach_risk_ros.core.predict.checkpoint import load_checkpoint, write_calibration
    from reach_risk_ros.core.predict.errors import PredictError
    from reach_risk_ros.core.predict.models import Predictor
    from reach_risk_ros.offline.predict.calibration_fit import fit_calibration
    from reach_risk_ros.offline.predict.calibration_report import fit_data

    torch.set_num_threads(max(args.threads, 1))  # more threads than free cores: 100x slower
    result: dict[str, Any] = {}
    for kind in _kinds(args.models):
        path = args.models_dir / f"{kind}.pt"
        loaded = load_checkpoint(path)
        if not isinstance(loaded.model, Predictor) or not loaded.model.spec.outputs_acceleration:
            raise PredictError(f"{path}: {kind} is not an acceleration model; calibrate "
                               "tlstma or slstma")
        if args.remove:
            write_calibration(path, None)
            result[kind] = None
            continue
        quiet = args.no_progress or args.json
        with tqdm(total=args.recordings, desc=f"{kind}: predict on calibration recordings",
                  disable=quiet) as bar:
            data = fit_data(loaded.model, args.recordings, args.duration,
                            progress=lambda _i: bar.update(1), noise_sigma_m=args.noise_sigma,
                            smoothing=_model_smoothing(args, loaded))
        params, observed = data.arrays()
        with tqdm(total=params.shape[-1], desc=f"{kind}: fit per step", disable=quiet) as bar:
            calibration = fit_calibration(
                params, observed, fitted_on=f"{data.name}, {args.duration:g} s each, "
                f"{len(data)} predictions", max_rows=args.max_rows,
                progress=lambda _j: bar.update(1))
        write_calibration(path, calibration)
        result[kind] = calibration.to_dict()
        if not args.json:
            print(f"{kind}: {path} calibrated on {calibration.fitted_on}")
            for line in describe(calibration):
                print(f"  {line}")
    if args.json:
        print_json(_clean(result))
    return 0


def _calibration_report(args: argparse.Namespace) -> int:
    """Coverage, NLL and PIT of each model and scheme on held-out recordings and bags."""
    import json

    import torch
    from tqdm import tqdm

    from reach_risk_ros.cli import print_json
    from reach_risk_ros.commands.sfrs_reference import read_topics
    from reach_risk_ros.core.predict.calibration import resolve
    from reach_risk_ros.core.predict.checkpoint import load_checkpoint
    from reach_risk_ros.core.predict.errors import PredictError
    from reach_risk_ros.core.predict.models import Predictor
    from reach_risk_ros.offline.predict.calibration_report import (
        ReportRow,
        bag_data,
        coverage_by_step,
        markdown_table,
        plot_pit,
        recordings_data,
    )
    from reach_risk_ros.offline.reproduce.data import held_out_recording

    torch.set_num_threads(max(args.threads, 1))
    schemes = [s.strip() for s in args.schemes.split(",") if s.strip()]
    bags = args.bag
    if bags is None:
        try:
            bags = [resources.bag_dir("highway_60s")]
        except resources.ResourceNotFoundError:
            bags = []
    recordings = [held_out_recording(i, args.duration, args.noise_sigma)
                  for i in range(1, args.recordings + 1)]
    held_out = ("held-out traffic" if args.noise_sigma <= 0.0
                else f"held-out traffic, noise {args.noise_sigma:g} m")
    bag_inputs = []
    for bag in bags:
        topics = read_topics(bag, ("/tracks", "/road"))
        if not topics["/tracks"] or not topics["/road"]:
            raise PredictError(f"bag {bag} has no /tracks or no /road messages")
        bag_inputs.append((bag.name, topics["/tracks"], topics["/road"][0]))
    rows: list[ReportRow] = []
    jobs = [(k, s) for k in _kinds(args.models) for s in schemes]
    quiet = args.json
    with tqdm(total=len(jobs) * (1 + len(bag_inputs)), desc="calibration report",
              disable=quiet) as bar:
        for kind, scheme in jobs:
            loaded = load_checkpoint(args.models_dir / f"{kind}.pt")
            calibration = resolve(scheme, loaded.calibration, str(loaded.path))
            model = loaded.model
            if not isinstance(model, Predictor):
                raise PredictError(f"{loaded.path} holds a {type(model).__name__}, not an "
                                   "acceleration model (tlstma, slstma)")
            smoothing = _model_smoothing(args, loaded)
            sets = [recordings_data(model, recordings, held_out, calibration,
                                    smoothing=smoothing)]
            bar.update(1)
            for name, frames, road in bag_inputs:
                sets.append(bag_data(model, frames, road, f"bag {name}",
                                     calibration=calibration, smoothing=smoothing))
                bar.update(1)
            for data in sets:
                steps, pooled = coverage_by_step(data)
                rows.append(ReportRow(kind, scheme, data.name, steps, pooled))
    args.out.mkdir(parents=True, exist_ok=True)
    plot_pit(rows, args.out / "calibration_pit.png")
    table = markdown_table(rows)
    (args.out / "calibration.md").write_text(table + "\n", encoding="utf-8")
    payload = {"rows": [r.to_dict() for r in rows],
               "held_out_recordings": [r.recording_id for r in recordings],
               "duration_s": args.duration, "noise_sigma_m": args.noise_sigma,
               "smoothing": ("as each checkpoint records" if args.smoothing_window < 0
                             else _describe_smoothing(args)),
               "bags": [str(b) for b in bags],
               "plot": str(args.out / "calibration_pit.png")}
    (args.out / "calibration.json").write_text(json.dumps(_clean(payload), indent=1),
                                               encoding="utf-8")
    if args.json:
        print_json(_clean(payload))
    else:
        print(table)
        for r in rows:
            print(f"{r.model} {r.scheme} {r.data}: "
                  f"{'within' if r.within_target() else 'NOT within'} 5 pp at every step")
        print(f"wrote {args.out}/calibration_pit.png, calibration.md, calibration.json")
    return 0
