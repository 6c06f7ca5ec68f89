"""Start and stop the three nodes as real processes (``reach-risk run``, the demo, the tests).

There is no ``launch`` package in this platform's wheels, so this is the launcher: each node is
``python -m reach_risk_ros.nodes.<node>`` with ``--ros-args --params-file config/reach_risk.yaml``
(the same as its console script and as ``ros2 run reach_risk_ros <node>``). A full ROS install
can use ``launch/reach_risk.launch.py`` instead.

No orphans: on Linux every node is started with ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` (set in the
child before ``exec``), so the kernel kills it when the launcher dies, however it dies (SIGKILL,
OOM killer, a crash), with no watchdog to die first; a clean stop (``stop``) still sends SIGINT
and waits. Each node is in a process group of its own, so a terminal's Ctrl-C reaches only the
launcher, which forwards it (``reach-risk run``) instead of every node getting it twice.

Supervision (``restart=RestartPolicy(...)``, what ``reach-risk run`` turns on): ``check_alive``
restarts a node that exited, after a backoff, at most ``max_restarts`` times within
``window_s``; one more exit in the window raises ``RestartsExhaustedError``. Without a policy (the
tests' fixtures, the demo) ``check_alive`` raises on the first exit, as before.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import IO

from reach_risk_ros.core.errors import ReachRiskError

NODES: tuple[str, ...] = ("brs_gate_node", "predictor_node", "sfrs_node")

#: Each node's own parameter file (every parameter, documented), loaded before the system file.
NODE_PARAM_FILES = {
    "brs_gate_node": "brs.yaml", "predictor_node": "predictor.yaml", "sfrs_node": "sfrs.yaml",
}


class LaunchError(ReachRiskError):
    """A node could not be started or died."""


class RestartsExhaustedError(LaunchError):
    """A supervised node exited once more than its ``RestartPolicy`` allows."""


@dataclass(frozen=True)
class RestartPolicy:
    """Restart a node that exited: at most ``max_restarts`` times within ``window_s`` seconds.

    The n-th restart within the window waits ``backoff_s * 2 ** (n - 1)`` seconds (at most
    ``max_backoff_s``); the exit after the last allowed restart gives up. ``max_restarts=0``:
    no restart (the first exit stops everything).
    """

    max_restarts: int = 3
    window_s: float = 60.0
    backoff_s: float = 1.0
    max_backoff_s: float = 30.0

    def delay_s(self, restart: int) -> float:
        """Seconds before the ``restart``-th restart (1-based) within the window."""
        return min(self.max_backoff_s, self.backoff_s * 2.0 ** max(0, restart - 1))


@dataclass(frozen=True)
class NodeState:
    """What the launcher knows of one node now (``NodeProcesses.node_states``; ``reach-risk
    run`` publishes it on /diagnostics).

    ``state``: ``running``; ``restarting`` (exited, restart pending); ``stopped`` (stopped by
    the launcher); ``failed`` (exited once more than the restart policy allows, or exited with
    no policy). ``restarts``: restarts so far over the whole run; ``restarts_in_window``:
    within the policy's window (what the limit counts). ``last_exit``: ``describe_exit`` of the
    latest exit (None: never exited), ``last_exit_age_s`` seconds ago; ``restart_in_s``: seconds
    until the pending restart.
    """

    name: str
    state: str
    pid: int | None
    restarts: int
    restarts_in_window: int
    max_restarts: int
    last_exit: str | None
    last_exit_age_s: float | None
    restart_in_s: float | None


PR_SET_PDEATHSIG = 1


def _die_with_parent() -> Callable[[], None] | None:
    """A ``preexec_fn`` that makes the child get SIGKILL when this thread's process dies.

    Linux only (None elsewhere). Everything the child runs between ``fork`` and ``exec`` is
    prepared here, in the parent: one ``prctl`` and one ``getppid`` call. If the parent died
    before the ``prctl`` took effect (``getppid`` no longer ours), the child ends itself.
    PR_SET_PDEATHSIG fires when the *thread* that started the child exits: start and supervise
    the nodes from a thread that lives as long as they do (the main thread does).
    """
    if not sys.platform.startswith("linux"):
        return None
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong,
                      ctypes.c_ulong]
    prctl.restype = ctypes.c_int
    parent = os.getpid()
    kill_signal = int(signal.SIGKILL)

    def preexec() -> None:
        prctl(PR_SET_PDEATHSIG, kill_signal, 0, 0, 0)
        if os.getppid() != parent:
            os._exit(1)

    return preexec


def describe_exit(code: int | None) -> str:
    """``"code 1"``, ``"code -9 (SIGKILL)"``, ``"running"``."""
    if code is None:
        return "running"
    if code < 0:
        try:
            return f"code {code} ({signal.Signals(-code).name})"
        except ValueError:
            pass
    return f"code {code}"


def config_file(name: str) -> Path:
    """config/<name> of the package (``core.resources``: source tree, install prefix, ament
    index); ``LaunchError`` naming the places looked at when it is in none."""
    from reach_risk_ros.core import resources

    try:
        return resources.config_file(name)
    except resources.ResourceNotFoundError as err:
        raise LaunchError(f"parameter file {err}") from err


def default_params_file() -> Path:
    """The system parameter file, config/reach_risk.yaml."""
    return config_file("reach_risk.yaml")


@dataclass
class NodeProcesses:
    """The running nodes; use as a context manager so that they are always stopped."""

    nodes: Sequence[str] = NODES
    params_file: Path | None = None
    use_sim_time: bool = False
    env: Mapping[str, str] | None = None
    log_dir: Path | None = None
    extra_args: Mapping[str, Sequence[str]] = field(default_factory=dict)
    processes: dict[str, subprocess.Popen[bytes]] = field(default_factory=dict)
    #: supervision: restart a node that exited (None: ``check_alive`` raises on an exit)
    restart: RestartPolicy | None = None
    #: where the launcher's own messages go (start, exit, restart): e.g. ``print``
    on_event: Callable[[str], None] | None = None
    #: Linux: the kernel kills the nodes when this process dies (PR_SET_PDEATHSIG)
    die_with_parent: bool = True
    _logs: list[IO[bytes]] = field(default_factory=list)
    _log_of: dict[str, IO[bytes]] = field(default_factory=dict)
    _restarts: dict[str, list[float]] = field(default_factory=dict)
    _pending: dict[str, float] = field(default_factory=dict)
    _stopped: set[str] = field(default_factory=set)
    _restart_total: dict[str, int] = field(default_factory=dict)
    #: node -> (exit code, monotonic time the exit was seen)
    _last_exit: dict[str, tuple[int, float]] = field(default_factory=dict)
    _failed: set[str] = field(default_factory=set)

    def _say(self, message: str) -> None:
        if self.on_event is not None:
            self.on_event(message)

    def pids(self) -> dict[str, int]:
        """The process id of each node started (the latest one after a restart)."""
        return {name: proc.pid for name, proc in self.processes.items()}

    def command(self, node: str) -> list[str]:
        """The command line of one node."""
        params = self.params_file or default_params_file()
        args = [sys.executable, "-m", f"reach_risk_ros.nodes.{node}", "--ros-args"]
        if node in NODE_PARAM_FILES:
            args += ["--params-file", str(config_file(NODE_PARAM_FILES[node]))]
        args += ["--params-file", str(params)]
        if self.use_sim_time:
            args += ["-p", "use_sim_time:=true"]
        return args + list(self.extra_args.get(node, ()))

    def start(self, node: str | None = None) -> None:
        """Start every node (or one, e.g. to restart it after a fault test)."""
        for name in [node] if node else list(self.nodes):
            if name in self.processes and self.processes[name].poll() is None:
                continue
            out: IO[bytes] | int = subprocess.DEVNULL
            if self.log_dir is not None:
                self.log_dir.mkdir(parents=True, exist_ok=True)
                previous = self._log_of.pop(name, None)
                if previous is not None:  # a restart: the old process is gone
                    previous.close()
                    self._logs.remove(previous)
                handle = open(self.log_dir / f"{name}.log", "ab")  # noqa: SIM115
                self._logs.append(handle)
                self._log_of[name] = handle
                out = handle
            self.processes[name] = subprocess.Popen(
                self.command(name), env=dict(self.env) if self.env is not None else None,
                stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
                process_group=0,
                # only prctl + getppid between fork and exec (see _die_with_parent)
                preexec_fn=_die_with_parent() if self.die_with_parent else None,  # noqa: PLW1509
            )
            self._stopped.discard(name)
            self._pending.pop(name, None)
            self._failed.discard(name)
            self._say(f"started {name} (pid {self.processes[name].pid})")

    def check_alive(self) -> None:
        """Raise naming the node(s) that exited, with their exit codes and log files.

        With a ``restart`` policy: restart them instead (``supervise``), raising
        ``RestartsExhaustedError`` only when a node exits more often than the policy allows.
        """
        if self.restart is not None:
            self.supervise()
            return
        dead = {n: p.returncode for n, p in self.processes.items() if p.poll() is not None}
        if dead:
            raise LaunchError(f"node(s) exited: {dead}{self._where()}")

    def _where(self) -> str:
        return f" (logs in {self.log_dir})" if self.log_dir else ""

    def supervise(self, now: float | None = None) -> None:
        """Restart the nodes that exited (not those ``stop`` stopped), per ``restart``.

        Non-blocking: a node that exited is restarted by a later call once its backoff has
        passed, so call this often (``reach-risk run``: every 0.1 s). Each exit and restart is
        reported through ``on_event`` with the exit code.
        """
        policy = self.restart or RestartPolicy(max_restarts=0)
        now = time.monotonic() if now is None else now
        for name, proc in list(self.processes.items()):
            if name in self._stopped:
                continue
            if name in self._pending:
                if now >= self._pending[name]:
                    old = proc.pid
                    self.start(name)
                    self._restart_total[name] = self._restart_total.get(name, 0) + 1
                    self._say(f"restarted {name} (pid {self.processes[name].pid}, was {old})")
                continue
            code = proc.poll()
            if code is None or name in self._failed:
                continue
            self._last_exit[name] = (code, now)
            recent = [t for t in self._restarts.get(name, []) if now - t < policy.window_s]
            if len(recent) >= policy.max_restarts:
                self._failed.add(name)
                raise RestartsExhaustedError(
                    f"{name} (pid {proc.pid}) exited with {describe_exit(code)}; "
                    f"{len(recent)} restart(s) within {policy.window_s:g} s already "
                    f"(max_restarts {policy.max_restarts}): giving up{self._where()}")
            recent.append(now)
            self._restarts[name] = recent
            delay = policy.delay_s(len(recent))
            self._pending[name] = now + delay
            self._say(f"{name} (pid {proc.pid}) exited with {describe_exit(code)}; restart "
                      f"{len(recent)}/{policy.max_restarts} within {policy.window_s:g} s "
                      f"in {delay:g} s")

    def node_states(self, now: float | None = None) -> list[NodeState]:
        """Each started node's state now (see ``NodeState``), in start order."""
        now = time.monotonic() if now is None else now
        policy = self.restart or RestartPolicy(max_restarts=0)
        states = []
        for name, proc in self.processes.items():
            code = proc.poll()
            if name in self._stopped:
                state = "stopped"
            elif name in self._pending:
                state = "restarting"
            elif code is None:
                state = "running"
            else:
                state = "failed"  # given up, or exited with no restart policy
                if name not in self._last_exit:
                    self._last_exit[name] = (code, now)
            exit_seen = self._last_exit.get(name)
            in_window = sum(1 for t in self._restarts.get(name, []) if now - t < policy.window_s)
            states.append(NodeState(
                name=name, state=state, pid=proc.pid if code is None else None,
                restarts=self._restart_total.get(name, 0), restarts_in_window=in_window,
                max_restarts=policy.max_restarts,
                last_exit=describe_exit(exit_seen[0]) if exit_seen else None,
                last_exit_age_s=now - exit_seen[1] if exit_seen else None,
                restart_in_s=max(0.0, self._pending[name] - now)
                if name in self._pending else None))
        return states

    def stop(self, node: str | None = None, timeout_s: float = 10.0,
             sig: int = signal.SIGINT) -> dict[str, int]:
        """``sig`` (SIGINT), then SIGKILL after ``timeout_s``; returns the exit codes.

        A stopped node is not restarted by ``supervise`` (until ``start`` starts it again).
        """
        names = [node] if node else list(self.processes)
        for name in names:
            self._stopped.add(name)
            self._pending.pop(name, None)
            proc = self.processes[name]
            if proc.poll() is None:
                proc.send_signal(sig)
        codes: dict[str, int] = {}
        deadline = time.monotonic() + timeout_s
        for name in names:
            proc = self.processes[name]
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self._say(f"{name} (pid {proc.pid}) still running {timeout_s:g} s after "
                          f"{signal.Signals(sig).name}: SIGKILL")
                proc.kill()
                proc.wait()
            codes[name] = proc.returncode
        return codes

    def kill_all(self) -> None:
        """SIGKILL every node still running, without waiting (safe in a signal handler)."""
        for proc in self.processes.values():
            if proc.returncode is None:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(proc.pid, signal.SIGKILL)

    def kill(self, node: str) -> None:
        """SIGKILL one node (fault injection)."""
        proc = self.processes[node]
        proc.kill()
        proc.wait()

    def __enter__(self) -> NodeProcesses:
        self.start()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self.processes:
            self.stop()
        for handle in self._logs:
            handle.close()


def stop_process(proc: subprocess.Popen[bytes], timeout_s: float = 10.0) -> int:
    """SIGINT (rclpy shuts down cleanly on it), SIGKILL after ``timeout_s``; the exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def isolated_env(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment with its own ROS_DOMAIN_ID and localhost-only discovery."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env
