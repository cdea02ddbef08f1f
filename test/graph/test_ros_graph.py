"""The node suite over real DDS.

Every node is a subprocess on loopback in the test run's ROS_DOMAIN_ID (set by conftest, inherited
through os.environ); a probe node in the test process records topics, publishes malformed messages
and calls services. Every process is stopped in a finally (fixture teardown); every wait is bounded.
"""
import math
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

rclpy = pytest.importorskip("rclpy")

from builtin_interfaces.msg import Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from pam_controller.valves import PressureLimits  # noqa: E402
from pam_interfaces import params, topics  # noqa: E402
from pam_interfaces.layout import pack_desired, pack_pressures, unpack_desired, unpack_pressures  # noqa: E402
from pam_interfaces.qos import qos_for  # noqa: E402
from pam_interfaces.runtime.node_support import config_defaults  # noqa: E402
from pam_interfaces.runtime.scheduling import fifo_threads  # noqa: E402
from pam_interfaces.runtime.trajectory_buffer import TrajectoryBuffer  # noqa: E402
from pam_sim.graph.api import take_queued  # noqa: E402
from pam_sim.graph.bringup import node_command, node_environment, stop_all  # noqa: E402
from pam_sim.metrics import ise_deg2s  # noqa: E402
from pam_sim.scenario import load_scenario  # noqa: E402

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[2] / "config"
PAPER = CONFIG / "paper.yaml"
THREE_LINK = CONFIG / "three_link.yaml"
RIG = CONFIG / "rig.yaml"
LOCKSTEP_DURATION_S = 10.0
"""The paper scenario's full 10 s at 1 kHz (10 001 lockstep steps)."""
PRIORITY = 50
"""SCHED_FIFO priority of the nodes in the realtime test (as a real-time rig would give them)."""
START_TIMEOUT_S = 60.0
RECORDED_SHARE = 0.25
"""Least share of a lockstep run's samples the probe must hold for a comparison: the probe (one Python
thread) falls behind a lockstep graph that runs several times faster than real time and loses what
overflows its reader's queue; the loop itself misses none (no watchdog trip is asserted)."""


def node_parameters(config):
    """Return the parameter values the nodes start with for ``config`` (schema defaults + config)."""
    return {**params.defaults(), **config_defaults(yaml.safe_load(Path(config).read_text()))}


class Probe:
    """A node in the test process, on its own rclpy context."""

    def __init__(self):
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("test_probe", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._recordings = []

    def record(self, msg_type, topic, qos=None):
        """List that fills with (steady receive time, message)."""
        out = []
        qos = qos or QoSProfile(depth=100_000, reliability=ReliabilityPolicy.RELIABLE,
                                history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.VOLATILE)
        sub = self.node.create_subscription(msg_type, topic, lambda m: out.append((time.monotonic(), m)), qos)
        self._recordings.append((sub, out))
        return out

    def _drain(self):
        """Take every message already queued on the recording subscriptions.

        Why the probe lost messages of busy writers: the executor takes one message per ready
        subscription per wait, 0.4-1.2 ms a message on this loaded machine (taken here in a loop:
        0.04-0.15 ms). Behind three 2 kHz topics it fell 7-15 s behind; its reader's queue holds
        about 6000 samples whatever depth the subscription asks for (measured: a reader not taken
        from for 7 s held 6004-6027 of 20000), and a sample it could not queue was gone from the
        writer's 1000-sample history before it was repaired (one run lost 40 % of each topic).
        Drained, the probe fell 1.5-2.3 s behind in the same runs.
        """
        for sub, out in self._recordings:
            take_queued(sub, lambda msg, _info, out=out: out.append((time.monotonic(), msg)))

    def matched(self):
        """Whether every recording reader, but those of the trajectory node's topic, has a writer."""
        return all(sub.get_publisher_count() > 0 for sub, _ in self._recordings
                   if sub.topic_name.lstrip("/") != topics.DESIRED_TRAJECTORY.lstrip("/"))

    def publisher(self, msg_type, topic):
        return self.node.create_publisher(msg_type, topic, qos_for(topic).to_rclpy())

    def spin_until(self, predicate, timeout):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.01)
            self._drain()
        return bool(predicate())

    def spin_for(self, seconds):
        self.spin_until(lambda: False, seconds)

    def call(self, name, timeout=START_TIMEOUT_S):
        client = self.node.create_client(Trigger, name)
        assert self.spin_until(client.service_is_ready, timeout), f"service {name} not available"
        future = client.call_async(Trigger.Request())
        assert self.spin_until(future.done, timeout), f"service {name} did not answer"
        return future.result()

    def set_parameters(self, node_name, **values):
        """Set each parameter separately on a running node; {name: SetParametersResult}."""
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient

        client = AsyncParameterClient(self.node, node_name)
        # spin while waiting: rclpy's wait_for_services sleeps between polls, and the
        # messages queued meanwhile would reach the recorders late
        assert self.spin_until(client.services_are_ready, START_TIMEOUT_S), f"{node_name} parameter services"
        results = {}
        for name, value in values.items():
            future = client.set_parameters([Parameter(name, value=value)])
            assert self.spin_until(future.done, START_TIMEOUT_S)
            results[name] = future.result().results[0]
        return results

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class Graph:
    """Node subprocesses with their output in files."""

    def __init__(self, tmp_path):
        self.tmp = tmp_path
        self.procs = {}

    def start(self, name, remap=None, **parameters):
        """Start node ``name`` with ``parameters``; ``remap`` {from: to} adds ``-r from:=to`` rules."""
        argv = node_command(name, parameters).argv + [a for k, v in (remap or {}).items() for a in ("-r", f"{k}:={v}")]
        out = open(self.tmp / f"{name}.log", "w")
        self.procs[name] = subprocess.Popen(argv, env=node_environment(dict(os.environ)),
                                            stdout=out, stderr=subprocess.STDOUT)
        out.close()
        return self.procs[name]

    def alive(self, name):
        return self.procs[name].poll() is None

    def output(self, name):
        return (self.tmp / f"{name}.log").read_text()

    def stop(self):
        stop_all(self.procs)


