"""A simulator, controller or trajectory node SIGKILLed and started again rejoins the run, every time.

Each test kills one node of a running graph and starts it again, :data:`RESTARTS` times in a row,
and holds that every one rejoins within :data:`BOUND_S`; it prints how many rejoined within the aim,
:data:`REJOIN_S` = 2 s (``bench/bench_restart.py`` prints those counts beside the target of 20
of 20; beside a CPU hog 180 of 180 took at most 0.98 s). The rejoin is counted from the moment
the new node is ready (its start-up log line; Python's start-up before it is the machine's load).
The moments come from the nodes' log stamps (``RCUTILS_CONSOLE_OUTPUT_FORMAT`` with ``{time}``,
the system clock) and the probe's receive times on the same clock. Every wait is bounded.

What made restarts slow (measured here beside the running graph, 2 shared cores):

* a restarted participant met the running ones only at their periodic announcement (Fast DDS:
  every 3 s): the nodes' profile announces every 0.5 s;
* Fast DDS gave the restarted process the killed one's participant id, hence its ports, while the
  running participants still held the dead one: their samples reached the new readers only
  1.6-3.3 s after the start, though both sides had matched (a restarted simulator waited up to
  2.4 s for its first command). Each process now claims an id of its own
  (``pam_interfaces.runtime.discovery``);
* a command written before the writer had matched the new reader was never delivered: the
  controller sends its first answer of a time line again when a reader has been matched since;
* a restarted controller never got the state the run waits at (published, volatile, before it
  matched): a lockstep simulator republishes it once a new commander appears;
* a restarted trajectory node publishes from its first ``/clock`` on;
* a live node kept pushing to the dead one's shared-memory port until its lease ended, each push
  waiting on that port's lock: the simulator's event thread stood 0.6-2.3 s in Fast DDS's
  ``SharedMemManager::Port::try_push``, and its discovery of the restarted node waited behind it
  (beside a CPU hog 6 of 120 controller restarts took 2.0-3.0 s). On loopback the nodes' profile
  puts user data on UDPv4 127.0.0.1 and opens no shared-memory port
  (:func:`test_the_nodes_open_no_shared_memory_port`); then none of 120 took over 0.68 s.
"""
from pathlib import Path
import re
import signal

import pytest

rclpy = pytest.importorskip("rclpy")

from graph_harness import PAPER, START_TIMEOUT_S  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from pam_controller.node import WAITED_LOG  # noqa: E402
from pam_interfaces import topics  # noqa: E402
from pam_sim.nodes.sim_node import FIRST_COMMAND_LOG, RESUMED_LOG  # noqa: E402
from pam_sim.nodes.trajectory_node import FIRST_SEGMENT_LOG  # noqa: E402

pytestmark = pytest.mark.ros

RESTARTS = 20
REJOIN_S = 2.0
"""The aim [s]: the longest a restarted node should take, from ready, until the run goes on with it."""
BOUND_S = 5.0
"""What the test holds [s]: every restart rejoins within it (the aim is printed as a count)."""
WATCHDOG_S = 10.0
"""The simulator's watchdog [s] (its schema's highest): above a start-up, so a slow one never makes the
run self-paced (which an assertion would show)."""
TRAJECTORY_WAIT_S = 60.0
"""The controller's wait for desired samples [s] beside a restarted trajectory node (its schema's highest)."""
LOG_FORMAT = "[{time}] [{name}] {message}"
READY = {"sim_node": "lockstep simulation of", "controller_node": "afftsmc for", "trajectory_node": "streaming a"}
"""Start of each node's start-up line: printed once its interfaces are built."""


