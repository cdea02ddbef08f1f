"""The valve driver against live simulated hardware on loopback.

A simulated Modbus TCP coupler on 127.0.0.1 holding a regulator bank with a first-order lag, and a
simulated valve board on a pseudo-terminal pair (pam_sim.nodes.valves.peers; each serves
from a child process, so the probe's work in this process cannot delay its answers).

* the full graph (trajectory, controller, valve_driver with each backend) tracks: the arm
  (sim_node, remapped to take the valve driver's *measured* pressures as its input) moves
  with the pressures the simulated regulators really reached;
* every fault (nothing at start, peer gone, timeout, garbled frame, device status,
  feedback far from the command) latches the e-stop, vents where the link still works
  (else the device's own watchdog vents), publishes ERROR on /diagnostics and ends the
  node with exit code 1; the time from injection to the ERROR and to the exit is printed
  (``pytest -s``), judged only through generous bounded waits;
* an invalid valves section or parameter stops the driver (exit 2) before any request.
Each test starts at most four node processes and every wait is bounded.
"""
import math
from pathlib import Path
import time

import numpy as np
import pytest
import yaml

pytest.importorskip("rclpy")
pytest.importorskip("pymodbus")
pytest.importorskip("serial")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from graph_harness import START_TIMEOUT_S, node_parameters, stamped  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from pam_interfaces import topics  # noqa: E402
from pam_interfaces.layout import pack_pressures, unpack_desired, unpack_pressures  # noqa: E402
from pam_interfaces.qos import qos_for  # noqa: E402
from pam_interfaces.runtime.trajectory_buffer import TrajectoryBuffer  # noqa: E402
from pam_sim.nodes.valves.peers import PeerProcess, free_port  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]

PAPER = Path(__file__).resolve().parents[2] / "config" / "paper.yaml"
LAG_S = 0.02
FAULT_TIMEOUT_S = 30.0
"""Bound of every wait for a fault's consequences (generous: a loaded machine)."""


def write_config(tmp_path, base, valves, name="rig.yaml"):
    cfg = yaml.safe_load(Path(base).read_text())
    cfg["valves"] = valves
    path = tmp_path / name
    path.write_text(yaml.safe_dump(cfg))
    return str(path)


def level(status):
    return status.level if isinstance(status.level, int) else ord(status.level)


def backend_errors(diagnostics):
    """(receive time, message) of every ERROR status of a backend."""
    return [(t, s.message) for t, m in diagnostics for s in m.status if "backend" in s.name and level(s) == 2]