@pytest.fixture
def probe():
    p = Probe()
    try:
        yield p
    finally:
        p.close()


@pytest.fixture
def graph(tmp_path):
    g = Graph(tmp_path)
    try:
        yield g
    finally:
        g.stop()


def stamped(states):
    """Return unique (t [s], q) of recorded joint_states, by stamp."""
    by_stamp = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec: np.array(m.position) for _, m in states}
    stamps = sorted(by_stamp)
    return np.array(stamps) * 1e-9, np.array([by_stamp[s] for s in stamps])


def start_lockstep_graph(graph, config, duration_s=0.0, **sim):
    graph.start("trajectory_node", config_file=str(config), use_sim_time=True)
    graph.start("controller_node", config_file=str(config))
    graph.start("sim_node", config_file=str(config), mode="lockstep", duration_s=float(duration_s), **sim)


LOCKSTEP_WATCHDOG_S = 5.0
"""Lockstep simulator watchdog [s] in the lockstep-equals-offline runs."""
TRAJECTORY_WAIT_S = 60.0
"""The controller's ``trajectory_wait_s`` [s] in the lockstep-equals-offline runs."""


def assert_lockstep_matches_offline(graph, probe, config, duration_s, timeout_s, **controller):
    """Run the lockstep graph; it must reproduce the offline sampled-data loop.

    q at every recorded stamp k·T_s equals the offline measured q_k (1e-9 rad; the true q where the
    config's sensors are exact), and so does the ISE.
    ``controller``: extra controller_node parameters.
    """
    states = probe.record(JointState, topics.JOINT_STATES)
    # the simulator first: it waits at t_0 (republishing it) until the controller answers, so
    # once the probe has a state it is connected before the first step and misses none
    # the lockstep watchdog `pam-arm up` gives lockstep: a trip (the controller starved that
    # long on a loaded machine) would make the run self-pace and differ from offline
    graph.start("sim_node", config_file=str(config), mode="lockstep", duration_s=float(duration_s),
                watchdog_timeout_s=LOCKSTEP_WATCHDOG_S)
    assert probe.spin_until(lambda: states, START_TIMEOUT_S), graph.output("sim_node")
    # a state whose desired sample is later than trajectory_wait_s (wall clock; node default 2 s,
    # which a loaded machine exceeded once) is answered by holding position, which leaves the
    # offline loop without the simulator's watchdog noticing: wait as long as the run may take
    graph.start("controller_node", config_file=str(config), **{"trajectory_wait_s": TRAJECTORY_WAIT_S, **controller})
    # the controller holds the first state until the plan arrives, so the run starts only with the
    # trajectory node: by then every probe reader of a simulator or controller topic has matched
    # its writer (a reader that matched after a run of a few wall seconds got nothing: volatile)
    assert probe.spin_until(probe.matched, START_TIMEOUT_S), "the probe's readers did not match the graph"
    graph.start("trajectory_node", config_file=str(config), use_sim_time=True)
    assert probe.spin_until(lambda: not graph.alive("sim_node"), timeout_s), "lockstep run did not finish"
    assert graph.procs["sim_node"].returncode == 0, graph.output("sim_node")
    assert "no longer deterministic" not in graph.output("sim_node"), (
        f"the lockstep watchdog ({LOCKSTEP_WATCHDOG_S:g} s) tripped, so this run is not the "
        "deterministic one:\n" + graph.output("sim_node")[-1500:])
    # the final state (stamped duration_s) is the last the simulator publishes
    ended = probe.spin_until(lambda: stamped(states[-1:])[0][0] == pytest.approx(duration_s), 30.0)
    assert ended, "final state missing"
    p = node_parameters(config)
    scenario = load_scenario(config).replace(limits=PressureLimits(p["p_min_pa"], p["p_max_pa"]),
                                             duration_s=duration_s)
    offline = scenario.run()
    t, q = stamped(states)
    # a probe that falls more than its reader's queue (~6000 samples) plus the writer's history
    # (1000) behind loses states (Probe._drain); the loop itself misses none: no watchdog trip
    assert len(t) >= RECORDED_SHARE * len(offline.t), f"recorded {len(t)} of {len(offline.t)} states"
    assert t[0] == 0.0 and t[-1] == pytest.approx(duration_s)
    k = np.rint(t * scenario.settings.rate_hz).astype(int)
    np.testing.assert_allclose(t, offline.t[k], rtol=0, atol=1e-9)  # stamps on the offline grid
    deviation = np.abs(q - offline.q_measured[k]).max()
    error = q - np.array([scenario.reference(ti).q for ti in t])
    ise_graph, ise_offline = ise_deg2s(t, error), ise_deg2s(t, offline.error[k])
    print(f"{Path(config).name}: max |q_graph - q_offline| = {deviation:.3g} rad over {len(t)} of "
          f"{len(offline.t)} stamps; ISE graph {ise_graph}, offline on those stamps {ise_offline} deg^2 s")
    assert deviation <= 1e-9, f"the graph's q departs from the offline loop's by {deviation:.3g} rad"
    np.testing.assert_allclose(ise_graph, ise_offline, rtol=1e-9)
    assert "watchdog trips 0" in graph.output("sim_node")
    return t, error, offline


