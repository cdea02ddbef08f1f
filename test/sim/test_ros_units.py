"""The rclpy-free pieces of the node suite.

Trajectory buffer, mock valves, config defaults, bringup command lines, trajectory
parameters, tick statistics.
"""
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from pam_controller.parameters import GAINS
from pam_controller.parameters import PARAMETERS as CONTROLLER_PARAMETERS
from pam_interfaces import params
from pam_interfaces.layout import DesiredTrajectory
from pam_interfaces.param_spec import ParameterError
from pam_interfaces.runtime.node_support import config_defaults
from pam_interfaces.runtime.trajectory_buffer import Coverage, TrajectoryBuffer
from pam_sim.graph.bringup import node_command, node_commands, node_environment
from pam_sim.nodes.valves.mock import MockBackend
from pam_sim.nodes.valves.settings import PARAMETER_TABLE as VALVE_PARAMETERS
from pam_sim.reference import reference_from_config

CONFIG = Path(__file__).resolve().parents[2] / "config"


def segment(t0, times, fn, stamp=None):
    """Return a DesiredTrajectory whose point i is fn(t0 + times[i]) (positions; rates fn' and fn'')."""
    times = np.asarray(times, dtype=float)
    t = t0 + times
    q = np.stack([fn(t), -fn(t)], axis=1)
    return DesiredTrajectory(t0 if stamp is None else stamp, times, q, 2 * q, 3 * q)


# ------------------------------------------------------------------ trajectory buffer
def test_buffer_exact_on_grid_and_linear_between():
    buf = TrajectoryBuffer(2)
    buf.add(segment(1.0, np.arange(5) * 0.01, np.sin), receipt_s=0.0)
    sample, cov = buf.sample(1.02 + 4e-10)  # a nanosecond-rounding away from a point
    assert cov is Coverage.EXACT
    assert sample.q[0] == np.sin(1.0 + 0.02)
    sample, cov = buf.sample(1.025)
    assert cov is Coverage.INTERPOLATED
    assert sample.q[0] == pytest.approx(0.5 * (np.sin(1.02) + np.sin(1.03)))
    assert sample.qd[1] == pytest.approx(-(np.sin(1.02) + np.sin(1.03)))


def test_buffer_before_holds_first_pose_after_and_empty_have_no_sample():
    buf = TrajectoryBuffer(2)
    assert buf.sample(0.0) == (None, Coverage.EMPTY)
    buf.add(segment(1.0, [0.0, 0.1], np.cos), receipt_s=0.0)
    sample, cov = buf.sample(0.5)
    assert cov is Coverage.BEFORE
    np.testing.assert_array_equal(sample.q, [np.cos(1.0), -np.cos(1.0)])
    np.testing.assert_array_equal(sample.qd, [0.0, 0.0])
    assert buf.sample(1.2) == (None, Coverage.AFTER)


def test_buffer_new_segment_takes_over_from_its_first_point():
    buf = TrajectoryBuffer(2)
    buf.add(segment(0.0, np.arange(10) * 0.1, np.sin), receipt_s=0.0)
    buf.add(segment(0.5, np.arange(3) * 0.1, np.cos), receipt_s=0.0)
    assert buf.sample(0.3)[0].q[0] == pytest.approx(np.sin(0.3))  # older points before 0.5 kept
    assert buf.sample(0.6)[0].q[0] == pytest.approx(np.cos(0.6))  # replaced from 0.5 on
    assert buf.sample(0.9) == (None, Coverage.AFTER)  # the old tail is gone
    assert buf.end_s == pytest.approx(0.7)


def test_buffer_zero_stamp_starts_on_receipt_and_prune_keeps_history():
    buf = TrajectoryBuffer(2, keep_s=0.2)
    buf.add(segment(0.0, np.arange(11) * 0.1, lambda t: t, stamp=0.0), receipt_s=5.0)
    assert buf.sample(5.3)[0].q[0] == pytest.approx(0.3)
    buf.prune(5.6)  # keeps 5.6 - keep_s and the point before it
    assert buf.sample(5.3)[1] is Coverage.EXACT
    assert buf.sample(5.2)[1] is Coverage.BEFORE
    np.testing.assert_allclose(buf.last_position(), [1.0, -1.0])


