"""``pam-arm record``: record topics into a rosbag2 bag (MCAP or sqlite3) without a ROS install.

A recorder node subscribes with ``raw=True`` (the serialized CDR bytes, no per-message Python
conversion) and writes them through the ``rosbags`` library. Each topic's type comes from the
graph (``get_topic_names_and_types``), its message definition and RIHS01 hash from rosbags'
stock Jazzy typestore, and its offered QoS profiles from the publishers on the graph.

Stopping: Ctrl-C, SIGTERM or the end of ``--duration`` stop the recorder cleanly: messages
already received by the DDS reader are taken and written first, then the bag is closed, so
every message received before the signal is in the bag and the bag opens.

Space: before the disk or the file-size limit (``RLIMIT_FSIZE``) runs out, the recorder stops,
closes the bag (complete and readable, with what it holds) and exits with status 1 and a
message saying so. See ``docs/recording.md``.
"""
from __future__ import annotations

import argparse
import dataclasses
import importlib
import os
import resource
import shutil
import signal
import sys
import time
from contextlib import suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Optional, Sequence

from pam_interfaces import qos as contract_qos
from pam_interfaces import topics

if TYPE_CHECKING:  # pragma: no cover - typing only
    from rclpy.node import Node
    from rclpy.qos import QoSProfile

STORAGES = ("mcap", "sqlite3")
DEFAULT_TOPICS: tuple[str, ...] = tuple(topics.TOPICS)
"""Every topic of the suite's contract (relative names resolve in the recorder's namespace)."""

GRAPH_POLL_S = 0.1
"""Interval [s] between looks at the graph for topics still to subscribe."""

SPACE_RESERVE_BYTES = 2 * 2**20
"""Space [B] kept free for closing the bag: the MCAP plugin's in-memory chunk (≤ 1 MiB, flushed
on close), the summary section or sqlite3 commit, and metadata.yaml."""

SPACE_CHECK_S = 0.25
"""Interval [s] between measurements of free disk space and of the file size."""


FIRST_MESSAGE_LOG = "record: recording"
"""Start of the line logged with the first message of each topic (``record: recording /joint_states``)."""


class RecordError(RuntimeError):
    """The bag cannot be created or written; the message says why and what was kept."""


# ----------------------------------------------------------------------------- graph helpers
def message_class(type_name: str) -> type:
    """The rclpy message class of ``pkg/msg/Type`` (e.g. ``sensor_msgs/msg/JointState``).

    Raises
    ------
    LookupError
        If the type is malformed or its Python package is not installed.
    """
    parts = type_name.split("/")
    if len(parts) != 3 or not all(parts):
        raise LookupError(f"message type {type_name!r} is not of the form pkg/msg/Type")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.{parts[1]}"), parts[2])
    except (ImportError, AttributeError) as exc:
        raise LookupError(f"message type {type_name!r} is not installed: {exc}") from None


def topic_types(node: Node) -> dict[str, list[str]]:
    """Fully qualified topic name -> its types, as the graph knows them now."""
    return {name: list(types) for name, types in node.get_topic_names_and_types()}


def offered_profiles(node: Node, topic: str) -> list[QoSProfile]:
    """The QoS profiles of the publishers of ``topic`` on the graph (empty if none)."""
    return [info.qos_profile for info in node.get_publishers_info_by_topic(topic)]