def assert_in_order(received, expected, atol=1e-3):
    """Every row of ``received`` equals a row of ``expected`` [Pa], the rows taken in order."""
    k = 0
    for row in received:
        while k < len(expected) and not np.allclose(row, expected[k], rtol=0, atol=atol):
            k += 1
        assert k < len(expected), f"received {row.tolist()} is not the offline run's next value"


# ---------------------------------------------------------------------------- tests
@pytest.mark.slow
def test_lockstep_paper_scenario_reproduces_the_offline_ise(graph, probe):
    diagnostics = probe.record(DiagnosticArray, topics.DIAGNOSTICS)
    assert_lockstep_matches_offline(graph, probe, PAPER, LOCKSTEP_DURATION_S, timeout_s=240.0)
    # the controller reports the discrete loop gain T_s(k + γ/φ_c) and flags chatter risk
    reports = [{kv.key: kv.value for kv in s.values} for _, a in diagnostics for s in a.status
               if s.name.endswith(": controller")]
    reports = [r for r in reports if "chatter_risk" in r]
    assert reports, "no controller diagnostics with the loop gain"
    for r in reports:
        gains = [float(v) for k, v in r.items() if k.startswith("loop_gain[")]
        peaks = [float(v) for k, v in r.items() if k.startswith("loop_gain_peak[")]
        assert len(gains) == len(peaks) == 2 and all(p >= g for p, g in zip(peaks, gains))
        assert r["adaptation"] == "paper" and all(
            float(v) == float("inf") for k, v in r.items() if k.startswith("gamma_max_rad_s2["))
        # flagged exactly when s alternates sign each sample: loop gain > 1 (test_simulate shows it),
        # at the last sample or any since the previous report
        assert (r["chatter_risk"] == "true") == (max(peaks) > 1.0)
    # at 1 kHz the loop gain passes 1 once γ > φ_c (1/T_s − k) ≈ 10 rad/s², which γ2 reaches
    assert any(r["chatter_risk"] == "true" for r in reports)


