"""A ROS tool that joins a running realtime graph: started from ``pam-arm env`` it stalls no node.

A participant with Fast DDS's defaults announces shared-memory locators, and a node's first send to
it can wait 333 ms in Fast DDS's shared-memory port check with every send of the node behind it
(pam_interfaces.runtime.discovery). The simulator then loses a third of a second of periods, and a
stalled controller sends no command for longer than the watchdog. The test joins a plain rclpy
reader :data:`JOINS` times, and the real ``ros2 topic echo`` :data:`ECHOES` times where ros2cli is
available (:mod:`ros2cli_harness`), in the environment ``pam-arm env`` prints, and holds both at zero.

Checked by starting the reader without the profile (Fast DDS's defaults): 4 of 4 runs failed,
the simulator losing 206-655 periods in stalls of about 330, with up to 3 watchdog trips (and 3 of
4 runs of 20 joins, up to 1,201 periods and 5 trips). With it, 4 of 4 runs lost no period.
"""
import os
from pathlib import Path
import subprocess
import sys
import time

import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from graph_harness import PAPER, START_TIMEOUT_S  # noqa: E402
from ros2cli_harness import ATTEMPT_S  # noqa: E402

from pam_interfaces import topics  # noqa: E402
from pam_interfaces.qos import qos_for  # noqa: E402
from pam_interfaces.runtime.discovery import PROFILE_VARIABLES  # noqa: E402
from pam_sim.graph.tool_env import tool_environment  # noqa: E402

pytestmark = pytest.mark.slow

READER = Path(__file__).with_name("foreign_reader.py")
JOINS = 40
"""Joins of the reader: without the profile 8 of 80 stalled a node (four runs of 20 at 1 kHz)."""
RATE_HZ = 1000.0
"""Control rate [Hz]: a stall of 333 ms loses about 330 periods."""
LOST_BOUND = 100
"""Most periods the simulator may lose to host noise over the joins (a stall loses about 330)."""
JOINS_TIMEOUT_S = 120.0
ECHOES = 12
"""Runs of the real ``ros2 topic echo --once`` (each a new participant; about 2 s each here)."""
REPORT_WAIT_S = 10.0
"""Longest wait [s] for the nodes' diagnostics after the joins (they report every second)."""


def latest(diagnostics, name, after=0.0):
    """Return the values of the newest status ``name`` received after steady time ``after``, or None."""
    for received, array in reversed(diagnostics):
        if received <= after:
            return None
        for status in array.status:
            if status.name == name:
                return {kv.key: kv.value for kv in status.values}
    return None


class RealtimeGraph:
    """The three nodes at :data:`RATE_HZ` in realtime, with the simulator's counters read off ``/diagnostics``."""

    SIM, GUARD = "sim_node: simulator", "sim_node: command guard"

    def __init__(self, graph, probe):
        self.graph, self.probe = graph, probe
        self.diagnostics = probe.record(DiagnosticArray, topics.DIAGNOSTICS, qos_for(topics.DIAGNOSTICS).to_rclpy())
        config = str(PAPER)
        graph.start("trajectory_node", config_file=config, control_rate_hz=RATE_HZ)
        graph.start("controller_node", config_file=config, control_rate_hz=RATE_HZ)
        graph.start("sim_node", config_file=config, mode="realtime", control_rate_hz=RATE_HZ)

        def simulating():
            guard = latest(self.diagnostics, self.GUARD)
            return guard is not None and int(float(guard["accepted"])) > 0 and latest(self.diagnostics, self.SIM)

        assert probe.spin_until(simulating, START_TIMEOUT_S), graph.output("sim_node")
        self.before = self.counters()

    def counters(self, after=0.0):
        """Return (lost periods, watchdog trips) of the newest reports received after steady time ``after``."""
        sim, guard = latest(self.diagnostics, self.SIM, after), latest(self.diagnostics, self.GUARD, after)
        return int(float(sim["lost_periods"])), int(float(guard["watchdog_trips"]))

    def stalls(self):
        """Return (periods lost, watchdog trips) since the start, from reports newer than now."""
        done = time.monotonic()
        assert self.probe.spin_until(lambda: latest(self.diagnostics, self.GUARD, done)
                                     and latest(self.diagnostics, self.SIM, done), REPORT_WAIT_S)
        assert self.graph.alive("sim_node"), self.graph.output("sim_node")
        (lost, trips), (lost0, trips0) = self.counters(done), self.before
        return lost - lost0, trips - trips0


def pam_arm_env():
    """Return (this process's environment as ``eval "$(pam-arm env)"`` leaves a shell with it, the lines' variables)."""
    plain = {k: v for k, v in os.environ.items() if k not in PROFILE_VARIABLES}
    lines = tool_environment(plain)
    return {**plain, **lines}, lines


def test_a_tool_started_from_pam_arm_env_joins_without_stalling_the_nodes(graph, probe):
    rt = RealtimeGraph(graph, probe)
    reader = subprocess.Popen([sys.executable, str(READER), str(JOINS)], env=pam_arm_env()[0],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert probe.spin_until(lambda: reader.poll() is not None, JOINS_TIMEOUT_S), "the reader's joins did not end"
    finally:
        reader.kill()
        joins = reader.communicate()[0]
    assert reader.returncode == 0, joins
    lost, trips = rt.stalls()
    print(f"{JOINS} joins of a reader from pam-arm env: {lost} periods lost, {trips} watchdog trips")
    assert lost <= LOST_BOUND and trips == 0, f"{lost} periods lost, {trips} watchdog trips over {JOINS} joins\n{joins}"


def test_ros2_topic_echo_started_from_pam_arm_env_stalls_no_node(ros2, graph, probe):
    """The real ``ros2 topic echo --once`` :data:`ECHOES` times (its daemon stopped first, so it starts anew).

    Checked by running the echoes without the profile: 2 of 2 runs failed (122 periods lost and a
    watchdog trip; 4 trips with no period lost, a stalled controller). A scratch script gave, in
    batches of 12 echoes with the daemon stopped before each, 3 of 4 stalled batches without the
    profile (210, 324 and 1,628 periods lost; up to 5 trips) and 4 of 4 clean ones with it.
    """
    rt = RealtimeGraph(graph, probe)
    env = pam_arm_env()[1]
    ros2("daemon", "stop", environ=env)
    for i in range(ECHOES):
        echo = ros2("topic", "echo", "--once", "/joint_states", "sensor_msgs/msg/JointState", popen=True, environ=env)
        try:
            assert probe.spin_until(lambda: echo.poll() is not None, ATTEMPT_S), f"echo {i} did not end"
        finally:
            echo.kill()
            printed = echo.communicate()[0]
        assert echo.returncode == 0 and "position:" in printed, printed[-1000:]
    lost, trips = rt.stalls()
    print(f"{ECHOES} ros2 topic echo from pam-arm env: {lost} periods lost, {trips} watchdog trips")
    assert lost <= LOST_BOUND and trips == 0, f"{lost} periods lost, {trips} watchdog trips over {ECHOES} echoes"
