"""A recorder on a busy machine gets every control sample the simulator published.

Two tests:

* the lockstep graph runs a bounded paper scenario while two busy-loop processes load both
  cores, ``pam-arm record`` records every suite topic and is stopped (SIGSTOP) mid-run while
  the simulator publishes ``STALL_STATES`` states (counted by a listener in this process), for
  at most ``STALL_LIMIT_S``; the verdict is by stamps: every lockstep state the simulator published
  (t = 0 to its last step) must be in the bag. Checked in a scratch copy with ``CONTROL_PUBLISHER_DEPTH`` = 1:
  the recorder then lost 799-800 messages of each control topic (2 runs, quiet) and 119-142 (2 runs
  at load 11, the stall ended by its time limit), and the test failed each time. Beside a third busy
  loop (load 13) it passed 3 of 3 with today's depth;
* the recorder is stopped while a writer with the contract's publisher profile
  (``qos.publisher_qos``) sends ``STOPPED_SAMPLES`` numbered states, more than the transport
  holds for a stopped reader and fewer than ``qos.CONTROL_PUBLISHER_DEPTH``: the samples the
  transport dropped can only be repaired from the writer's history. The same stall with a
  depth-1 writer is run beside it and must lose samples, so the test shows the stall is long
  enough.

With depth-1 publishers a recorder on a loaded machine loses states; the control topics'
publishers keep ``qos.CONTROL_PUBLISHER_DEPTH`` samples for it.
"""
import dataclasses
from pathlib import Path
import re
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from test_record import node, start_recorder, wait_matched  # noqa: F401  (node: the publisher fixture)

from pam_interfaces import qos, topics
from pam_interfaces.layout import pack_joint_state
from pam_interfaces.runtime.discovery import LEASE_S

pytestmark = [pytest.mark.ros, pytest.mark.slow]

PAPER = Path(__file__).resolve().parents[2] / "config" / "paper.yaml"
DURATION_S = 3.0
"""Simulated run [s]: 3,001 lockstep states at the paper's 1 kHz."""
WATCHDOG_S = 10.0
"""The simulator's watchdog [s] here: far above any stall of a loaded two-core machine."""
STALL_AFTER_STATES, STALL_STATES = 300, 700
"""The recorder is stopped (SIGSTOP) once a listener in this process has heard lockstep step
STALL_AFTER_STATES, and resumed once it has heard STALL_STATES steps more: above the 340-590 states the
transport holds for a stopped reader, below the publishers' history (qos.CONTROL_PUBLISHER_DEPTH = 5,000)
with room for the listener's own lag behind a fast lockstep: 200 states beside the test's two busy loops,
about 1,100 beside a third (when the history was 1,000, the recorder then lost 811 states)."""
STALL_LIMIT_S = LEASE_S / 2
"""Longest stop of the recorder [s]. A participant silent for its lease (``LEASE_S``) is dropped by the
others, and its readers matched again later start from the writers' newest sample: a loaded lockstep took
7.9 s for the stall's states once, and the recorder lost 708-791 states of each control topic."""
WAIT_S = 300.0
"""Bound [s] on each wait for the run to get somewhere (a loaded machine)."""
CONTROL_TOPICS = (topics.JOINT_STATES, topics.PRESSURE_COMMANDS, topics.MUSCLE_PRESSURES)
"""Recorded in the lockstep test: the topics whose publishers keep ``qos.CONTROL_PUBLISHER_DEPTH``."""
HOGS = 2
"""Busy-loop processes: one per core of the two-core test machine."""
HOG_LIMIT_S = 240
"""Each busy-loop process ends by itself after this long [s] even if the test is killed."""

HOG = f"import time\nend = time.monotonic() + {HOG_LIMIT_S}\nwhile time.monotonic() < end:\n    pass\n"


def _collect(stream, into):
    for line in stream:
        into.append(line)


def _listen_states(ros_node):
    """Subscribe to the states; return a list holding the newest lockstep step k (stamp × 1 kHz) received."""
    from sensor_msgs.msg import JointState

    newest = [-1]

    def on_state(msg, _info=None):
        newest[0] = max(newest[0], round((msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec) * 1000.0))

    sub = ros_node.create_subscription(JointState, topics.JOINT_STATES, on_state,
                                       qos.qos_for(topics.JOINT_STATES).to_rclpy())
    return newest, sub


