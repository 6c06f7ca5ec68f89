"""``reach-risk run``, ``reach-risk replay BAG`` and ``reach-risk demo``: the system as a whole."""

from __future__ import annotations

import argparse
import os
import random
import signal
import time
from pathlib import Path
from typing import Any

#: ``reach-risk demo``'s bag, installed with the package (share/reach_risk_ros/bags/)
DEMO_BAG = "cutin_30_25"
#: what ``reach-risk run`` forwards to the nodes (a terminal, systemd, docker stop, supervisors)
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def private_ros_env() -> tuple[int, dict[str, str]]:
    """A ROS domain of its own for nodes started by a command (``ROS_DOMAIN_ID`` if set, else
    a random one in 120..200), set in this process too; returns (domain, node environment)."""
    from reach_risk_ros.ros.launcher import isolated_env

    domain = int(os.environ.get("ROS_DOMAIN_ID", random.Random().randint(120, 200)))
    env = isolated_env(domain)
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")})
    return domain, env


def register(subparsers: Any) -> None:
    """Add the ``run``, ``replay`` and ``demo`` subcommands."""
    run = subparsers.add_parser("run", help="start the three nodes with config/reach_risk.yaml")
    run.add_argument("--params-file", type=Path, default=None,
                     help="ROS parameter file (default: config/reach_risk.yaml)")
    run.add_argument("--use-sim-time", action="store_true",
                     help="nodes follow /clock (what `replay` publishes)")
    run.add_argument("--log-dir", type=Path, default=None, help="write each node's log here")
    run.add_argument("--max-restarts", type=int, default=3,
                     help="restart a node that exits at most this often within "
                          "--restart-window, then stop all and exit 1 (0: no restart)")
    run.add_argument("--restart-window", type=float, default=60.0,
                     help="seconds over which --max-restarts counts")
    run.add_argument("--restart-backoff", type=float, default=1.0,
                     help="seconds before the first restart, doubling for each further "
                          "restart within the window (at most 30 s)")
    run.add_argument("--stop-timeout", type=float, default=10.0,
                     help="seconds the nodes get to exit after a stop signal before SIGKILL")
    run.add_argument("--diagnostics-period", type=float, default=1.0,
                     help="publish each node's supervision status (state, restarts, last "
                          "exit) on /diagnostics this often [s], and at once on a change "
                          "(0: not at all)")
    run.set_defaults(func=_run)

    replay = subparsers.add_parser("replay", help="feed a bag through the running nodes")
    replay.add_argument("bag", type=Path, help="rosbag2 directory (metadata.yaml + .mcap)")
    _replay_arguments(replay)
    replay.add_argument("--json", action="store_true", help="print one JSON object")
    replay.set_defaults(func=_replay)

    demo = subparsers.add_parser(
        "demo", help="start the nodes, replay bags/cutin_30_25, print the timeline, plot it")
    demo.add_argument("--bag", type=Path, default=None,
                      help="rosbag2 directory (default: the package's bags/cutin_30_25)")
    demo.add_argument("--out", type=Path, default=Path("demo_out"))
    demo.add_argument("--object-id", type=int, default=None,
                      help="object to show (default: the one with the highest P_col)")
    demo.add_argument("--threshold", type=float, default=0.05)
    demo.set_defaults(func=_demo)


def _replay_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--rate", type=float, default=1.0, help="bag time / wall time")
    parser.add_argument("--lockstep", action="store_true",
                        help="each frame waits for its /collision_risk (deterministic)")
    parser.add_argument("--record", type=Path, default=None,
                        help="write /collision_risk, /brs_gate, /predictions to this new bag")
    parser.add_argument("--connect-timeout", type=float, default=60.0,
                        help="seconds to wait for the nodes to appear")
    parser.add_argument("--frame-timeout", type=float, default=5.0,
                        help="lockstep: seconds to wait for one frame's result")
    parser.add_argument("--subscribers", type=int, default=3,
                        help="wait until /tracks has this many subscribers (3 = all nodes)")


