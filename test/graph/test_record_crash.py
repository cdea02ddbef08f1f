"""A killed recorder loses at most its last checkpoint interval; ``pam-arm bag recover`` mends the bag.

The recovered bag is readable by rosbags' stock reader with every complete message; damaged bags are refused.

Two levels:

* the bag writer in a child process on a simulated clock, killed (SIGKILL, by itself) after a
  chosen message: the bound ``CHECKPOINT_S`` is checked exactly, without depending on load;
* ``pam-arm record`` killed with SIGKILL while a publisher streams numbered messages: the
  recovered bag holds an unbroken prefix of what was sent, at least every message the
  recorder had reported as on disk (``--progress``) before it died.
"""
import os
import signal
import struct
import subprocess
import sys
import textwrap
import threading
import time

import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from pam_interfaces import topics
from pam_interfaces.layout import pack_joint_state
from pam_interfaces.runtime import discovery
from pam_sim import cli
from pam_sim.bags.writer import CHECKPOINT_S, STORAGES
from pam_sim.graph.record import PROGRESS_LOG

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
DT = 0.01  # simulated time [s] between two messages of the child writer

CHILD = textwrap.dedent("""
    import os, signal, sys
    from pathlib import Path
    from rosbags.typesys import Stores, get_typestore
    from pam_interfaces import qos
    from pam_sim.bags.writer import BagWriter

    out, storage, n, dt = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
    ts = get_typestore(Stores.ROS2_JAZZY)
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    k = 0
    bag = BagWriter(out, storage, clock=lambda: k * dt)
    rec = bag.add_topic("/seq", "std_msgs/msg/Header", qos.offered_qos_profiles("joint_states"))
    for k in range(n):
        data = ts.serialize_cdr(Header(stamp=Time(sec=k, nanosec=0), frame_id="f%06d" % k), "std_msgs/msg/Header")
        bag.write(rec, 10**9 + k, bytes(data))
    os.kill(os.getpid(), signal.SIGKILL)
""")


def stock_read(bag):
    """(topic, message) of every message, through rosbags' stock reader and Jazzy typestore."""
    with Reader(bag) as reader:
        return [(c.topic, TYPESTORE.deserialize_cdr(raw, c.msgtype)) for c, _, raw in reader.messages()]


def killed_child_bag(tmp_path, storage, n):
    bag = tmp_path / f"bag_{storage}_{n}"
    proc = subprocess.run([sys.executable, "-c", CHILD, str(bag), storage, str(n), str(DT)],
                          capture_output=True, text=True)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    return bag


@pytest.mark.parametrize("storage", STORAGES)
@pytest.mark.parametrize("n", [0, 1, 50, 51, 52, 237])
def test_kill_at_any_message_loses_at_most_the_checkpoint_interval(tmp_path, storage, n, capsys):
    """Checked in a scratch copy with ``BagWriter.tick`` never checkpointing.

    6 of the 12 cases failed (those killed after 51, 52 and 237 messages).
    """
    bag = killed_child_bag(tmp_path, storage, n)
    assert (bag / "metadata.yaml").exists()  # written at open, rewritten at every checkpoint
    assert cli.main(["bag", "recover", str(bag)]) == 0
    got = stock_read(bag)
    stamps = [m.stamp.sec for _, m in got]
    assert stamps == list(range(len(stamps)))  # an unbroken prefix, every message complete
    assert all(m.frame_id == f"f{k:06d}" for k, (_, m) in enumerate(got))
    last = (n - 1) * DT  # simulated time of the last message written before the kill
    safe = sum(1 for k in range(n) if k * DT <= last - CHECKPOINT_S + 1e-9)
    assert safe <= len(stamps) <= n
    assert cli.main(["bag", "verify", str(bag)]) == 0
    assert f"{len(stamps)} messages" in capsys.readouterr().out


@pytest.mark.parametrize("storage", STORAGES)
def test_a_killed_bag_is_refused_until_recovered(tmp_path, storage, capsys):
    """Checked in a scratch copy without ``check_bag``'s refusal of a truncated MCAP file.

    mcap then fails (sqlite3 passes: its refusal is the message count's).
    """
    bag = killed_child_bag(tmp_path, storage, 120)
    assert cli.main(["bag", "verify", str(bag)]) == 1
    assert "recover" in capsys.readouterr().err
    assert cli.main(["report", str(bag), "--out", str(tmp_path / "r"), "--no-figures"]) == 1
    err = capsys.readouterr().err
    assert "recover" in err and "Traceback" not in err


