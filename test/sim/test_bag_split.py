"""Split and compressed bags (``pam-arm record --max-bag-duration/--max-bag-size/--compression``).

Written in-process with a simulated clock and read back with rosbags' stock reader.
"""
from pathlib import Path
import sqlite3

import pytest
from rosbags.rosbag2 import Reader
from rosbags.rosbag2.storage_mcap import McapReader
from ruamel.yaml import YAML

from pam_sim.bags.writer import BagWriter, Split
from pam_sim.graph.record_command import split_options

STRING = "std_msgs/msg/String"


def write_bag(path: Path, n: int, split: Split, storage: str = "mcap", compression: str = "",
              period_ns: int = 10**6) -> BagWriter:
    """``n`` numbered strings on two topics, one every ``period_ns`` of receive time, 2 ms of writer clock apart."""
    bag = BagWriter(path, storage, clock=iter(k * 0.002 for k in range(10**7)).__next__, split=split,
                    compression=compression)
    topics = [bag.add_topic(name, STRING, []) for name in ("/a", "/b")]
    msg = bag.typestore.types[STRING]
    for k in range(n):
        data = bytes(bag.typestore.serialize_cdr(msg(data=f"{k:06d}" + "x" * 80), STRING))
        assert bag.write(topics[k % 2], 10**9 + k * period_ns, data)
    bag.close()
    return bag


def metadata(path: Path) -> dict:
    return YAML(typ="safe").load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def read_all(path: Path) -> list[tuple[str, int, str]]:
    with Reader(path) as reader:
        return [(c.topic, t, reader_text(raw)) for c, t, raw in reader.messages()]


def reader_text(raw: bytes) -> str:
    return bytes(raw[8:14]).decode()


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_split_by_duration(tmp_path, storage):
    bag = write_bag(tmp_path / "run", 3500, Split(max_duration_s=1.0), storage)
    ext = "mcap" if storage == "mcap" else "db3"
    names = [f"run_{i}.{ext}" for i in range(4)]
    assert bag.files == names and sorted(p.name for p in (tmp_path / "run").glob(f"*.{ext}")) == names
    info = metadata(tmp_path / "run")
    assert info["relative_file_paths"] == names and info["message_count"] == 3500
    # rosbag2's rule: a message more than 1 s after the file's first opens the next file
    assert [f["message_count"] for f in info["files"]] == [1001, 1001, 1001, 497]
    assert [f["duration"]["nanoseconds"] for f in info["files"]] == [10**9, 10**9, 10**9, 496 * 10**6]
    assert [f["starting_time"]["nanoseconds_since_epoch"] for f in info["files"]] == [
        10**9 + k * 1001 * 10**6 for k in range(4)]
    assert info["duration"]["nanoseconds"] == 3499 * 10**6
    assert [t["message_count"] for t in info["topics_with_message_count"]] == [1750, 1750]
    got = read_all(tmp_path / "run")
    expected = [("/a" if k % 2 == 0 else "/b", f"{k:06d}") for k in range(3500)]
    assert [(topic, text) for topic, _, text in got] == expected
    for entry in info["files"]:  # each file alone holds every topic and its own messages
        file = tmp_path / "run" / entry["path"]
        if storage == "mcap":
            single = McapReader(file)
            single.open()
            try:
                assert sorted(c.topic for c in single.connections) == ["/a", "/b"]
                assert sum(1 for _ in single.messages(single.connections)) == entry["message_count"]
            finally:
                single.close()
        else:
            with sqlite3.connect(file) as conn:
                assert conn.execute("SELECT COUNT(*) FROM messages").fetchone()[0] == entry["message_count"]
                assert sorted(r[0] for r in conn.execute("SELECT name FROM topics")) == ["/a", "/b"]


