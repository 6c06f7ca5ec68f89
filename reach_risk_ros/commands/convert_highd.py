"""``reach-risk convert-highd``: highD CSV files -> rosbag2 MCAP bag (/tracks, /road, /ego_plan).

Works on the real highD dataset and on the project's simulated highD-format recordings.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from reach_risk_ros.cli import print_json


def _ego(text: str) -> int | str:
    if text == "auto":
        return text
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--ego must be a track id or 'auto', got {text!r}"
        ) from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"--ego must be a positive track id, got {value}")
    return value


def register(subparsers: Any) -> None:
    """Add ``convert-highd`` to the ``reach-risk`` parser."""
    parser = subparsers.add_parser(
        "convert-highd", help="highD CSV files -> rosbag2 MCAP bag (/tracks, /road, /ego_plan)"
    )
    parser.add_argument("--data-dir", type=Path, required=True, help="directory of XX_*.csv")
    parser.add_argument("--recording", type=int, required=True, help="recording id XX")
    parser.add_argument(
        "--ego",
        type=_ego,
        required=True,
        help="track id of the ego, or 'auto' (longest track with a neighbour most of its life)",
    )
    parser.add_argument("--out", type=Path, required=True, help="bag directory to create")
    parser.add_argument("--start-frame", type=int, default=None, help="first highD frame")
    parser.add_argument("--end-frame", type=int, default=None, help="last highD frame")
    parser.add_argument(
        "--duration", type=float, default=None, help="at most this many seconds of frames"
    )
    parser.add_argument(
        "--plan-step", type=float, default=0.2, help="spacing of /ego_plan poses [s]"
    )
    parser.add_argument("--plan-horizon", type=float, default=2.0, help="length of /ego_plan [s]")
    parser.add_argument(
        "--max-distance",
        type=float,
        default=None,
        help="only objects within this distance of the ego along x [m] (default: all)",
    )
    parser.add_argument(
        "--position-noise", type=float, default=0.0,
        help="add tracking noise N(0, sigma^2) [m] to every position before converting "
             "(0: none; 0.05 is highD's size, offline/highd/noise.py)")
    parser.add_argument("--noise-seed", type=int, default=0, help="seed of --position-noise")
    parser.add_argument("--force", action="store_true", help="replace an existing bag")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from reach_risk_ros.offline.bagio.highd_bag import (
        ConvertConfig,
        choose_ego,
        convert_recording,
    )
    from reach_risk_ros.offline.highd.reader import read_recording
    from reach_risk_ros.offline.highd.road_frame import road_frame_tracks

    recording = read_recording(args.data_dir, args.recording)
    if args.position_noise > 0.0:
        import numpy as np

        from reach_risk_ros.offline.highd.noise import add_position_noise

        recording = add_position_noise(recording, args.position_noise,
                                       np.random.default_rng(args.noise_seed))
    ego = args.ego if isinstance(args.ego, int) else choose_ego(road_frame_tracks(recording))
    options = ConvertConfig(
        start_frame=args.start_frame,
        end_frame=args.end_frame,
        duration_s=args.duration,
        plan_horizon_s=args.plan_horizon,
        plan_step_s=args.plan_step,
        max_distance_m=args.max_distance,
        overwrite=args.force,
    )
    result = convert_recording(recording, ego, args.out, options)
    if args.json:
        print_json(
            {
                "messages": result.messages,
                "topics": sorted(result.topic_counts),
                "topic_counts": result.topic_counts,
                "ego_id": result.ego_id,
                "first_frame": result.first_frame,
                "last_frame": result.last_frame,
                "out": str(args.out),
            }
        )
    else:
        counts = ", ".join(f"{t} {n}" for t, n in sorted(result.topic_counts.items()))
        print(
            f"{args.out}: {result.messages} messages ({counts}); ego {result.ego_id}, "
            f"frames {result.first_frame}..{result.last_frame}"
        )
    return 0
