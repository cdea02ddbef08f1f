#!/usr/bin/env python3
"""ROS 2 node-suite figures: lockstep control steps/s against a bare rclpy ping-pong measured in
the same run, and realtime-mode period jitter.

    python bench/bench_ros.py [--config FILE] [--round-trips N] [--lockstep-s S]
                              [--jitter-rate HZ] [--jitter-s S] [--realtime-priority N] [--compute-only]
                              [--clock-ab R]

1. ping-pong: this process publishes a ``JointState`` on ``bench_ping``, an echo process (this
   script with ``--echo``) answers with a ``Float64MultiArray`` on ``bench_pong`` (the loop's
   message types and QoS, ``SingleThreadedExecutor`` on both sides); round trips per second.
2. lockstep: trajectory, controller and simulator nodes (``pam-arm up``'s command lines) on the
   paper configuration; control steps per second from the simulator's ``/diagnostics``
   (median of its 1 s windows), the ratio to the ping-pong (target >= 0.8), and, measured in
   this process without DDS, the compute a step needs (controller step, pressure split, RK4,
   message packing), which bounds the ratio from above: 1 / (1 + compute · pingpong rate);
   and the CPU time the three node processes used per step (start-up included). With
   ``--clock-ab R``, R more runs with ``/clock`` at every step alternate with R at the
   simulator's default ``clock_rate_hz`` (the default run counts as one of them).
3. cold start: each node's process start to its first message (target <= 2 s); the controller's
   first message is its answer to a ``joint_states`` this process publishes.
4. realtime: the same graph in realtime mode at ``--jitter-rate`` (default 500 Hz) for
   ``--jitter-s`` (default 60 s); p50/p99/max of |tick interval − period| of the simulator's
   steady-clock timer (its own ring buffer, reported on ``/diagnostics``), and lost periods;
   ``--realtime-priority`` gives the three nodes that ``realtime_priority`` (docs/nodes.md).

Prints ``BENCH name value unit`` lines (bench/README.md); never fails on a timing. DDS stays on
loopback: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` is forced before rclpy is imported and
every child inherits it and this process's ``ROS_DOMAIN_ID``.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
for _var in ("ROS_STATIC_PEERS", "ROS_DISCOVERY_SERVER"):
    os.environ.pop(_var, None)
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))

ROOT = Path(__file__).resolve().parent.parent
PING, PONG = "bench_ping", "bench_pong"


def control_qos():
    from pam_interfaces import topics
    from pam_interfaces.qos import qos_for

    return qos_for(topics.JOINT_STATES).to_rclpy()


def echo() -> int:
    """The far side of the ping-pong: answer every ping with a pong."""
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    rclpy.init()
    node = rclpy.create_node("bench_echo")
    pub = node.create_publisher(Float64MultiArray, PONG, control_qos())
    pong = Float64MultiArray(data=[3e5] * 4)
    node.create_subscription(JointState, PING, lambda m: pub.publish(pong), control_qos())
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def ping_pong(round_trips: int) -> float:
    """Round trips per second between this process and an echo process."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    proc = subprocess.Popen([sys.executable, __file__, "--echo"], env=dict(os.environ))
    rclpy.init()
    node = rclpy.create_node("bench_ping")
    pub = node.create_publisher(JointState, PING, control_qos())
    ping = JointState(name=["joint1", "joint2"], position=[0.1, 0.2], velocity=[0.0, 0.0])
    warmup, count, marks = 200, [0], {}

    def on_pong(_msg):
        count[0] += 1
        if count[0] in (warmup, warmup + round_trips):
            marks[count[0]] = time.perf_counter()
        if count[0] < warmup + round_trips:
            pub.publish(ping)

    node.create_subscription(Float64MultiArray, PONG, on_pong, control_qos())
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        deadline = time.monotonic() + 60
        while (pub.get_subscription_count() == 0 or node.count_publishers(PONG) == 0) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        time.sleep(0.5)  # let discovery settle in both directions
        pub.publish(ping)
        while count[0] < warmup + round_trips and time.monotonic() < deadline + 120:
            executor.spin_once(timeout_sec=1.0)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        proc.terminate()
        proc.wait(timeout=10)
    if len(marks) < 2:
        return float("nan")
    return round_trips / (marks[warmup + round_trips] - marks[warmup])


