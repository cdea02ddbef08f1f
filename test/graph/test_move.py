"""``pam-arm move`` against a running graph.

``pam-arm up`` (lockstep) and a valve driver with the mock backend (the arm simulated behind
it). Exit codes 0 reached, 1 not in time, 2 refused. Each test runs one graph and a few bounded
``pam-arm move`` processes.
"""
import os
from pathlib import Path
import subprocess
import sys

import pytest
import yaml

pytest.importorskip("rclpy")

from graph_harness import START_TIMEOUT_S  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from pam_interfaces import topics  # noqa: E402
from pam_sim.graph.bringup import node_environment, stop_all  # noqa: E402

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[2] / "config"
MOVE_TIMEOUT_S = 300.0


def move(*argv):
    """Run ``pam-arm move`` (bounded); the completed process."""
    return subprocess.run([sys.executable, "-m", "pam_sim.cli", "move", *argv], env=node_environment(dict(os.environ)),
                          capture_output=True, text=True, timeout=MOVE_TIMEOUT_S)


def test_move_against_pam_arm_up(tmp_path, probe):
    states = probe.record(JointState, topics.JOINT_STATES)
    log = open(tmp_path / "up.log", "w")
    up = subprocess.Popen([sys.executable, "-m", "pam_sim.cli", "up", "--config", str(CONFIG / "rig.yaml")],
                          env=node_environment(dict(os.environ)), stdout=log, stderr=subprocess.STDOUT)
    log.close()
    try:
        assert probe.spin_until(lambda: states, START_TIMEOUT_S), (tmp_path / "up.log").read_text()
        refused = move("--to", "0.3", "3.0", "--in", "1.0")
        assert refused.returncode == 2, refused.stderr
        assert "refused" in refused.stderr and "outside the joint stops" in refused.stderr
        reached = move("--to", "0.4", "-0.2", "--in", "1.5", "--tolerance", "0.02")
        assert reached.returncode == 0, reached.stdout + reached.stderr
        assert "reached" in reached.stdout and "joint1" in reached.stdout and "joint2" in reached.stdout
        points = tmp_path / "points.yaml"
        points.write_text(yaml.safe_dump({"joint_names": ["joint2", "joint1"], "points": [
            {"time_s": 1.0, "positions": [0.1, 0.2], "velocities": [0.0, 0.1]},
            {"time_s": 2.0, "positions": [0.0, -0.1], "velocities": [0.0, 0.0], "accelerations": [0.0, 0.0]}]}))
        by_yaml = move("--waypoints", str(points), "--tolerance", "0.02")
        assert by_yaml.returncode == 0, by_yaml.stdout + by_yaml.stderr
        table = tmp_path / "points.csv"
        table.write_text("time_s,joint1,joint2\n1.0,0.2,0.1\n2.0,0.25,0.0\n")
        by_csv = move("--waypoints", str(table), "--tolerance", "0.02")
        assert by_csv.returncode == 0, by_csv.stdout + by_csv.stderr
        late = move("--to", "-0.3", "0.2", "--in", "1.0", "--tolerance", "1e-6", "--timeout", "0.5")
        assert late.returncode == 1 and "NOT reached" in late.stdout, late.stdout + late.stderr
        assert up.poll() is None, (tmp_path / "up.log").read_text()[-2000:]
    finally:
        stop_all({"up": up})


def test_move_against_the_valve_driver_with_the_mock_backend(tmp_path, graph, probe):
    """Trajectory -> controller -> valve_driver (mock valves, 60 ms wall lag) -> measured pressures -> the arm.

    The arm: sim_node in lockstep on the measured pressures, one 5 ms period per driver tick, the driver at a
    sixth of that rate in wall time (test_valve_rig explains the arrangement).
    """
    rate, dilation = 200.0, 6.0
    cfg = yaml.safe_load((CONFIG / "paper.yaml").read_text())
    cfg["valves"] = {"backend": "mock", "mock": {"lag_s": dilation * 0.01}}
    config = tmp_path / "mock.yaml"
    config.write_text(yaml.safe_dump(cfg))
    states = probe.record(JointState, topics.JOINT_STATES)
    graph.start("trajectory_node", config_file=str(config), control_rate_hz=rate, use_sim_time=True)
    graph.start("controller_node", config_file=str(config), control_rate_hz=rate, phi_c=2.0)
    graph.start("sim_node", config_file=str(config), mode="lockstep", control_rate_hz=rate, watchdog_timeout_s=5.0,
                remap={topics.PRESSURE_COMMANDS: topics.MUSCLE_PRESSURES, topics.MUSCLE_PRESSURES: "arm_pressures"})
    graph.start("valve_driver", config_file=str(config), control_rate_hz=rate / dilation, watchdog_timeout_s=5.0)
    assert probe.spin_until(lambda: states, START_TIMEOUT_S), graph.output("sim_node")
    reached = move("--to", "0.3", "-0.1", "--in", "1.0", "--tolerance", "0.05", "--timeout", "10")
    assert reached.returncode == 0, reached.stdout + reached.stderr + graph.output("valve_driver")[-1500:]
    refused = move("--to", "0.3", "-0.1", "0.2", "--in", "1.0")
    assert refused.returncode == 2 and "joint3" in refused.stderr, refused.stderr
    assert graph.alive("valve_driver") and graph.alive("trajectory_node")