@pytest.mark.parametrize("t_s", [0.5, 1.0, 1.02 + 4e-10, 1.025, 1.04, 1.2])
def test_sample_into_writes_the_samples_values_and_leaves_uncovered_times_alone(t_s):
    """The controller's lookup (sample_into its reference buffer) gives sample()'s values for every coverage."""
    buf = TrajectoryBuffer(2)
    out = np.full(6, 7.0)
    assert buf.sample_into(t_s, out) is Coverage.EMPTY and (out == 7.0).all()
    buf.add(segment(1.0, np.arange(5) * 0.01, np.sin), receipt_s=0.0)
    sample, coverage = buf.sample(t_s)
    assert buf.sample_into(t_s, out) is coverage
    if sample is None:
        assert coverage is Coverage.AFTER and (out == 7.0).all()
    else:
        assert out.tobytes() == np.concatenate(sample).tobytes()


# ------------------------------------------------------------------------ mock valves
def test_mock_backend_is_a_first_order_lag_and_rejects_bad_input():
    now = [0.0]
    valves = MockBackend(1, lag_s=0.1, clock=lambda: now[0])
    np.testing.assert_array_equal(valves.read(), np.zeros((1, 2)))  # starts vented
    valves.apply(np.array([[4e5, 2e5]]))
    now[0] = 0.1
    np.testing.assert_allclose(valves.read(), [[4e5 * (1 - math.exp(-1)), 2e5 * (1 - math.exp(-1))]])
    now[0] = 2.0
    np.testing.assert_allclose(valves.read(), [[4e5, 2e5]], rtol=1e-8)
    for bad in (np.zeros((2, 2)), np.array([[np.nan, 0.0]])):
        with pytest.raises(ValueError):
            valves.apply(bad)
    with pytest.raises(ValueError):
        MockBackend(1, lag_s=-1.0)


def test_mock_backend_result_does_not_depend_on_call_rate():
    now = [0.0]
    coarse = MockBackend(1, 0.05, clock=lambda: now[0])
    fine = MockBackend(1, 0.05, clock=lambda: now[0])
    target = np.array([[3e5, 1e5]])
    coarse.apply(target)
    fine.apply(target)
    for k in range(1, 11):
        now[0] = 0.003 * k
        fine.read()
    np.testing.assert_allclose(coarse.read(), fine.read(), rtol=1e-12)


# -------------------------------------------------------------------- config defaults
def test_config_defaults_of_the_paper_config():
    cfg = yaml.safe_load((CONFIG / "paper.yaml").read_text())
    got = config_defaults(cfg)
    assert got["p0_pa"] == cfg["controller"]["p0_pa"]
    assert got["p_max_pa"] == cfg["plant"]["p_max_pa"]  # no controller limit: the supply limit
    assert "p_min_pa" not in got  # schema default (0 Pa gauge, venting)
    assert got["control_rate_hz"] == cfg["simulation"]["rate_hz"]
    assert got["controller_type"] == cfg["controller"]["type"]
    assert {g: got[g] for g in cfg["controller"]["gains"] if g in got} == {
        g: v for g, v in cfg["controller"]["gains"].items() if g in GAINS}
    assert got["joint_names"] == ["joint1", "joint2"]
    params.validate_parameters(got, table={**params.PARAMETERS, **CONTROLLER_PARAMETERS, **VALVE_PARAMETERS})


def test_config_defaults_of_the_three_link_config():
    cfg = yaml.safe_load((CONFIG / "three_link.yaml").read_text())
    got = config_defaults(cfg)
    assert got["joint_names"] == ["joint1", "joint2", "joint3"]
    assert got["p_max_pa"] == cfg["controller"]["p_max_pa"]  # the controller limit wins


@pytest.mark.parametrize("cfg, name", [
    ({"controller": {"p0_pa": [[3e5, 3e5], [3e5, 4e5]]}}, "p0_pa"),
    ({"controller": {"gains": {"k2": 1.5}}}, "k2"),
    ({"simulation": {"rate_hz": 0.5}}, "control_rate_hz"),
    ({"controller": {"type": "pid"}}, "controller_type"),
])
def test_config_defaults_reject_values_the_nodes_cannot_take(cfg, name):
    with pytest.raises(ParameterError) as info:
        config_defaults(cfg)
    assert info.value.name == name
    assert "config key" in str(info.value)


def test_uniform_per_muscle_p0_collapses_to_one_value():
    assert config_defaults({"controller": {"p0_pa": [[3e5, 3e5], [3e5, 3e5]]}})["p0_pa"] == 3e5


# --------------------------------------------------------------------- bringup helpers
def test_node_commands_type_parameters_for_rclpy():
    cmds = {c.name: c.argv for c in node_commands(Path("/x.yaml"), "lockstep", 2,
                                                  {"sim_node": {"watchdog_timeout_s": 1}})}
    assert list(cmds) == ["trajectory_node", "controller_node", "sim_node"]  # simulator last
    sim = " ".join(cmds["sim_node"])
    assert "mode:=lockstep" in sim and "duration_s:=2.0" in sim and "watchdog_timeout_s:=1" in sim
    assert "use_sim_time:=true" in " ".join(cmds["trajectory_node"])
    argv = node_command("trajectory_node", {"amplitude_rad": [1, 0.5], "x": True}).argv
    assert "amplitude_rad:=[1, 0.5]" in argv and "x:=true" in argv


