"""The node suite over real DDS: lockstep runs equal the offline loop, the realtime graph tracks.

Each node is a subprocess (:mod:`graph_harness`); a probe node in the test process records topics.
"""
import math
import re

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from graph_harness import (  # noqa: E402
    LOCKSTEP_DURATION_S,
    PAPER,
    PRIORITY,
    RECORDED_SHARE,
    RIG,
    START_TIMEOUT_S,
    THREE_LINK,
    assert_lockstep_matches_offline,
    node_parameters,
    stamped,
)
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from pam_interfaces import topics  # noqa: E402
from pam_interfaces.layout import unpack_desired, unpack_pressures  # noqa: E402
from pam_interfaces.qos import qos_for  # noqa: E402
from pam_interfaces.runtime.scheduling import fifo_threads  # noqa: E402
from pam_interfaces.runtime.trajectory_buffer import TrajectoryBuffer  # noqa: E402
from pam_sim.metrics import ise_deg2s  # noqa: E402

pytestmark = pytest.mark.ros


def assert_in_order(received, expected, atol=1e-3):
    """Every row of ``received`` equals a row of ``expected`` [Pa], the rows taken in order."""
    k = 0
    for row in received:
        while k < len(expected) and not np.allclose(row, expected[k], rtol=0, atol=atol):
            k += 1
        assert k < len(expected), f"received {row.tolist()} is not the offline run's next value"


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