def adapted_qos(offers: Sequence[QoSProfile], depth: Optional[int] = None) -> QoSProfile:
    """A subscription profile that connects to every offer without losing what they keep.

    Reliable only if every publisher is reliable, transient-local only if every one is (as
    ``ros2 bag record`` and ``ros2 topic echo`` adapt). History KEEP_ALL when ``depth`` is
    None (the recorder: a reliable message is acknowledged only once it is in the reader's
    queue, and that queue never drops one), else KEEP_LAST ``depth``. With no offers:
    reliable, volatile.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in offers)
    latched = bool(offers) and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL if depth is None else HistoryPolicy.KEEP_LAST,
        depth=1 if depth is None else depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def describe_offers(topic: str, offers: Sequence[QoSProfile]) -> list[dict[str, Any]]:
    """rosbag2 ``offered_qos_profiles`` entries of ``offers``.

    The graph reports history ``unknown`` (depth 0) for remote publishers; for a topic of the
    suite's contract whose reliability and durability match the contract profile, history and
    depth are taken from the contract, so that a replay can recreate the publisher faithfully.
    """
    key = suite_topic(topic)
    contract = None if key is None else contract_qos.describe_qos(contract_qos.qos_for(key))
    entries = []
    for profile in offers:
        entry = contract_qos.describe_qos(profile)
        if (
            contract is not None
            and entry["history"] == "unknown"
            and all(entry[k] == contract[k] for k in ("reliability", "durability"))
        ):
            entry.update(history=contract["history"], depth=contract["depth"])
        entries.append(entry)
    return entries


# ------------------------------------------------------------------------------- bag writer
class SpaceGuard:
    """Tells when a bag file is about to outgrow the free disk space or ``RLIMIT_FSIZE``.

    Parameters
    ----------
    file : Path
        The storage file being written (the ``.mcap`` or ``.db3``).
    reserve_bytes : int
        Headroom [B] that must stay available for closing the bag.
    """

    def __init__(self, file: Path, reserve_bytes: int = SPACE_RESERVE_BYTES) -> None:
        self.file = file
        self.reserve = int(reserve_bytes)
        soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
        self.fsize_limit: Optional[int] = None if soft == resource.RLIM_INFINITY else int(soft)
        self.logical = 0
        self._on_disk = 0
        self._free = sys.maxsize
        self._next_check = 0.0

    def add(self, nbytes: int) -> Optional[str]:
        """Account for one more message of ``nbytes`` [B]; a reason to stop, or None.

        The projected size counts every message at 1.25× its size plus 64 B (the per-message
        overhead of either storage plugin is below that), whether or not it reached the disk.
        """
        self.logical += int(1.25 * nbytes) + 64
        now = time.monotonic()
        if now >= self._next_check:
            self._next_check = now + SPACE_CHECK_S
            with suppress(OSError):
                self._on_disk = self.file.stat().st_size
            with suppress(OSError):
                st = os.statvfs(self.file.parent)
                self._free = st.f_bavail * st.f_frsize
        projected = max(self.logical, self._on_disk)
        growth = projected - self._on_disk
        if self.fsize_limit is not None and projected + self.reserve > self.fsize_limit:
            return f"the file-size limit (RLIMIT_FSIZE = {self.fsize_limit} B) is nearly reached"
        if growth + self.reserve > self._free:
            return (
                f"the disk holding {self.file.parent} is nearly full ({self._free} B free when last "
                f"measured, about {growth} B still to be written, {self.reserve} B kept for closing)"
            )
        return None


@dataclass
class TopicRecord:
    """One recorded topic: its bag connection and how many messages it got."""

    name: str
    type_name: str
    connection: Any
    count: int = 0


class BagWriter:
    """A rosbag2 bag being written through ``rosbags`` (format version 9, Jazzy).

    Parameters
    ----------
    path : Path
        Bag directory to create; it must not exist.
    storage : {'mcap', 'sqlite3'}

    Raises
    ------
    RecordError
        If the directory exists or cannot be created.
    """

    def __init__(self, path: Path, storage: str = "mcap") -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
        from rosbags.typesys import Stores, get_typestore

        if storage not in STORAGES:
            raise RecordError(f"storage must be one of {STORAGES}, got {storage!r}")
        self.path = Path(path)
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        try:
            self._writer = Writer(self.path, version=Writer.VERSION_LATEST, storage_plugin=plugin)
            self._writer.open()
        except WriterError as exc:
            raise RecordError(f"cannot create bag {self.path}: {exc}") from None
        except OSError as exc:
            raise RecordError(f"cannot create bag {self.path}: {exc.strerror or exc}") from None
        self.file = self._writer.storage.path
        self.guard = SpaceGuard(self.file)
        self.topics: dict[str, TopicRecord] = {}
        self.stop_reason: Optional[str] = None
        self._open = True

    def add_topic(self, name: str, type_name: str, offered: Sequence[dict[str, Any]]) -> TopicRecord:
        """Register a topic with its type and offered QoS entries (rosbag2 v9 dicts).

        Raises
        ------
        LookupError
            If the type is not in the stock Jazzy typestore.
        """
        from rosbags.rosbag2.metadata import parse_qos

        if type_name not in self.typestore.fielddefs:
            raise LookupError(f"{type_name} is not a standard ROS 2 Jazzy message type")
        conn = self._writer.add_connection(
            name, type_name, typestore=self.typestore, offered_qos_profiles=parse_qos(list(offered))
        )
        record = TopicRecord(name, type_name, conn)
        self.topics[name] = record
        return record

    def write(self, record: TopicRecord, timestamp_ns: int, data: bytes) -> bool:
        """Write one serialized message; False once the recorder must stop (see ``stop_reason``).

        Raises
        ------
        RecordError
            If the storage reports an error (the bag is left as it is on disk).
        """
        if self.stop_reason is not None:
            return False
        reason = self.guard.add(len(data))
        if reason is not None:
            self.stop_reason = reason
            return False
        try:
            self._writer.write(record.connection, timestamp_ns, data)
        except OSError as exc:
            self.stop_reason = f"write failed: {exc.strerror or exc}"
            self._abort()
            raise RecordError(
                f"writing {self.path} failed after {self.message_count} messages: "
                f"{exc.strerror or exc}; the bag lacks its index (an MCAP file can be rebuilt "
                f"with `mcap recover`)"
            ) from None
        record.count += 1
        return True

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(t.count for t in self.topics.values())

    def close(self) -> None:
        """Finish the storage file and write ``metadata.yaml``.

        Does nothing if the bag was already closed or aborted.

        Raises
        ------
        RecordError
            If closing fails (e.g. no space left even for the reserve).
        """
        if not self._open:
            return
        self._open = False
        try:
            self._writer.close()
        except OSError as exc:
            self._abort()
            raise RecordError(f"closing {self.path} failed: {exc.strerror or exc}") from None

    def _abort(self) -> None:
        self._open = False
        with suppress(Exception):
            self._writer.abort()


# --------------------------------------------------------------------------------- recorder
def suite_topic(name: str, namespace: Optional[str] = None) -> Optional[str]:
    """The suite topic (a key of ``pam_interfaces.topics.TOPICS``) a fully qualified name stands for.

    ``/clock`` and ``/diagnostics`` match exactly; the relative suite topics match on the last
    name component (``/arm_a/joint_states`` is ``joint_states``), or, with ``namespace``, only
    directly under it. None for any other name.
    """
    for key in topics.TOPICS:
        if key.startswith("/"):
            if name == key:
                return key
        elif namespace is not None:
            if name == "/" + "/".join(p for p in (namespace.strip("/"), key) if p):
                return key
        elif name.rsplit("/", 1)[-1] == key:
            return key
    return None


def compatible(offer: QoSProfile, reader: QoSProfile) -> bool:
    """Whether a publisher offering ``offer`` can serve a reader asking for ``reader``."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    reliable_ok = reader.reliability != ReliabilityPolicy.RELIABLE or offer.reliability == ReliabilityPolicy.RELIABLE
    latched_ok = (reader.durability != DurabilityPolicy.TRANSIENT_LOCAL
                  or offer.durability == DurabilityPolicy.TRANSIENT_LOCAL)
    return reliable_ok and latched_ok