def _run(args: argparse.Namespace) -> int:
    """Start and supervise the nodes until SIGINT, SIGTERM or SIGHUP (forwarded, then waited
    for); a node that exits is restarted (--max-restarts ...), exit 1 when that gives up."""
    from reach_risk_ros.ros.launcher import LaunchError, NodeProcesses, RestartPolicy

    if args.max_restarts < 0 or args.restart_window <= 0 or args.restart_backoff < 0:
        print("reach-risk run: error: --max-restarts and --restart-backoff must be >= 0 and "
              "--restart-window > 0")
        return 2

    def say(message: str) -> None:
        print(f"reach-risk run: {message}", flush=True)

    nodes = NodeProcesses(params_file=args.params_file, use_sim_time=args.use_sim_time,
                          log_dir=args.log_dir, on_event=say,
                          restart=RestartPolicy(max_restarts=args.max_restarts,
                                                window_s=args.restart_window,
                                                backoff_s=args.restart_backoff))
    received: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:
        if received:  # a second signal while stopping: no more waiting
            nodes.kill_all()
        received.append(signum)

    for sig in STOP_SIGNALS:
        signal.signal(sig, on_signal)
    from reach_risk_ros.core import resources

    say("resources: " + ", ".join(f"{k} {v}" for k, v in resources.describe().items()))
    say("starting: " + ", ".join(nodes.nodes)
        + " (Ctrl-C, SIGTERM or SIGHUP stops them; a second one kills them)")
    diagnostics = None
    if args.diagnostics_period > 0:
        from reach_risk_ros.ros.launcher_diagnostics import LauncherDiagnostics

        diagnostics = LauncherDiagnostics(period_s=args.diagnostics_period)

    def report(force: bool = False) -> None:
        if diagnostics is not None:
            diagnostics.update(nodes.node_states(), force=force)

    try:
        with nodes:
            try:
                while not received:
                    nodes.check_alive()
                    report()
                    time.sleep(0.1)
            except LaunchError as err:
                report(force=True)  # the failed node, ERROR
                say(f"error: {err}; stopping the other nodes")
                nodes.stop(timeout_s=args.stop_timeout)
                report(force=True)
                return 1
            name = signal.Signals(received[0]).name
            # rclpy shuts down cleanly on SIGINT and SIGTERM; it has no SIGHUP handler
            forward = signal.SIGTERM if received[0] == signal.SIGHUP else received[0]
            say(f"{name}: sending {signal.Signals(forward).name} to the nodes")
            started = time.monotonic()
            codes = nodes.stop(timeout_s=args.stop_timeout, sig=forward)
            report(force=True)  # every node stopped (STALE)
            say(f"stopped in {time.monotonic() - started:.2f} s, exit codes {codes}")
        return 0
    finally:
        if diagnostics is not None:
            diagnostics.close()


def _replay_options(args: argparse.Namespace) -> Any:
    from reach_risk_ros.ros.replay import ReplayConfig

    return ReplayConfig(rate=args.rate, lockstep=args.lockstep, record=args.record,
                         connect_timeout_s=args.connect_timeout,
                         frame_timeout_s=args.frame_timeout,
                         wait_for_subscribers=args.subscribers)


