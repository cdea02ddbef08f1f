"""Faults around the nodes, in-process.

A restarted clock at the controller, a second commander at the pressure-applying nodes, a lockstep
run that stopped being deterministic, a plant fault. Callbacks are called directly (or the graph is
spun until a condition holds, bounded), so the verdicts do not depend on the machine's load. The
same faults with separate processes are in test_node_faults_graph.py.
"""
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from test_pressure_node import context, overrides  # noqa: E402,F401 - the in-process node fixture

from pam_controller.node import ControllerNode  # noqa: E402
from pam_interfaces import topics  # noqa: E402
from pam_interfaces.layout import pack_joint_state, pack_pressures  # noqa: E402
from pam_interfaces.qos import qos_for  # noqa: E402
from pam_interfaces.runtime.guard_state import GuardState  # noqa: E402
from pam_interfaces.runtime.loop import steady_clock  # noqa: E402
from pam_sim.nodes import valve_driver  # noqa: E402
from pam_sim.nodes.commanders import GRAPH_POLL_S  # noqa: E402
from pam_sim.nodes.sim_node import SimNode  # noqa: E402
from pam_sim.nodes.valves import mock  # noqa: E402
from pam_sim.nodes.valves.mock import MockBackend  # noqa: E402

DISCOVERY_LIMIT_S = 30.0
"""Bound of every wait for the graph (generous: a loaded machine discovers slowly)."""


# ---------------------------------------------------------------- clock jumps back
def test_a_clock_that_jumps_back_resets_the_controller_with_a_warning_and_it_answers(context):  # noqa: F811 - imported pytest fixture
    """Checked in a scratch copy without the controller's reset in ``_on_time_jump``: fails on γ."""
    node = ControllerNode(context=context, parameter_overrides=overrides(trajectory_wait_s=0.0))
    sent = []
    node._pub.publish = sent.append  # the commands, without DDS
    names = node._names
    try:
        def state(t):
            return pack_joint_state(names, [0.1, 0.2], [0.0, 0.0], None, t)

        for t in (1.000, 1.001, 1.002):
            node._on_state(state(t))
        assert len(sent) == 3
        node._on_state(state(1.002))  # the same stamp again (start-up republishing): ignored
        assert len(sent) == 3 and node._count["stale_states"] == 1
        node._controller.gamma = 7.0 * node._controller.initial_gamma() + 1.0  # an adapted γ
        node._on_state(state(0.0))  # a new simulator starts at t = 0
        assert len(sent) == 4, "the state after the jump got no command"
        assert node._count["time_jumps"] == 1 and node._last_stamp == 0.0
        assert np.array_equal(node._controller.gamma, node._controller.initial_gamma())
        node._on_state(state(0.001))  # and the loop goes on on the new time line
        assert len(sent) == 5 and node._count["time_jumps"] == 1
    finally:
        node.destroy_node()


def test_the_controller_reports_on_diagnostics_before_its_first_state(context):  # noqa: F811 - imported pytest fixture
    """Checked in a scratch copy without the ``_last_out is not None`` guard of ``_on_diagnostics``: fails."""
    # a controller started before its simulator (or a valve rig) must say it is waiting, not
    # fail in its diagnostics callback (it did: the chatter flag read the absent last output)
    node = ControllerNode(context=context, parameter_overrides=overrides(trajectory_wait_s=0.0))
    reports = []
    node._pub_diag.publish = reports.append
    try:
        node._on_diagnostics()
        (status,) = reports[-1].status
        values = {kv.key: kv.value for kv in status.values}
        assert status.level == DiagnosticStatus.OK and values["states"] == "0" and "chatter_risk" not in values
        node._pub.publish = lambda _msg: None
        node._on_state(pack_joint_state(node._names, [0.1, 0.2], [0.0, 0.0], None, 1.0))
        node._on_diagnostics()
        values = {kv.key: kv.value for kv in reports[-1].status[0].values}
        assert values["states"] == "1" and values["chatter_risk"] in ("true", "false")
    finally:
        node.destroy_node()


