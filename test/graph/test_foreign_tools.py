"""A ROS tool that joins a running realtime graph: started from ``pam-arm env`` it stalls no node.

A participant with Fast DDS's defaults announces shared-memory locators, and a node's first send to
it can wait 333 ms in Fast DDS's shared-memory port check with every send of the node behind it
(pam_interfaces.runtime.discovery). The simulator then loses a third of a second of periods, and a
stalled controller sends no command for longer than the watchdog. The test joins a plain rclpy
reader :data:`JOINS` times in the environment ``pam-arm env`` prints and holds both at zero.

Checked by starting the reader without the profile (Fast DDS's defaults): 3 of 3 runs failed,
the simulator losing 206-655 periods in stalls of about 330, with up to one watchdog trip (and 3 of
4 runs of 20 joins, up to 1,201 periods and 5 trips). With it, 3 of 3 runs lost no period.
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


def test_a_tool_started_from_pam_arm_env_joins_without_stalling_the_nodes(graph, probe):
    diagnostics = probe.record(DiagnosticArray, topics.DIAGNOSTICS, qos_for(topics.DIAGNOSTICS).to_rclpy())
    config = str(PAPER)
    graph.start("trajectory_node", config_file=config, control_rate_hz=RATE_HZ)
    graph.start("controller_node", config_file=config, control_rate_hz=RATE_HZ)
    graph.start("sim_node", config_file=config, mode="realtime", control_rate_hz=RATE_HZ)

    def simulating():
        guard = latest(diagnostics, "sim_node: command guard")
        return guard is not None and int(float(guard["accepted"])) > 0 and latest(diagnostics, "sim_node: simulator")

    assert probe.spin_until(simulating, START_TIMEOUT_S), graph.output("sim_node")
    before = latest(diagnostics, "sim_node: simulator")
    trips_before = int(float(latest(diagnostics, "sim_node: command guard")["watchdog_trips"]))
    plain = {k: v for k, v in os.environ.items() if k not in PROFILE_VARIABLES}
    reader = subprocess.Popen([sys.executable, str(READER), str(JOINS)], env={**plain, **tool_environment(plain)},
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert probe.spin_until(lambda: reader.poll() is not None, JOINS_TIMEOUT_S), "the reader's joins did not end"
    finally:
        reader.kill()
        joins = reader.communicate()[0]
    assert reader.returncode == 0, joins
    done = time.monotonic()
    assert probe.spin_until(lambda: latest(diagnostics, "sim_node: command guard", done)
                            and latest(diagnostics, "sim_node: simulator", done), REPORT_WAIT_S)
    after = latest(diagnostics, "sim_node: simulator", done)
    lost = int(float(after["lost_periods"])) - int(float(before["lost_periods"]))
    trips = int(float(latest(diagnostics, "sim_node: command guard", done)["watchdog_trips"])) - trips_before
    print(f"{JOINS} joins of a reader from pam-arm env: {lost} periods lost, {trips} watchdog trips")
    assert graph.alive("sim_node") and lost <= LOST_BOUND and trips == 0, (
        f"{lost} periods lost, {trips} watchdog trips over {JOINS} joins\n{joins}")
