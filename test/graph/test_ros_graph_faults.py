"""The node suite over real DDS under faults.

E-stop and a dead controller, malformed messages, bad parameters, the valve driver's guard, and
`pam-arm up` stopping its nodes.
Each node is a subprocess (:mod:`graph_harness`); a probe node in the test process records topics,
publishes malformed messages and calls services.
"""
import math
import os
import signal
import subprocess
import time

import numpy as np
import pytest
import yaml

rclpy = pytest.importorskip("rclpy")

from builtin_interfaces.msg import Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from graph_harness import (  # noqa: E402
    PAPER,
    START_TIMEOUT_S,
    node_parameters,
    pam_arm_up,
    start_lockstep_graph,
)
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from pam_interfaces import topics  # noqa: E402
from pam_interfaces.layout import pack_desired, pack_pressures, unpack_pressures  # noqa: E402
from pam_interfaces.qos import qos_for  # noqa: E402
from pam_sim.graph.bringup import node_command, node_environment, stop_all  # noqa: E402

pytestmark = pytest.mark.ros


def first_of_final_run(messages, start, holds):
    """Return the index of the first message from ``start`` on after which every message satisfies ``holds``.

    len(messages) if the last one does not.
    """
    i = len(messages)
    while i > start and holds(np.array(messages[i - 1][1].data)):
        i -= 1
    return i


@pytest.mark.slow
def test_estop_latches_and_a_dead_controller_leads_to_the_safe_state(graph, probe):
    # Judged by message order, not by the probe's receive times: messages published before
    # the e-stop may still be queued in the probe when the service reply arrives. The guard
    # latches before the reply is sent, so from the first vented message on every message
    # must be vented; the receive-time bounds below only have to hold for a probe that keeps
    # up at all, and every wait is long: a machine this loaded (load average 20 on two
    # cores) stalls the lockstep loop past the watchdog while the controller is alive and
    # lets the self-paced simulator publish a few states per second.
    watchdog, bound, patience = 0.2, 5.0, 60.0
    p0 = node_parameters(PAPER)["p0_pa"]
    pressures = probe.record(Float64MultiArray, topics.MUSCLE_PRESSURES)
    diagnostics = probe.record(DiagnosticArray, topics.DIAGNOSTICS)
    start_lockstep_graph(graph, PAPER, watchdog_timeout_s=watchdog, safe_state="hold")
    assert probe.spin_until(lambda: len(pressures) > 300, START_TIMEOUT_S), graph.output("sim_node")
    # while running: gains change at run time with validation, start-up settings do not
    results = probe.set_parameters("controller_node", k2=1.5, c1=25.0, p0_pa=4e5)
    assert not results["k2"].successful and "k2" in results["k2"].reason
    assert results["c1"].successful
    assert not results["p0_pa"].successful  # read-only after start
    assert probe.spin_until(lambda: "c1 = 25.0" in graph.output("controller_node"), START_TIMEOUT_S)  # via a pipe

    def vented(v):
        return np.all(v == 0.0)

    def held(v):
        return np.all(v == p0)

    def first(since, holds):
        return next((i for i in range(since, len(pressures)) if holds(np.array(pressures[i][1].data))), None)

    # e-stop: vents and stays vented while the controller keeps commanding
    i_estop = len(pressures)
    assert probe.call("/sim_node/estop").success
    t_reply = time.monotonic()
    assert probe.spin_until(lambda: first(i_estop, vented) is not None, patience), "no vented message"
    i_vented = first(i_estop, vented)
    assert pressures[i_vented][0] - t_reply <= bound, f"vented {pressures[i_vented][0] - t_reply:.3f} s after"
    assert probe.spin_until(lambda: len(pressures) - i_vented > 50, patience), (
        "the simulator stopped advancing during the e-stop")
    assert all(vented(np.array(m.data)) for _, m in pressures[i_vented:]), "a command was applied during the e-stop"
    assert graph.alive("controller_node")
    assert probe.spin_until(lambda: any(s.message.startswith("estop") for _, a in diagnostics for s in a.status
                                        if s.name.endswith("command guard")), patience), (
        "e-stop not reported on /diagnostics")  # published at 1 Hz
    assert all(vented(np.array(m.data)) for _, m in pressures[i_vented:]), "a command was applied during the e-stop"
    # reset: the controller's commands are applied again
    i_reset = len(pressures)
    assert probe.call("/sim_node/reset").success
    assert probe.spin_until(lambda: first(i_reset, lambda v: np.any(v != 0.0) and not held(v)) is not None, patience)
    # kill the controller: the safe state (hold = P0 on every muscle) once the watchdog
    # expires, and it holds (judged from the last non-P0 message on: a stall before the kill
    # may have tripped the watchdog already, and the loop resumed).
    i_kill = len(pressures)
    t_kill = time.monotonic()
    graph.procs["controller_node"].send_signal(signal.SIGKILL)
    assert probe.spin_until(lambda: len(pressures) - first_of_final_run(pressures, i_kill, held) > 50, patience), (
        "the safe state did not hold")
    i_safe = first_of_final_run(pressures, i_kill, held)
    seen = pressures[i_safe][0] - t_kill
    assert seen <= watchdog + bound, (f"safe state seen {seen:.3f} s after the kill (message {i_safe - i_kill} of "
                                      f"{len(pressures) - i_kill})\n{graph.output('sim_node')[-800:]}")
    n_safe = len(pressures)
    assert probe.spin_until(lambda: len(pressures) > n_safe + 50, patience), "the simulator stopped advancing"
    assert first_of_final_run(pressures, i_kill, held) == i_safe, "the safe state did not hold"
    assert graph.alive("sim_node")