# ------------------------------------------------------------------ the full graph
@pytest.mark.parametrize("kind", ["modbus", "serial"])
def test_full_graph_tracks_through_simulated_regulators(kind, graph, probe, tmp_path):
    # trajectory -> controller -> valve_driver -> simulated regulators -> measured pressures ->
    # the arm. The arm is sim_node in lockstep, remapped to take the valve driver's measured
    # pressures as its input, so it advances one 5 ms period per driver tick. The driver ticks
    # at a sixth of that rate in wall time (33 Hz): simulated time runs 6x slower than the wall
    # clock, which leaves the controller 30 ms per period, so the verdict stands on a loaded
    # machine (in realtime the arm ran away from a controller starved at load 20; at 4x and
    # 100 Hz the error still varied with the load). The regulators' 60 ms wall-clock lag is
    # ~10 ms of simulated time, and the pressure read after a write reflects the previous
    # command: the loop has two periods of delay plus the lag, so the boundary layer is widened
    # to 2 rad/s and the reference slowed to 0.5 rad/s. Offline (same gains, 20 ms lag, no
    # delay) the error has a transient of up to 0.1 rad that is over by 3 s; the graph's comes
    # ~2 s later (measured: 0.11-0.13 rad at 3 s, < 0.015 rad from 4.5 s on), so the error is
    # judged from 5 s on against the streamed plan: rms < 0.05, peak < 0.15 rad (an arm that
    # does not track: ~0.2-0.7 rad).
    duration, rate, dilation, settle = 8.0, 200.0, 6.0, 5.0
    names = node_parameters(PAPER)["joint_names"]
    peer = PeerProcess(kind, len(names), lag_s=dilation * 0.01)  # 10 ms of simulated time
    try:
        config = write_config(tmp_path, PAPER, {**peer.valves_config(timeout_s=2.0),
                                               "feedback_tolerance_pa": 3e5, "feedback_timeout_s": 4.0})
        states = probe.record(JointState, topics.JOINT_STATES)
        measured = probe.record(Float64MultiArray, topics.MUSCLE_PRESSURES)
        plan = probe.record(JointTrajectory, topics.DESIRED_TRAJECTORY, qos_for(topics.DESIRED_TRAJECTORY).to_rclpy())
        commands = probe.record(Float64MultiArray, topics.PRESSURE_COMMANDS)
        graph.start("trajectory_node", config_file=config, control_rate_hz=rate, frequency_rad_s=[0.5, 0.5],
                    use_sim_time=True)
        graph.start("controller_node", config_file=config, control_rate_hz=rate, phi_c=2.0)
        graph.start("sim_node", config_file=config, mode="lockstep", duration_s=duration, control_rate_hz=rate,
                    watchdog_timeout_s=2.0,
                    remap={topics.PRESSURE_COMMANDS: topics.MUSCLE_PRESSURES, topics.MUSCLE_PRESSURES: "arm_pressures"})
        graph.start("valve_driver", config_file=config, control_rate_hz=rate / dilation, watchdog_timeout_s=4.0)
        assert probe.spin_until(lambda: commands, START_TIMEOUT_S), "no pressure command"
        t_control = stamped(states)[0][-1] if states else 0.0  # simulation time of the first command
        assert probe.spin_until(lambda: not graph.alive("sim_node"),
                                60.0 + 4 * dilation * duration), graph.output("sim_node")[-800:]
        assert graph.procs["sim_node"].returncode == 0, graph.output("sim_node")
        assert graph.alive("valve_driver"), graph.output("valve_driver")
        t, q = stamped(states)
        assert np.all(np.isfinite(q))
        judged = t >= t_control + settle
        assert judged.sum() > 0.5 * rate * (duration - settle), f"only {judged.sum()} states after {settle} s"
        desired = TrajectoryBuffer(len(names), keep_s=math.inf)
        for _, m in plan:
            desired.add(unpack_desired(m, names), 0.0)
        error = q[judged] - np.array([desired.sample(ti)[0].q for ti in t[judged]])
        rms, peak = np.sqrt(np.mean(error**2, axis=0)), np.abs(error).max(axis=0)
        # the regulators really moved: their feedback varies with the commands
        fed = np.array([unpack_pressures(m, len(names)) for _, m in measured[len(measured) // 2:]])
        assert fed.shape[0] > rate / dilation and fed.std(axis=0).min() > 1e3, "regulator feedback did not move"
        print(f"{kind}: rms e = {rms}, max |e| = {peak} rad; {peer.get('bank.writes')} setpoint writes")
        assert np.all(rms < 0.05) and np.all(peak < 0.15), (
            f"{kind} tracking error rms {rms}, max {peak} rad\n{graph.output('valve_driver')[-800:]}")
        graph.stop()  # SIGINT: the driver vents on the way out
        assert graph.procs["valve_driver"].returncode == 0, graph.output("valve_driver")
        assert not np.any(peer.get("bank.setpoints")), "the driver did not vent on SIGINT"
    finally:
        graph.stop()
        peer.close()


# ------------------------------------------------------------------------ faults
CMD = np.array([[4e5, 2e5], [3e5, 1e5]])

FAULTS = {
    # name: (backend, injection, channels that must end vented, what vents them)
    "modbus peer gone": ("modbus", lambda p: p.vanish(), range(4), "coupler watchdog"),
    "modbus timeout": ("modbus", lambda p: p.set("stall_s", 4.0), range(4), "unconfirmed vent"),
    "modbus stuck valve": ("modbus", lambda p: p.get("bank.fail", 0, "stuck"), range(1, 4), "driver"),
    "serial peer gone": ("serial", lambda p: p.vanish(), range(4), "board watchdog"),
    "serial timeout": ("serial", lambda p: p.set("silent", True), range(4), "unconfirmed vent"),
    "serial garbled frame": ("serial", lambda p: p.set("garble_next", True), range(4), "driver"),
    "serial device status": ("serial", lambda p: p.set("status", 1), range(4), "driver"),
    "serial burst muscle": ("serial", lambda p: p.get("bank.fail", 0, "burst"), range(4), "driver"),
}
"""A device watchdog vents when the link is gone; after a timeout the driver's vent is written
but not confirmed (the device applies it, its answer does not come in time)."""
DEVICE_WATCHDOG_MS = 2000
"""Coupler / board watchdog of the fault tests (generous: a loaded machine's late ticks)."""


@pytest.mark.parametrize("fault", list(FAULTS))
def test_a_fault_latches_the_estop_vents_reports_error_and_exits_1(fault, graph, probe, tmp_path):
    kind, inject, vented, by = FAULTS[fault]
    peer = PeerProcess(kind, 2, lag_s=LAG_S, **({"watchdog_ms": DEVICE_WATCHDOG_MS} if kind == "serial" else {}))
    try:
        # a 1 s answer timeout and feedback window: at load 20 answers later than 0.25 s faulted the
        # driver before the injection (a timeout, then pymodbus's transaction-id mismatch)
        valves = {**peer.valves_config(timeout_s=1.0), "feedback_tolerance_pa": 1e5, "feedback_timeout_s": 1.0}
        if kind == "modbus":
            valves["modbus"]["watchdog"] = {"address": 200, "value": DEVICE_WATCHDOG_MS}
        config = write_config(tmp_path, PAPER, valves)
        diagnostics = probe.record(DiagnosticArray, topics.DIAGNOSTICS)
        measured = probe.record(Float64MultiArray, topics.MUSCLE_PRESSURES)
        proc = graph.start("valve_driver", config_file=config, control_rate_hz=100.0, watchdog_timeout_s=1.0)
        pub = probe.publisher(Float64MultiArray, topics.PRESSURE_COMMANDS)
        command = CMD.copy()

        def reached():
            pub.publish(pack_pressures(command))
            return bool(measured) and np.allclose(unpack_pressures(measured[-1][1], 2), command, atol=1e3)

        assert probe.spin_until(reached, START_TIMEOUT_S), graph.output("valve_driver")
        inject(peer)
        if fault == "modbus stuck valve":
            command = CMD * [[0.25, 1.0], [1.0, 1.0]]  # the stuck valve cannot follow
        t_inject = time.monotonic()
        exited = probe.spin_until(lambda: (pub.publish(pack_pressures(command)), proc.poll() is not None)[1],
                                  FAULT_TIMEOUT_S)
        t_exit = time.monotonic()
        assert exited, f"{fault}: the driver is still running\n{graph.output('valve_driver')}"
        assert proc.returncode == 1, graph.output("valve_driver")
        assert probe.spin_until(lambda: backend_errors(diagnostics), 5.0), f"{fault}: no ERROR on /diagnostics"
        t_error, message = backend_errors(diagnostics)[0]
        assert "BackendFault" in message
        text = graph.output("valve_driver")
        assert "e-stop latched" in text and ("could not vent" in text) == (by != "driver"), text
        assert probe.spin_until(lambda: not np.any(peer.get("bank.setpoints")[list(vented)]), 10.0), (
            f"{fault}: channels {list(vented)} not vented by the {by}: {peer.get('bank.setpoints')}")
        print(f"{fault}: ERROR {1e3 * (t_error - t_inject):.0f} ms, exit {1e3 * (t_exit - t_inject):.0f} ms "
              f"after injection (this process's view); vented by the {by}: {message[:90]}")
    finally:
        graph.stop()
        peer.close()


@pytest.mark.parametrize("kind", ["modbus", "serial"])
def test_no_device_at_start_is_a_fault_not_a_hang(kind, graph, probe, tmp_path):
    diagnostics = probe.record(DiagnosticArray, topics.DIAGNOSTICS)
    config = write_config(tmp_path, PAPER, {"backend": kind, "serial": {"port": str(tmp_path / "ttyNONE")}, "modbus": {
        "port": free_port(), "connect_timeout_s": 1.0, "setpoint": {"address": 0}, "feedback": {"address": 100}}})
    proc = graph.start("valve_driver", config_file=config)
    assert probe.spin_until(lambda: proc.poll() is not None, 60.0), "the driver hangs without its device"
    text = graph.output("valve_driver")
    assert proc.returncode == 1, text
    assert ("no Modbus TCP peer" if kind == "modbus" else "cannot open") in text
    assert "could not vent through the" in text and "BackendFault: connect: no link" in text
    assert "Traceback" not in text
    assert probe.spin_until(lambda: backend_errors(diagnostics), 5.0), "no ERROR on /diagnostics"


# ----------------------------------------------------------------- invalid starts
def test_an_invalid_valves_section_or_parameter_stops_the_driver_before_any_request(graph, probe, tmp_path):
    peer = PeerProcess("serial", 2)
    try:
        seen = probe.record(Float64MultiArray, topics.MUSCLE_PRESSURES)
        bad = write_config(tmp_path, PAPER, {**peer.valves_config(), "feedback_timeout_s": -1.0}, "bad.yaml")
        cases = [({"config_file": bad}, "valves.feedback_timeout_s"),
                 ({"config_file": write_config(tmp_path, PAPER, peer.valves_config()), "serial_baud": 10},
                  "serial_baud")]
        for i, (parameters, key) in enumerate(cases):
            proc = graph.start("valve_driver", **parameters)
            assert proc.wait(timeout=60) == 2, graph.output("valve_driver")
            text = graph.output("valve_driver")
            assert "invalid parameter or configuration" in text and key in text, text
            assert "Traceback" not in text
        assert peer.get("frames") == 0 and peer.get("rejected") == 0, "the board was talked to"
        probe.spin_for(0.2)
        assert not seen
    finally:
        peer.close()