def test_recover_of_a_missing_bag_is_an_argument_error(tmp_path, capsys):
    """Checked in a scratch copy without the bag-directory check of ``pam-arm bag``: fails."""
    assert cli.main(["bag", "recover", str(tmp_path / "nope")]) == 2
    assert capsys.readouterr().err.count("\n") == 1


# ---------------------------------------------------------------- the real recorder, SIGKILLed
def _lines(stream, into):
    for line in stream:
        into.append(line)


def _matched_recorder(node, command):
    """Start ``command`` (a recorder of joint_states) and a reliable publisher; return them once matched.

    (publisher, process, its stderr lines so far, the thread reading them, the deadline of the test).
    """
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    pub = node.create_publisher(JointState, topics.JOINT_STATES,
                                QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE))
    proc = subprocess.Popen(command, stderr=subprocess.PIPE, text=True)
    err: list[str] = []
    reader = threading.Thread(target=_lines, args=(proc.stderr, err), daemon=True)
    reader.start()
    deadline = time.monotonic() + 60
    while pub.get_subscription_count() == 0:
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            proc.wait()
            raise AssertionError("".join(err))
        time.sleep(0.05)
    return pub, proc, err, reader, deadline


@pytest.mark.ros
@pytest.mark.parametrize("storage", STORAGES)
def test_sigkilled_recorder_keeps_every_checkpointed_message(tmp_path, node, storage):
    """Checked in a scratch copy whose checkpoint ends no MCAP chunk (mcap) / commits nothing (sqlite3).

    Both then fail (fewer messages recovered than reported on disk).
    """
    bag = tmp_path / "bag"
    pub, proc, err, reader, deadline = _matched_recorder(node, [
        sys.executable, "-m", "pam_sim.cli", "record", topics.JOINT_STATES, "-o", str(bag), "--storage", storage,
        "--progress"])
    try:
        def on_disk():
            return max([int(line.split()[2]) for line in err if line.startswith(PROGRESS_LOG)], default=0)

        sent, sent_at = 0, []
        while on_disk() < 400:  # stream until two or more checkpoints are reported, then kill mid-stream
            assert proc.poll() is None and time.monotonic() < deadline, "".join(err)
            pub.publish(pack_joint_state(["j"], [float(sent)], None, None, 1e-3 * sent))
            sent_at.append(time.monotonic())
            sent += 1
            time.sleep(0.002)
        for _ in range(100):
            pub.publish(pack_joint_state(["j"], [float(sent)], None, None, 1e-3 * sent))
            sent_at.append(time.monotonic())
            sent += 1
            time.sleep(0.002)
        killed_at = time.monotonic()
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(timeout=10)
    reported = on_disk()
    assert cli.main(["bag", "recover", str(bag)]) == 0
    got = [int(m.position[0]) for _, m in stock_read(bag)]
    assert got == list(range(len(got)))
    assert reported <= len(got) <= sent
    window = killed_at - sent_at[len(got) - 1]  # measured, not asserted: it depends on load
    print(f"{storage}: sent {sent}, last reported on disk {reported}, recovered {len(got)}, "
          f"lost {sent - len(got)} = the last {window:.3f} s before the kill")


HUNG_TEARDOWN = textwrap.dedent("""
    import runpy, sys, threading
    import rclpy.node

    rclpy.node.Node.destroy_node = lambda self: threading.Event().wait()  # a middleware teardown that never ends
    sys.argv = ["pam-arm"] + sys.argv[1:]
    runpy.run_module("pam_sim.cli", run_name="__main__")
""")


