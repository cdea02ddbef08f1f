"""``pam-arm demo``: the paper's scenario and a realisable rig through the real ROS 2 graph.

Two cases, each recorded, reported and plotted in its own directory: ``paper`` (config/paper.yaml,
the reproduction, whose commands the graph clamps to real valve limits) and ``rig``
(config/rig.yaml, the geometry, valves, pressure lag, constrained allocation and anti-windup of
docs/realizable.md). ``--config F`` runs that one configuration instead, into ``--out`` itself.
The summary says per run whether it tracks, its ISE, least pressure and least muscle force.

For each controller (AFFTSMC, then ABFTSMC) the demo starts, as ``pam-arm up`` does
(:mod:`pam_sim.graph.bringup`: same node command lines, environment, supervision and stop), a
recorder (``pam-arm record``) and the trajectory, controller and simulator nodes in lockstep,
and waits for the simulator to finish ``--duration`` seconds of simulation time.

DDS discovery between two processes on loopback usually takes milliseconds but now and then
waits for the next periodic participant announcement (every 3 s by default). A process that
starts the loop while the recorder has not yet matched it would leave the first steps out of
the bag (measured: 33 and 175 steps lost when the simulator started last). So the trajectory
node, whose plan starts the loop, starts last: first the recorder, the controller (which waits
up to :data:`TRAJECTORY_WAIT_S` for a plan) and the simulator (which waits at t = 0 for the
first command, republishing its state); once the recorder has received that state, the demo
waits :data:`SETTLE_S` (longer than the announcement period, so the recorder has met the
controller too) and starts the trajectory node. Its plan is transient-local, so the recorder
gets it even if it matches the trajectory node a little later. A run whose bag does not hold
every step from t = 0, or in which the simulator stepped without a command, is reported and
run once more.

Then the bags are reported (:mod:`pam_sim.bags.report`), the figures written, and a Table 3
comparison printed: the paper's numbers, the ROS runs and, unless ``--no-offline``, the
offline sampled-data loop (:mod:`pam_sim.simulate`) of the same configuration with the
pressure limits the node graph applies (the schema's ``p_min_pa``/``p_max_pa`` as the
configuration sets them), which the lockstep graph should reproduce.

Output per case in ``--out/<case>/`` (default ``out/``; ``--out`` itself with ``--config``):
``bags/<controller>/`` (rosbag2, MCAP), ``demo_<controller>.yaml`` (the configuration each graph
ran), ``logs/`` (node output),
``ros_metrics.json`` (report of each bag), ``demo.json`` (the table's rows and any warnings),
``ros_*.png``. Old demo bags in ``bags/`` are replaced.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
import shutil
import subprocess
import sys
import time
from typing import Any, Optional

import numpy as np
import yaml

from pam_controller import CONTROLLERS
from pam_interfaces import topics
from pam_interfaces.runtime.config_file import default_config_path
from pam_sim import arguments
from pam_sim.graph import bringup
from pam_sim.graph.record import FIRST_MESSAGE_LOG
from pam_sim.graph.watch import ClockProgress, LineWatcher
from pam_sim.scenario import Scenario, load_scenario
from pam_sim.studies.experiment import PAPER_TABLE3, print_table

READY_TIMEOUT_S = 60.0
"""Wall time [s] allowed for the recorder to receive the first state and trajectory."""

SETTLE_S = 3.5
"""Wall time [s] between the recorder's first ``joint_states`` and the trajectory node's start."""

TRAJECTORY_WAIT_S = 60.0
"""The controller's ``trajectory_wait_s`` [s] in the demo (node default 2 s): how long the first
state waits for the plan, which the demo publishes last."""

WATCHDOG_S = 2.0
"""The simulator's ``watchdog_timeout_s`` [s] in the demo (node default 0.1 s). In lockstep a
command later than the timeout makes the simulator advance on the wall clock with its safe
state, which ends the lockstep reproduction; on a loaded machine (two cores shared with other
work) a Python controller occasionally answers later than 0.1 s, so the demo allows 2 s."""

ATTEMPTS = 2
"""Runs tried per controller before the demo reports an unclean run and goes on."""

STOP_S = 30.0
"""Wall time [s] each process gets to exit after SIGINT at the end of a run (``pam-arm up``: 5 s). The
recorder closes its bag first and then shuts rclpy down, which on a loaded machine took longer than
5 s (measured: killed after printing that the bag was closed); that teardown is bounded
(``stop_signal.TEARDOWN_LIMIT_S``, 5 s), so the recorder ends within about 6 s of its drain."""


class DemoError(RuntimeError):
    """A stage of the demo failed; the message says which and where the logs are."""


def graph_limits(config: dict[str, Any]) -> tuple[float, float]:
    """(p_min, p_max) [Pa] the node graph applies for this configuration (schema defaults + config)."""
    from pam_interfaces import params
    from pam_interfaces.runtime.node_support import config_defaults

    values = {**params.defaults(), **config_defaults(config)}
    return float(values["p_min_pa"]), float(values["p_max_pa"])


def write_config(config: dict[str, Any], kind: str, path: Path) -> Path:
    """Return the configuration with ``controller.type`` = ``kind``, as YAML at ``path``."""
    cfg = {**config, "controller": {**(config.get("controller") or {}), "type": kind}}
    path.write_text(f"# written by pam-arm demo: the configuration the {kind} graph ran\n"
                    + yaml.safe_dump(cfg, sort_keys=False))
    return path


def run_graph(kind: str, config_path: Path, bag: Path, duration_s: float, logs: Path,
              extra: Optional[dict[str, dict[str, Any]]] = None) -> None:
    """One recorded lockstep run of the graph (see the module docstring).

    ``extra`` adds node parameters as in :func:`pam_sim.graph.bringup.node_commands` (e.g. another
    ``config_file``).

    Raises
    ------
    DemoError
        If a process fails, or the simulator does not come up within :data:`READY_TIMEOUT_S`.
    """
    env = bringup.node_environment()
    nodes = {n.name: n for n in bringup.node_commands(config_path, "lockstep", duration_s, extra)}
    nodes["sim_node"].argv.extend(["-p", f"watchdog_timeout_s:={WATCHDOG_S}"])
    nodes["controller_node"].argv.extend(["-p", f"trajectory_wait_s:={TRAJECTORY_WAIT_S}"])
    record_cmd = [sys.executable, "-m", "pam_sim.cli", "record", "-o", str(bag)]
    procs: dict[str, subprocess.Popen[Any]] = {}
    log_files = []

    def start(name: str, argv: list[str]) -> None:
        log_file = (logs / f"{kind}_{name}.log").open("w")
        log_files.append(log_file)
        procs[name] = subprocess.Popen(argv, env=env, stdout=log_file, stderr=subprocess.STDOUT)

    progress: Optional[ClockProgress] = None
    try:
        procs["recorder"] = subprocess.Popen(record_cmd, env=env, stdout=subprocess.DEVNULL,
                                             stderr=subprocess.PIPE, text=True)
        watcher = LineWatcher(procs["recorder"].stderr)
        watcher.start()
        for name in ("controller_node", "sim_node"):
            start(name, nodes[name].argv)
        ready = f"{FIRST_MESSAGE_LOG} /{topics.JOINT_STATES}"
        if not watcher.wait_for({ready}, READY_TIMEOUT_S, lambda: all(p.poll() is None for p in procs.values())):
            raise DemoError(f"{kind}: the recorder did not receive /{topics.JOINT_STATES} within "
                            f"{READY_TIMEOUT_S:g} s; recorder said: {' | '.join(watcher.lines)}; logs in {logs}/")
        time.sleep(SETTLE_S)
        progress = ClockProgress(kind.upper(), duration_s)
        start("trajectory_node", nodes["trajectory_node"].argv)
        code = bringup.supervise(procs, "sim_node")
        if code != 0:
            raise DemoError(f"{kind}: a process failed (exit {code}); recorder said: {' | '.join(watcher.lines[-3:])}; "
                            f"logs in {logs}/")
        # a run of a few wall seconds can end before the recorder has matched the trajectory node;
        # its plan is transient-local, so the recorder still gets it once matched: wait for that
        watcher.wait_for({f"{FIRST_MESSAGE_LOG} /{topics.DESIRED_TRAJECTORY}"}, READY_TIMEOUT_S,
                         lambda: procs["recorder"].poll() is None)
    finally:
        if progress is not None:
            progress.close()
        bringup.stop_all(procs, STOP_S)
        for f in log_files:
            f.close()
    watcher.join(timeout=2.0)
    if procs["recorder"].returncode != 0:
        raise DemoError(f"{kind}: the recorder exited with {procs['recorder'].returncode}: "
                        f"{' | '.join(watcher.lines[-3:])}")
    print(f"  {watcher.lines[-1] if watcher.lines else 'recorded'}", flush=True)


def table_record(kind: str, scenario: Scenario, scheme: str, metrics: dict[str, Any]) -> dict[str, Any]:
    """Return a row for :func:`pam_sim.studies.experiment.print_table`."""
    return {"controller": kind, "mass_error": round(scenario.mass_factor - 1.0, 6),
            "p0_pa": float(np.ravel(scenario.control.p0)[0]), "actuator_mode": scenario.actuators.mode,
            "scheme": scheme, **metrics}


def offline_records(scenario: Scenario, limits: tuple[float, float]) -> list[dict[str, Any]]:
    """Return the offline sampled-data runs of both controllers with the graph's pressure limits."""
    from pam_controller.valves import PressureLimits
    from pam_sim.metrics import run_metrics

    out = []
    for kind in CONTROLLERS:
        res = scenario.replace(kind=kind, scheme="sampled", limits=PressureLimits(*limits)).run()
        metrics = run_metrics(res.t, res.error, res.dp, res.p_applied, res.force)
        out.append(table_record(kind, scenario, "sampled", metrics))
    return out