# ---------------------------------------------------------------- two commanders
class RecordingBackend(MockBackend):
    """Mock valves that remember every setpoint written."""

    written: list = []

    def apply(self, pressures_pa):
        super().apply(pressures_pa)
        RecordingBackend.written.append(np.array(pressures_pa))


def spin_until(executor, predicate, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end and not predicate():
        executor.spin_once(timeout_sec=0.01)
    return predicate()


def test_a_second_commander_is_reported_error_and_the_valve_driver_refuses_and_applies_the_safe_state(
        context, monkeypatch):  # noqa: F811 - imported pytest fixture
    """Checked in a scratch copy with ``Commanders.refusing`` always False: fails."""
    monkeypatch.setattr(mock, "BACKEND", RecordingBackend)
    RecordingBackend.written = []
    driver = valve_driver.ValveDriverNode(context=context, parameter_overrides=overrides(
        safe_state="hold", watchdog_timeout_s=10.0))
    other = rclpy.create_node("second_commander", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(driver)
    executor.add_node(other)
    qos = qos_for(topics.PRESSURE_COMMANDS).to_rclpy()
    try:
        assert driver.commanders.refuse_multiple  # on by default for the valve driver
        command = np.full((2, 2), 4.2e5)
        first = other.create_publisher(Float64MultiArray, topics.PRESSURE_COMMANDS, qos)
        assert spin_until(executor, lambda: driver.commanders.count == 1, DISCOVERY_LIMIT_S)
        driver._on_command(pack_pressures(command))  # one commander: applied
        driver.drive(steady_clock())
        assert np.array_equal(RecordingBackend.written[-1], command)
        assert driver.diagnostics(steady_clock())[1].level == DiagnosticStatus.OK

        t_second = time.monotonic()
        second = other.create_publisher(Float64MultiArray, topics.PRESSURE_COMMANDS, qos)
        assert spin_until(executor, lambda: driver.commanders.count == 2, DISCOVERY_LIMIT_S)
        print(f"second commander seen after {time.monotonic() - t_second:.3f} s (poll {GRAPH_POLL_S} s)")
        own = driver.diagnostics(steady_clock())[1]
        assert own.level == DiagnosticStatus.ERROR and "2 publishers on pressure_commands" in own.message
        assert driver.commanders.refusing and driver.pacing
        accepted = driver.guard.status(steady_clock())["accepted"]
        driver._on_command(pack_pressures(np.full((2, 2), 5e5)))  # refused
        assert driver.guard.status(steady_clock())["accepted"] == accepted and driver.commanders.refused == 1
        driver.drive(steady_clock())  # the safe state (hold = P0), not the last accepted command
        assert np.array_equal(RecordingBackend.written[-1], driver.guard.p0)

        other.destroy_publisher(second)
        assert spin_until(executor, lambda: driver.commanders.count == 1, DISCOVERY_LIMIT_S)
        assert not driver.commanders.refusing and driver.diagnostics(steady_clock())[1].level == DiagnosticStatus.OK
        driver.drive(steady_clock())  # the command from before the conflict is not resumed
        assert np.array_equal(RecordingBackend.written[-1], driver.guard.p0)
        driver._on_command(pack_pressures(command))
        driver.drive(steady_clock())
        assert np.array_equal(RecordingBackend.written[-1], command)
        other.destroy_publisher(first)
    finally:
        executor.shutdown()
        other.destroy_node()
        driver.destroy_node()


def test_the_simulator_reports_a_second_commander_and_a_second_pressure_writer_but_keeps_applying(context):  # noqa: F811 - imported pytest fixture
    """Checked in a scratch copy counting no other ``muscle_pressures`` writer in ``_on_graph``: fails."""
    sim = SimNode(context=context, parameter_overrides=overrides(mode="realtime"))
    other = rclpy.create_node("valve_driver_beside", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(sim)
    executor.add_node(other)
    try:
        assert not sim.commanders.refuse_multiple  # the simulator's default: report, do not refuse
        for topic in (topics.PRESSURE_COMMANDS, topics.PRESSURE_COMMANDS, topics.MUSCLE_PRESSURES):
            other.create_publisher(Float64MultiArray, topic, qos_for(topic).to_rclpy())
        assert spin_until(executor, lambda: sim.commanders.count == 2 and sim.commanders.other_writers == 1,
                          DISCOVERY_LIMIT_S)
        own = sim.diagnostics(steady_clock())[1]
        assert own.level == DiagnosticStatus.ERROR
        assert "2 publishers on pressure_commands" in own.message and "muscle_pressures" in own.message
        sim._on_command(pack_pressures(np.full((2, 2), 4.2e5)))
        assert sim.guard.state(steady_clock()) is GuardState.OK and not sim.commanders.refusing
    finally:
        executor.shutdown()
        other.destroy_node()
        sim.destroy_node()


# ---------------------------------------------------------------- lockstep determinism
def test_a_lockstep_run_that_self_paces_says_loudly_it_is_no_longer_deterministic(context):  # noqa: F811 - imported pytest fixture
    """Checked in a scratch copy without the count of self-paced periods in ``SimNode.drive``: fails."""
    node = SimNode(context=context, parameter_overrides=overrides(mode="lockstep", watchdog_timeout_s=0.2))
    try:
        for _ in range(3):
            node._on_command(pack_pressures(np.full((2, 2), 4e5)))
        assert "; deterministic; " in node.summary()
        assert {kv.key: kv.value for kv in node.diagnostics(steady_clock())[1].values}["deterministic"] == "true"
        late = steady_clock() + 0.5
        node.on_watchdog(late)  # the controller went quiet: the node paces itself
        node.drive(late, 2)  # two periods on the wall clock, not by a command
        own = node.diagnostics(late)[1]
        values = {kv.key: kv.value for kv in own.values}
        assert own.level == DiagnosticStatus.WARN and "NOT deterministic (2 self-paced periods)" in own.message
        assert values["deterministic"] == "false" and values["self_paced_periods"] == "2"
        assert f"NOT deterministic: 2 self-paced periods from t = {3 * node.period_s:.6f} s" in node.summary()
        node._on_command(pack_pressures(np.full((2, 2), 4e5)))  # back to lockstep: the verdict stays
        assert "NOT deterministic" in node.summary()
    finally:
        node.destroy_node()


# ---------------------------------------------------------------- a plant fault
@pytest.mark.parametrize("fault", ["domain", "non-finite"])
def test_a_failing_plant_step_latches_the_estop_reports_error_and_ends_the_simulator_with_1(context, fault):  # noqa: F811 - imported pytest fixture
    """Checked in a scratch copy without the ``APPLY_FAULTS`` handler of ``PressureNode.drive``: both fail."""
    sim = SimNode(context=context, parameter_overrides=overrides(mode="realtime"))
    published = []
    sim._pub_diag.publish = published.append  # what /diagnostics gets, without DDS
    try:
        now = steady_clock()
        sim.drive(now)  # a healthy step
        assert not sim.finished
        if fault == "domain":
            def hold(t, period, substeps):
                raise ValueError("stretch [1.0317] outside the geometric limits (0.1032, 1.0311) of this muscle")
        else:
            def hold(t, period, substeps):
                sim._run.x[:] = np.nan
        sim._run.hold = hold
        sim.drive(now)
        assert sim.finished and sim.exit_code == 1 and sim.fault
        assert sim.guard.state(now) is GuardState.ESTOP and np.all(sim.guard.output(now) == 0.0)
        assert published, "the ERROR was not published at once"
        own = [s for s in published[-1].status if s.name == "sim_node: simulator"][0]
        assert own.level == DiagnosticStatus.ERROR
        if fault == "domain":
            assert "outside the geometric limits" in own.message
        else:  # a NaN state fails the model's domain check when it is reported (before it is published)
            assert "nan" in own.message
        steps = sim._k
        sim._on_tick()  # a finished node applies nothing more
        assert sim._k == steps
    finally:
        sim.destroy_node()