@pytest.mark.ros
def test_a_ros_teardown_that_never_ends_does_not_hold_the_recorder(tmp_path, node):
    """SIGINT while destroying the node hangs: the bag is closed, one line says so, status 0 on time.

    Checked with the bag closed after the teardown and no bound on it (as before): the recorder
    never ends (the wait below times out).
    """
    from pam_interfaces.runtime.stop_signal import TEARDOWN_LIMIT_S
    from pam_sim.graph.record import DRAIN_LIMIT_S

    bag = tmp_path / "bag"
    pub, proc, err, reader, deadline = _matched_recorder(node, [
        sys.executable, "-c", HUNG_TEARDOWN, "record", topics.JOINT_STATES, "-o", str(bag), "--progress"])
    try:
        sent = 0
        while not any(line.startswith(PROGRESS_LOG) for line in err):  # something on disk
            assert proc.poll() is None and time.monotonic() < deadline, "".join(err)
            pub.publish(pack_joint_state(["j"], [float(sent)], None, None, 1e-3 * sent))
            sent += 1
            time.sleep(0.01)
        proc.send_signal(signal.SIGINT)
        status = proc.wait(timeout=DRAIN_LIMIT_S + TEARDOWN_LIMIT_S + 20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(timeout=10)  # to the end of its stderr
    text = "".join(err)
    assert status == 0, text
    assert "ROS teardown did not end" in text and "Traceback" not in text
    registry = discovery._read(discovery._registry_file(int(os.environ.get("ROS_DOMAIN_ID") or 0), None))
    assert all(entry["pid"] != proc.pid for entry in registry.values()), registry  # its participant id given back
    assert cli.main(["bag", "verify", str(bag)]) == 0
    got = [int(m.position[0]) for _, m in stock_read(bag)]
    assert 0 < len(got) <= sent and got == list(range(got[0], got[0] + len(got)))


# ------------------------------------------------------------------------- damaged bags
def _closed_bag(tmp_path, storage, n=300):
    from pam_interfaces import qos
    from pam_sim.bags.writer import BagWriter

    bag = BagWriter(tmp_path / f"ok_{storage}", storage, clock=iter(k * 0.002 for k in range(10**6)).__next__)
    rec = bag.add_topic("/joint_states", "sensor_msgs/msg/JointState", qos.offered_qos_profiles("joint_states"))
    for k in range(n):
        msg = pack_joint_state(["joint1"], [0.001 * k], [0.0], [0.0], 0.001 * k)
        from rclpy.serialization import serialize_message

        bag.write(rec, 10**9 + 10**6 * k, serialize_message(msg))
    bag.close()
    return bag.path, bag.file


def test_every_single_byte_flip_of_an_mcap_bag_is_caught_or_harmless(tmp_path, capsys):
    """Flip one byte at 60 spread offsets: verify must refuse the bag, or it must read back identical.

    Checked in a scratch copy without the chunk CRC-32 comparison of ``mcap_scan``: still passes (the
    record and size checks catch these 60 flips too); the next test demonstrates the CRC check alone.
    """
    bag, file = _closed_bag(tmp_path, "mcap")
    original = file.read_bytes()
    reference = [(t, m.header.stamp.nanosec, tuple(m.position)) for t, m in stock_read(bag)]
    size = len(original)
    silent = []
    for i in range(60):
        offset = 8 + (i * (size - 16)) // 60
        damaged = bytearray(original)
        damaged[offset] ^= 0xFF
        file.write_bytes(bytes(damaged))
        if cli.main(["bag", "verify", str(bag)]) == 0:
            try:
                now = [(t, m.header.stamp.nanosec, tuple(m.position)) for t, m in stock_read(bag)]
            except Exception:  # noqa: BLE001 - unreadable is also "caught" only if verify said so
                now = None
            if now != reference:
                silent.append(offset)
    capsys.readouterr()
    file.write_bytes(original)
    assert not silent, f"byte flips at {silent} changed the data without verify noticing"


def test_a_flipped_bit_inside_a_message_value_is_caught_by_the_chunk_crc(tmp_path, capsys):
    """A bit flipped in a joint position (every record and size still well formed): only the CRC can tell.

    Checked in a scratch copy without the chunk CRC-32 comparison of ``mcap_scan``: verify then
    reported the bag intact and the test failed.
    """
    from rclpy.serialization import serialize_message

    bag, file = _closed_bag(tmp_path, "mcap")
    original = file.read_bytes()
    position = struct.pack("<d", 0.001 * 150)  # joint1's position in message 150 (little-endian CDR)
    payload = serialize_message(pack_joint_state(["joint1"], [0.001 * 150], [0.0], [0.0], 0.001 * 150))
    assert original.count(payload) == 1 and payload.count(position) == 1  # uncompressed chunks: found as written
    offset = original.index(payload) + payload.index(position)
    damaged = bytearray(original)
    damaged[offset] ^= 0x01  # the lowest mantissa bit: a plausible value, no size or record changes
    file.write_bytes(bytes(damaged))
    assert cli.main(["bag", "verify", str(bag)]) == 1
    assert "CRC-32 mismatch" in capsys.readouterr().err

