"""``pam-arm record``: record topics into a rosbag2 bag (MCAP or sqlite3) without a ROS install.

A recorder node subscribes with ``raw=True`` (the serialized CDR bytes, no per-message Python
conversion) and writes them through the ``rosbags`` library. Each topic's type comes from the
graph (``get_topic_names_and_types``), its message definition and RIHS01 hash from rosbags'
stock Jazzy typestore, and its offered QoS profiles from the publishers on the graph.

Stopping: Ctrl-C, SIGTERM or the end of ``--duration`` stop the recorder at once: it takes no
message received after that moment, writes those the DDS readers already hold (for at most
:data:`DRAIN_LIMIT_S`), closes the bag and names the stop in its summary. A second signal cuts
that drain short; the bag is closed (and opens) all the same. The bag is closed before the ROS
teardown (executor, node, context), and that teardown gets at most
:data:`~pam_interfaces.runtime.stop_signal.TEARDOWN_LIMIT_S`: where the middleware takes longer,
the recorder says so in one line and ends without it (the bag is complete either way).

Crash safety: the bag writer checkpoints at most every ``CHECKPOINT_S`` (0.5 s) of receive
time (:mod:`pam_sim.bags.writer`), so after a SIGKILL or power loss the bag holds every message
received up to the last checkpoint; ``pam-arm bag recover BAG`` makes it readable.

Long runs: ``--max-bag-duration``/``--max-bag-size`` split the bag into numbered files
(:class:`~pam_sim.bags.writer.Split`), ``--compression`` compresses its MCAP chunks.

Loss: DDS numbers each publisher's messages 1, 2, 3, … A gap in those numbers between two
messages of a topic's only publisher means messages that never reached the recorder (it fell
further behind than the publisher's history holds): the recorder warns at once, counts them per
topic (:class:`SequenceGaps`; a lower bound, since a loss after the last message that arrives
leaves no gap) and ``pam-arm record`` exits with status 1 naming them.

Scheduling: every thread of the process runs under ``SCHED_BATCH``
(:func:`~pam_interfaces.runtime.scheduling.request_batch`), so a reader woken by a control message
never preempts a control node; its CPU share is unchanged. See ``docs/recording.md``.

Space: before the disk or the file-size limit (``RLIMIT_FSIZE``) runs out, the recorder stops,
closes the bag (complete and readable, with what it holds) and exits with status 1 and a
message saying so. See ``docs/recording.md``.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
import functools
from pathlib import Path
import shutil
import sys
import time
from typing import TYPE_CHECKING, Any, Callable, Optional, Sequence

from pam_interfaces import qos as contract_qos
from pam_interfaces import topics
from pam_interfaces.qos import compatible, describe_offers
from pam_interfaces.runtime.discovery import use_discovery_profile
from pam_interfaces.runtime.step_loop import step_group
from pam_interfaces.runtime.stop_signal import TEARDOWN_LIMIT_S, StopFlag, bounded_teardown
from pam_interfaces.topics import suite_topic
from pam_sim.bags.writer import BagWriter, RecordError, Split, TopicRecord
from pam_sim.graph.api import adapted_qos, message_class, offered_profiles, take_queued, topic_types
from pam_sim.graph.record_selection import TopicSelection

if TYPE_CHECKING:  # pragma: no cover - typing only
    from rclpy.qos import QoSProfile

DEFAULT_TOPICS: tuple[str, ...] = tuple(topics.TOPICS)
"""Every topic of the suite's contract (relative names resolve in the recorder's namespace)."""

GRAPH_POLL_S = 0.1
"""Interval [s] between looks at the graph for topics still to subscribe."""

TAKE_PERIOD_S = 0.02
"""Interval [s] at which the recorder takes what its readers hold and serves its node's services.
An executor wait per message, on every entity of the node and its QoS event handlers, was 80 % of
the recorder's CPU time beside a 1 kHz graph; the readers keep every message meanwhile (KEEP_ALL;
the publishers' history holds :data:`~pam_interfaces.qos.CONTROL_PUBLISHER_DEPTH`). The interval is
slept (``time.sleep``), which a signal interrupts, so two quick Ctrl-C are two (within one C-level
wait their Python handler would run once)."""

DRAIN_LIMIT_S = 0.5
"""Longest time [s] the recorder spends, after the stop, writing the messages its readers received
before it (a recorder far behind its publishers is cut there; what it wrote is in the bag)."""
PROGRESS_LOG = "record: checkpoint:"
"""Start of the ``--progress`` line logged after each checkpoint (``record: checkpoint: 1234 messages on disk``)."""

FIRST_MESSAGE_LOG = "record: recording"
"""Start of the line logged with the first message of each topic (``record: recording /joint_states``)."""


@dataclass
class SequenceGaps:
    """Messages lost between one topic's publisher and the recorder.

    Found from the gaps in the publication sequence numbers (each DDS writer numbers its messages 1, 2, 3, …).
    """

    last: Optional[int] = None

    def lost(self, seq: Optional[int], publishers: Callable[[], int]) -> int:
        """Count the messages missing just before the one numbered ``seq``.

        0 when it follows the last one, for the first message, for an unknown number (None), for a lower number (a new
        writer: a restart) and when the topic has other than one publisher (``publishers()``,
        asked only on a gap: the numbers of several writers interleave).
        """
        prev, self.last = self.last, seq
        if seq is None or prev is None or seq <= prev + 1:
            return 0
        return seq - prev - 1 if publishers() == 1 else 0


@dataclass
class Recorder:
    """Subscribes (raw) to the wanted topics and writes what arrives to a bag.

    Its subscriptions are in a callback group no executor waits on: :meth:`take_queued` takes
    their messages every :data:`TAKE_PERIOD_S`. Suite topics (``pam_interfaces.topics``, matched on
    the last name component) are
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
    selection : TopicSelection
        Further topics taken from the graph as they appear, and the exclusions.
    """

    node: Any
    bag: BagWriter
    wanted: Sequence[str]
    log: Callable[[str], None]
    selection: TopicSelection = TopicSelection()
    subscriptions: dict[str, tuple[str, Any]] = field(default_factory=dict)
    warned: set[str] = field(default_factory=set)
    sequences: dict[str, SequenceGaps] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.group = step_group()  # taken by take_queued, never by the executor
        self.resolved = [name for name in dict.fromkeys(self.node.resolve_topic_name(n) for n in self.wanted)
                         if self.selection.keeps(name)]
        for name in self.resolved:
            key = suite_topic(name)
            if key is not None:
                spec = dataclasses.replace(contract_qos.qos_for(key), history=contract_qos.History.KEEP_ALL)
                self._subscribe(name, topics.TOPICS[key].type_name, spec.to_rclpy())

    def _subscribe(self, name: str, type_name: str, profile: QoSProfile) -> None:
        self.subscriptions[name] = (type_name, self.node.create_subscription(
            message_class(type_name), name, self._writer_for(name, type_name), profile, raw=True,
            callback_group=self.group))
        self.log(f"record: subscribed {name} [{type_name}]")

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self.warned:
            self.warned.add(key)
            self.log(f"record: {text}")

    def poll_graph(self) -> None:
        """Subscribe to wanted topics that now have a publisher; warn about unusable publishers."""
        known = topic_types(self.node)
        self.resolved += [name for name in known if name not in self.resolved and self.selection.wants(name)]
        for name in self.resolved:
            if name not in known:
                continue
            offers = offered_profiles(self.node, name)
            if name in self.subscriptions:
                type_name, sub = self.subscriptions[name]
                if type_name not in known[name]:
                    self._warn_once(f"type {name}",
                                    f"{name} is published as {known[name]}, not {type_name}: not recorded")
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

    def _writer_for(self, name: str, type_name: str) -> Callable[[bytes, dict[str, Any]], None]:
        record: Optional[TopicRecord] = None
        sequence = self.sequences.setdefault(name, SequenceGaps())
        publishers = functools.partial(self.node.count_publishers, name)

        def on_message(data: bytes, info: dict[str, Any]) -> None:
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
                record.best_effort = self.subscriptions[name][1].qos_profile.reliability.name == "BEST_EFFORT"
                self.log(f"{FIRST_MESSAGE_LOG} {name}")
                first = info.get("publication_sequence_number")
                if first is not None and first > 1 and publishers() == 1:
                    self.log(f"record: {name}: the first message received is its writer's number {first}; the "
                             f"{first - 1} before it were published before the recorder matched the writer")
            gap = sequence.lost(info.get("publication_sequence_number"), publishers)
            if gap:
                record.lost += gap
                why = ("best effort: dropped on the way, which its QoS allows" if record.best_effort else
                       "the recorder fell further behind than the publisher's history")
                self._warn_once(f"lost {name}", f"{name}: {gap} message(s) lost before reaching the recorder "
                                                f"(a gap in the publisher's sequence numbers; {why}); every loss "
                                                "is counted")
            self.bag.write(record, info.get("received_timestamp") or time.time_ns(), data)

        return on_message

    def take_queued(self, more: Callable[[], bool] = lambda: True) -> None:
        """Write every message already queued on the subscriptions while ``more()`` holds.

        See (:func:`~pam_sim.graph.api.take_queued`).
        """
        for _, sub in self.subscriptions.values():
            take_queued(sub, sub.callback, more=more)

    def take_received(self, until_ns: int, more: Callable[[], bool]) -> None:
        """Write the queued messages received (system clock) up to ``until_ns`` [ns], while ``more()``."""
        for _, sub in self.subscriptions.values():
            take_queued(sub, sub.callback, until_ns, more)

    @property
    def missing(self) -> list[str]:
        """Wanted topics of which nothing was recorded."""
        return [n for n in self.resolved if n not in self.bag.topics]


def record(
    wanted: Sequence[str],
    out: Path,
    storage: str = "mcap",
    duration_s: Optional[float] = None,
    node_name: str = "pam_recorder",
    log: Callable[[str], None] = lambda text: print(text, file=sys.stderr, flush=True),
    progress: bool = False,
    stop: Optional[StopFlag] = None,
    selection: TopicSelection = TopicSelection(),
    split: Split = Split(),
    compression: str = "",
) -> tuple[BagWriter, str, bool]:
    """Record ``wanted`` topics into a new bag at ``out`` until a signal, ``duration_s`` [s] or a full disk.

    ``split``: when to start the next numbered file; ``compression``: MCAP chunk compression ('' for none).

    With ``progress``, logs ``record: N messages on disk`` after each checkpoint. ``stop``: the
    flag SIGINT/SIGTERM set (made here if None and restored on return; a caller that passes one
    restores it).

    Returns
    -------
    BagWriter
        The closed bag (``topics`` holds the counts, ``stop_reason`` is set if space ran out).
    str
        What stopped it: ``SIGINT``, ``SIGTERM``, ``SIGINT twice`` (drain cut short), ``duration``
        or ``space``.
    bool
        Whether the ROS teardown ended within ``TEARDOWN_LIMIT_S`` (else the caller ends the
        process with :func:`~pam_interfaces.runtime.stop_signal.end_now`).

    Raises
    ------
    RecordError
        If the bag cannot be created, written or closed.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    bag = BagWriter(out, storage, split=split, compression=compression)
    own_flag = stop is None
    stop = StopFlag() if stop is None else stop
    context = rclpy.Context()
    use_discovery_profile()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    teardown: list[Callable[[], object]] = [lambda: rclpy.shutdown(context=context)]
    try:
        node = rclpy.create_node(node_name, context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        teardown[:0] = [executor.shutdown, node.destroy_node]
        log(f"record: writing {out} ({storage}{', ' + compression if compression else ''})")
        try:
            recorder = Recorder(node, bag, wanted, log, selection)
        except RuntimeError as exc:  # rclpy's RCLError for an invalid topic name
            bag.close()
            shutil.rmtree(bag.path)  # created just now and empty: let the same -o work next time
            raise RecordError(f"invalid topic name among {list(wanted)}: {exc}") from None
        deadline = None if duration_s is None else time.monotonic() + duration_s
        next_poll = 0.0
        reported = 0
        while stop.signal is None and bag.stop_reason is None:
            now = time.monotonic()
            if deadline is not None and now >= deadline:
                break
            if now >= next_poll:
                recorder.poll_graph()
                next_poll = now + GRAPH_POLL_S
            time.sleep(TAKE_PERIOD_S)  # a signal interrupts it, so each one is counted (not so a C-level wait)
            executor.spin_once(timeout_sec=0.0)  # the node's services, if asked
            recorder.take_queued(lambda: stop.signal is None)
            bag.tick()
            if progress and bag.on_disk != reported:
                reported = bag.on_disk
                log(f"{PROGRESS_LOG} {reported} messages on disk")
        until_ns = stop.wall_ns or time.time_ns()
        drain_end = time.monotonic() + DRAIN_LIMIT_S
        recorder.take_received(until_ns, lambda: stop.count < 2 and time.monotonic() < drain_end
                               and bag.stop_reason is None)
    finally:
        try:
            bag.close()  # before the ROS teardown, which may wait on the middleware
        finally:
            ended = bounded_teardown(teardown)
            if not ended:
                log(f"record: the ROS teardown did not end within {TEARDOWN_LIMIT_S:g} s; "
                    "ending without it (the bag is closed)")
            if own_flag:
                stop.restore()
    if recorder.missing:
        log(f"record: nothing received on: {' '.join(recorder.missing)}")
    if stop.signal is not None:
        return bag, stop.name + (" twice" if stop.count > 1 else ""), ended
    return bag, "space" if bag.stop_reason is not None else "duration", ended