def stamp_s(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def log_times(text, start):
    """System times [s] of the log lines of ``text`` that begin (after the stamp and name) with ``start``."""
    return [float(t) for t in re.findall(rf"^\[(\d+\.\d+)\] \[\w+\] {re.escape(start)}", text, re.M)]


@pytest.fixture
def timed_logs(monkeypatch):
    """Node logs with system-time stamps, written as they come."""
    monkeypatch.setenv("RCUTILS_CONSOLE_OUTPUT_FORMAT", LOG_FORMAT)
    monkeypatch.setenv("RCUTILS_LOGGING_BUFFERED_STREAM", "0")


def lockstep_graph(graph, probe, states, trajectory_wait_s=2.0):
    """Start trajectory, controller and lockstep simulator; return once states beyond 0.3 s arrive."""
    graph.start("trajectory_node", config_file=str(PAPER), use_sim_time=True)
    graph.start("controller_node", config_file=str(PAPER), trajectory_wait_s=trajectory_wait_s)
    graph.start("sim_node", config_file=str(PAPER), mode="lockstep", watchdog_timeout_s=WATCHDOG_S)
    assert probe.spin_until(lambda: any(stamp_s(m) > 0.3 for _, m in states), START_TIMEOUT_S), (
        graph.output("sim_node")[-1500:])


def kill(graph, name):
    graph.procs[name].send_signal(signal.SIGKILL)
    graph.procs[name].wait(timeout=30)


def wait_ready(graph, probe, name, **parameters):
    """Start ``name`` again; its ready time [s, system clock]."""
    graph.start(name, config_file=str(PAPER), **parameters)
    found = []

    def ready():
        found[:] = log_times(graph.output(name), READY[name])
        return found

    assert probe.spin_until(ready, START_TIMEOUT_S), graph.output(name)[-1500:]
    return found[0]


def shared_memory_ports(pid):
    """Return the Fast DDS shared-memory port files process ``pid`` has mapped."""
    maps = Path(f"/proc/{pid}/maps").read_text()
    return sorted({line.split()[-1] for line in maps.splitlines() if "/dev/shm/fastrtps_port" in line})


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="needs Linux /proc/<pid>/maps")
def test_the_nodes_open_no_shared_memory_port(graph, probe):
    """A SIGKILLed node's shared-memory port stalls the others' sends (module docstring): none is opened.

    Checked by taking the user-data locator list out of the profile: every node mapped its own port
    files and the test failed.
    """
    states = probe.record(JointState, topics.JOINT_STATES)
    lockstep_graph(graph, probe, states)
    mapped = {name: shared_memory_ports(proc.pid) for name, proc in graph.procs.items()}
    assert all(graph.alive(name) for name in mapped) and mapped == {name: [] for name in mapped}, mapped


def report(kind, rejoins):
    """Print the rejoin times [s] and the count within :data:`REJOIN_S`; hold every one within :data:`BOUND_S`."""
    text = (f"{kind} restarts rejoined after {sorted(round(w, 3) for w in rejoins)} s; "
            f"{sum(w <= REJOIN_S for w in rejoins)} of {len(rejoins)} within {REJOIN_S:g} s")
    print(text)
    assert max(rejoins) <= BOUND_S, text


@pytest.mark.slow
def test_a_sigkilled_lockstep_simulator_started_again_rejoins_every_time(graph, probe, timed_logs):  # noqa: F811 - imported pytest fixture
    """From the new simulator's ready line to its line that the first command came.

    Checked by naming the profile before (Fast DDS's 20 s lease, no participant id of its own) as
    the user's profile file: 19 of 20 within 2 s, the longest 2.0-2.4 s, in two rows of three (and
    by Fast DDS's 3 s periodic announcement and heartbeat before that: the longest 6.1 s, so the 5 s
    bound failed). ``test_participant_ids`` holds the participant id claim itself.
    """
    states = probe.record(JointState, topics.JOINT_STATES)
    lockstep_graph(graph, probe, states)
    rejoins = []
    for _ in range(RESTARTS):
        kill(graph, "sim_node")
        n0 = len(states)
        ready = wait_ready(graph, probe, "sim_node", mode="lockstep", watchdog_timeout_s=WATCHDOG_S)
        found = []

        def first_command():
            found[:] = log_times(graph.output("sim_node"), FIRST_COMMAND_LOG)
            return found

        assert probe.spin_until(first_command, START_TIMEOUT_S), graph.output("sim_node")[-1500:]
        rejoins.append(found[0] - ready)
        # running: states of the new time line beyond t_0 reach the probe
        assert probe.spin_until(lambda: any(stamp_s(m) > 0.01 for _, m in states[n0:]), START_TIMEOUT_S)
    report("simulator", rejoins)
    for name in ("controller_node", "trajectory_node"):
        assert graph.alive(name), graph.output(name)


