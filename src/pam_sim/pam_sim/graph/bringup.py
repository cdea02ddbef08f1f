"""``pam-arm up``: the simulator, controller and trajectory nodes as three processes.

Separate processes rather than one multi-node process, so that

* a crash (or a kill) of one node cannot take the others down: the simulator's
  watchdog then applies its safe state, exactly as a valve driver would on a real arm
  (see "When a node dies" below);
* the simulator can be replaced by a valve driver on the real arm without touching
  the controller (the controller never talks to the simulator directly, only to
  ``pressure_commands`` / ``joint_states``);
* each node spins its own single-threaded executor on its own core time.

The nodes are started as ``python -m <module> --ros-args -p ...`` with this
interpreter (the same modules as the ``ros2 run`` executables), trajectory and
controller first, simulator last. In lockstep the controller and trajectory nodes run
with ``use_sim_time`` (the simulator owns ``/clock``) and ``--duration`` is simulation
time; in realtime it is wall-clock time. The simulator ends the run itself (parameter
``duration_s``); then, on Ctrl-C or SIGTERM, every node is asked to stop (SIGINT) and
killed if it has not within a few seconds.

Stopping: SIGINT and SIGTERM only set a :class:`~pam_interfaces.runtime.stop_signal.StopFlag` in
``pam-arm up``, so a signal is never a ``KeyboardInterrupt`` in the middle of something. A
terminal's Ctrl-C reaches the whole process group: the nodes get it too and may exit before
``pam-arm up`` has looked. The flag is read before any node's exit is judged, so such an exit
is part of the stop, never "unexpected" nor "finished the run": ``pam-arm up`` got its copy of
the signal before any node could act on its own. One line says the graph is stopping, then each
node's end follows (``stopped``); further signals during the stop only count. The
nodes start with the signals blocked and unblock them once their own handler is in place
(:class:`pam_interfaces.runtime.stop_signal.StopFlag`), so a stop that comes while a node is still
importing waits for it instead of a ``KeyboardInterrupt`` traceback.

Lockstep watchdog: in lockstep the simulator gets ``watchdog_timeout_s`` =
:data:`LOCKSTEP_WATCHDOG_S` unless ``--watchdog`` is given. The watchdog is on the wall
clock and a trip makes the simulator advance by itself, which changes the run; a timeout
far above any scheduling delay of a loaded machine keeps ``pam-arm up`` runs reproducible
(a trip is still reported loudly by the simulator: ERROR log, WARN diagnostics,
"NOT deterministic" in its final line). The controller then waits for a late desired sample
:data:`LOCKSTEP_PLAN_WAIT_FACTOR` times as long (``trajectory_wait_s``, node default 2 s)
before it holds position: a hold also changes the run, and a plan that late trips the
simulator's watchdog first, so the run says it is no longer deterministic instead of
differing silently. Realtime keeps the configuration's timeout and the node's wait.

When a node dies (policy): the node that applies pressures (:data:`PRESSURE_NODES`)
is never stopped because another node died. If the controller or trajectory node exits
while running, the event is printed and the rest keeps running — the simulator's
watchdog applies its safe state and it keeps publishing states and diagnostics —
until the user stops the graph (Ctrl-C, SIGTERM) or the simulator ends its
``--duration``. The graph is stopped at once only when the pressure-applying node
itself exits, or when any node exits with code 2 (invalid parameter or configuration:
the graph as configured cannot run). Exit code: 0 after a clean end or a requested stop
with every node alive; otherwise the code of the first node that failed (1 if it died by
a signal), also when the user stopped the graph afterwards.

DDS discovery: unless ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is already set, the nodes get
``LOCALHOST``, so nothing leaves the machine by default. ``ROS_DOMAIN_ID`` is inherited.
Unless set, ``OPENBLAS_NUM_THREADS`` is 1 (:func:`node_environment`).
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Any, Final, NamedTuple

from pam_interfaces import topics
from pam_interfaces.runtime.config_file import default_config_path
from pam_interfaces.runtime.discovery import RANGE_VARIABLE
from pam_interfaces.runtime.loop import EXIT_FAILURE, EXIT_INVALID
from pam_interfaces.runtime.stop_signal import STOP_SIGNALS, StopFlag
from pam_sim.scenario import load_scenario

STOP_TIMEOUT_S: Final[float] = 5.0
POLL_S: Final[float] = 0.1
LOCKSTEP_WATCHDOG_S: Final[float] = 5.0
"""Simulator watchdog [s] of ``pam-arm up --mode lockstep`` (wall clock; see the module docstring)."""
LOCKSTEP_PLAN_WAIT_FACTOR: Final[float] = 2.0
"""In lockstep the controller's ``trajectory_wait_s`` is this times the simulator's watchdog."""
PRESSURE_NODES: Final = ("sim_node", "valve_driver")
"""Nodes that apply pressures: never stopped because another node died."""


class NodeProcess(NamedTuple):
    """A node to start: its name and command line."""

    name: str
    argv: list[str]


MODULES: Final[dict[str, str]] = {
    "trajectory_node": "pam_sim.nodes.trajectory_node",
    "controller_node": "pam_controller.node",
    "sim_node": "pam_sim.nodes.sim_node",
    "valve_driver": "pam_sim.nodes.valve_driver",
}
"""Node name → module run with ``python -m``: the ``ros2 run`` executables of the ``setup.py``
entry points (the registry; test_config_validation checks that the two agree)."""


def node_command(name: str, parameters: dict[str, Any], python: str = sys.executable) -> NodeProcess:
    """Command line running node ``name`` with ``-p key:=value`` for every parameter.

    Floats are written with a decimal point and lists in YAML flow style, so rclpy
    types them as doubles / arrays.
    """
    argv = [python, "-m", MODULES[name], "--ros-args"]
    for key, value in parameters.items():
        argv += ["-p", f"{key}:={_param_text(value)}"]
    return NodeProcess(name, argv)


def _param_text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_param_text(v) for v in value) + "]"
    return str(value)


def node_commands(config: Path, mode: str, duration_s: float,
                  extra: dict[str, dict[str, Any]] | None = None) -> list[NodeProcess]:
    """Command lines of the graph, in start order (simulator last).

    ``extra`` adds or overrides parameters per node name (e.g. tests, benchmarks).
    """
    extra = extra or {}
    sim_time = mode == "lockstep"
    base = {
        "trajectory_node": {"use_sim_time": sim_time},
        "controller_node": {},
        "sim_node": {"mode": mode, "duration_s": float(duration_s)},
    }
    return [node_command(name, {"config_file": str(config), **params, **extra.get(name, {})})
            for name, params in base.items()]


def node_environment(base: dict[str, str] | None = None) -> dict[str, str]:
    """Return the nodes' environment: ``base`` (default ``os.environ``) with loopback discovery by default.

    Also one BLAS thread by default (``OPENBLAS_NUM_THREADS=1``): a node's arrays have a few elements, and
    with more threads OpenBLAS's helpers spin about 0.1 s of CPU at every node start, beside the nodes
    already running (measured: 0.49-0.55 s of user CPU for a controller start, 0.37-0.40 s with one thread).
    """
    env = dict(os.environ if base is None else base)
    env.setdefault(RANGE_VARIABLE, "LOCALHOST")
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    return env


def describe_graph(mode: str) -> str:
    """Human-readable list of the topics and services of the graph."""
    lines = [f"topics ({mode}; relative names resolve in the nodes' namespace, '/' here):"]
    for spec in topics.TOPICS.values():
        if spec.name == topics.CLOCK and mode != "lockstep":
            continue
        lines.append(f"  {spec.name:<20} {spec.type_name:<38} from {spec.publisher}")
    lines.append(f"services: /sim_node/{topics.ESTOP_SERVICE[2:]}, /sim_node/{topics.RESET_SERVICE[2:]} "
                 "(std_srvs/srv/Trigger)")
    return "\n".join(lines)


class Stopped(Exception):
    """A stop signal (SIGINT or SIGTERM) reached ``pam-arm up``."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _check(stop: StopFlag | None) -> None:
    """Raise :class:`Stopped` once ``stop`` has a signal (a Python call: pending handlers run first)."""
    if stop is not None and stop.signal is not None:
        raise Stopped(stop.signal)