def lockstep_warnings(label: str, rec: dict[str, Any], duration_s: float, rate_hz: float) -> list[str]:
    """Return what in a recorded run departs from a clean lockstep run of ``duration_s`` at ``rate_hz``."""
    warnings = []
    timing = rec["timing_stamps"]
    expected = round(duration_s * rate_hz) + 1
    if timing.get("samples") != expected or timing.get("dropped_steps"):
        warnings.append(f"{label}: {timing.get('samples')} distinct joint_states stamps, expected {expected} "
                        f"({timing.get('dropped_steps')} missing steps)")
    commands = rec["topics"].get(topics.PRESSURE_COMMANDS, 0)
    if commands < expected - 1:
        warnings.append(f"{label}: {commands} pressure commands for {expected} states: the simulator advanced "
                        f"{expected - 1 - commands} steps without one (its watchdog fell back to the wall clock)")
    if rec.get("window_s") is None:
        warnings.append(f"{label}: no metrics, the bag lacks {', '.join(rec.get('missing') or ['signals'])}")
    return warnings


def verdict(label: str, kind: str, rec: dict[str, Any], p_range: tuple[float, float]) -> str:
    """One summary line.

    Whether the run tracks (ISE within the paper's Table 3 figure of its law on every joint, every command
    inside the valve range, no slack muscle), ISE, least pressure and force.
    """
    target = PAPER_TABLE3[kind]["ise_deg2s"]
    ise = rec.get("ise_deg2s") or [float("nan")] * len(target)
    lo, hi = rec.get("command_range_pa") or [float("nan")] * 2
    f_min = float(np.min(rec.get("min_force_n", [float("nan")])))
    p_min = float(np.min(rec.get("min_pressure_pa", [float("nan")])))
    tracks = (all(v <= t for v, t in zip(ise, target)) and p_range[0] <= lo and hi <= p_range[1] and f_min >= 0.0)
    return (f"{label} {kind.upper()}: {'tracks' if tracks else 'does NOT track'} - ISE "
            f"{' / '.join(f'{v:.2f}' for v in ise)} deg²·s (Table 3: {' / '.join(f'{t:g}' for t in target)}), "
            f"commands {lo / 1e3:.0f} … {hi / 1e3:.0f} kPa (valves {p_range[0] / 1e3:g} … {p_range[1] / 1e3:g}), "
            f"min pressure {p_min / 1e3:.1f} kPa, min muscle force {f_min:.1f} N")