@pytest.mark.slow
def test_a_sigkilled_controller_started_again_rejoins_the_lockstep_run_every_time(graph, probe, timed_logs):  # noqa: F811 - imported pytest fixture
    """From the new controller's ready line to the simulator's line that a new commander stepped it.

    Checked by reverting the simulator's republication of the state it waits at: no restarted
    controller got a state until the simulator's watchdog made it self-paced (7.2-8.4 s after
    ready, 0 of 20 within 2 s); the test failed.
    """
    states = probe.record(JointState, topics.JOINT_STATES)
    lockstep_graph(graph, probe, states)
    rejoins = []
    for k in range(RESTARTS):
        kill(graph, "controller_node")
        ready = wait_ready(graph, probe, "controller_node")
        resumed = []

        def stepped():
            resumed[:] = log_times(graph.output("sim_node"), RESUMED_LOG)
            return len(resumed) > k

        assert probe.spin_until(stepped, START_TIMEOUT_S), graph.output("sim_node")[-1500:]
        rejoins.append(resumed[k] - ready)
    report("controller", rejoins)
    text = graph.output("sim_node")
    assert "NOT deterministic" not in text and "no longer deterministic" not in text, text[-1500:]
    assert graph.alive("sim_node") and graph.alive("trajectory_node")


@pytest.mark.slow
def test_a_sigkilled_trajectory_node_started_again_rejoins_lockstep_every_time(graph, probe, timed_logs):  # noqa: F811 - imported pytest fixture
    """From the new trajectory node's ready line to its first segment (its log), used by the controller.

    The new node publishes from the time t_1 of the first ``/clock`` it gets; the dead one covered at
    most its last time + the window, which is at most t_1 + window. A state stamped later proves that
    the controller answered from the new node's samples (its wait for them is set far above any
    start-up, so it never holds position instead). If the run stalled meanwhile, the controller's line
    that it answered after the wait is held within the bound too. Checked by restoring the
    publication at start-up (time 0, before any ``/clock``): the first segment began at t = 0,
    which the controller reads as "from receipt" and shifts the plan to its time; the test failed.
    """
    states = probe.record(JointState, topics.JOINT_STATES)
    lockstep_graph(graph, probe, states, trajectory_wait_s=TRAJECTORY_WAIT_S)
    window = 0.5  # the node's default window_s [s]
    rejoins = []
    for _ in range(RESTARTS):
        kill(graph, "trajectory_node")
        n0 = len(states)
        ready = wait_ready(graph, probe, "trajectory_node", use_sim_time=True)
        first = []

        def published():
            first[:] = re.findall(rf"^\[(\d+\.\d+)\] \[\w+\] {FIRST_SEGMENT_LOG} (\d+\.\d+) s",
                                  graph.output("trajectory_node"), re.M)
            return first

        assert probe.spin_until(published, START_TIMEOUT_S), graph.output("trajectory_node")[-1500:]
        at, t_1 = float(first[0][0]), float(first[0][1])
        assert t_1 > 0.0, ("the new node's stream began at t = 0, not at the run's time (the run was at "
                           f"{max(stamp_s(m) for _, m in states):.3f} s):\n" + graph.output("trajectory_node")[-1500:])
        assert probe.spin_until(lambda: any(stamp_s(m) > t_1 + window for _, m in states[n0:]), START_TIMEOUT_S)
        waited = [t for t in log_times(graph.output("controller_node"), WAITED_LOG) if t > ready]
        rejoins.append(max([at, *waited[:1]]) - ready)
    report("trajectory node", rejoins)
    assert "holding" not in graph.output("controller_node"), graph.output("controller_node")[-1500:]
    assert graph.alive("sim_node") and graph.alive("controller_node")