def _spin_until(ros_node, sub, predicate, timeout):
    """Spin ``ros_node`` (taking every queued state after each wait, so it keeps up) until ``predicate()``."""
    from rclpy.executors import SingleThreadedExecutor

    from pam_sim.graph.api import take_queued

    executor = SingleThreadedExecutor(context=ros_node.context)
    executor.add_node(ros_node)
    end = time.monotonic() + timeout
    try:
        while not predicate():
            assert time.monotonic() < end, "the run did not get there in time"
            executor.spin_once(timeout_sec=0.01)
            take_queued(sub, sub.callback)
    finally:
        executor.remove_node(ros_node)
        executor.shutdown()


def _record_lockstep(node, bag, duration_s, hogs, hold):  # noqa: F811 - node: the imported pytest fixture
    """Record a ``duration_s`` lockstep paper run beside ``hogs`` busy loops, the recorder stopped a while.

    The recorder is SIGSTOPped from lockstep step STALL_AFTER_STATES (as heard by a listener) until
    ``hold(newest, stalled_from)`` is true or for STALL_LIMIT_S. Returns (the 1 kHz steps of the states
    in the bag, the simulator's last step).
    """
    from pam_sim.graph.bringup import node_commands, node_environment, stop_all

    # A long watchdog keeps the loaded simulator in lockstep (one published state per step);
    # a trip would make it self-pace and skip publishing the states of caught-up periods.
    nodes = {n.name: n.argv for n in node_commands(PAPER, "lockstep", duration_s,
                                                   {"sim_node": {"watchdog_timeout_s": WATCHDOG_S}})}
    env = node_environment()
    busy = [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(hogs)]
    procs: dict[str, subprocess.Popen] = {}
    rec_err: list[str] = []
    try:
        procs["recorder"] = rec = subprocess.Popen(
            # the control topics: /clock keeps a short history of its own (a stall this long loses
            # some of it, counted as lost by the recorder), the others are not judged here
            [sys.executable, "-m", "pam_sim.cli", "record", "-o", str(bag), *CONTROL_TOPICS],
            stderr=subprocess.PIPE, text=True, env=env)
        threading.Thread(target=_collect, args=(rec.stderr, rec_err), daemon=True).start()
        # The simulator waits at t = 0 (republishing it) until the first command: the recorder
        # is matched before the controller exists, so no step can precede the match.
        for name in ("trajectory_node", "sim_node"):
            procs[name] = subprocess.Popen(nodes[name], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                           text=True)
        newest, sub = _listen_states(node)
        _spin_until(node, sub, lambda: any(line.startswith("record: recording /joint_states") for line in rec_err)
                    and newest[0] >= 0, WAIT_S)
        procs["controller_node"] = subprocess.Popen(nodes["controller_node"], env=env)
        _spin_until(node, sub, lambda: newest[0] >= STALL_AFTER_STATES, WAIT_S)
        rec.send_signal(signal.SIGSTOP)  # a subscriber that falls behind (page fault, GC, scheduling)
        try:
            stalled_from, resume_at = newest[0], time.monotonic() + STALL_LIMIT_S
            _spin_until(node, sub, lambda: hold(newest[0], stalled_from) or time.monotonic() > resume_at, WAIT_S)
            print(f"recorder stopped while the listener heard states {stalled_from}-{newest[0]}")
        finally:
            rec.send_signal(signal.SIGCONT)
        sim_out, _ = procs["sim_node"].communicate(timeout=400)
        assert procs["sim_node"].returncode == 0, sim_out[-2000:]
        rec.send_signal(signal.SIGINT)
        rec.wait(timeout=60)
        assert rec.returncode == 0, "".join(rec_err)
    finally:
        stop_all(procs)
        for p in busy:
            p.kill()
            p.wait()
    steps = [int(m.group(1)) for m in re.finditer(r"after (\d+) steps", sim_out)]
    assert steps, sim_out[-2000:]
    ts = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == "/" + topics.JOINT_STATES]
        stamps = [ts.deserialize_cdr(raw, c.msgtype).header.stamp for c, _, raw in reader.messages(conns)]
    return set(np.rint([(s.sec + 1e-9 * s.nanosec) * 1000.0 for s in stamps]).astype(int).tolist()), steps[-1]