@dataclass
class Recorder:
    """Subscribes (raw) to the wanted topics and writes what arrives to a bag.

    Suite topics (``pam_interfaces.topics``, matched on the last name component) are
    subscribed at once with the contract's type, reliability and durability (KEEP_ALL), so a
    run started after the recorder is recorded from its first message. Other topics are
    subscribed when the graph shows a publisher, with a profile adapted to the offers. A
    topic enters the bag with its first message, with the offered QoS profiles of the
    publishers on the graph at that moment (the contract profile if the graph has none yet).

    Parameters
    ----------
    node : rclpy.node.Node
    bag : BagWriter
    wanted : sequence of str
        Topic names (relative ones resolve in the node's namespace).
    log : callable
        Where progress lines go.
    """

    node: Any
    bag: BagWriter
    wanted: Sequence[str]
    log: Callable[[str], None]
    subscriptions: dict[str, tuple[str, Any]] = field(default_factory=dict)
    warned: set[str] = field(default_factory=set)

    def __post_init__(self) -> None:
        self.resolved = list(dict.fromkeys(self.node.resolve_topic_name(name) for name in self.wanted))
        for name in self.resolved:
            key = suite_topic(name)
            if key is not None:
                spec = dataclasses.replace(contract_qos.qos_for(key), history=contract_qos.History.KEEP_ALL)
                self._subscribe(name, topics.TOPICS[key].type_name, spec.to_rclpy())

    def _subscribe(self, name: str, type_name: str, profile: QoSProfile) -> None:
        self.subscriptions[name] = (type_name, self.node.create_subscription(
            message_class(type_name), name, self._writer_for(name, type_name), profile, raw=True))
        self.log(f"record: subscribed {name} [{type_name}]")

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self.warned:
            self.warned.add(key)
            self.log(f"record: {text}")

    def poll_graph(self) -> None:
        """Subscribe to wanted topics that now have a publisher; warn about unusable publishers."""
        known = topic_types(self.node)
        for name in self.resolved:
            if name not in known:
                continue
            offers = offered_profiles(self.node, name)
            if name in self.subscriptions:
                type_name, sub = self.subscriptions[name]
                if type_name not in known[name]:
                    self._warn_once(f"type {name}", f"{name} is published as {known[name]}, not {type_name}: not recorded")
                elif not all(compatible(o, sub.qos_profile) for o in offers):
                    self._warn_once(f"qos {name}", f"a publisher of {name} offers a QoS the contract reader cannot "
                                                   f"match (best effort or volatile): its messages are not recorded")
                continue
            if not offers or name in self.warned:
                continue
            type_name = known[name][0]
            if len(known[name]) > 1:
                self.log(f"record: {name} has several types {known[name]}; recording {type_name}")
            try:
                self._subscribe(name, type_name, adapted_qos(offers))
            except LookupError as exc:
                self._warn_once(name, f"skipping {name}: {exc}")

    def _writer_for(self, name: str, type_name: str) -> Callable[[bytes], None]:
        record: Optional[TopicRecord] = None

        def on_message(data: bytes) -> None:
            nonlocal record
            if record is None:
                offers = offered_profiles(self.node, name)
                key = suite_topic(name)
                entries = (describe_offers(name, offers) if offers or key is None
                           else contract_qos.offered_qos_profiles(key))
                try:
                    record = self.bag.add_topic(name, type_name, entries)
                except LookupError as exc:
                    self._warn_once(name, f"skipping {name}: {exc}")
                    return
                self.log(f"{FIRST_MESSAGE_LOG} {name}")
            self.bag.write(record, time.time_ns(), data)

        return on_message

    @property
    def missing(self) -> list[str]:
        """Wanted topics of which nothing was recorded."""
        return [n for n in self.resolved if n not in self.bag.topics]


