"""The graph driven with the real ROS 2 command-line tools, as a ROS user does.

``src/`` built with colcon and ros2cli installed beside it (the ``ros2`` fixture of
:mod:`ros2cli_harness`, once per session). Then: ``ros2 run`` of every
node, ``ros2 topic echo --once`` of the control topics, a refused and an accepted
``ros2 param set``, ``ros2 service call`` of e-stop and reset. Skipped, with the reason, where the
archives are absent (a fresh clone). Every wait is bounded; discovery gets retries.
"""
import os
import signal
import subprocess

import pytest
from ros2cli_harness import MISSING, REPO, retry

pytestmark = [pytest.mark.ros, pytest.mark.slow]

CONFIG = REPO / "config" / "paper.yaml"

if MISSING:
    pytest.skip(MISSING, allow_module_level=True)


@pytest.fixture(scope="module")
def graph(ros2):
    """Start every node with ``ros2 run``, as ``pam-arm up`` starts them.

    Lockstep: a loaded machine cannot make the simulator miss periods; the valve driver in its own
    namespace.
    """
    common = ["-p", f"config_file:={CONFIG}"]
    nodes = {
        "trajectory_node": ["pam_sim", "trajectory_node", "--ros-args", *common, "-p", "use_sim_time:=true"],
        "controller_node": ["pam_controller", "controller_node", "--ros-args", *common],
        "sim_node": ["pam_sim", "sim_node", "--ros-args", *common, "-p", "mode:=lockstep", "-p", "duration_s:=0.0"],
        "valve_driver": ["pam_sim", "valve_driver", "--ros-args", *common, "-r", "__ns:=/bench"],
    }
    procs = {name: ros2("run", *argv, popen=True) for name, argv in nodes.items()}
    try:
        # every node on the graph (a condition, not a time): a node that died never shows up
        names = ("/trajectory_node", "/controller_node", "/sim_node", "/bench/valve_driver")
        retry(ros2, "node", "list", ok=lambda r: all(n in r.stdout.split() for n in names)
              or any(p.poll() is not None for p in procs.values()))
        dead = {name: p.poll() for name, p in procs.items() if p.poll() is not None}
        assert not dead, {name: procs[name].stdout.read()[-2000:] for name in dead}
        yield procs
    finally:
        for p in procs.values():
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
        for p in procs.values():
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


def test_every_node_is_on_the_graph(ros2, graph):
    names = {"/trajectory_node", "/controller_node", "/sim_node", "/bench/valve_driver"}
    listed = retry(ros2, "node", "list", "--no-daemon", ok=lambda r: names <= set(r.stdout.split()))
    assert names <= set(listed.stdout.split()), listed.stdout + listed.stderr


@pytest.mark.parametrize("topic, field", [("/joint_states", "position:"), ("/pressure_commands", "data:"),
                                          ("/muscle_pressures", "data:")])
def test_topic_echo_once_prints_a_control_message(ros2, graph, topic, field):
    echoed = retry(ros2, "topic", "echo", "--once", topic, ok=lambda r: r.returncode == 0 and field in r.stdout)
    assert echoed.returncode == 0 and field in echoed.stdout, echoed.stdout[-1000:] + echoed.stderr[-1000:]


def test_param_set_refuses_an_out_of_range_gain_and_accepts_a_valid_one(ros2, graph):
    before = retry(ros2, "param", "get", "/controller_node", "k2")
    assert before.returncode == 0, before.stderr
    refused = ros2("param", "set", "/controller_node", "k2", "1.5")
    assert "Setting parameter failed" in refused.stdout + refused.stderr, refused.stdout + refused.stderr
    # rclpy's range check, as docs/nodes.md quotes
    assert "Parameter k2 out of range Min: 0.0, Max: 1.0" in refused.stderr
    assert ros2("param", "get", "/controller_node", "k2").stdout == before.stdout  # unchanged
    accepted = ros2("param", "set", "/controller_node", "k2", "0.55")
    assert "Set parameter successful" in accepted.stdout, accepted.stdout + accepted.stderr
    assert "0.55" in ros2("param", "get", "/controller_node", "k2").stdout


def test_service_call_latches_the_estop_and_reset_releases_it(ros2, graph):
    stopped = retry(ros2, "service", "call", "/sim_node/estop", "std_srvs/srv/Trigger")
    assert stopped.returncode == 0 and "success=True" in stopped.stdout, stopped.stdout + stopped.stderr
    reset = ros2("service", "call", "/sim_node/reset", "std_srvs/srv/Trigger")
    assert reset.returncode == 0 and "success=True" in reset.stdout, reset.stdout + reset.stderr


def documented_topic_pub():
    """Return the ``ros2 topic pub`` goal docs/nodes.md gives, as arguments (the shell's quoting undone)."""
    import shlex

    text = (REPO / "docs" / "nodes.md").read_text()
    start = text.index("ros2 topic pub")
    command = text[start:text.index("```", start)].replace("\\\n", " ")
    return shlex.split(command)[1:]  # without "ros2"


def test_the_documented_topic_pub_goal_is_accepted(ros2, graph):
    """Send docs/nodes.md's ``ros2 topic pub`` of a joint_trajectory goal: it reaches the trajectory node.

    The node counts it accepted on /diagnostics.
    """
    sent = retry(ros2, *documented_topic_pub())
    assert sent.returncode == 0 and "publishing" in sent.stdout, sent.stdout + sent.stderr
    verdict = retry(ros2, "topic", "echo", "--once", "--field", "status", "/diagnostics",
                    ok=lambda r: "trajectory_node: trajectory" in r.stdout and "goals_accepted', value='1'" in r.stdout)
    assert "goals_accepted', value='1'" in verdict.stdout, verdict.stdout[-2000:] + verdict.stderr[-1000:]
