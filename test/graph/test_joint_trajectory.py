"""Commanding the arm from outside: joint_trajectory goals to ``pam-arm up`` over loopback DDS.

* an independent client (test/graph/jtc_client.py: rclpy and trajectory_msgs only, no pam_arm
  import) sends three goals; the arm reaches each within tolerance by the time asked plus the
  fixed-time bound T_max of its gains, and stays there until the next goal, in lockstep and in
  realtime;
* a barrage of malformed goals leaves the trajectory node running, each refusal counted on
  /diagnostics, and the plan unchanged (the streamed samples are the config's reference);
* the simulator publishes robot_description (transient local: a late subscriber gets it).
Each test runs one graph (three node processes) and the client; every wait is bounded.
"""
import json
import math
import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
import yaml

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from graph_harness import RECORDED_SHARE, START_TIMEOUT_S, stamped  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from pam_controller.fixed_time import fixed_time_bound  # noqa: E402
from pam_interfaces import topics  # noqa: E402
from pam_interfaces.layout import seconds_to_duration, unpack_desired  # noqa: E402
from pam_interfaces.qos import qos_for  # noqa: E402
from pam_model.config import load_valid_config  # noqa: E402
from pam_sim.description import robot_description  # noqa: E402
from pam_sim.graph.bringup import node_environment, stop_all  # noqa: E402
from pam_sim.scenario import load_scenario  # noqa: E402

pytestmark = pytest.mark.ros

RIG = Path(__file__).resolve().parents[2] / "config" / "rig.yaml"
PAPER = RIG.with_name("paper.yaml")
CLIENT = Path(__file__).resolve().parent / "jtc_client.py"
NAMES = ["joint1", "joint2"]
GOALS = [  # at [s] after the client starts, names in any order, rest-to-rest in `duration` [s]
    {"at": 0.5, "names": NAMES, "positions": [0.4, -0.2], "duration": 1.5},
    {"at": 5.0, "names": NAMES[::-1], "positions": [0.3, -0.3], "duration": 1.5},
    {"at": 9.5, "names": NAMES, "positions": [0.0, 0.0], "duration": 1.0},
]
TOLERANCE_RAD = 0.02
REALTIME_TOLERANCE_RAD = 0.05
"""Realtime: the widened boundary layer (φ_c = 1 rad/s) leaves a steady error (measured 0.025-0.035 rad)."""
REALTIME_RATE_HZ = 200.0
HOLD_S = 4.5
"""Each goal is judged until the next one is sent (or this long for the last)."""


def realtime_config(tmp_path):
    """Return the paper's arm at 200 Hz with the boundary layer widened to 1 rad/s.

    The realtime graph's loop has a period of delay plus transport jitter (test_ros_graph's realtime
    test explains the choice), which the rig's high gains (k = 53/s) do not tolerate.
    """
    cfg = yaml.safe_load(PAPER.read_text())
    cfg["simulation"]["rate_hz"] = REALTIME_RATE_HZ
    cfg["controller"]["gains"]["phi_c"] = 1.0
    path = tmp_path / "rig_realtime.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def start_up(tmp_path, mode, duration_s, config=RIG):
    log = open(tmp_path / "up.log", "w")
    proc = subprocess.Popen([sys.executable, "-m", "pam_sim.cli", "up", "--config", str(config), "--mode", mode,
                             "--duration", str(duration_s)], env=node_environment(dict(os.environ)),
                            stdout=log, stderr=subprocess.STDOUT)
    log.close()
    return proc


def trajectory_status(diagnostics):
    """{key: value} of the last trajectory-node status."""
    for _, msg in reversed(diagnostics):
        for status in msg.status:
            if status.name.endswith(": trajectory"):
                return {kv.key: kv.value for kv in status.values}
    return {}


def run_client(tmp_path, sim_time):
    argv = [sys.executable, str(CLIENT), json.dumps(GOALS)] + (["--sim-time"] if sim_time else [])
    env = node_environment(dict(os.environ))
    env.pop("PYTHONPATH", None)
    return subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            cwd=tmp_path)


def assert_goals_reached(states, sent, up_log, config=RIG, tolerance=TOLERANCE_RAD):
    """Every goal: |q − goal| ≤ tolerance from sent + duration + T_max until the next goal."""
    t, q = stamped(states)
    gains = load_scenario(config).control.gains
    settle = float(np.max(fixed_time_bound(gains.c1, gains.c2, gains.k1, gains.k2)))
    for i, goal in enumerate(GOALS):
        target = np.array([dict(zip(goal["names"], goal["positions"]))[n] for n in NAMES])
        begin = sent[i] + goal["duration"] + settle
        end = sent[i + 1] if i + 1 < len(GOALS) else sent[i] + HOLD_S
        window = (t >= begin) & (t < end)
        assert window.sum() > 10, f"goal {i}: only {window.sum()} states in [{begin:.3f}, {end:.3f}) s\n{up_log()}"
        worst = np.abs(q[window] - target).max(axis=0)
        print(f"goal {i} {goal['positions']}: max |q - goal| {np.round(worst, 4).tolist()} rad from "
              f"{goal['duration']:g} s + T_max {settle:.3f} s after it was sent")
        assert np.all(worst <= tolerance), f"goal {i} not held within {tolerance} rad: {worst}"