def step_compute_s(config: Path, steps: int = 2000) -> tuple[float, float]:
    """(wall, CPU) seconds of compute per lockstep step without DDS: the calls the two nodes make
    per step (pack/unpack and validation of both messages, the guard, the shared ``command`` and
    ``hold``, the simulator's feedback). On a loaded machine the CPU time is the compute itself,
    the wall time adds the waits for a core."""
    from pam_controller.command import command
    from pam_interfaces.command_guard import CommandGuard
    from pam_interfaces.layout import pack_joint_state, pack_pressures, seconds_to_time, unpack_joint_state
    from pam_interfaces.guard_io import offer_message
    from pam_sim.scenario import load_scenario

    scenario = load_scenario(config)
    plant, controller = scenario.build_plant(), scenario.build_controller()
    names = [f"joint{i + 1}" for i in range(scenario.dof)]
    limits = scenario.control.limits
    guard = CommandGuard(scenario.dof, 0.0, 1e7, controller.model.p0, watchdog_timeout_s=1e9)
    x = plant.initial_state(scenario.q0, scenario.qd0, controller.model.p0)
    dt = scenario.settings.period
    _, torque = plant.feedback(x, controller.model.p0)
    state_msg = command_msg = pressure_msg = None  # refilled every step, as the nodes do
    start = cpu = 0.0
    for k in range(steps + 1):
        if k == 1:  # step 0 imports the message types
            start, cpu = time.perf_counter(), time.process_time()
        q, qd, _ = plant.split(x)
        state_msg = pack_joint_state(names, q, qd, torque, seconds_to_time(k * dt), out=state_msg)
        state = unpack_joint_state(state_msg, names)
        cmd = command(controller, state.q, state.qd, scenario.reference(k * dt), dt, limits)
        command_msg = pack_pressures(cmd.pressures, command_msg)
        offer_message(guard, command_msg, float(k))
        held = guard.output(float(k))
        x = plant.hold(x, k * dt, held, dt, scenario.settings.substeps)
        pressures, torque = plant.feedback(x, held)
        pressure_msg = pack_pressures(pressures, pressure_msg)
    return (time.perf_counter() - start) / steps, (time.process_time() - cpu) / steps