def _replay(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from reach_risk_ros.cli import print_json
    from reach_risk_ros.ros.replay import SLOW_WAIT_S, replay_bag

    with tqdm(desc=f"replay {args.bag.name}", unit="frame", disable=args.json) as bar:
        def progress(done: int, total: int) -> None:
            bar.total = total
            bar.update(done - bar.n)

        result = replay_bag(args.bag, _replay_options(args), on_frame=progress)
    payload = {"frames": result.frames, "alerts": result.alerts, "answered": result.answered,
               "skipped": result.skipped, "lost": result.lost, "dropped": result.dropped}
    if args.json:
        print_json(payload)
    else:
        print(f"frames {result.frames}  alerts {result.alerts}  answered {result.answered}  "
              f"skipped {result.skipped}  lost {result.lost}  dropped {result.dropped}"
              + (f"  recorded {result.recorded_messages} messages to {args.record}"
                 if args.record else ""))
        if result.slow_waits:
            print(f"lockstep: {result.slow_waits} frame(s) waited over {SLOW_WAIT_S:.0f} s for "
                  f"their answer (longest {result.longest_wait_s:.2f} s): a DDS sample lost on "
                  "the way is resent at its writer's next heartbeat (Fast DDS: every 3 s)")
    return 0


def _demo(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from reach_risk_ros.core import resources
    from reach_risk_ros.core.errors import ReachRiskError
    from reach_risk_ros.offline.timeline import (
        first_time,
        format_rows,
        plot_frame_risk,
        timeline_rows,
    )
    from reach_risk_ros.ros.launcher import NodeProcesses
    from reach_risk_ros.ros.replay import ReplayConfig, replay_bag

    if args.bag is None:
        args.bag = resources.bag_dir(DEMO_BAG)
    if not (args.bag / "metadata.yaml").is_file():
        raise ReachRiskError(f"{args.bag}: no bag there; regenerate the bags (bags/README.md)")
    domain, env = private_ros_env()
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"demo: bag {args.bag}; starting the three nodes (ROS_DOMAIN_ID={domain}, logs in "
          f"{args.out}/logs)")
    started = time.monotonic()
    with NodeProcesses(use_sim_time=True, env=env, log_dir=args.out / "logs") as nodes, \
            tqdm(desc=f"replay {args.bag.name} (lockstep)", unit="frame") as bar:
        def progress(done: int, total: int) -> None:
            bar.total = total
            bar.update(done - bar.n)
            nodes.check_alive()

        result = replay_bag(args.bag, ReplayConfig(lockstep=True, wait_for_subscribers=3,
                                                    connect_timeout_s=120.0),
                            on_frame=progress)
    object_id = args.object_id if args.object_id is not None else _riskiest(result)
    rows = timeline_rows(result.input_frames, result.risk_frames, object_id)
    print(format_rows(rows, colour=os.isatty(1)))
    crash = _crash_time(result, object_id)
    png = args.out / "frame_risk_cutin.png"
    plot_frame_risk(rows, png, f"{args.bag.name}: object {object_id}", crash_time_s=crash)
    red = first_time(rows, "red")
    first_unsafe = next((r.t_s for r in rows if r.colour != "green"), None)
    print(f"\nframes {result.frames}, dropped {result.dropped}, alerts {result.alerts}; "
          f"first not verified safe at {_fmt(first_unsafe)} s, first alert at {_fmt(red)} s, "
          f"boxes overlap (crash) at {_fmt(crash)} s"
          + (f": alert {crash - red:.2f} s before the crash" if crash and red is not None else ""))
    print(f"figure: {png}   ({time.monotonic() - started:.0f} s)")
    return 0 if result.dropped == 0 else 1


def _fmt(value: float | None) -> str:
    return "never" if value is None else f"{value:.2f}"


def _riskiest(result: Any) -> int:
    best: dict[int, float] = {}
    for frame in result.risk_frames:
        for risk in frame.risks:
            best[risk.object_id] = max(best.get(risk.object_id, 0.0), risk.collision_probability)
    if not best:
        return result.input_frames[0].objects[0].id if result.input_frames else 0
    return max(best, key=lambda k: best[k])


def _crash_time(result: Any, object_id: int) -> float | None:
    """First time [s] the ego's and the object's boxes overlap in the input frames."""
    if not result.input_frames:
        return None
    t0 = result.input_frames[0].stamp_ns
    for frame in result.input_frames:
        for obj in frame.objects:
            if obj.id != object_id:
                continue
            ego = frame.ego
            if (abs(obj.x - ego.x) < (obj.length + ego.length) / 2
                    and abs(obj.y - ego.y) < (obj.width + ego.width) / 2):
                return float((frame.stamp_ns - t0) / 1e9)
    return None