def test_node_environment_defaults_to_loopback_discovery():
    assert node_environment({})["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert node_environment({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"


def test_node_environment_defaults_to_one_blas_thread():
    assert node_environment({})["OPENBLAS_NUM_THREADS"] == "1"
    assert node_environment({"OPENBLAS_NUM_THREADS": "4"})["OPENBLAS_NUM_THREADS"] == "4"


# ------------------------------------------------------------------ trajectory params
def test_trajectory_parameters_override_the_config_section():
    pytest.importorskip("rclpy")
    from pam_sim.nodes.trajectory_node import trajectory_section

    cfg = yaml.safe_load((CONFIG / "paper.yaml").read_text())["trajectory"]
    section = trajectory_section(cfg, "sinusoid", {"offset_rad": [0.1, -0.1]}, 2)
    ref = reference_from_config(section, 2)
    np.testing.assert_allclose(ref(0.0).q, [0.1, -0.1])
    quintic = trajectory_section(cfg, "quintic", {"times_s": [0.0, 1.0], "points_rad": [0, 0, 1, 2]}, 2)
    assert "amplitude_rad" not in quintic  # the config's sinusoid keys do not apply
    np.testing.assert_allclose(reference_from_config(quintic, 2)(1.0).q, [1.0, 2.0])
    with pytest.raises(ParameterError, match="points_rad"):
        trajectory_section(cfg, "quintic", {"points_rad": [0.0, 1.0, 2.0]}, 2)


def test_tick_stats_report_deviation_from_the_period():
    from pam_sim.nodes.pacing import TickStats

    stats = TickStats(0.002, range_us=1000)
    assert stats.summary()["jitter_p50_us"] is None
    for t in (0.0, 0.002, 0.0045, 0.006):  # intervals 2.0, 2.5, 1.5 ms
        stats.tick(t)
    s = stats.summary()
    assert s["ticks"] == 3
    assert s["jitter_p50_us"] == pytest.approx(500.0)
    assert s["jitter_max_us"] == pytest.approx(500.0)
    for k in range(1, 201):  # 200 more: two ticks 3 ms late (beyond the bins), each making two intervals off
        stats.tick(0.006 + k * 0.002 + (0.003 if k in (50, 100) else 0.0))
    s = stats.summary()
    assert s["ticks"] == 203 and s["jitter_p50_us"] == 0.0 and s["jitter_max_us"] == pytest.approx(3000.0)
    assert s["jitter_p99_us"] == 1000.0  # 4 of 203 intervals (> 1 %) in the last bin


def test_pacer_returns_each_period_once_and_bounds_the_catch_up():
    from pam_sim.nodes.pacing import Pacer

    pacer = Pacer(0.01, max_catch_up=10)
    pacer.start(0.0)
    assert [pacer.due(t) for t in (0.005, 0.0101, 0.0349)] == [0, 1, 2]  # 3 periods elapsed, each once
    assert pacer.due(0.2049) == 10  # 20 elapsed, 17 due: 10 applied, 7 lost, counting restarts here
    assert (pacer.late_ticks, pacer.lost_periods) == (1, 7)
    assert pacer.due(0.2155) == 1
    pacer.start(5.0)  # a new pacing session counts from its own start
    assert pacer.due(5.0) == 0 and pacer.due(5.0301) == 3
    s = pacer.summary()
    assert (s["late_ticks"], s["lost_periods"]) == (1, 7) and s["ticks"] == 5  # restart drops one interval
    with pytest.raises(ValueError, match="period_s"):
        Pacer(0.0)


def test_a_tick_that_lost_a_fifth_of_a_second_or_more_is_a_stall_with_its_likely_cause():
    from pam_sim.nodes.pacing import STALL_WARN_S, Pacer, stall_warning

    pacer = Pacer(0.001, max_catch_up=10)
    pacer.start(0.0)
    assert pacer.due(0.3435) == 10 and pacer.last_lost == 333  # 343 due: a send held up 333 ms
    assert pacer.due(0.3445) == 1 and pacer.last_lost == 0
    line = stall_warning(333, 0.001)
    assert line.startswith("the loop was held up 0.33 s (333 periods lost)") and 'eval "$(pam-arm env)"' in line
    assert stall_warning(round(STALL_WARN_S / 0.001) - 1, 0.001) == "" and stall_warning(40, 0.005)
