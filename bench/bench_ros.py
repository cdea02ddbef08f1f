#!/usr/bin/env python3
"""ROS 2 node-suite figures.

Lockstep control steps/s against a bare rclpy ping-pong measured in the same run, and
realtime-mode period jitter.

    python bench/bench_ros.py [--config FILE] [--round-trips N] [--lockstep-s S]
                              [--jitter-rate HZ] [--jitter-s S] [--realtime-priority N] [--no-record]
                              [--compute-only] [--clock-ab R] [--ab TREE [--ab-runs R]] [--skip-realtime]
                              [--skip-lockstep]

1. probes (bench/probe/minimal.py, no project code): a bare rclpy ping-pong (round trips/s) and
   the same two processes busy-waiting a project step's compute per round trip (a minimal
   lockstep), with its fraction of the compute-bound ceiling and its overhead.
2. lockstep: trajectory, controller and simulator nodes (``pam-arm up``'s command lines) on the
   paper configuration; control steps per second from the simulator's ``/diagnostics``
   (median of its full 1 s windows; a run with none is an error), the ratio to the ping-pong
   (target >= 0.8), and, measured in this process without DDS, the compute a step needs
   (controller step, pressure split, RK4, message packing), which bounds the ratio from above:
   the ceiling 1 / (1 + compute · pingpong rate); the fraction of that ceiling (target >= 0.93),
   the **per-step overhead** 1/steps − 1/round trips − compute (target <= 15 µs) and the CPU
   time the three node processes used per step (start-up included). ``--clock-ab R``: R more
   runs with ``/clock`` at every step alternated with R at the default ``clock_rate_hz``;
   ``--ab TREE``: runs of another source tree's nodes alternated with this tree's.
3. cold start: each node's process start to its first message (target <= 2 s); the controller's
   first message is its answer to a ``joint_states`` this process publishes.
4. realtime: the same graph in realtime mode at ``--jitter-rate`` (default 1 kHz, the paper's) for
   ``--jitter-s`` (default 60 s), ``pam-arm record`` beside it unless ``--no-record``;
   p50/p99/max of |tick interval − period| of the simulator's pacing (its 1 µs histogram,
   reported on ``/diagnostics``), lost periods, and the fraction of periods the controller
   answered from that period's state (its ``answered_fraction``) with the two ways a period goes
   unanswered (a late tick that applies several periods and publishes one state; a state replaced
   in the controller's depth-1 reader before it took it); then the minimal loop at the same rate
   and length, and the ratio of the p99 jitters (target <= 2).
   ``--realtime-priority`` gives the three nodes that ``realtime_priority`` (docs/nodes.md), and the
   minimal loop's two processes the same ``SCHED_FIFO`` priority. Then the same at
   ``--rig-priority`` (default 50, as a valve rig runs the nodes: figures named
   ``ros.realtime_fifo50_...`` and ``ros.minimal_loop_fifo50_...``) where the system grants it.

Prints ``BENCH name value unit`` lines (bench/README.md); never fails on a timing. DDS stays on
loopback: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` is forced before rclpy is imported and
every child inherits it and this process's ``ROS_DOMAIN_ID``.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import statistics
import subprocess
import sys
import time

import numpy as np

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
for _var in ("ROS_STATIC_PEERS", "ROS_DISCOVERY_SERVER"):
    os.environ.pop(_var, None)
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))
from probe.estop import estop_latency_s  # noqa: E402
from probe.graph import number, run_graph  # noqa: E402
from probe.minimal import ping_pong  # noqa: E402  (no project code)
from probe.realtime import fifo_granted, realtime  # noqa: E402
from probe.trees import tree_config, tree_environment  # noqa: E402

MIN_WINDOWS = 1
"""Full 1 s diagnostics windows a lockstep run needs (besides the partial first and last)."""


def step_compute_s(config: Path, steps: int = 2000) -> tuple[float, float]:
    """(wall, CPU) seconds of compute per lockstep step without DDS.

    The calls the two nodes make per step on the serialized messages (pam_interfaces.cdr): the
    simulator's state packed, the controller's fast read, its desired sample looked up in a
    trajectory buffer holding the run's reference (as the trajectory node streams it), its period
    on the buffers it owns (:class:`~pam_controller.period.ControlPeriod`), the command packed, offered to the guard
    (``offer_bytes``) and held, the simulator's hold and feedback on the buffers it owns
    (:class:`~pam_sim.plant_period.PlantPeriod`) and its pressures packed. On a loaded machine
    the CPU time is the compute itself, the wall time adds the waits for a core.
    """
    from pam_controller.period import ControlPeriod
    from pam_interfaces.cdr import JointStateDecoder, JointStateEncoder, PressureDecoder, PressureEncoder
    from pam_interfaces.layout import DesiredTrajectory
    from pam_interfaces.runtime.command_guard import CommandGuard
    from pam_interfaces.runtime.guard_io import offer_bytes
    from pam_interfaces.runtime.trajectory_buffer import TrajectoryBuffer
    from pam_sim.plant_period import PlantPeriod
    from pam_sim.reference import reference_path
    from pam_sim.scenario import load_scenario

    scenario = load_scenario(config)
    plant, controller = scenario.build_plant(), scenario.build_controller()
    n = scenario.dof
    names = [f"joint{i + 1}" for i in range(n)]
    dt = scenario.settings.period
    step = ControlPeriod(controller, dt, scenario.control.limits, scenario.control.split)
    guard = CommandGuard(n, 0.0, 1e7, controller.model.p0, watchdog_timeout_s=1e9)
    encode_state, decode_state = JointStateEncoder(names), JointStateDecoder(names)
    encode_pressures, decode_pressures = PressureEncoder(n), PressureDecoder(n)
    run = PlantPeriod(plant, plant.initial_state(scenario.q0, scenario.qd0, controller.model.p0))
    run.command[...] = controller.model.p0
    run.feedback()
    times = np.arange(steps + 1) * dt
    buffer = TrajectoryBuffer(n)
    buffer.add(DesiredTrajectory(0.0, times, *reference_path(scenario.reference, times)), 0.0)
    start = cpu = 0.0
    for k in range(steps + 1):
        if k == 1:  # step 0 warms the caches
            start, cpu = time.perf_counter(), time.process_time()
        sec, nanosec = divmod(k * round(dt * 1e9), 1_000_000_000)
        _, values = decode_state.accepted(encode_state(run.q, run.qd, run.torques, sec, nanosec))  # controller
        step.measured(values)
        buffer.sample_into(k * dt, step.reference)
        step()
        offer_bytes(guard, decode_pressures, encode_pressures(step.pressures), float(k))  # simulator node
        run.command[...] = guard.output(float(k))
        run.hold(k * dt, dt, scenario.settings.substeps)
        run.feedback()
        encode_pressures(run.pressures)
    return (time.perf_counter() - start) / steps, (time.process_time() - cpu) / steps


def lockstep_run(config: Path, duration_s: float, sim: dict, env: dict | None = None) -> tuple[float, float]:
    """One lockstep run of ``duration_s`` simulated seconds with extra simulator parameters ``sim``.

    (steps/s, median of the simulator's full 1 s windows; graph CPU [s] per step).

    Raises
    ------
    SystemExit
        If the run gave fewer than :data:`MIN_WINDOWS` full windows (too short to measure).
    """
    from pam_sim.scenario import load_scenario

    reports, cpu_s = run_graph(config, "lockstep", duration_s, {"sim_node": {"watchdog_timeout_s": 2.0, **sim}},
                               timeout_s=60 + 20 * duration_s, env=env)
    rates = [number(r, "steps_per_s") for r in reports["simulator"] if r.get("self_paced") == "false"]
    steady = rates[1:-1]  # the first and last windows are partial
    if len(steady) < MIN_WINDOWS:
        raise SystemExit(f"bench_ros.py: the lockstep run gave {len(steady)} full 1 s diagnostics window(s), "
                         f"too short to measure; raise --lockstep-s (now {duration_s:g})")
    steps = round(duration_s * load_scenario(config).settings.rate_hz)  # the run's, when it finishes
    return statistics.median(steady), cpu_s / steps


def alternate(name: str, runs: int, first: tuple[float, float], a, b) -> None:
    """Run ``runs`` more lockstep runs of ``b`` alternated with ``runs`` of ``a`` (``first`` is one of a's).

    Medians of steps/s and graph CPU per step, and the ratios b/a.
    """
    results: dict[str, list[tuple[float, float]]] = {"a": [first], "b": []}
    for i in range(2 * runs):
        side = "b" if i % 2 == 0 else "a"
        results[side].append((b if side == "b" else a)())
    (rate_a, cpu_a), (rate_b, cpu_b) = ((statistics.median(r for r, _ in v), statistics.median(c for _, c in v))
                                        for v in (results["a"], results["b"]))
    n = f"(median of {len(results['a'])} / {len(results['b'])})"
    print(f"BENCH ros.{name}_a_steps_per_s {rate_a:.6g} steps/s {n}")
    print(f"BENCH ros.{name}_b_steps_per_s {rate_b:.6g} steps/s {n}")
    print(f"BENCH ros.{name}_a_graph_cpu_us_per_step {cpu_a * 1e6:.6g} us/step")
    print(f"BENCH ros.{name}_b_graph_cpu_us_per_step {cpu_b * 1e6:.6g} us/step")
    print(f"BENCH ros.{name}_a_over_b {rate_a / rate_b:.4g} ratio (steps/s)")
    print(f"BENCH ros.{name}_a_over_b_cpu {cpu_a / cpu_b:.4g} ratio (graph CPU per step)")


def cold_start_s(config: Path, timeout_s: float = 30.0) -> dict[str, float]:
    """Seconds from starting each node's process to its first message, one node at a time.

    sim_node its first joint_states (lockstep); controller_node its first pressure_commands, in
    answer to the joint_states this process publishes every 10 ms (stamps advancing; with
    ``trajectory_wait_s`` 0 it answers without a trajectory by holding position, the same step);
    trajectory_node its first desired_trajectory (with a /clock from this process: it plans from its first
    simulation time). NaN where none came within ``timeout_s`` or the
    process ended first (no wait for a node that died).
    """
    from builtin_interfaces.msg import Time
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import JointTrajectory

    from pam_interfaces import topics
    from pam_interfaces.layout import pack_joint_state
    from pam_interfaces.qos import publisher_qos, qos_for
    from pam_sim.graph.bringup import node_commands, node_environment, stop_all
    from pam_sim.scenario import load_scenario

    rclpy.init()
    node = rclpy.create_node("bench_cold_start")
    first: dict[str, float] = {}
    watch = {"sim_node": (JointState, topics.JOINT_STATES),
             "controller_node": (Float64MultiArray, topics.PRESSURE_COMMANDS),
             "trajectory_node": (JointTrajectory, topics.DESIRED_TRAJECTORY)}
    current = {"name": ""}

    def seen(name: str, msg) -> None:
        # the simulator's first state is t_0 = 0: a state this process published for the controller
        # (stamped from one period on) that arrives late is not it
        t_0 = name != "sim_node" or (msg.header.stamp.sec, msg.header.stamp.nanosec) == (0, 0)
        if current["name"] == name and t_0:
            first.setdefault(name, time.perf_counter())

    for name, (kind, topic) in watch.items():
        node.create_subscription(kind, topic, lambda msg, name=name: seen(name, msg), qos_for(topic).to_rclpy())
    states = node.create_publisher(JointState, topics.JOINT_STATES, publisher_qos(topics.JOINT_STATES).to_rclpy())
    clock = node.create_publisher(Clock, topics.CLOCK, qos_for(topics.CLOCK).to_rclpy())
    scenario = load_scenario(config)
    names = [f"joint{i + 1}" for i in range(scenario.dof)]
    sent = {"count": 0}

    def stimulate() -> None:  # the controller's input, while the controller is the node under test
        if current["name"] == "controller_node":
            sent["count"] += 1
            stamp = sent["count"] * scenario.settings.period
            states.publish(pack_joint_state(names, scenario.q0, [0.0] * scenario.dof, None, stamp))
        elif current["name"] == "trajectory_node":  # a use_sim_time trajectory node plans from its first /clock
            clock.publish(Clock(clock=Time(nanosec=10_000_000)))

    node.create_timer(0.01, stimulate)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    out = {}
    try:
        for cmd in node_commands(config, "lockstep", 1.0, {"controller_node": {"trajectory_wait_s": 0.0}}):
            if cmd.name not in watch:
                continue
            current["name"] = cmd.name
            start = time.perf_counter()
            procs = {cmd.name: subprocess.Popen(cmd.argv, env=node_environment(), stdout=subprocess.DEVNULL,
                                                stderr=subprocess.DEVNULL)}
            try:
                while (cmd.name not in first and time.perf_counter() - start < timeout_s
                       and procs[cmd.name].poll() is None):
                    executor.spin_once(timeout_sec=0.01)
            finally:
                stop_all(procs)
            out[cmd.name] = first.get(cmd.name, float("nan")) - start
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return out


def lockstep_figures(args: argparse.Namespace, compute: float) -> None:
    """Cold starts, the probes, the lockstep run and its ratios, ``--clock-ab`` and ``--ab``."""
    for name, seconds in cold_start_s(args.config).items():
        print(f"BENCH ros.cold_start_{name}_s {seconds:.4g} s (process start to first message; target <= 2)")

    rtt = ping_pong(args.round_trips)
    ceiling = 1.0 / (1.0 + compute * rtt)
    probe = ping_pong(args.round_trips, busy_s=compute)
    print(f"BENCH ros.pingpong_round_trips_per_s {rtt:.6g} round trips/s")
    print(f"BENCH ros.probe_lockstep_steps_per_s {probe:.6g} steps/s (minimal rclpy, the step's compute busy-waited)")
    print(f"BENCH ros.probe_lockstep_over_ceiling {probe / rtt / ceiling:.4g} ratio")
    print(f"BENCH ros.probe_overhead_us_per_step {(1 / probe - 1 / rtt - compute) * 1e6:.4g} us/step")

    lockstep, cpu = lockstep_run(args.config, args.lockstep_s, {})
    print(f"BENCH ros.lockstep_steps_per_s {lockstep:.6g} steps/s")
    print(f"BENCH ros.lockstep_over_pingpong {lockstep / rtt:.4g} ratio (target >= 0.8)")
    print(f"BENCH ros.lockstep_over_pingpong_ceiling {ceiling:.4g} ratio (compute-bound limit)")
    print(f"BENCH ros.lockstep_over_ceiling {lockstep / rtt / ceiling:.4g} ratio (target >= 0.93)")
    print(f"BENCH ros.lockstep_overhead_us_per_step {(1 / lockstep - 1 / rtt - compute) * 1e6:.4g} us/step "
          "(step - round trip - compute; target <= 15)")
    print(f"BENCH ros.lockstep_graph_cpu_us_per_step {cpu * 1e6:.6g} us/step (three node processes, start-up included)")
    if args.clock_ab:
        from pam_sim.scenario import load_scenario

        every_step = {"clock_rate_hz": load_scenario(args.config).settings.rate_hz}
        alternate("lockstep_clock_default_vs_every_step", args.clock_ab, (lockstep, cpu),
                  lambda: lockstep_run(args.config, args.lockstep_s, {}),
                  lambda: lockstep_run(args.config, args.lockstep_s, every_step))
    if args.ab:
        env, config = tree_environment(args.ab.resolve()), tree_config(args.ab.resolve(), args.config)
        alternate("lockstep_this_vs_tree", args.ab_runs, (lockstep, cpu),
                  lambda: lockstep_run(args.config, args.lockstep_s, {}),
                  lambda: lockstep_run(config, args.lockstep_s, {}, env))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", type=Path, default=ROOT / "config" / "paper.yaml")
    parser.add_argument("--round-trips", type=int, default=5000)
    parser.add_argument("--lockstep-s", type=float, default=30.0, help="simulated seconds of the lockstep run")
    parser.add_argument("--jitter-rate", type=float, default=1000.0, help="realtime control rate [Hz]")
    parser.add_argument("--jitter-s", type=float, default=60.0, help="realtime run length [s]")
    parser.add_argument("--realtime-priority", type=int, default=0,
                        help="realtime_priority of the three nodes in the realtime run (SCHED_FIFO 1-99; 0 = normal)")
    parser.add_argument("--rig-priority", type=int, default=50, metavar="P",
                        help="then the realtime run again with the three nodes and the minimal loop at SCHED_FIFO P, "
                             "as a valve rig runs them, where the system grants it (default 50; 0: no such run)")
    parser.add_argument("--no-record", action="store_true", help="no `pam-arm record` beside the realtime graph")
    parser.add_argument("--compute-only", action="store_true", help="only the compute per lockstep step (no DDS)")
    parser.add_argument("--clock-ab", type=int, default=0, metavar="R",
                        help="R more lockstep runs with /clock at every step, alternated with R at the default "
                             "clock_rate_hz (ratios of steps/s and graph CPU per step)")
    parser.add_argument("--ab", type=Path, metavar="TREE",
                        help="another pam_arm source tree: --ab-runs lockstep runs of its nodes alternated with "
                             "as many of this tree's (ratios of steps/s and graph CPU per step)")
    parser.add_argument("--ab-runs", type=int, default=2, metavar="R")
    parser.add_argument("--skip-realtime", action="store_true", help="no realtime run and no minimal loop")
    parser.add_argument("--skip-lockstep", action="store_true", help="no cold starts, probes or lockstep runs")
    args = parser.parse_args()
    from pam_interfaces.params import MAX_PRIORITY
    from pam_interfaces.runtime.discovery import use_discovery_profile

    use_discovery_profile(claim_id=False)  # the nodes' discovery periods for this process's own contexts too
    if args.clock_ab < 0 or args.ab_runs < 1:
        parser.error("--clock-ab must be >= 0 and --ab-runs >= 1")
    if not 0 <= args.rig_priority <= MAX_PRIORITY:
        parser.error(f"--rig-priority must be 0-{MAX_PRIORITY}, got {args.rig_priority}")
    compute, compute_cpu = step_compute_s(args.config)
    print(f"BENCH ros.lockstep_compute_us_per_step {compute * 1e6:.6g} us/step (wall, no DDS; target <= 15)")
    print(f"BENCH ros.lockstep_compute_cpu_us_per_step {compute_cpu * 1e6:.6g} us/step (CPU time, no DDS)")
    if args.compute_only:
        return 0
    if not args.skip_lockstep:
        lockstep_figures(args, compute)
    if not args.skip_realtime:
        latencies = estop_latency_s(args.config, args.jitter_rate)
        worst = max(latencies) * 1e3 if latencies else float("nan")
        print(f"BENCH ros.estop_latency_max_ms {worst:.4g} ms (request to the first 0 Pa, {len(latencies)} e-stops "
              f"at {args.jitter_rate:g} Hz; promise <= 20)")
        realtime(args)
        if args.rig_priority and args.rig_priority != args.realtime_priority:
            granted, message = fifo_granted(args.rig_priority)
            if granted:
                realtime(argparse.Namespace(**{**vars(args), "realtime_priority": args.rig_priority, "ab": None}),
                         f"fifo{args.rig_priority}_")
            else:
                print(f"bench_ros.py: no rig-priority run: {message}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
