"""The pressure-applying skeleton (pam_sim.nodes.pressure_node) in-process.

Its callbacks are called directly with chosen steady times, so the verdicts do not depend on
the machine's load. The same behaviour over DDS, with separate processes, is in
test_ros_graph.py and test_ros_graph_faults.py.
"""
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from pam_interfaces.cdr import decode_joint_state  # noqa: E402
from pam_interfaces.layout import pack_pressures  # noqa: E402
from pam_interfaces.runtime.guard_state import GuardState  # noqa: E402
from pam_interfaces.runtime.loop import EXIT_FAILURE, steady_clock  # noqa: E402
from pam_sim.nodes import valve_driver  # noqa: E402
from pam_sim.nodes.sim_node import SimNode  # noqa: E402
from pam_sim.nodes.valves import mock  # noqa: E402
from pam_sim.nodes.valves.mock import MockBackend  # noqa: E402

PAPER = Path(__file__).resolve().parents[2] / "config" / "paper.yaml"


@pytest.fixture
def context():
    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def overrides(**values):
    return [Parameter(k, value=v) for k, v in {"config_file": str(PAPER), **values}.items()]


class FailingReads(MockBackend):
    """Mock valves whose feedback fails after the first read (a device that drops off the bus)."""

    vented: list = []

    def __init__(self, n_joints, lag_s):
        super().__init__(n_joints, lag_s)
        self.reads = 0

    def apply(self, pressures_pa):
        super().apply(pressures_pa)
        FailingReads.vented.append(bool(np.all(np.asarray(pressures_pa) == 0.0)))

    def read(self):
        self.reads += 1
        if self.reads > 1:
            raise OSError("bus off")
        return super().read()


def test_a_backend_fault_latches_the_estop_reports_error_vents_and_exits_1(context, monkeypatch):
    monkeypatch.setattr(mock, "BACKEND", FailingReads)
    FailingReads.vented = []
    node = valve_driver.ValveDriverNode(context=context, parameter_overrides=overrides(safe_state="hold"))
    try:
        now = steady_clock()
        node.start(now)  # what the executor's first turn does: open the device, pace
        node.drive(now)  # a healthy tick: the safe state (hold = P0) is written
        assert not node.finished and node.diagnostics(now)[1].level == DiagnosticStatus.OK
        node.drive(now)  # the feedback read raises
        assert node.finished and node.exit_code == EXIT_FAILURE
        assert node.guard.state(now) is GuardState.ESTOP and node.guard.estopped
        assert np.all(node.guard.output(now) == 0.0)  # vent from now on, until ~/reset
        guard, own = node.diagnostics(now)
        assert own.level == DiagnosticStatus.ERROR and "OSError: bus off" in own.message
        assert {kv.key: kv.value for kv in own.values}["fault"] == "OSError: bus off"
        assert "bus off" in {kv.key: kv.value for kv in guard.values}["estop_reason"]
        assert FailingReads.vented == [False, False]  # P0 written on both ticks
        node.close()  # shutdown vents through the backend
        assert FailingReads.vented == [False, False, True]
    finally:
        node.destroy_node()


def test_lockstep_sim_advances_one_period_per_accepted_command_and_self_paces_on_the_watchdog(context):
    node = SimNode(context=context, parameter_overrides=overrides(mode="lockstep", watchdog_timeout_s=0.2))
    try:
        t0 = steady_clock()
        assert not node.pacing and node.sim_time_s == 0.0
        node.on_watchdog(t0)  # before the first command: republish t_0, keep waiting
        assert not node.pacing and node.sim_time_s == 0.0
        for k in (1, 2, 3):
            node._on_command(pack_pressures(np.full((2, 2), 4e5)))
            assert node.sim_time_s == pytest.approx(k * node.period_s) and not node.pacing
        node._on_command(pack_pressures(np.full((1, 2), 4e5)))  # one joint of two: rejected, no step
        assert node.sim_time_s == pytest.approx(3 * node.period_s)
        late = steady_clock() + 0.5
        node.on_watchdog(late)  # the controller went quiet: self-pace with the safe state
        assert node.pacing and node.guard.state(late) is GuardState.WATCHDOG
        assert np.array_equal(node.guard.output(late), node.guard.p0)
        node._on_command(pack_pressures(np.full((2, 2), 4e5)))  # commands resume: lockstep again
        assert not node.pacing and node.sim_time_s == pytest.approx(4 * node.period_s)
        node.on_estop()  # an e-stop acts at once
        assert node.pacing
        node.finish()
        assert node.finished and node.exit_code == 0 and not node.pacing
    finally:
        node.destroy_node()