def stop_all(procs: dict[str, subprocess.Popen[Any]], timeout_s: float = STOP_TIMEOUT_S,
             report: bool = False) -> None:
    """SIGINT every running node, wait up to ``timeout_s``, then SIGKILL the rest.

    With ``report``, prints how each node still there when the stop began ended.
    """
    running = [name for name, proc in procs.items() if proc.returncode is None]
    for name in running:
        if procs[name].poll() is None:
            procs[name].send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout_s
    for name in running:
        proc = procs[name]
        try:
            code = proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            print(f"pam-arm up: {name} did not stop within {timeout_s:g} s; killing it", file=sys.stderr, flush=True)
            proc.kill()
            proc.wait()
            continue
        if report:
            print(f"pam-arm up: {name} stopped" + (f" (exit code {code})" if code else ""), flush=True)


def supervise(procs: dict[str, subprocess.Popen[Any]], end_node: str | None,
              failures: list[int] | None = None, stop: StopFlag | None = None) -> int:
    """Wait until ``end_node`` exits with 0 (normal end) or the graph must stop (module docstring).

    Parameters
    ----------
    procs : dict
        Node name → running process.
    end_node : str or None
        The node whose exit with code 0 is the normal end of the run.
    failures : list of int, optional
        Filled with the exit code of every node that failed (1 if killed by a signal), in
        order; a caller that stops the graph later still knows them.

    Returns
    -------
    int
        0 for the normal end with no failure, else the first failing node's exit code.

    stop : StopFlag, optional
        Set by SIGINT/SIGTERM.

    Raises
    ------
    Stopped
        Once ``stop`` holds a signal: checked before judging any node's exit, so an exit caused
        by the same Ctrl-C is not reported, and after each wait.
    """
    failures = [] if failures is None else failures
    gone: set[str] = set()
    while True:
        for name, proc in procs.items():
            code = proc.poll()
            if code is None or name in gone:
                continue
            _check(stop)
            gone.add(name)
            if code == 0 and name == end_node:
                print(f"pam-arm up: {name} finished the run", flush=True)
                return failures[0] if failures else 0
            failed = code if code > 0 else EXIT_FAILURE
            if code != 0:
                failures.append(failed)
            if name in PRESSURE_NODES or code == EXIT_INVALID:
                print(f"pam-arm up: {name} exited unexpectedly with code {code}; stopping the graph",
                      file=sys.stderr, flush=True)
                return failures[0] if failures else failed
            print(f"pam-arm up: {name} exited unexpectedly with code {code}; the other nodes keep running "
                  "(the pressure-applying node applies its safe state after its watchdog); Ctrl-C to stop",
                  file=sys.stderr, flush=True)
        time.sleep(POLL_S)
        _check(stop)