def bad_pressure_messages(n):
    good = pack_pressures(np.full((n, 2), 3e5))
    layout = good.layout
    wrong_labels = MultiArrayLayout(dim=[MultiArrayDimension(label="row", size=n, stride=2 * n),
                                         MultiArrayDimension(label="col", size=2, stride=2)])
    three = pack_pressures(np.full((n + 1, 2), 3e5))
    return [
        Float64MultiArray(layout=layout, data=[math.nan] * (2 * n)),
        Float64MultiArray(layout=layout, data=[math.inf] * (2 * n)),
        Float64MultiArray(layout=layout, data=[-math.inf] + [3e5] * (2 * n - 1)),
        Float64MultiArray(layout=layout, data=[3e5] * (2 * n - 1)),
        three,
        Float64MultiArray(data=[3e5] * (2 * n)),
        Float64MultiArray(layout=wrong_labels, data=[3e5] * (2 * n)),
        Float64MultiArray(),
        pack_pressures(np.full((n, 2), 1e9)),  # valid layout, beyond P_max: clamped
        pack_pressures(np.full((n, 2), -1e6)),  # below P_min: clamped
    ]


def bad_state_messages(names):
    n = len(names)
    ok = dict(name=list(names), position=[0.1] * n, velocity=[0.0] * n)
    return [
        JointState(**{**ok, "position": [math.nan] * n}),
        JointState(**{**ok, "velocity": [math.inf] * n}),
        JointState(**{**ok, "name": [f"x{i}" for i in range(n)]}),
        JointState(**{**ok, "name": [names[0]] * n}),
        JointState(**{**ok, "position": [0.1] * (n + 1)}),
        JointState(**{**ok, "velocity": []}),
        JointState(),
        JointState(**ok),  # well-formed but stamped 0: stale
    ]