def case_configs(config: Optional[Path]) -> list[tuple[str, Path, Optional[str]]]:
    """(label, config file, output subdirectory) of each case.

    ``--config`` alone into ``--out``, else the paper reproduction (``paper.yaml``) and the
    realisable rig (``rig.yaml``, beside it).
    """
    if config is not None:
        return [(config.stem, config.resolve(), None)]
    paper = default_config_path().resolve()
    return [("paper", paper, "paper"), ("rig", paper.with_name("rig.yaml"), "rig")]


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``pam-arm demo``."""
    parser.add_argument("--config", type=Path, default=None,
                        help="scenario YAML (default: config/paper.yaml, then config/rig.yaml)")
    parser.add_argument("--out", type=Path, default=Path("out"), help="output directory (default: out)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="simulated time per run [s] (default: the config's, 10 s)")
    parser.add_argument("--no-offline", action="store_true", help="skip the offline reference runs")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")


def run(args: argparse.Namespace) -> int:
    """Run the demo's cases; 0 on success, 1 if a stage failed, 2 for invalid arguments."""
    try:
        arguments.positive("--duration", args.duration)
        arguments.output_directory("--out", args.out)
    except arguments.ArgumentProblem as problem:
        return arguments.refuse("demo", problem)
    start = time.perf_counter()
    summary = []
    for label, config_path, sub in case_configs(args.config):
        out = args.out if sub is None else args.out / sub
        lines = run_case(label, config_path, out, args)
        if lines is None:
            return 1
        summary += lines
    print("\nSummary (through the ROS 2 graph; 'tracks' = ISE within the paper's Table 3 figure on every joint, "
          "every command inside the valve range, no slack muscle):")
    for line in summary:
        print(f"  {line}")
    print(f"({time.perf_counter() - start:.0f} s)")
    return 0


