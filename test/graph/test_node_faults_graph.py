"""Faults around the nodes with the nodes as separate processes over real DDS.

DDS on loopback, in the test run's ROS_DOMAIN_ID. The faults: a killed controller under
``pam-arm up``, a restarted lockstep simulator, a lockstep run under a CPU hog, a second
commander beside a valve driver, a ROS teardown that never ends (restarts in a row:
``test_restart.py``). Verdicts are judged by message order and content; every wait is bounded
and generous, every process (hogs included) is stopped in a finally.
"""
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from graph_harness import LOCKSTEP_WATCHDOG_S, PAPER, START_TIMEOUT_S, graph, node_parameters, pam_arm_up, probe  # noqa: E402,F401
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from pam_interfaces import topics  # noqa: E402
from pam_interfaces.layout import pack_pressures  # noqa: E402

pytestmark = pytest.mark.ros

HOG_LIMIT_S = 120.0
"""Longest a CPU hog may run (it is killed at the end of its test in any case)."""


def stamp_s(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def sim_statuses(diagnostics, since=0.0):
    """(receive time, status) of the simulator's own status on /diagnostics."""
    return [(t, s) for t, a in diagnostics if t >= since for s in a.status if s.name == "sim_node: simulator"]


def stop_up(up):
    """End ``pam-arm up`` if it still runs: SIGTERM, so it stops its nodes (a SIGKILL would orphan them)."""
    if up.poll() is None:
        up.send_signal(signal.SIGTERM)
        try:
            up.wait(timeout=30)
        except subprocess.TimeoutExpired:
            up.kill()
            up.wait()


def wait_for_text(path, text, proc, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end and proc.poll() is None:
        if text in path.read_text():
            return True
        time.sleep(0.1)
    return text in path.read_text()


@pytest.mark.slow
def test_a_killed_controller_under_pam_arm_up_leaves_the_simulator_applying_the_safe_state(tmp_path, probe):  # noqa: F811 - imported pytest fixture
    """Checked in a scratch copy whose lockstep simulator ignores its watchdog (``SimNode.on_watchdog``): fails."""
    p0 = node_parameters(PAPER)["p0_pa"]
    pressures = probe.record(Float64MultiArray, topics.MUSCLE_PRESSURES)
    diagnostics = probe.record(DiagnosticArray, topics.DIAGNOSTICS)
    log = tmp_path / "up.log"
    with open(log, "w") as out:
        up = pam_arm_up("--watchdog", "1.0", stdout=out)  # lockstep, the default mode
    try:
        assert wait_for_text(log, "Ctrl-C to stop", up, START_TIMEOUT_S), log.read_text()
        pids = {line.split()[0]: int(line.split("pid")[1]) for line in log.read_text().splitlines() if " pid " in line}
        assert probe.spin_until(lambda: any(np.any(np.array(m.data) != p0) for _, m in pressures), START_TIMEOUT_S)
        os.kill(pids["controller_node"], signal.SIGKILL)
        t_kill = time.monotonic()
        assert probe.spin_until(lambda: any(t > t_kill and np.all(np.array(m.data) == p0) for t, m in pressures), 30.0)
        t_safe = next(t for t, m in pressures if t > t_kill and np.all(np.array(m.data) == p0))
        assert probe.spin_until(lambda: len(sim_statuses(diagnostics, t_safe)) >= 3, 30.0), "no diagnostics"
        after = [np.array(m.data) for t, m in pressures if t >= t_safe]
        assert len(after) > 100 and all(np.all(v == p0) for v in after), "the safe state did not hold"
        assert up.poll() is None, log.read_text()
        os.kill(pids["sim_node"], 0)  # still running
        up.send_signal(signal.SIGTERM)
        assert up.wait(timeout=30) == 1  # the controller died by a signal: the graph reports it
    finally:
        stop_up(up)
    text = log.read_text()
    assert "controller_node exited unexpectedly with code -9; the other nodes keep running" in text
    for pid in pids.values():
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


RESTART_DURATION_S = 5.0
"""Simulated time [s] the restarted simulator runs before it ends by itself."""


def new_time_line(stamps):
    """Return the stamps [s] from the last backward jump on: the newest time line the probe heard.

    After a restart the probe may also receive the dead simulator's last states late, and it
    hears the new simulator only from the moment DDS has matched it (measured here up to 0.92 s
    of the new run missed; VOLATILE topics deliver nothing from before the match).
    """
    jumps = [i + 1 for i in range(len(stamps) - 1) if stamps[i + 1] < stamps[i]]
    return stamps[jumps[-1]:] if jumps else list(stamps)


@pytest.mark.slow
def test_restarting_the_lockstep_simulator_resumes_the_loop(graph, probe):  # noqa: F811 - imported pytest fixture
    """Checked in a scratch copy without the controller's handling of a clock that jumps back: fails."""
    states = probe.record(JointState, topics.JOINT_STATES)
    graph.start("trajectory_node", config_file=str(PAPER), use_sim_time=True)
    graph.start("controller_node", config_file=str(PAPER))
    graph.start("sim_node", config_file=str(PAPER), mode="lockstep", watchdog_timeout_s=LOCKSTEP_WATCHDOG_S)
    assert probe.spin_until(lambda: any(stamp_s(m) > 0.3 for _, m in states), START_TIMEOUT_S), graph.output("sim_node")
    graph.procs["sim_node"].send_signal(signal.SIGKILL)
    graph.procs["sim_node"].wait(timeout=10)
    t_restart = time.monotonic()
    graph.start("sim_node", config_file=str(PAPER), mode="lockstep", watchdog_timeout_s=LOCKSTEP_WATCHDOG_S,
                duration_s=RESTART_DURATION_S)
    # the new simulator starts at t_0 = 0 and advances only on accepted commands, so its own final
    # line proves the loop resumed: every step of the new run was commanded, or (a controller
    # starved beyond the watchdog on a loaded machine) counted and declared as self-paced
    assert probe.spin_until(lambda: not graph.alive("sim_node"), 240.0), graph.output("sim_node")[-1500:]
    assert graph.procs["sim_node"].returncode == 0, graph.output("sim_node")[-1500:]
    steps = round(RESTART_DURATION_S * node_parameters(PAPER)["control_rate_hz"])
    final = re.search(rf"t = {RESTART_DURATION_S:.6f} s after {steps} steps; (deterministic|NOT deterministic: "
                      r"(\d+) self-paced periods from t = (\d+\.\d+) s); guard ok: accepted (\d+)",
                      graph.output("sim_node"))
    assert final, graph.output("sim_node")[-1500:] + graph.output("controller_node")[-1500:]
    self_paced = int(final.group(2) or 0)
    assert int(final.group(4)) >= steps - self_paced, final.group(0)
    assert final.group(3) is None or float(final.group(3)) > 0.0, final.group(0)  # commanded from t_0 on
    # the controller saw the clock jump back to the new t_0, reset itself and answered it
    jump = re.search(r"clock jumped back from (\d+\.\d+) s to 0\.000000000 s", graph.output("controller_node"))
    assert jump and float(jump.group(1)) > 0.0, graph.output("controller_node")[-1500:]
    # the probe (matched whenever DDS got to it) heard the new time line in order up to its end
    assert probe.spin_until(lambda: any(stamp_s(m) == RESTART_DURATION_S for t, m in states if t > t_restart), 30.0), (
        "the final state of the new run did not reach the probe")
    line = new_time_line([stamp_s(m) for t, m in states if t > t_restart])
    # non-decreasing: until the first command the simulator republishes t_0
    assert line[-1] == RESTART_DURATION_S and np.all(np.diff(line) >= 0.0), line[:5] + line[-5:]
    for name in ("controller_node", "trajectory_node"):
        assert graph.alive(name), graph.output(name)


def cpu_hogs(n):
    """Start ``n`` busy-looping processes, each ending itself after HOG_LIMIT_S."""
    code = f"import time\nend = time.monotonic() + {HOG_LIMIT_S}\nwhile time.monotonic() < end: pass\n"
    return [subprocess.Popen([sys.executable, "-c", code]) for _ in range(n)]


@pytest.mark.slow
def test_a_lockstep_run_under_a_cpu_hog_stays_deterministic_with_the_default_watchdog(tmp_path):
    log = tmp_path / "up.log"
    hogs = cpu_hogs(2)  # as many as the machine has cores
    try:
        with open(log, "w") as out:
            up = pam_arm_up("--duration", "1.0", stdout=out)  # lockstep, default watchdog
        try:
            assert up.wait(timeout=HOG_LIMIT_S) == 0, log.read_text()[-2000:]
        finally:
            stop_up(up)
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
    text = log.read_text()
    assert "watchdog 5 s" in text  # the lockstep default of pam-arm up reached the simulator
    assert "after 1000 steps; deterministic; guard" in text and "watchdog trips 0" in text, text[-1500:]


@pytest.mark.slow
def test_a_second_commander_beside_a_valve_driver_is_reported_error_and_refused(graph, probe):  # noqa: F811 - imported pytest fixture
    """Checked in a scratch copy with ``Commanders.refusing`` always False: fails."""
    p0 = node_parameters(PAPER)["p0_pa"]
    measured = probe.record(Float64MultiArray, topics.MUSCLE_PRESSURES)
    diagnostics = probe.record(DiagnosticArray, topics.DIAGNOSTICS)
    graph.start("valve_driver", config_file=str(PAPER), mock_lag_s=0.0, watchdog_timeout_s=5.0,
                control_rate_hz=200.0)
    first = probe.publisher(Float64MultiArray, topics.PRESSURE_COMMANDS)
    command = np.full(4, 4.2e5)

    def driver_status(since):
        return [(t, s) for t, a in diagnostics if t >= since
                for s in a.status if s.name == "valve_driver: mock backend"]

    def applied(value, since):
        return any(t > since and np.array_equal(np.array(m.data), value) for t, m in measured)

    assert probe.spin_until(lambda: first.get_subscription_count() > 0 and measured, START_TIMEOUT_S)
    t0 = time.monotonic()
    while not applied(command, t0) and time.monotonic() - t0 < 30.0:
        first.publish(pack_pressures(command.reshape(2, 2)))
        probe.spin_for(0.05)
    assert applied(command, t0), graph.output("valve_driver")
    second = probe.node.create_publisher(Float64MultiArray, topics.PRESSURE_COMMANDS, first.qos_profile)
    t_second = time.monotonic()
    assert probe.spin_until(lambda: any(s.level == DiagnosticStatus.ERROR for _, s in driver_status(t_second)), 30.0)
    t_error = next(t for t, s in driver_status(t_second) if s.level == DiagnosticStatus.ERROR)
    print(f"second commander: ERROR on /diagnostics after {t_error - t_second:.3f} s")
    probe.spin_for(0.5)
    first.publish(pack_pressures((command + 1e4).reshape(2, 2)))  # refused
    probe.spin_for(0.5)
    assert applied(np.full(4, p0), t_error) and not applied(command + 1e4, t_error)
    conflict = "commander conflict: 2 publishers on pressure_commands"  # the log line crosses a pipe: waited for
    assert probe.spin_until(lambda: conflict in graph.output("valve_driver"), START_TIMEOUT_S), (
        graph.output("valve_driver"))
    probe.node.destroy_publisher(second)
    assert graph.alive("valve_driver")



HALF_BUILT = """
import sys
from rclpy.node import Node
from std_msgs.msg import String
from pam_interfaces.runtime.loop import run_node

destroyed = []


class HalfBuilt(Node):
    def __init__(self):
        super().__init__("half_built")
        self.create_subscription(String, "/half_built", lambda msg: None, 1)
        raise ValueError("amplitude_rad: 3 values for 2 joints")

    def destroy_node(self):
        destroyed.append(True)
        super().destroy_node()


code = run_node(HalfBuilt, "half_built", ["half_built"])
print("destroyed" if destroyed else "left to the collector", flush=True)
sys.exit(code)
"""


def test_a_node_whose_constructor_refuses_a_parameter_is_destroyed_before_the_context_ends():
    """A constructor that raises after the rclpy node exists leaves nothing to exit's teardown."""
    proc = subprocess.run([sys.executable, "-c", HALF_BUILT], capture_output=True, text=True, timeout=120.0)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip() == "half_built: invalid parameter or configuration: amplitude_rad: 3 values for 2 joints"
    assert proc.stdout.strip() == "destroyed"


HUNG_NODE_TEARDOWN = """
import sys, threading
import rclpy.node

rclpy.node.Node.destroy_node = lambda self: threading.Event().wait()  # a middleware teardown that never ends
from pam_sim.nodes.sim_node import main

sys.exit(main(sys.argv[1:]))
"""


def test_a_node_whose_ros_teardown_never_ends_still_exits_after_its_close(tmp_path):
    """SIGINT to a simulator whose ``destroy_node`` hangs: its close runs, one line says so, status 0 on time.

    Checked with ``run_node``'s teardown unbounded (as before): the node never exits (the wait
    below times out).
    """
    from pam_interfaces.runtime import discovery
    from pam_interfaces.runtime.stop_signal import TEARDOWN_LIMIT_S

    log = tmp_path / "sim.log"
    with open(log, "w") as out:
        proc = subprocess.Popen([sys.executable, "-c", HUNG_NODE_TEARDOWN, "--ros-args", "-p", "mode:=realtime"],
                                stdout=out, stderr=subprocess.STDOUT)
    try:
        assert wait_for_text(log, "watchdog", proc, START_TIMEOUT_S), log.read_text()
        proc.send_signal(signal.SIGINT)
        status = proc.wait(timeout=TEARDOWN_LIMIT_S + 30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = log.read_text()
    assert status == 0, text
    assert "stopped: " in text, text  # its close ran: outputs safe, summary logged
    assert "sim_node: the ROS teardown did not end within" in text and "Traceback" not in text, text
    registry = discovery._read(discovery._registry_file(int(os.environ.get("ROS_DOMAIN_ID") or 0), None))
    assert all(entry["pid"] != proc.pid for entry in registry.values()), registry  # its participant id given back