def _assert_every_state(k, last):
    published = set(range(last + 1))
    missing = sorted(published - k)
    assert not missing, f"{len(missing)} of {len(published)} published states missing from the bag, first {missing[:5]}"
    assert k == published


def test_recorded_states_equal_the_published_ones_under_cpu_load(tmp_path, node):  # noqa: F811 - imported pytest fixture
    _assert_every_state(*_record_lockstep(node, tmp_path / "bag", DURATION_S, HOGS,
                                          lambda newest, since: newest >= since + STALL_STATES))


TAIL_S = 1.0
"""Simulated run [s] of the tail test: 1,001 states, the last 700 sent while the recorder is stopped (more
than the transport holds for it)."""
HOLD_S = 0.5
"""The recorder stays stopped this long [s] after the listener heard the run's last state."""


def test_a_recorder_stopped_as_the_run_ends_still_gets_its_last_states(tmp_path, node):  # noqa: F811 - imported pytest fixture
    """The fault: the recorder is stopped through the end of a run and HOLD_S past it.

    What the transport held for it arrives on resume, the rest only from the simulator's history, so
    the simulator must outlive the run until its readers acknowledged it (``runtime.loop``). Checked
    in a scratch copy with the former fixed 0.2 s after the run (load 5): 697 of 1,001 states were
    missing and the test failed, 3 of 3 times; with the fix it passed 3 of 3.
    """
    last = round(TAIL_S * 1000.0)
    ended = [None]

    def hold(newest, _since):
        if newest >= last and ended[0] is None:
            ended[0] = time.monotonic()
        return ended[0] is not None and time.monotonic() >= ended[0] + HOLD_S

    _assert_every_state(*_record_lockstep(node, tmp_path / "bag", TAIL_S, 0, hold))


# ------------------------------------------------------------ a stall longer than the transport holds
RATE_HZ = 1000.0
"""Publishing rate of the numbered states [Hz]: the paper's control rate."""
BEFORE_SAMPLES = 100
"""States sent (and acknowledged) before the recorder is stopped."""
STOPPED_SAMPLES = 900
"""States sent while the recorder is stopped (0.9 s at 1 kHz). Fast DDS's shared-memory transport
held 340-590 states for a stopped reader here (measured with depth-1 writers: 1-2 joints, 0.5-2 s
stalls at 0.5-1 kHz); the rest must come from the writer's history of
qos.CONTROL_PUBLISHER_DEPTH = 5000."""
ACK_TIMEOUT_S = 60.0
"""Bound on the wait for the recorder to acknowledge everything after it resumes [s] (the writer's
periodic heartbeat, which starts the repair, comes every few seconds)."""


def _publish(pub, first, count):
    """Publish states ``first`` … ``first + count − 1`` (the number in position[0]) at RATE_HZ."""
    start = time.monotonic()
    for i in range(count):
        delay = start + i / RATE_HZ - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        k = first + i
        pub.publish(pack_joint_state(["joint1", "joint2"], [float(k), 0.0], None, None, k / RATE_HZ))


def _record_across_a_stall(ros_node, bag, spec):
    """Record from a writer of QoS ``spec`` while the recorder is stopped for STOPPED_SAMPLES states.

    Returns (the numbers of the states in the bag, in bag order; the recorder's exit code and
    stderr).
    """
    from rclpy.duration import Duration
    from sensor_msgs.msg import JointState

    pub = ros_node.create_publisher(JointState, topics.JOINT_STATES, spec.to_rclpy())
    rec = start_recorder(bag, topics.JOINT_STATES)
    try:
        wait_matched(rec, pub)
        _publish(pub, 0, BEFORE_SAMPLES)
        assert pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))
        rec.send_signal(signal.SIGSTOP)
        try:
            _publish(pub, BEFORE_SAMPLES, STOPPED_SAMPLES)
        finally:
            rec.send_signal(signal.SIGCONT)
        # by the protocol, not by time: every sample still in the writer's history is acknowledged
        assert pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S)), "the recorder did not catch up"
        rec.send_signal(signal.SIGINT)
        _, err = rec.communicate(timeout=60)
    finally:
        if rec.poll() is None:
            rec.kill()
            rec.communicate()
        ros_node.destroy_publisher(pub)
    ts = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        numbers = [int(ts.deserialize_cdr(raw, c.msgtype).position[0]) for c, _, raw in reader.messages()]
    return numbers, rec.returncode, err