@pytest.mark.parametrize(("clock_rate_hz", "clock_steps"), [
    (250.0, [0, 4, 8, 11]),  # every 4th step at 1 kHz, and the end of the run
    (1000.0, list(range(12))),  # at the control rate: every step
    (5000.0, list(range(12))),  # above it: still once a step
])
def test_lockstep_clock_goes_out_at_its_rate_in_simulation_time_and_at_the_end(context, clock_rate_hz, clock_steps):
    node = SimNode(context=context, parameter_overrides=overrides(
        mode="lockstep", control_rate_hz=1000.0, duration_s=0.011, clock_rate_hz=clock_rate_hz))
    sent = []
    node._pub_clock.publish = lambda msg: sent.append(msg.clock.sec * 10**9 + msg.clock.nanosec)
    states = []
    publish_state = node._pub_state.publish
    node._pub_state.publish = lambda msg: (states.append(decode_joint_state(msg).header.stamp.nanosec),
                                           publish_state(msg))
    try:
        node.start(steady_clock())  # publishes t_0
        while not node.finished:
            node._on_command(pack_pressures(np.full((2, 2), 4e5)))
        assert states == [k * 1_000_000 for k in range(12)]  # joint_states: every step
        assert sent == [k * 1_000_000 for k in clock_steps]  # /clock: stamps of those steps only
    finally:
        node.destroy_node()


def test_realtime_pacing_counts_periods_from_the_first_executor_turn_not_from_the_constructor(context):
    from rclpy.executors import SingleThreadedExecutor

    node = SimNode(context=context, parameter_overrides=overrides(mode="realtime", control_rate_hz=200.0))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        assert not node.pacing  # nothing is due while the runtime is still setting up
        built = steady_clock()
        while steady_clock() < built + 0.3:  # e.g. imports, gc.freeze, priority: 60 periods at 200 Hz
            pass
        deadline = built + 30.0
        while not node.pacing and steady_clock() < deadline:
            executor.spin_once(timeout_sec=0.1)
        assert node.pacing
        # counted from the start in the first turn: at most the periods since then, none lost
        # (from the constructor on it would have been 10 applied and 50 lost)
        assert node.pacer.due(steady_clock()) <= 2 and node.pacer.lost_periods == 0
    finally:
        executor.remove_node(node)
        node.destroy_node()


def test_a_stalled_loop_is_logged_with_its_likely_cause_at_most_every_stall_log_interval(context, monkeypatch):
    from pam_sim.nodes.pressure_node import STALL_LOG_S

    node = SimNode(context=context, parameter_overrides=overrides(mode="realtime", control_rate_hz=1000.0))
    warnings = []
    monkeypatch.setattr(node, "get_logger", lambda: type("Log", (), {"warning": staticmethod(warnings.append)}))
    try:
        node.start_pacing(100.0)
        node._on_tick(100.35)  # 350 periods due: 10 applied, 340 lost
        node._on_tick(100.351)  # on time again: nothing more
        node._on_tick(100.70)  # a second stall within STALL_LOG_S: suppressed
        node._on_tick(100.70 + STALL_LOG_S)
        assert len(warnings) == 2 and node.pacer.lost_periods > 3 * 300, warnings
        assert warnings[0].startswith("the loop was held up 0.34 s (340 periods lost)")
        assert "pam-arm env" in warnings[0] and warnings[1].endswith("(1 similar suppressed)")
    finally:
        node.destroy_node()
