"""``pam-arm record`` over loopback DDS: round trip, clean stop on signals, space limits, bad paths.

The recorder runs as a subprocess (``python -m pam_sim.cli record``), as a user starts it;
test publishers live in this process. Bags are read back with rosbags' stock Jazzy typestore.
"""
import os
import resource
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from pam_interfaces import qos, topics
from pam_interfaces.layout import pack_desired, pack_joint_state, pack_pressures
from pam_interfaces.runtime.scheduling import policy_threads
from pam_sim import cli

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
NAMES = ["joint1", "joint2"]


def read_back(bag):
    """Topic -> list of stock-typestore messages, and topic -> connection."""
    out, conns = {}, {}
    with Reader(bag) as reader:
        for conn in reader.connections:
            conns[conn.topic] = conn
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(TYPESTORE.deserialize_cdr(raw, conn.msgtype))
    return out, conns


def start_recorder(bag, *extra, preexec_fn=None, wrap=None):
    cmd = [sys.executable, "-m", "pam_sim.cli", "record", "-o", str(bag), *extra]
    if wrap is not None:
        cmd = wrap(cmd)
    return subprocess.Popen(cmd, env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=preexec_fn)


def finish(proc, timeout=30):
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"recorder did not stop in {timeout} s:\n{err}")
    return proc.returncode, err


@pytest.fixture
def node():
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    n = rclpy.create_node("record_test_publisher", context=context)
    yield n
    n.destroy_node()
    rclpy.shutdown(context=context)


def wait_matched(proc, *publishers, timeout=60.0):
    """Wait until every publisher sees the recorder.

    The recorder's side of discovery may lag: a reliable writer keeps what it publishes meanwhile until the
    recorder acknowledges it (KEEP_ALL, or acknowledged sample by sample: :func:`publish_acked`).
    """
    deadline = time.monotonic() + timeout
    while any(p.get_subscription_count() == 0 for p in publishers):
        if proc.poll() is not None or time.monotonic() > deadline:
            err = proc.stderr.read() if proc.poll() is not None else ""
            pytest.fail(f"recorder never subscribed (rc {proc.poll()}): {err}")
        time.sleep(0.05)


def publish_acked(pub, msg, count, spec, timeout=30.0):
    """Publish the ``count``-th message (from 1) on a writer of QoS ``spec``.

    Once its KEEP_LAST history is full, wait until every matched reader acknowledged it, so the writer never
    replaces a sample the recorder has not yet received (depth 1: every sample).
    """
    from rclpy.duration import Duration

    pub.publish(msg)
    if spec.history is qos.History.KEEP_LAST and count % spec.depth == 0:
        assert pub.wait_for_all_acked(Duration(seconds=timeout)), f"{pub.topic_name}: not acknowledged in {timeout} s"


def reliable_keep_all():
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