@pytest.mark.slow
def test_three_link_configuration_runs_through_the_graph(graph, probe):
    commands = probe.record(Float64MultiArray, topics.PRESSURE_COMMANDS)
    t, error, _ = assert_lockstep_matches_offline(graph, probe, THREE_LINK, 1.0, timeout_s=120.0)
    assert error.shape[1] == 3
    p = node_parameters(THREE_LINK)
    sent = np.array([unpack_pressures(m, 3) for _, m in commands])
    # every lockstep step took one accepted command (the simulator counts them); a probe that falls
    # far behind may miss some of them (see Probe._drain)
    accepted = int(re.search(r"accepted (\d+)", graph.output("sim_node").split("finished:")[-1]).group(1))
    assert accepted >= round(t[-1] * p["control_rate_hz"]), accepted
    assert len(sent) > RECORDED_SHARE * len(t), (accepted, len(sent))
    assert sent.shape[1:] == (3, 2)
    assert sent.min() >= p["p_min_pa"] and sent.max() <= p["p_max_pa"]


@pytest.mark.slow
def test_rig_configuration_tracks_through_the_graph_as_offline(graph, probe):
    """Run config/rig.yaml (real valves, pressure lag, constrained allocation, anti-windup) in lockstep.

    The lockstep run is the offline sampled run state for state, every command stays inside the
    valve range, no muscle goes slack, and it tracks within the paper's own AFFTSMC ISE.
    """
    commands = probe.record(Float64MultiArray, topics.PRESSURE_COMMANDS)
    applied = probe.record(Float64MultiArray, topics.MUSCLE_PRESSURES)
    # the first state waits up to 60 s (not 2 s) for the plan: on a loaded machine the trajectory
    # node's plan can take longer, and a controller that holds position instead leaves lockstep
    t, error, offline = assert_lockstep_matches_offline(graph, probe, RIG, LOCKSTEP_DURATION_S, timeout_s=300.0,
                                                        trajectory_wait_s=60.0)
    p = node_parameters(RIG)
    sent = np.array([unpack_pressures(m, 2) for _, m in commands])
    assert len(sent) >= RECORDED_SHARE * len(offline.t)
    assert sent.min() >= p["p_min_pa"] and sent.max() <= p["p_max_pa"]
    # commands and applied pressures carry no stamp and a busy probe may miss some: every one
    # received is the offline run's, in order; the offline run's forces then are the graph's
    assert_in_order(sent, offline.p_cmd)
    assert_in_order(np.array([unpack_pressures(m, 2) for _, m in applied]), offline.p_measured)
    assert offline.model_force.min() > 0.0, offline.model_force.min()
    assert np.all(ise_deg2s(t, error) <= np.array([10.91, 11.29]))


