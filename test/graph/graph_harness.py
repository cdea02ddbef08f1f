"""The graph tests' harness: a probe node, node subprocesses, and the lockstep-equals-offline check.

Every node is a subprocess on loopback in the test run's ROS_DOMAIN_ID (set by conftest, inherited
through os.environ); the probe node in the test process records topics, publishes and calls
services. The ``probe`` and ``graph`` fixtures stop everything in a finally; every wait is bounded.
"""
import os
from pathlib import Path
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

rclpy = pytest.importorskip("rclpy")

from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from pam_controller.valves import PressureLimits  # noqa: E402
from pam_interfaces import params, topics  # noqa: E402
from pam_interfaces.qos import qos_for  # noqa: E402
from pam_interfaces.runtime.node_support import config_defaults  # noqa: E402
from pam_sim.graph.api import take_queued  # noqa: E402
from pam_sim.graph.bringup import node_command, node_environment, stop_all  # noqa: E402
from pam_sim.metrics import ise_deg2s  # noqa: E402
from pam_sim.scenario import load_scenario  # noqa: E402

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


def pam_arm_up(*args, stdout):
    """``pam-arm up ARGS`` as a subprocess (this interpreter, this environment)."""
    return subprocess.Popen([sys.executable, "-m", "pam_sim.cli", "up", *args], env=dict(os.environ),
                            stdout=stdout, stderr=subprocess.STDOUT, text=True)