def run_graph(config: Path, mode: str, duration_s: float, extra: dict, timeout_s: float) -> tuple[list, float]:
    """Run the three nodes until the simulator finishes: (the simulator's diagnostics values, CPU
    seconds the three node processes used, start-up included, from ``RUSAGE_CHILDREN``)."""
    import resource

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor

    from pam_interfaces import topics
    from pam_interfaces.qos import qos_for
    from pam_sim.graph.bringup import node_commands, node_environment, stop_all

    rclpy.init()
    node = rclpy.create_node("bench_listener")
    reports: list[dict[str, str]] = []

    def on_diag(msg):
        for status in msg.status:
            if status.name.endswith(": simulator"):
                reports.append({kv.key: kv.value for kv in status.values})

    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diag, qos_for(topics.DIAGNOSTICS).to_rclpy())
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    procs = {}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    try:
        for cmd in node_commands(config, mode, duration_s, extra):
            procs[cmd.name] = subprocess.Popen(cmd.argv, env=node_environment(), stdout=subprocess.DEVNULL,
                                               stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + timeout_s
        while procs["sim_node"].poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
    finally:
        stop_all(procs)  # waits for every process, so their CPU time is in RUSAGE_CHILDREN
        node.destroy_node()
        rclpy.try_shutdown()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return reports, (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)


def lockstep_run(config: Path, duration_s: float, sim: dict) -> tuple[float, float]:
    """One lockstep run of ``duration_s`` simulated seconds with extra simulator parameters
    ``sim``: (steps/s, median of the simulator's full 1 s windows; graph CPU [s] per step)."""
    from pam_sim.scenario import load_scenario

    reports, cpu_s = run_graph(config, "lockstep", duration_s, {"sim_node": {"watchdog_timeout_s": 2.0, **sim}},
                               timeout_s=60 + 20 * duration_s)
    rates = [number(r, "steps_per_s") for r in reports if r.get("self_paced") == "false"]
    steady = rates[1:-1] or rates  # the first and last windows are partial
    steps = round(duration_s * load_scenario(config).settings.rate_hz)  # the run's, when it finishes
    return (statistics.median(steady) if steady else float("nan")), cpu_s / steps


def cold_start_s(config: Path, timeout_s: float = 30.0) -> dict[str, float]:
    """Seconds from starting each node's process to its first message, one node at a time:
    sim_node its first joint_states (lockstep); controller_node its first pressure_commands, in
    answer to the joint_states this process publishes every 10 ms (stamps advancing; with
    ``trajectory_wait_s`` 0 it answers without a trajectory by holding position, the same
    step); trajectory_node its first desired_trajectory. NaN where none came within
    ``timeout_s`` or the process ended first (no wait for a node that died)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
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

    def seen(name: str) -> None:
        if current["name"] == name:
            first.setdefault(name, time.perf_counter())

    for name, (kind, topic) in watch.items():
        node.create_subscription(kind, topic, lambda _msg, name=name: seen(name), qos_for(topic).to_rclpy())
    states = node.create_publisher(JointState, topics.JOINT_STATES, publisher_qos(topics.JOINT_STATES).to_rclpy())
    scenario = load_scenario(config)
    names = [f"joint{i + 1}" for i in range(scenario.dof)]
    sent = {"count": 0}

    def stimulate() -> None:  # the controller's input, while the controller is the node under test
        if current["name"] == "controller_node":
            sent["count"] += 1
            stamp = sent["count"] * scenario.settings.period
            states.publish(pack_joint_state(names, scenario.q0, [0.0] * scenario.dof, None, stamp))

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


def clock_ab(args: argparse.Namespace, default_rate: float, default_cpu: float) -> None:
    """``--clock-ab R``: R more lockstep runs with ``/clock`` at every step (``clock_rate_hz`` =
    the control rate) alternated with R at the default rate; medians and their ratios."""
    from pam_sim.scenario import load_scenario

    every_step = {"clock_rate_hz": load_scenario(args.config).settings.rate_hz}
    runs: dict[str, list[tuple[float, float]]] = {"every_step": [], "default": [(default_rate, default_cpu)]}
    for i in range(2 * args.clock_ab):
        name = "every_step" if i % 2 == 0 else "default"
        runs[name].append(lockstep_run(args.config, args.lockstep_s, every_step if name == "every_step" else {}))
    (rate_e, cpu_e), (rate_d, cpu_d) = ((statistics.median(r for r, _ in v), statistics.median(c for _, c in v))
                                        for v in (runs["every_step"], runs["default"]))
    print(f"BENCH ros.lockstep_clock_every_step_steps_per_s {rate_e:.6g} steps/s (median of {len(runs['every_step'])})")
    print(f"BENCH ros.lockstep_clock_default_steps_per_s {rate_d:.6g} steps/s (median of {len(runs['default'])})")
    print(f"BENCH ros.lockstep_clock_default_over_every_step {rate_d / rate_e:.4g} ratio (steps/s)")
    print(f"BENCH ros.lockstep_clock_every_step_graph_cpu_us_per_step {cpu_e * 1e6:.6g} us/step")
    print(f"BENCH ros.lockstep_clock_default_graph_cpu_us_per_step {cpu_d * 1e6:.6g} us/step")
    print(f"BENCH ros.lockstep_clock_default_over_every_step_cpu {cpu_d / cpu_e:.4g} ratio (graph CPU per step)")


def number(report: dict, key: str) -> float:
    value = report.get(key, "")
    return float(value) if value not in ("", None) else float("nan")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--echo", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--config", type=Path, default=ROOT / "config" / "paper.yaml")
    parser.add_argument("--round-trips", type=int, default=5000)
    parser.add_argument("--lockstep-s", type=float, default=10.0, help="simulated seconds of the lockstep run")
    parser.add_argument("--jitter-rate", type=float, default=500.0, help="realtime control rate [Hz]")
    parser.add_argument("--jitter-s", type=float, default=60.0, help="realtime run length [s]")
    parser.add_argument("--realtime-priority", type=int, default=0,
                        help="realtime_priority of the three nodes in the realtime run (SCHED_FIFO 1-99; 0 = normal)")
    parser.add_argument("--compute-only", action="store_true", help="only the compute per lockstep step (no DDS)")
    parser.add_argument("--clock-ab", type=int, default=0, metavar="R",
                        help="R more lockstep runs with /clock at every step, alternated with R at the default "
                             "clock_rate_hz (ratios of steps/s and graph CPU per step)")
    args = parser.parse_args()
    if args.clock_ab < 0:
        parser.error("--clock-ab must be >= 0")
    if args.echo:
        return echo()
    compute, compute_cpu = step_compute_s(args.config)
    print(f"BENCH ros.lockstep_compute_us_per_step {compute * 1e6:.6g} us/step (wall, no DDS; target <= 120)")
    print(f"BENCH ros.lockstep_compute_cpu_us_per_step {compute_cpu * 1e6:.6g} us/step (CPU time, no DDS)")
    if args.compute_only:
        return 0
    for name, seconds in cold_start_s(args.config).items():
        print(f"BENCH ros.cold_start_{name}_s {seconds:.4g} s (process start to first message; target <= 2)")

    rtt = ping_pong(args.round_trips)
    print(f"BENCH ros.pingpong_round_trips_per_s {rtt:.6g} round trips/s")

    lockstep, cpu = lockstep_run(args.config, args.lockstep_s, {})
    print(f"BENCH ros.lockstep_steps_per_s {lockstep:.6g} steps/s")
    print(f"BENCH ros.lockstep_over_pingpong {lockstep / rtt:.4g} ratio (target >= 0.8)")
    print(f"BENCH ros.lockstep_over_pingpong_ceiling {1.0 / (1.0 + compute * rtt):.4g} ratio (compute-bound limit)")
    print(f"BENCH ros.lockstep_graph_cpu_us_per_step {cpu * 1e6:.6g} us/step (three node processes, start-up included)")
    if args.clock_ab:
        clock_ab(args, lockstep, cpu)

    reports, _ = run_graph(args.config, "realtime", args.jitter_s,
                        {name: {"control_rate_hz": args.jitter_rate, "realtime_priority": args.realtime_priority}
                         for name in ("sim_node", "controller_node", "trajectory_node")},
                        timeout_s=60 + 2 * args.jitter_s)
    last = reports[-1] if reports else {}
    print(f"BENCH ros.realtime_priority {args.realtime_priority} (SCHED_FIFO priority requested; 0 = normal)")
    print(f"BENCH ros.realtime_{args.jitter_rate:g}hz_jitter_p50_us {number(last, 'jitter_p50_us'):.6g} us")
    print(f"BENCH ros.realtime_{args.jitter_rate:g}hz_jitter_p99_us {number(last, 'jitter_p99_us'):.6g} us")
    print(f"BENCH ros.realtime_{args.jitter_rate:g}hz_jitter_max_us {number(last, 'jitter_max_us'):.6g} us")
    print(f"BENCH ros.realtime_{args.jitter_rate:g}hz_ticks {number(last, 'ticks'):.6g} ticks")
    print(f"BENCH ros.realtime_{args.jitter_rate:g}hz_lost_periods {number(last, 'lost_periods'):.6g} periods")
    return 0


if __name__ == "__main__":
    sys.exit(main())