@pytest.mark.ros
@pytest.mark.slow
def test_round_trip_of_every_suite_type_with_contract_qos(tmp_path, node):
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, Header
    from trajectory_msgs.msg import JointTrajectory

    types = {topics.JOINT_STATES: JointState, topics.PRESSURE_COMMANDS: Float64MultiArray,
             topics.MUSCLE_PRESSURES: Float64MultiArray, topics.DESIRED_TRAJECTORY: JointTrajectory,
             topics.CLOCK: Clock, topics.DIAGNOSTICS: DiagnosticArray}
    pubs = {name: node.create_publisher(cls, name, qos.qos_for(name).to_rclpy()) for name, cls in types.items()}
    proc = start_recorder(tmp_path / "bag")
    wait_matched(proc, *pubs.values())
    n = 40
    sent = {name: [] for name in types}
    for k in range(n):
        t = 0.001 * k
        msgs = {
            topics.JOINT_STATES: pack_joint_state(NAMES, [t, -t], [1.0, 2.0 + k], [0.1, 0.2], t),
            topics.PRESSURE_COMMANDS: pack_pressures([[3e5 + k, 3e5 - k], [3.5e5, 3.5e5]]),
            topics.MUSCLE_PRESSURES: pack_pressures([[2e5, 2e5 + k], [1e5, 1e5]]),
            topics.DESIRED_TRAJECTORY: pack_desired(NAMES, [0.0, 0.5], [[t, 0], [t, 1]], [[0, 0], [1, 1]],
                                                    [[0, 0], [2, 2]], stamp=t),
            topics.CLOCK: Clock(clock=Time(sec=k, nanosec=7)),
            topics.DIAGNOSTICS: DiagnosticArray(header=Header(stamp=Time(sec=k)), status=[
                DiagnosticStatus(level=DiagnosticStatus.WARN, name="sim: guard", message=f"m{k}",
                                 values=[KeyValue(key="k", value=str(k))])]),
        }
        # the contract's control writers keep one sample: each is acknowledged before the next;
        # /clock is best effort (nothing to wait for): published once the recorder has acknowledged
        # this round's samples (so its readers have matched this node's writers), except in the
        # last round, where it goes first, so that it is not sent just before the SIGINT (a message
        # received after the signal is not recorded, by design)
        last = k == n - 1
        if last:
            pubs[topics.CLOCK].publish(msgs[topics.CLOCK])
        for name, msg in msgs.items():
            if name != topics.CLOCK:
                publish_acked(pubs[name], msg, k + 1, qos.qos_for(name))
            sent[name].append(msg)
        if not last:
            pubs[topics.CLOCK].publish(msgs[topics.CLOCK])
    proc.send_signal(signal.SIGINT)
    rc, err = finish(proc)
    assert rc == 0, err
    got, conns = read_back(tmp_path / "bag")

    for name in types:
        full = node.resolve_topic_name(name)
        conn = conns[full]
        assert conn.msgtype == topics.TOPICS[name].type_name
        assert len(got[full]) == n, (name, err)
        profiles = conn.ext.offered_qos_profiles
        spec = qos.qos_for(name)
        assert profiles and all(p.reliability.name.lower() == spec.reliability.value and
                                p.durability.name.lower() == spec.durability.value and
                                p.history.name.lower() == spec.history.value and p.depth == spec.depth
                                for p in profiles)
    for a, b in zip(sent[topics.JOINT_STATES], got["/joint_states"]):
        assert list(b.name) == list(a.name) and b.header.stamp.nanosec == a.header.stamp.nanosec
        np.testing.assert_array_equal(b.position, a.position)
        np.testing.assert_array_equal(b.velocity, a.velocity)
        np.testing.assert_array_equal(b.effort, a.effort)
    for name in (topics.PRESSURE_COMMANDS, topics.MUSCLE_PRESSURES):
        for a, b in zip(sent[name], got["/" + name]):
            np.testing.assert_array_equal(b.data, a.data)
            dims = [[(d.label, d.size, d.stride) for d in m.layout.dim] for m in (b, a)]
            assert dims[0] == dims[1]
    for a, b in zip(sent[topics.DESIRED_TRAJECTORY], got["/desired_trajectory"]):
        assert list(b.joint_names) == NAMES and b.header.stamp.nanosec == a.header.stamp.nanosec
        for pa, pb in zip(a.points, b.points):
            np.testing.assert_array_equal(pb.positions, pa.positions)
            np.testing.assert_array_equal(pb.accelerations, pa.accelerations)
            assert pb.time_from_start.nanosec == pa.time_from_start.nanosec
    assert [m.clock.sec for m in got["/clock"]] == list(range(n))
    assert [(s.level, s.message, s.values[0].value) for m in got["/diagnostics"] for s in m.status] == \
        [(1, f"m{k}", str(k)) for k in range(n)]


@pytest.mark.ros
def test_duration_stops_the_recorder_cleanly(tmp_path):
    start = time.monotonic()
    proc = start_recorder(tmp_path / "bag", topics.JOINT_STATES, "--duration", "1")
    rc, err = finish(proc, timeout=60)
    assert rc == 0, err
    assert time.monotonic() - start >= 1.0, "stopped before its duration"
    assert "0 messages" in err and read_back(tmp_path / "bag")[0] == {}


@pytest.mark.ros
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_keeps_every_acknowledged_message(tmp_path, node, signum):
    from rclpy.duration import Duration
    from sensor_msgs.msg import JointState

    pub = node.create_publisher(JointState, topics.JOINT_STATES, reliable_keep_all())
    storage = "sqlite3" if signum == signal.SIGTERM else "mcap"
    proc = start_recorder(tmp_path / "bag", topics.JOINT_STATES, "--storage", storage)
    wait_matched(proc, pub)
    n = 3000
    for k in range(n):  # as fast as this process can publish: the recorder queues
        pub.publish(pack_joint_state(NAMES, [float(k), 0.0], None, None, 1e-3 * k))
    assert pub.wait_for_all_acked(Duration(seconds=20))
    batch, threads = policy_threads(proc.pid, os.SCHED_BATCH)  # its DDS threads as well: it never preempts a node
    assert batch == threads >= 3
    proc.send_signal(signum)
    rc, err = finish(proc)
    assert rc == 0, err
    got, _ = read_back(tmp_path / "bag")
    assert [int(m.position[0]) for m in got["/joint_states"]] == list(range(n))
    assert f"{n} messages" in err


def _blob_publisher(node):
    from std_msgs.msg import Float64MultiArray

    return node.create_publisher(Float64MultiArray, "blob", reliable_keep_all()), Float64MultiArray


def _publish_until_exit(proc, pub, cls, limit=2000):
    """16 KiB messages numbered 0, 1, ... until the recorder exits; returns how many were sent."""
    k = 0
    while proc.poll() is None and k < limit:
        pub.publish(cls(data=[float(k)] * 2048))
        k += 1
        time.sleep(0.002)
    return k


def _assert_prefix(bag):
    got, _ = read_back(bag)
    values = [int(m.data[0]) for m in got.get("/blob", [])]
    assert values and values == list(range(len(values)))
    assert all(len(m.data) == 2048 for m in got["/blob"])
    return len(values)