def drain(executor: Any, count: Callable[[], int], idle_spins: int = 20, limit_s: float = 2.0) -> None:
    """Run callbacks until ``idle_spins`` consecutive spins bring no new message (or ``limit_s``)."""
    idle, deadline = 0, time.monotonic() + limit_s
    while idle < idle_spins and time.monotonic() < deadline:
        before = count()
        executor.spin_once(timeout_sec=0.005)
        idle = idle + 1 if count() == before else 0


class StopFlag:
    """Set by SIGINT/SIGTERM (rclpy's own handlers are off, so the context stays usable)."""

    def __init__(self) -> None:
        self.signal: Optional[int] = None
        self._previous = {s: signal.signal(s, self._handle) for s in (signal.SIGINT, signal.SIGTERM)}

    def _handle(self, signum: int, _frame: Any) -> None:
        self.signal = signum

    def restore(self) -> None:
        """Reinstall the handlers that were there before."""
        for s, handler in self._previous.items():
            signal.signal(s, handler)


def record(
    wanted: Sequence[str],
    out: Path,
    storage: str = "mcap",
    duration_s: Optional[float] = None,
    node_name: str = "pam_recorder",
    log: Callable[[str], None] = lambda text: print(text, file=sys.stderr, flush=True),
) -> BagWriter:
    """Record ``wanted`` topics into a new bag at ``out`` until a signal, ``duration_s`` [s] or a full disk.

    Returns
    -------
    BagWriter
        The closed bag (``topics`` holds the counts, ``stop_reason`` is set if space ran out).

    Raises
    ------
    RecordError
        If the bag cannot be created, written or closed.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    bag = BagWriter(out, storage)
    stop = StopFlag()
    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node(node_name, context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        log(f"record: writing {out} ({storage})")
        try:
            recorder = Recorder(node, bag, wanted, log)
        except RuntimeError as exc:  # rclpy's RCLError for an invalid topic name
            bag.close()
            shutil.rmtree(bag.path)  # created just now and empty: let the same -o work next time
            raise RecordError(f"invalid topic name among {list(wanted)}: {exc}") from None
        deadline = None if duration_s is None else time.monotonic() + duration_s
        next_poll = 0.0
        while stop.signal is None and bag.stop_reason is None:
            now = time.monotonic()
            if deadline is not None and now >= deadline:
                break
            if now >= next_poll:
                recorder.poll_graph()
                next_poll = now + GRAPH_POLL_S
            executor.spin_once(timeout_sec=0.05)
        drain(executor, lambda: bag.message_count)
        executor.shutdown()
        node.destroy_node()
    finally:
        try:
            bag.close()
        finally:
            stop.restore()
            with suppress(Exception):
                rclpy.shutdown(context=context)
    if recorder.missing:
        log(f"record: nothing received on: {' '.join(recorder.missing)}")
    return bag


# ------------------------------------------------------------------------------------- CLI
def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``pam-arm record``."""
    parser.add_argument("topics", nargs="*", metavar="TOPIC",
                        help=f"topics to record (default: every suite topic: {' '.join(DEFAULT_TOPICS)})")
    parser.add_argument("-o", "--output", required=True, type=Path, metavar="BAG",
                        help="bag directory to create (must not exist)")
    parser.add_argument("--storage", choices=STORAGES, default="mcap", help="storage plugin (default: mcap)")
    parser.add_argument("--duration", type=float, metavar="S", help="stop after S seconds [s] (default: until Ctrl-C)")


def run(args: argparse.Namespace) -> int:
    """Record; 0 on a clean stop, 1 if the bag could not be written or space ran out."""
    if args.duration is not None and not args.duration > 0:
        print(f"pam-arm record: --duration must be > 0 s, got {args.duration}", file=sys.stderr)
        return 2
    try:
        bag = record(args.topics or DEFAULT_TOPICS, args.output, args.storage, args.duration)
    except RecordError as exc:
        print(f"pam-arm record: error: {exc}", file=sys.stderr)
        return 1
    counts = ", ".join(f"{t.name}: {t.count}" for t in bag.topics.values()) or "no topics"
    print(f"record: closed {bag.path}: {bag.message_count} messages ({counts})", file=sys.stderr)
    if bag.stop_reason is not None:
        print(f"pam-arm record: error: stopped early because {bag.stop_reason}; the bag is complete "
              f"and holds every message received until then", file=sys.stderr)
        return 1
    return 0