@pytest.mark.parametrize("compression", ["", "zstd"])
def test_split_by_size_keeps_each_file_under_the_limit(tmp_path, compression):
    limit = 64 * 1024
    bag = write_bag(tmp_path / "big", 6000, Split(max_bytes=limit), compression=compression)
    sizes = [(tmp_path / "big" / name).stat().st_size for name in bag.files]
    assert len(sizes) >= (2 if compression else 8)
    assert max(sizes) <= limit
    # files are filled, not split early; compressed, the pending chunk (here ~27 kB of 250 messages) counts
    # uncompressed, as a bound
    assert min(sizes[:-1]) > (limit // 4 if compression else limit * 3 // 4)
    assert len(read_all(tmp_path / "big")) == 6000


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_compressed_chunks_read_back(tmp_path, compression):
    plain = write_bag(tmp_path / "plain", 2000, Split())
    packed = write_bag(tmp_path / "packed", 2000, Split(), compression=compression)
    assert plain.files == ["plain.mcap"] and packed.files == ["packed.mcap"]  # unsplit: rosbags' naming
    assert read_all(tmp_path / "packed") == read_all(tmp_path / "plain")
    assert (tmp_path / "packed" / "packed.mcap").stat().st_size < (tmp_path / "plain" / "plain.mcap").stat().st_size / 2
    raw = (tmp_path / "packed" / "packed.mcap").read_bytes()
    assert compression.encode() in raw


def test_compression_needs_mcap(tmp_path):
    from pam_sim.bags.writer import RecordError

    with pytest.raises(RecordError, match="mcap"):
        BagWriter(tmp_path / "x", "sqlite3", compression="zstd")


@pytest.mark.parametrize(("duration", "size", "expected"), [
    ("0", "0", Split()), ("30", "0", Split(30.0, None)), ("0.5", "1048576", Split(0.5, 1048576)),
])
def test_split_options(duration, size, expected):
    assert split_options(duration, size) == expected


@pytest.mark.parametrize(("duration", "size", "option"), [
    ("-1", "0", "--max-bag-duration"), ("nan", "0", "--max-bag-duration"), ("inf", "0", "--max-bag-duration"),
    ("ten", "0", "--max-bag-duration"), ("0", "-5", "--max-bag-size"), ("0", "1.5", "--max-bag-size"),
    ("0", "1MB", "--max-bag-size"),
])
def test_split_options_refuse_bad_values(duration, size, option):
    with pytest.raises(ValueError, match=f"^{option} must be"):
        split_options(duration, size)


@pytest.mark.parametrize("bad", [["--max-bag-size", "-5"], ["--max-bag-size", "1e6"], ["--max-bag-duration", "abc"],
                                 ["--max-bag-duration", "-1"], ["--compression", "zstd", "--storage", "sqlite3"]])
def test_record_refuses_bad_split_options(tmp_path, capsys, bad):
    from pam_sim import cli

    out = tmp_path / "bag"
    assert cli.main(["record", "-o", str(out), *bad]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("pam-arm record: ") and bad[0] in err
    assert not out.exists()


KILLED_CHILD = """
import os, signal, sys
from pathlib import Path
from rosbags.typesys import Stores, get_typestore
from pam_sim.bags.writer import BagWriter, Split

out, storage, n = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3])
ts = get_typestore(Stores.ROS2_JAZZY)
k = 0
bag = BagWriter(out, storage, clock=lambda: k * 0.01, split=Split(max_duration_s=1.0))
rec = bag.add_topic("/seq", "std_msgs/msg/String", [])
for k in range(n):
    bag.write(rec, 10**9 + k * 10**7, bytes(ts.serialize_cdr(ts.types["std_msgs/msg/String"](data="%06d" % k),
                                                             "std_msgs/msg/String")))
os.kill(os.getpid(), signal.SIGKILL)
"""


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
@pytest.mark.parametrize("n", [102, 130, 250, 355])
def test_sigkill_in_a_split_run_loses_at_most_the_open_files_checkpoint(tmp_path, storage, n, capsys):
    """A SIGKILL mid split run loses at most the open file's last checkpoint interval.

    A writer splitting every 1 s (100 messages, 10 ms apart on its clock) kills itself after ``n``
    messages; ``pam-arm bag recover`` keeps the finished files as they are, rebuilds the open one and
    lists every file in ``metadata.yaml``; the stock reader then reads an unbroken prefix holding
    every message written more than ``CHECKPOINT_S`` before the kill. Checked against the recover of
    a single storage file (scratch revert of its split support): all 8 cases failed (exit 1).
    """
    import signal
    import subprocess
    import sys

    from pam_sim import cli
    from pam_sim.bags.writer import CHECKPOINT_S

    path = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-c", KILLED_CHILD, str(path), storage, str(n)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    ext = "mcap" if storage == "mcap" else "db3"
    opened = (n - 1) // 101 + 1  # files opened: 101 messages (t .. t + 1 s) per file
    names = [f"run_{i}.{ext}" for i in range(opened)]
    assert sorted(p.name for p in path.glob(f"*.{ext}")) == names
    finished = {name: (path / name).read_bytes() for name in names[:-1]}
    assert cli.main(["bag", "verify", str(path)]) == 1  # refused until recovered
    capsys.readouterr()
    assert cli.main(["bag", "recover", str(path)]) == 0
    assert f"kept as {path / names[-1]}.orig" in capsys.readouterr().out
    assert all((path / name).read_bytes() == data for name, data in finished.items())
    assert not any((path / f"{name}.orig").exists() for name in finished)
    info = metadata(path)
    assert info["relative_file_paths"] == names and [f["path"] for f in info["files"]] == names
    got = [text for _, _, text in read_all(path)]
    assert got == [f"{k:06d}" for k in range(len(got))]
    assert info["message_count"] == len(got) == sum(f["message_count"] for f in info["files"])
    safe = sum(1 for k in range(n) if k * 0.01 <= (n - 1) * 0.01 - CHECKPOINT_S + 1e-9)
    assert safe <= len(got) <= n
    assert cli.main(["bag", "verify", str(path)]) == 0