@pytest.mark.slow
def test_realtime_mode_tracks_with_bounded_error(graph, probe, fifo_permitted):
    # 200 Hz leaves a Python graph on two shared (often busy) cores headroom. A command
    # computed from the state of tick k is applied from tick k+1 on (one period of delay,
    # plus transport jitter), so the boundary layer phi_c is widened (0.05 -> 1 rad/s) to
    # keep the delayed sampled loop out of chattering; the same loop offline with exactly
    # one period of delay stays within 0.06 rad from 3 s on. The simulator runs from its
    # start, the controller only once discovery has connected it, so the error is judged
    # from 3 s after the first command on. Measured here: rms 0.02-0.06 rad, peak 0.05-0.11
    # rad at the config's 1-2 rad/s; a loaded machine's late ticks once gave 0.08 rms / 0.49 peak
    # on joint 2. The reference is therefore slowed to 0.5 rad/s (the delay-induced error scales
    # with the speed). Beside a CPU hog with no period lost, joint 2 once reached rms 0.088 rad /
    # peak 0.33 rad (a late tick's command is applied one period later), so the bounds are rms
    # 0.12 rad and peak 0.5 rad for amplitudes of 0.3-0.5 rad: the rms still fails an arm that
    # does not track (its rms error would be ~0.2-0.35 rad). At normal priority beside a CPU
    # hog on a slow machine the controller answered under half the ticks and joint 3 reached
    # rms 0.13-0.47 rad, so the nodes run at SCHED_FIFO PRIORITY, as a real-time rig would run
    # them (docs/nodes.md): then 6 of 6 runs beside the hog passed, rms <= 0.06 rad.
    duration, rate, settle = 8.0, 200.0, 3.0
    config = str(THREE_LINK)
    names = node_parameters(config)["joint_names"]
    states = probe.record(JointState, topics.JOINT_STATES)
    commands = probe.record(Float64MultiArray, topics.PRESSURE_COMMANDS)
    plan = probe.record(JointTrajectory, topics.DESIRED_TRAJECTORY, qos_for(topics.DESIRED_TRAJECTORY).to_rclpy())
    graph.start("trajectory_node", config_file=config, control_rate_hz=rate, frequency_rad_s=[0.5, 0.5, 0.5],
                realtime_priority=PRIORITY)
    graph.start("controller_node", config_file=config, control_rate_hz=rate, phi_c=1.0, realtime_priority=PRIORITY)
    # the simulator last, once the plan is out and the controller subscribes to the states, so
    # a slow start-up on a loaded machine does not eat into the judged window
    assert probe.spin_until(lambda: plan and probe.node.count_subscribers(topics.JOINT_STATES) >= 2,
                            START_TIMEOUT_S), graph.output("controller_node")
    graph.start("sim_node", config_file=config, mode="realtime", duration_s=duration, control_rate_hz=rate,
                watchdog_timeout_s=0.5, realtime_priority=PRIORITY)
    assert probe.spin_until(lambda: commands, START_TIMEOUT_S), "no pressure command"
    for name in ("trajectory_node", "controller_node", "sim_node"):
        fifo, total = fifo_threads(graph.procs[name].pid)
        # granted: every thread of every node, DDS threads included; refused: logged, and the node runs
        # on at normal priority. The log line crosses a pipe to this process's reader thread: waited for
        # (beside a CPU hog it was not there yet when the threads were already under SCHED_FIFO)
        line = (f"realtime_priority {PRIORITY}: SCHED_FIFO on" if fifo_permitted
                else f"realtime_priority {PRIORITY} not granted")
        assert (fifo == total > 1) if fifo_permitted else fifo == 0, name
        assert probe.spin_until(lambda: line in graph.output(name), START_TIMEOUT_S), graph.output(name)
    t_control = probe.node.get_clock().now().nanoseconds * 1e-9  # ROS (system) time, like the stamps
    assert probe.spin_until(lambda: not graph.alive("sim_node"), 60.0)
    assert graph.procs["sim_node"].returncode == 0, graph.output("sim_node")
    assert graph.alive("controller_node") and graph.alive("trajectory_node")
    t, q = stamped(states)
    assert np.all(np.isfinite(q))
    judged = t >= t_control + settle
    assert judged.sum() > 0.5 * rate, f"only {judged.sum()} states after the settling time"
    # the error against the streamed plan the controller used (it starts with the trajectory node)
    desired = TrajectoryBuffer(len(names), keep_s=math.inf)
    for _, m in plan:
        desired.add(unpack_desired(m, names), 0.0)
    error = q[judged] - np.array([desired.sample(ti)[0].q for ti in t[judged]])
    rms, peak = np.sqrt(np.mean(error**2, axis=0)), np.abs(error).max(axis=0)
    print(f"realtime {rate:g} Hz, {judged.sum()} states from {settle:g} s after the first command: "
          f"rms e = {rms}, max |e| = {peak} rad at t = {t[judged][np.abs(error).argmax(axis=0)] - t_control} s")
    assert np.all(rms < 0.12) and np.all(peak < 0.5), (
        f"realtime tracking error rms {rms}, max {peak} rad\n{graph.output('sim_node')[-600:]}")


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
    from rclpy.qos import QoSProfile, ReliabilityPolicy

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


def pam_arm_up(*args, stdout):
    """``pam-arm up ARGS`` as a subprocess (this interpreter, this environment)."""
    return subprocess.Popen([sys.executable, "-m", "pam_sim.cli", "up", *args], env=dict(os.environ),
                            stdout=stdout, stderr=subprocess.STDOUT, text=True)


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