def bad_trajectory_messages(names):
    n = len(names)
    good = pack_desired(names, [0.0, 0.1], np.zeros((2, n)), np.zeros((2, n)), np.zeros((2, n)), 1.0)
    nan = pack_desired(names, [0.0], np.zeros(n), np.zeros(n), np.zeros(n), 1.0)
    nan.points[0].positions = [math.nan] * n
    backwards = pack_desired(names, [0.0, 0.1], np.zeros((2, n)), np.zeros((2, n)), np.zeros((2, n)), 1.0)
    backwards.points[1].time_from_start = backwards.points[0].time_from_start
    short = pack_desired(names, [0.0], np.zeros(n), np.zeros(n), np.zeros(n), 1.0)
    short.points[0].accelerations = [0.0] * (n - 1)
    return [
        nan,
        backwards,
        short,
        JointTrajectory(header=good.header, joint_names=["elbow", "wrist"][:n] + ["x"] * max(0, n - 2),
                        points=good.points),
        JointTrajectory(header=good.header, joint_names=list(names), points=[]),
        JointTrajectory(header=good.header, joint_names=list(names), points=[JointTrajectoryPoint()]),
        JointTrajectory(),
    ]


@pytest.mark.slow
def test_malformed_message_barrage_kills_no_node_and_no_pressure_leaves_its_limits(graph, probe):
    p = node_parameters(PAPER)
    names = p["joint_names"]
    n = len(names)
    measured = probe.record(Float64MultiArray, topics.MUSCLE_PRESSURES)
    commanded = probe.record(Float64MultiArray, topics.PRESSURE_COMMANDS)
    states = probe.record(JointState, topics.JOINT_STATES)
    diagnostics = probe.record(DiagnosticArray, topics.DIAGNOSTICS)
    start_lockstep_graph(graph, PAPER, watchdog_timeout_s=0.5)
    graph.start("valve_driver", config_file=str(PAPER), control_rate_hz=200.0)
    assert probe.spin_until(lambda: len(states) > 200 and len(measured) > 400, START_TIMEOUT_S)
    barrage = [
        (probe.publisher(Float64MultiArray, topics.PRESSURE_COMMANDS), bad_pressure_messages(n)),
        (probe.publisher(JointState, topics.JOINT_STATES), bad_state_messages(names)),
        (probe.publisher(JointTrajectory, topics.DESIRED_TRAJECTORY), bad_trajectory_messages(names)),
        # negative seconds make rclpy's own time source raise inside the nodes' executors
        (probe.publisher(Clock, topics.CLOCK), [Clock(), Clock(clock=Time(sec=10**6)), Clock(clock=Time(sec=-5))]),
    ]
    ours = [np.array(m.data) for m in barrage[0][1]]
    for _ in range(15):  # 15 rounds x 28 messages, ~2 s, loopback only
        for pub, messages in barrage:
            for msg in messages:
                pub.publish(msg)
        probe.spin_for(0.1)
    t_end = time.monotonic()
    probe.spin_for(2.0)
    for name in ("sim_node", "controller_node", "trajectory_node", "valve_driver"):
        assert graph.alive(name), f"{name} died:\n{graph.output(name)}"
    assert any(t > t_end + 0.5 for t, _ in states), "the lockstep loop stopped"
    lo, hi = p["p_min_pa"], p["p_max_pa"]
    for _, m in measured:
        v = np.array(m.data)
        assert v.shape == (2 * n,) and np.all(np.isfinite(v))
        assert np.all(v == 0.0) or (v.min() >= lo and v.max() <= hi), v
    from_controller = [v for v in (np.array(m.data) for _, m in commanded)
                       if not any(np.array_equal(v, o, equal_nan=True) for o in ours)]
    assert len(from_controller) > 100
    assert all(v.min() >= lo and v.max() <= hi for v in from_controller)
    # the simulator's guard counted rejections (only the barrage sends malformed commands) and
    # logged one; not matched on "pressure command" alone, which the watchdog warning contains too
    def sim_rejections():
        return [int(kv.value) for _, a in diagnostics for st in a.status if st.name == "sim_node: command guard"
                for kv in st.values if kv.key == "rejected"]
    assert probe.spin_until(lambda: any(n > 0 for n in sim_rejections()), START_TIMEOUT_S), sim_rejections()
    assert probe.spin_until(lambda: "pressure command: pressure array" in graph.output("sim_node"), START_TIMEOUT_S), (
        graph.output("sim_node")[-800:])
    # the controller's state reader keeps only the newest sample (depth 1): a bad state that a good
    # one from the simulator replaced before a loaded controller took it is never seen, so a bad
    # state is sent until one is (bounded), and it must be refused with a warning, not used
    for (pub, messages), text in ((barrage[1], "joint_states ignored"), (barrage[2], "desired_trajectory ignored")):
        end = time.monotonic() + START_TIMEOUT_S
        i = 0
        while text not in graph.output("controller_node") and time.monotonic() < end:
            pub.publish(messages[i % len(messages)])
            i += 1
            probe.spin_for(0.05)
        assert text in graph.output("controller_node"), graph.output("controller_node")[-800:]
    assert graph.alive("controller_node"), graph.output("controller_node")[-800:]
    # a peer the reliable state reader cannot connect to is reported (pam_interfaces.runtime.endpoint_watch,
    # which replaces rclpy's per-endpoint QoS event handlers in every node run_node starts)

    probe.node.create_publisher(JointState, topics.JOINT_STATES,
                                QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    text = "on '/joint_states' has a QoS incompatible with this node's subscription (ERROR: Best effort publisher"
    assert probe.spin_until(lambda: text in graph.output("controller_node"), START_TIMEOUT_S), (
        graph.output("controller_node")[-800:])


INVALID_STARTS = [
    ("sim_node", {"p_min_pa": 5e5, "p_max_pa": 4e5}, "p_min_pa"),
    ("sim_node", {"watchdog_timeout_s": 0.0005}, "watchdog_timeout_s"),
    ("sim_node", {"joint_names": ["a", "b", "c"]}, "joint_names"),
    ("sim_node", {"config_file": "/nonexistent/arm.yaml"}, "config_file"),
    ("sim_node", {"p_max_pa": 2e6}, "p_max_pa"),
    ("sim_node", {"mode": "lockstep", "clock_rate_hz": 0.0}, "clock_rate_hz"),
    ("controller_node", {"k2": 1.5}, "k2"),
    ("controller_node", {"control_rate_hz": 500}, "control_rate_hz"),
    ("trajectory_node", {"amplitude_rad": [1.0, 2.0, 3.0]}, "amplitude_rad"),
    ("valve_driver", {"backend": "can_bus"}, "backend"),
    ("valve_driver", {"realtime_priority": 100}, "realtime_priority"),
    ("trajectory_node", {"realtime_priority": -1}, "realtime_priority"),
]


@pytest.mark.slow
def test_invalid_parameters_stop_a_node_before_anything_moves(tmp_path, probe):
    seen = [probe.record(t, name) for t, name in ((JointState, topics.JOINT_STATES),
                                                  (Float64MultiArray, topics.MUSCLE_PRESSURES),
                                                  (Float64MultiArray, topics.PRESSURE_COMMANDS))]
    procs = []
    try:
        for i, (name, parameters, _) in enumerate(INVALID_STARTS):
            parameters = {"config_file": str(PAPER), **parameters}
            out = open(tmp_path / f"{i}.log", "w")
            procs.append(subprocess.Popen(node_command(name, parameters).argv, env=node_environment(dict(os.environ)),
                                          stdout=out, stderr=subprocess.STDOUT))
            out.close()
        assert probe.spin_until(lambda: all(p.poll() is not None for p in procs), 120.0)
    finally:
        stop_all(dict(enumerate(procs)))
    for i, (name, parameters, key) in enumerate(INVALID_STARTS):
        text = (tmp_path / f"{i}.log").read_text()
        assert procs[i].returncode == 2, f"{name} {parameters}: exit {procs[i].returncode}\n{text}"
        assert "invalid parameter" in text and key in text, text
    probe.spin_for(0.2)
    assert not any(seen), "a node that failed its start-up published"


@pytest.mark.slow
def test_valve_driver_applies_guarded_commands_through_its_backend(graph, probe):
    lag, watchdog = 0.02, 0.2
    p = node_parameters(PAPER)
    measured = probe.record(Float64MultiArray, topics.MUSCLE_PRESSURES)
    proc = graph.start("valve_driver", config_file=str(PAPER), mock_lag_s=lag, watchdog_timeout_s=watchdog,
                       safe_state="vent", control_rate_hz=200.0)
    pub = probe.publisher(Float64MultiArray, topics.PRESSURE_COMMANDS)
    target = np.array([[4e5, 2e5], [3.5e5, 1e9]])
    expected = np.clip(target, p["p_min_pa"], p["p_max_pa"])

    def command_until(done, timeout):
        """Publish the target every 20 ms until ``done()`` or ``timeout`` [s]; return whether it came.

        Judged by what the driver reports, not by a window: a loaded machine only delays it.
        """
        end = time.monotonic() + timeout
        while time.monotonic() < end and not done():
            pub.publish(pack_pressures(target))
            probe.spin_for(0.02)
        return done()

    def latest():
        return unpack_pressures(measured[-1][1], 2) if measured else None

    def reached():
        return measured and np.allclose(latest(), expected, rtol=1e-3)  # the clipped target, after the lag

    assert probe.spin_until(lambda: pub.get_subscription_count() > 0 and measured, START_TIMEOUT_S)
    assert command_until(reached, START_TIMEOUT_S), f"applied {latest()}, expected {expected}"
    t_stop = time.monotonic()
    assert probe.spin_until(lambda: np.all(latest() < 1e3), START_TIMEOUT_S)  # vented when commands stop ...
    assert time.monotonic() - t_stop > watchdog - 0.05  # ... not before the watchdog expired
    assert probe.call("/valve_driver/estop").success
    during = len(measured)
    command_until(lambda: len(measured) >= during + 50, START_TIMEOUT_S)  # 50 reports while commanded
    assert len(measured) >= during + 50
    assert all(np.all(unpack_pressures(m, 2) < 1e3) for _, m in measured[during:]), "commands applied during the e-stop"
    assert probe.call("/valve_driver/reset").success
    assert command_until(reached, START_TIMEOUT_S), f"after reset: applied {latest()}, expected {expected}"
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=10) == 0