def run_case(label: str, config_path: Path, out: Path, args: argparse.Namespace) -> Optional[list[str]]:
    """Both controllers of one configuration through the graph, recorded, reported and plotted.

    Each compared with the offline loop; the summary lines, or None if a stage failed.
    """
    from pam_model.config import load_valid_config
    from pam_sim.bags.report import json_safe, print_summary, report
    from pam_sim.bags.run_signals import ReportError

    config = load_valid_config(config_path)
    scenario = load_scenario(config_path)
    duration = scenario.settings.duration_s if args.duration is None else args.duration
    scenario = scenario.replace(duration_s=duration)
    logs, bags = out / "logs", out / "bags"
    logs.mkdir(parents=True, exist_ok=True)
    bags.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    print(f"pam-arm demo: {len(CONTROLLERS)} lockstep runs of {duration:g} s through the ROS 2 graph "
          f"({config_path.name}) -> {out}/", flush=True)
    try:
        for i, kind in enumerate(CONTROLLERS, 1):
            bag = bags / kind
            config_file = write_config(config, kind, out / f"demo_{kind}.yaml")
            for attempt in range(1, ATTEMPTS + 1):
                if bag.exists():
                    shutil.rmtree(bag)
                print(f"[{i}/{len(CONTROLLERS)}] {kind.upper()}: recorder, controller and simulator, "
                      f"then the trajectory node", flush=True)
                run_graph(kind, config_file, bag, duration, logs)
                check, _ = report([bag], [kind], scenario, None)
                problems = lockstep_warnings(kind.upper(), check[kind], duration, scenario.settings.rate_hz)
                if not problems:
                    break
                again = "; running it again" if attempt < ATTEMPTS else "; keeping it"
                print(f"  unclean run: {'; '.join(problems)}{again}", flush=True)
        print(f"[report] reading {len(CONTROLLERS)} bags" + ("" if args.no_figures else ", writing figures"),
              flush=True)
        labels = [k.upper() for k in CONTROLLERS]
        records, _ = report([bags / k for k in CONTROLLERS], labels, scenario, out, figures=not args.no_figures,
                            prefix="ros_")
        empty = [label for label in labels if records[label].get("window_s") is None]
        if empty:
            raise DemoError(f"no metrics for {', '.join(empty)} after {ATTEMPTS} runs: the bags lack "
                            f"{', '.join(sorted({m for label in empty for m in records[label].get('missing') or []}))}")
    except (DemoError, ReportError) as exc:
        print(f"pam-arm demo: error: {exc}", file=sys.stderr)
        return None
    print_summary(records)
    rows = [table_record(k, scenario, "ROS lockstep", records[k.upper()]) for k in CONTROLLERS]
    if not args.no_offline:
        print("[offline] the same configuration in the offline sampled-data loop, for reference", flush=True)
        rows += offline_records(scenario, graph_limits(config))
    print_table(rows)
    p_min, p_max = graph_limits(config)
    print(f"\nThe graph's CommandGuard clamps every command to [{p_min / 1e3:g}, {p_max / 1e3:g}] kPa "
          "(the offline rows "
          "use the same limits; `pam-arm paper` runs the paper's unlimited 'ideal' case). The ROS energies come from "
          "the clamped commands, the offline ones from the controller's ΔP.")
    warnings = [w for k in CONTROLLERS
                for w in lockstep_warnings(k.upper(), records[k.upper()], duration, scenario.settings.rate_hz)]
    for w in warnings:
        print(f"warning: {w}")
    lines = [verdict(label, k, records[k.upper()], (p_min, p_max)) for k in CONTROLLERS]
    (out / "demo.json").write_text(json.dumps(json_safe({"rows": rows, "warnings": warnings, "summary": lines}),
                                              indent=1))
    print(f"\nbags: {bags}/ (pam-arm report {bags}/afftsmc ...); metrics: {out / 'ros_metrics.json'}, "
          f"{out / 'demo.json'}"
          + ("" if args.no_figures else f"; figures: {out}/ros_*.png") + f"  ({time.perf_counter() - start:.0f} s)")
    return lines