@pytest.mark.ros
@pytest.mark.slow
def test_file_size_limit_stops_with_a_complete_bag(tmp_path, node):
    limit = 4 * 2**20

    def set_limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    pub, cls = _blob_publisher(node)
    proc = start_recorder(tmp_path / "bag", "/blob", preexec_fn=set_limit)
    wait_matched(proc, pub)
    sent = _publish_until_exit(proc, pub, cls)
    rc, err = finish(proc)
    assert rc == 1 and "file-size limit" in err and "bag is complete" in err, err
    kept = _assert_prefix(tmp_path / "bag")
    assert 0 < kept < sent and (tmp_path / "bag" / "bag.mcap").stat().st_size < limit


def _can_mount_tmpfs():
    if shutil.which("unshare") is None:
        return False
    probe = subprocess.run(["unshare", "-m", "sh", "-c", "mount -t tmpfs -o size=1m tmpfs /mnt"], capture_output=True)
    return probe.returncode == 0


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.skipif(not _can_mount_tmpfs(), reason="needs unshare -m and permission to mount a tmpfs")
def test_full_disk_stops_with_a_complete_bag(tmp_path, node):
    """A 4 MiB tmpfs in a private mount namespace; the bag is copied out before the namespace ends."""
    mnt = tmp_path / "mnt"
    mnt.mkdir()

    def wrap(cmd):
        script = (f'mount -t tmpfs -o size=4m tmpfs "{mnt}" && "$@"; rc=$?; '
                  f'cp -r "{mnt}/bag" "{tmp_path}/copy"; exit $rc')
        return ["unshare", "-m", "sh", "-c", script, "sh", *cmd]

    pub, cls = _blob_publisher(node)
    proc = start_recorder(mnt / "bag", "/blob", "--storage", "sqlite3", wrap=wrap)
    wait_matched(proc, pub)
    sent = _publish_until_exit(proc, pub, cls)
    rc, err = finish(proc)
    assert rc == 1 and "nearly full" in err, err
    assert 0 < _assert_prefix(tmp_path / "copy") < sent


def test_unusable_output_paths_are_clear_errors(tmp_path, capsys):
    existing = tmp_path / "old"
    existing.mkdir()
    assert cli.main(["record", "-o", str(existing)]) == 1
    assert "exists already" in capsys.readouterr().err
    (tmp_path / "file").write_text("")
    assert cli.main(["record", "-o", str(tmp_path / "file" / "bag")]) == 1
    err = capsys.readouterr().err
    assert "cannot create bag" in err and "Not a directory" in err
    assert cli.main(["record", "-o", str(tmp_path / "b"), "--duration", "0"]) == 2
    # the recorder gives its SCHED_BATCH back: run inside this process, it had left it to every test after
    # (and to their child processes: the nodes of the graph tests, test_latency's child)
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


@pytest.mark.parametrize("numbers, publishers, lost", [
    ([1, 2, 3, 4], 1, [0, 0, 0, 0]),          # in order
    ([7, 8, 11, 12], 1, [0, 0, 2, 0]),        # joined late at 7 (not a loss), then 9 and 10 missing
    ([5, 6, 1, 2, 4], 1, [0, 0, 0, 0, 1]),    # a restarted writer starts again at 1: not a loss
    ([1, 2, 5], 2, [0, 0, 0]),                # two writers interleave their numbers: not judged
    ([1, None, 3], 1, [0, 0, 0]),             # an RMW without numbers: nothing known
])
def test_sequence_gaps_count_what_one_publisher_sent_and_the_recorder_never_got(numbers, publishers, lost):
    from pam_sim.graph.record import SequenceGaps

    gaps = SequenceGaps()
    assert [gaps.lost(n, lambda: publishers) for n in numbers] == lost



@pytest.mark.ros
def test_regex_and_exclude_select_the_graph_topics(tmp_path, node):
    from std_msgs.msg import String

    pubs = {name: node.create_publisher(String, name, reliable_keep_all()) for name in ("sel_a", "sel_skip", "other")}
    proc = start_recorder(tmp_path / "bag", "-e", "^/sel_", "-x", "_skip$")
    try:
        wait_matched(proc, pubs["sel_a"])
        for k in range(20):
            for pub in pubs.values():
                pub.publish(String(data=str(k)))
        from rclpy.duration import Duration
        assert pubs["sel_a"].wait_for_all_acked(Duration(seconds=20))
        assert pubs["sel_skip"].get_subscription_count() == 0 and pubs["other"].get_subscription_count() == 0
    finally:
        proc.send_signal(signal.SIGINT)
    rc, err = finish(proc)
    assert rc == 0, err
    got, _ = read_back(tmp_path / "bag")
    assert list(got) == ["/sel_a"] and [m.data for m in got["/sel_a"]] == [str(k) for k in range(20)], err
    assert "subscribed /joint_states" not in err  # -e alone: the suite topics are not added


def test_a_bad_regex_is_an_argument_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["record", "-o", str(tmp_path / "bag"), "-e", "("])
    assert exc.value.code == 2 and "invalid regular expression" in capsys.readouterr().err