def _duration(text: str) -> float:
    """Parse ``--duration`` (an argparse type): a finite number of seconds >= 0."""
    value = float(text)
    if not (0.0 <= value < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number of seconds >= 0, got {text!r}")
    return value


def _watchdog(text: str) -> float:
    """Parse ``--watchdog`` (an argparse type): a finite number of seconds > 0 (the node checks its range)."""
    value = _duration(text)
    if value == 0.0:
        raise argparse.ArgumentTypeError("expected a watchdog timeout > 0 s, got 0")
    return value


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``pam-arm up``."""
    parser.add_argument("--config", type=Path, default=None,
                        help="YAML configuration (default: config/paper.yaml)")
    parser.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep",
                        help="lockstep: the simulator steps once per command and owns /clock; "
                             "realtime: wall-clock paced (default: lockstep)")
    parser.add_argument("--duration", type=_duration, default=0.0, metavar="S",
                        help="run length [s] (simulation time in lockstep); 0 = until Ctrl-C (default)")
    parser.add_argument("--watchdog", type=_watchdog, default=None, metavar="S",
                        help=f"simulator watchdog timeout [s] (wall clock; default: {LOCKSTEP_WATCHDOG_S:g} s "
                             "in lockstep, which keeps runs reproducible; the configuration's in realtime)")


def graph_overrides(mode: str, watchdog_s: float | None) -> dict[str, dict[str, Any]]:
    """Per-node parameters ``pam-arm up`` sets.

    The simulator's ``watchdog_timeout_s`` [s] (``watchdog_s``, in lockstep
    :data:`LOCKSTEP_WATCHDOG_S` by default) and, in lockstep, the controller's ``trajectory_wait_s``
    (see the module docstring).
    """
    if mode == "lockstep":
        watchdog_s = LOCKSTEP_WATCHDOG_S if watchdog_s is None else watchdog_s
        return {"sim_node": {"watchdog_timeout_s": watchdog_s},
                "controller_node": {"trajectory_wait_s": LOCKSTEP_PLAN_WAIT_FACTOR * watchdog_s}}
    return {} if watchdog_s is None else {"sim_node": {"watchdog_timeout_s": watchdog_s}}


def run(args: argparse.Namespace) -> int:
    """Start the graph, supervise it, stop it; see the module docstring for exit codes."""
    config = (args.config or default_config_path()).resolve()
    scenario = load_scenario(config)  # fail fast on an invalid file (ConfigError -> exit 2)
    env = node_environment()
    extra = graph_overrides(args.mode, args.watchdog)
    procs: dict[str, subprocess.Popen[Any]] = {}
    failures: list[int] = []
    stop = StopFlag()
    try:
        # the nodes start with the stop signals blocked (a fork copies this thread's mask) and
        # unblock them once their own StopFlag is in place, so a Ctrl-C during their imports
        # stops them without a traceback
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
        try:
            for node in node_commands(config, args.mode, args.duration, extra):
                procs[node.name] = subprocess.Popen(node.argv, env=env)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)
        print(f"pam-arm up: {args.mode} graph of {scenario.dof} joints from {config}", flush=True)
        for name, proc in procs.items():
            print(f"  {name:<16} pid {proc.pid}", flush=True)
        print(describe_graph(args.mode), flush=True)
        print(f"ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID', '0')} "
              f"{RANGE_VARIABLE}={env[RANGE_VARIABLE]}; "
              + ("stops after the duration" if args.duration else "Ctrl-C to stop"), flush=True)
        return supervise(procs, "sim_node" if args.duration else None, failures, stop)
    except Stopped as stopped:
        print(f"pam-arm up: stopped by {stopped}; stopping every node"
              + (f" (a node had failed with code {failures[0]})" if failures else ""), flush=True)
        stop_all(procs, report=True)
        return failures[0] if failures else 0
    finally:
        stop_all(procs)
        stop.restore()
