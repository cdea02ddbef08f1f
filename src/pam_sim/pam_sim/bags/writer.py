"""Writing rosbag2 bags (format version 9, Jazzy) through ``rosbags``.

A guard stops before the disk or the file-size limit runs out, and checkpoints on a bounded interval so that a
killed recorder loses at most the last :data:`CHECKPOINT_S` of messages. See ``docs/recording.md``.
"""
from __future__ import annotations

from contextlib import suppress
from dataclasses import dataclass
import os
from pathlib import Path
import resource
import sys
import time
from typing import Any, Callable, Optional, Sequence

STORAGES = ("mcap", "sqlite3")

SPACE_RESERVE_BYTES = 2 * 2**20
"""Space [B] kept free for closing the bag: the MCAP plugin's in-memory chunk (≤ 1 MiB, flushed
on close), the summary section or sqlite3 commit, and metadata.yaml."""

SPACE_CHECK_S = 0.25
"""Interval [s] between measurements of free disk space and of the file size."""

CHECKPOINT_S = 0.5
"""Longest time [s] a written message stays only in memory: a message written at t is on the disk
(complete MCAP chunk with CRC, or committed sqlite3 row, fsynced, counted in ``metadata.yaml``)
at the first :meth:`BagWriter.write` or :meth:`BagWriter.tick` at or after t + CHECKPOINT_S."""


class RecordError(RuntimeError):
    """The bag cannot be created or written; the message says why and what was kept."""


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


MCAP_MESSAGE_OVERHEAD = 1 + 8 + 2 + 4 + 8 + 8 + 16
"""Bytes [B] an MCAP file adds per message: the message record's header and its chunk-index entry."""


@dataclass(frozen=True)
class Split:
    """When a bag moves on to its next file, as rosbag2 splits.

    Once the open file holds a message and the next one would take it past ``max_bytes`` [B],
    or would be received more than ``max_duration_s`` [s] after the file's first message.
    0 (or None) disables that limit.
    """

    max_duration_s: Optional[float] = None
    max_bytes: Optional[int] = None

    @property
    def active(self) -> bool:
        """Whether either limit is set."""
        return bool(self.max_duration_s) or bool(self.max_bytes)

    def due(self, file: Any, size: Callable[[], int], timestamp_ns: int, nbytes: int) -> bool:
        """Whether the message (receive time ``timestamp_ns`` [ns], ``nbytes`` [B]) opens a new file.

        ``file``: the open file's :class:`~pam_sim.bags.durable.FileEntry`; ``size()``: its bytes [B].
        """
        if not self.active or not file.count:
            return False
        if self.max_duration_s and timestamp_ns - file.start_ns > self.max_duration_s * 1e9:
            return True
        return bool(self.max_bytes) and size() + nbytes + MCAP_MESSAGE_OVERHEAD > self.max_bytes


@dataclass
class TopicRecord:
    """One recorded topic.

    Its bag connection, how many messages it got and how many it knows were published but never arrived
    (``lost``); ``best_effort`` when it is read best effort, whose contract allows such losses.
    """

    name: str
    type_name: str
    connection: Any
    count: int = 0
    lost: int = 0
    best_effort: bool = False


class BagWriter:
    """A rosbag2 bag being written through ``rosbags`` (format version 9, Jazzy).

    Parameters
    ----------
    path : Path
        Bag directory to create; it must not exist.
    storage : {'mcap', 'sqlite3'}
    clock : callable
        Monotonic time [s] for the checkpoint interval (injectable for tests).
    split : Split
        When to start the next numbered file (rosbag2's ``--max-bag-duration``/``--max-bag-size``);
        with either limit set the files are ``<bag>_0``, ``<bag>_1``, …
    compression : str
        '' or an MCAP chunk compression (:data:`~pam_sim.bags.durable.COMPRESSIONS`).

    Raises
    ------
    RecordError
        If the directory exists or cannot be created.
    """

    def __init__(self, path: Path, storage: str = "mcap", clock: Callable[[], float] = time.monotonic,
                 split: Split = Split(), compression: str = "") -> None:
        from rosbags.rosbag2 import StoragePlugin, WriterError
        from rosbags.typesys import Stores, get_typestore

        from pam_sim.bags.durable import COMPRESSIONS, DurableWriter

        if storage not in STORAGES:
            raise RecordError(f"storage must be one of {STORAGES}, got {storage!r}")
        if compression and (storage != "mcap" or compression not in COMPRESSIONS):
            raise RecordError(f"compression must be one of {COMPRESSIONS} with mcap storage, got {compression!r}")
        self.path = Path(path)
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        try:
            self._writer = DurableWriter(self.path, version=DurableWriter.VERSION_LATEST, storage_plugin=plugin,
                                         numbered=split.active, compression=compression)
            self._writer.open()
        except WriterError as exc:
            raise RecordError(f"cannot create bag {self.path}: {exc}") from None
        except OSError as exc:
            raise RecordError(f"cannot create bag {self.path}: {exc.strerror or exc}") from None
        self.file = self._writer.storage.path
        self.guard = SpaceGuard(self.file)
        self.split = split
        self.topics: dict[str, TopicRecord] = {}
        self.stop_reason: Optional[str] = None
        self.on_disk = 0
        self._written = 0
        self._clock = clock
        self._last_checkpoint = clock()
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
        self._checkpoint()  # the connection is in metadata.yaml (and, sqlite3, on disk) at once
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
        try:
            if self.split.due(self._writer.files[-1], self._writer.file_size, timestamp_ns, len(data)):
                self._writer.split()
                self.on_disk = self.message_count
                self._last_checkpoint = self._clock()
                self.file = self._writer.storage.path
                self.guard = SpaceGuard(self.file, self.guard.reserve)
        except OSError as exc:
            self._fail("splitting", exc)
        reason = self.guard.add(len(data))
        if reason is not None:
            self.stop_reason = reason
            return False
        try:
            self._writer.write(record.connection, timestamp_ns, data)
        except OSError as exc:
            self._fail("writing", exc)
        record.count += 1
        self._written += 1
        self.tick()
        return True

    def tick(self) -> None:
        """Checkpoint if messages are pending and :data:`CHECKPOINT_S` has passed since the last one.

        Raises
        ------
        RecordError
            If the storage reports an error (the bag is left as it is on disk).
        """
        if self._open and self.on_disk != self.message_count and self._clock() - self._last_checkpoint >= CHECKPOINT_S:
            self._checkpoint()

    def _checkpoint(self) -> None:
        try:
            self._writer.checkpoint()
        except OSError as exc:
            self._fail("writing", exc)
        self.on_disk = self.message_count
        self._last_checkpoint = self._clock()

    def _fail(self, doing: str, exc: OSError) -> None:
        self.stop_reason = f"{doing} failed: {exc.strerror or exc}"
        self._abort()
        raise RecordError(
            f"{doing} {self.path} failed after {self.message_count} messages ({self.on_disk} of them "
            f"on disk): {exc.strerror or exc}; `pam-arm bag recover {self.path}` makes what is on "
            f"disk readable"
        ) from None

    @property
    def files(self) -> list[str]:
        """Names of the bag's storage files so far, in order."""
        return [f.path for f in self._writer.files]

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self._written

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
        try:
            self._writer.close()
        except OSError as exc:
            self._fail("closing", exc)
        finally:
            self._open = False
        self.on_disk = self.message_count

    def _abort(self) -> None:
        self._open = False
        with suppress(Exception):
            self._writer.abort()