@pytest.mark.slow
def test_bringup_stops_every_node_on_sigterm_and_reports_a_failing_node(tmp_path, probe):
    heard = [probe.record(Float64MultiArray, topics.PRESSURE_COMMANDS), probe.record(JointState, topics.JOINT_STATES),
             probe.record(JointTrajectory, topics.DESIRED_TRAJECTORY, qos_for(topics.DESIRED_TRAJECTORY).to_rclpy())]
    bad = yaml.safe_load(PAPER.read_text())
    bad["controller"]["p0_pa"] = [[3e5, 3e5], [3e5, 4e5]]  # a valid scenario the nodes refuse
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(bad))
    with open(tmp_path / "up.log", "w") as out, open(tmp_path / "bad.log", "w") as bad_out:
        up = pam_arm_up("--mode", "realtime", stdout=out)
        failing = pam_arm_up("--config", str(tmp_path / "bad.yaml"), stdout=bad_out)
        try:
            deadline = time.monotonic() + START_TIMEOUT_S
            while "Ctrl-C to stop" not in (tmp_path / "up.log").read_text() and time.monotonic() < deadline:
                time.sleep(0.1)
            # every node of the graph is up and publishing before the signal
            assert probe.spin_until(lambda: all(heard), START_TIMEOUT_S), (tmp_path / "up.log").read_text()
            assert up.poll() is None, (tmp_path / "up.log").read_text()
            up.send_signal(signal.SIGTERM)
            assert up.wait(timeout=30) == 0
            assert failing.wait(timeout=60) == 2
        finally:
            for proc in (up, failing):
                if proc.poll() is None:
                    proc.kill()
    text = (tmp_path / "up.log").read_text()
    pids = [int(line.split("pid")[1]) for line in text.splitlines() if " pid " in line]
    assert len(pids) == 3 and "/diagnostics" in text
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    assert "exited unexpectedly with code 2" in (tmp_path / "bad.log").read_text()