def malformed():
    """(label, message) of goals the trajectory node must refuse."""
    def goal(names, positions, times, velocities=None, accelerations=None):
        return JointTrajectory(joint_names=names, points=[
            JointTrajectoryPoint(positions=p, velocities=velocities or [], accelerations=accelerations or [],
                                 time_from_start=seconds_to_duration(t)) for p, t in zip(positions, times)])
    return [
        ("wrong name", goal(["joint1", "wrist"], [[0.1, 0.1]], [1.0])),
        ("duplicate name", goal(["joint1", "joint1"], [[0.1, 0.1]], [1.0])),
        ("NaN", goal(NAMES, [[math.nan, 0.1]], [1.0])),
        ("Inf", goal(NAMES, [[0.1, math.inf]], [1.0])),
        ("decreasing times", goal(NAMES, [[0.1, 0.1], [0.2, 0.1]], [2.0, 1.0])),
        ("out of stop", goal(NAMES, [[0.1, 3.0]], [1.0])),
        ("short positions", goal(NAMES, [[0.1]], [1.0])),
        ("accelerations only", goal(NAMES, [[0.1, 0.1]], [1.0], accelerations=[0.0, 0.0])),
        ("missing joint", goal(["joint2"], [[0.1]], [1.0])),
        ("unreachable torque", goal(NAMES, [[0.3, 0.0]], [1.0], velocities=[0.0, 0.0], accelerations=[900.0, 0.0])),
    ]


def test_an_independent_client_commands_the_arm_in_lockstep_and_a_barrage_changes_nothing(tmp_path, probe):
    states = probe.record(JointState, topics.JOINT_STATES)
    diagnostics = probe.record(DiagnosticArray, topics.DIAGNOSTICS)
    plan = probe.record(JointTrajectory, topics.DESIRED_TRAJECTORY, qos_for(topics.DESIRED_TRAJECTORY).to_rclpy())
    # simulation time runs as fast as the graph computes: 60 s leaves the barrage (wall time) and the
    # client's goals (11.5 s of simulation time after it starts) room however fast lockstep runs
    up = start_up(tmp_path, "lockstep", 60.0)
    procs = {"up": up}
    try:
        bad = probe.publisher(JointTrajectory, topics.JOINT_TRAJECTORY)
        assert probe.spin_until(lambda: bad.get_subscription_count() > 0 and states, START_TIMEOUT_S), \
            (tmp_path / "up.log").read_text()
        barrage = malformed() * 10
        for i, (label, message) in enumerate(barrage):  # one at a time: the topic's history is 10 deep
            bad.publish(message)
            assert probe.spin_until(lambda: trajectory_status(diagnostics).get("goals_refused") == str(i + 1),
                                    START_TIMEOUT_S), (label, trajectory_status(diagnostics))
        status = trajectory_status(diagnostics)
        assert status["goals_accepted"] == "0" and status["last_refusal"], status
        client = procs["client"] = run_client(tmp_path, sim_time=True)
        # spin while the client runs: lockstep outpaces the wall clock, and a reader not taken from
        # holds 5000 joint_states (5 s of simulation time at 1 kHz), and the rest is lost
        assert probe.spin_until(lambda: client.poll() is not None, 600), "the client did not finish"
        out = client.stdout.read()
        assert client.returncode == 0, out
        sent = [float(line.split()[2]) for line in out.splitlines() if line.startswith("SENT")]
        assert len(sent) == len(GOALS), out
        assert probe.spin_until(lambda: up.poll() is not None, 600), "pam-arm up did not end its duration"
        assert up.returncode == 0, (tmp_path / "up.log").read_text()[-2000:]
        assert trajectory_status(diagnostics)["goals_accepted"] == str(len(GOALS))
        assert_goals_reached(states, sent, lambda: (tmp_path / "up.log").read_text()[-2000:])
        # the plan before the first goal is the configured reference, sample for sample
        scenario = load_scenario(RIG)
        period = 1.0 / scenario.settings.rate_hz
        checked = 0
        for _, msg in plan:
            d = unpack_desired(msg, NAMES)
            for ti, qi, qdi in zip(d.stamp_s + d.t, d.q, d.qd):
                if ti < sent[0] - 0.1:
                    expected = scenario.reference(round(ti / period) * period)
                    assert np.array_equal(qi, expected.q) and np.array_equal(qdi, expected.qd), ti
                    checked += 1
        assert checked > 100, f"only {checked} samples before the first goal"
    finally:
        stop_all(procs)