def test_a_stall_longer_than_the_transport_holds_is_repaired_from_the_publishers_history(tmp_path, node):  # noqa: F811 - imported pytest fixture
    sent = BEFORE_SAMPLES + STOPPED_SAMPLES
    shallow, code, err = _record_across_a_stall(node, tmp_path / "depth1",
                                                dataclasses.replace(qos.CONTROL_QOS, depth=1))
    # what the depth-1 writer dropped is not lost silently: the recorder counts it and fails. The
    # count comes from gaps in the writer's sequence numbers, so it can only be a lower bound
    # (nothing shows a loss after the last message that arrives); exact in 3 of 4 runs here
    counted = re.search(rf"never received: /{topics.JOINT_STATES}: (\d+);", err)
    assert code == 1 and counted, err
    assert 0 < int(counted[1]) <= sent - len(shallow), err
    got, code, err = _record_across_a_stall(node, tmp_path / "contract", qos.publisher_qos(topics.JOINT_STATES))
    assert code == 0 and "lost" not in err, err
    print(f"recorder stopped for {STOPPED_SAMPLES} of {sent} states at {RATE_HZ:g} Hz: depth-1 writer "
          f"{len(shallow)} recorded, contract writer (depth {qos.CONTROL_PUBLISHER_DEPTH}) {len(got)}")
    assert shallow == sorted(shallow) and len(shallow) < sent, (
        "a depth-1 writer lost nothing: the stall no longer overflows the transport's buffers, "
        "so this test no longer shows the publishers' history at work; lengthen it")
    assert got == list(range(sent)), f"missing {sorted(set(range(sent)) - set(got))[:10]}"


SUSTAINED_S = 15.0
"""Length [s] of the sustained run below: 3 x the publishers' 5000-sample history at 1 kHz."""


def test_a_recorder_beside_cpu_hogs_keeps_up_with_three_control_topics_at_1_khz(tmp_path, node):  # noqa: F811 - imported pytest fixture
    # The loop's rate, sustained: joint_states, pressure_commands and muscle_pressures at 1 kHz
    # each for SUSTAINED_S. A recorder that took one message per executor wait (0.4-1.2 ms each
    # under load) fell behind by more than the writers' history and lost samples (measured at
    # load 12: 118 of 15,000 per topic; at 2 kHz, 50-70 %); it now takes each queue in a loop.
    from rclpy.duration import Duration
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from pam_interfaces.layout import pack_pressures

    names = (topics.JOINT_STATES, topics.PRESSURE_COMMANDS, topics.MUSCLE_PRESSURES)
    kinds = (JointState, Float64MultiArray, Float64MultiArray)
    pubs = [node.create_publisher(k, n, qos.publisher_qos(n).to_rclpy()) for k, n in zip(kinds, names)]
    hogs = [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(HOGS)]
    bag = tmp_path / "sustained"
    rec = start_recorder(bag, *names)
    count = int(SUSTAINED_S * RATE_HZ)
    try:
        wait_matched(rec, *pubs)
        start = time.monotonic()
        for k in range(count):
            delay = start + k / RATE_HZ - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            pubs[0].publish(pack_joint_state(["joint1", "joint2"], [float(k), 0.0], None, None, k / RATE_HZ))
            pubs[1].publish(pack_pressures([float(k), 0.0, 0.0, 0.0]))
            pubs[2].publish(pack_pressures([float(k), 1.0, 0.0, 0.0]))
        for pub in pubs:  # by the protocol: the writers hold nothing unacknowledged
            assert pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S)), "the recorder did not catch up"
        rec.send_signal(signal.SIGINT)
        _, err = rec.communicate(timeout=120)
        assert rec.returncode == 0, err
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
        if rec.poll() is None:
            rec.kill()
            rec.communicate()
        for pub in pubs:
            node.destroy_publisher(pub)
    ts = get_typestore(Stores.ROS2_JAZZY)
    got = {name: [] for name in names}
    with Reader(bag) as reader:
        for c, _, raw in reader.messages():
            msg = ts.deserialize_cdr(raw, c.msgtype)
            name = c.topic.lstrip("/")
            got[name].append(int(msg.position[0] if name == topics.JOINT_STATES else msg.data[0]))
    for name in names:
        assert got[name] == list(range(count)), (
            f"{name}: {len(got[name])} of {count} recorded, first missing "
            f"{sorted(set(range(count)) - set(got[name]))[:5]}")