def test_an_independent_client_commands_the_arm_in_realtime(tmp_path, probe):
    states = probe.record(JointState, topics.JOINT_STATES)
    up = start_up(tmp_path, "realtime", 0.0, realtime_config(tmp_path))
    procs = {"up": up}
    try:
        assert probe.spin_until(lambda: states, START_TIMEOUT_S), (tmp_path / "up.log").read_text()
        client = procs["client"] = run_client(tmp_path, sim_time=False)
        out, _ = client.communicate(timeout=120)
        assert client.returncode == 0, out
        sent = [float(line.split()[2]) for line in out.splitlines() if line.startswith("SENT")]
        probe.spin_for(HOLD_S + 0.5)
        assert up.poll() is None, (tmp_path / "up.log").read_text()[-2000:]
        assert_goals_reached(states, sent, lambda: (tmp_path / "up.log").read_text()[-2000:],
                             realtime_config(tmp_path), REALTIME_TOLERANCE_RAD)
    finally:
        stop_all(procs)


def test_the_simulator_publishes_the_robot_description_transient_local(tmp_path, probe):
    states = probe.record(JointState, topics.JOINT_STATES)
    up = start_up(tmp_path, "lockstep", 0.0)
    try:
        assert probe.spin_until(lambda: states, START_TIMEOUT_S), (tmp_path / "up.log").read_text()
        # subscribed after the simulator published it once: transient local delivers it anyway
        got = probe.record(String, topics.ROBOT_DESCRIPTION, qos_for(topics.ROBOT_DESCRIPTION).to_rclpy())
        assert probe.spin_until(lambda: got, START_TIMEOUT_S), (tmp_path / "up.log").read_text()
        assert got[0][1].data == robot_description(load_valid_config(RIG), NAMES, str(RIG))
    finally:
        stop_all({"up": up})


def test_a_stamped_goal_gives_the_offline_run_in_lockstep(tmp_path, probe):
    """Lockstep determinism with a goal.

    A goal stamped at simulation time 1.5 s gives, sample for sample, the offline sampled-data
    loop whose reference is the same plan (1e-9 rad).
    """
    import dataclasses

    from graph_harness import Graph, node_parameters

    from pam_controller.valves import PressureLimits
    from pam_sim.commanded import CommandedPlan, Envelope, goal_from_message

    duration = 4.0
    names = NAMES
    goal = JointTrajectory(joint_names=names, points=[JointTrajectoryPoint(
        positions=[0.4, -0.2], velocities=[0.0, 0.0], accelerations=[0.0, 0.0],
        time_from_start=seconds_to_duration(1.0))])
    goal.header.stamp.sec, goal.header.stamp.nanosec = 1, 500_000_000
    graph = Graph(tmp_path)
    states = probe.record(JointState, topics.JOINT_STATES)
    diagnostics = probe.record(DiagnosticArray, topics.DIAGNOSTICS)
    try:
        graph.start("trajectory_node", config_file=str(RIG), use_sim_time=True)
        pub = probe.publisher(JointTrajectory, topics.JOINT_TRAJECTORY)
        assert probe.spin_until(lambda: pub.get_subscription_count() > 0, START_TIMEOUT_S), \
            graph.output("trajectory_node")
        pub.publish(goal)
        assert probe.spin_until(lambda: trajectory_status(diagnostics).get("goals_accepted") == "1", START_TIMEOUT_S)
        graph.start("controller_node", config_file=str(RIG), trajectory_wait_s=60.0)
        graph.start("sim_node", config_file=str(RIG), mode="lockstep", duration_s=duration, watchdog_timeout_s=5.0)
        assert probe.spin_until(lambda: graph.procs["sim_node"].poll() is not None, 600), "lockstep run did not end"
        assert graph.procs["sim_node"].returncode == 0, graph.output("sim_node")
        assert "no longer deterministic" not in graph.output("sim_node"), graph.output("sim_node")[-1500:]
        assert probe.spin_until(lambda: stamped(states[-1:])[0][0] == pytest.approx(duration), 30.0)
    finally:
        graph.stop()
    p = node_parameters(RIG)
    scenario = load_scenario(RIG).replace(limits=PressureLimits(p["p_min_pa"], p["p_max_pa"]), duration_s=duration)
    plan = CommandedPlan(scenario.reference, names, scenario.joint_limits,
                         Envelope(scenario.control.manipulator, *scenario.valve_range), 1.0 / scenario.settings.rate_hz)
    plan.offer(goal_from_message(goal), 1.5, 0.0)
    offline = dataclasses.replace(scenario, reference=plan).run()
    t, q = stamped(states)
    k = np.rint(t * scenario.settings.rate_hz).astype(int)
    assert len(t) >= RECORDED_SHARE * len(offline.t) and t[-1] == pytest.approx(duration)
    deviation = np.abs(q - offline.q_measured[k]).max()
    print(f"stamped goal, lockstep vs offline: max |dq| = {deviation:.3g} rad over {len(t)} stamps; "
          f"|q(4 s) - goal| = {np.abs(offline.q[-1] - [0.4, -0.2]).max():.3g} rad")
    assert deviation <= 1e-9
    assert np.abs(offline.q[-1] - [0.4, -0.2]).max() < TOLERANCE_RAD  # the goal did change the run
