"""``pam-arm record``'s command line: its options, the run and the summary it prints.

The recording itself is :func:`pam_sim.graph.record.record` (what it records, how it stops, its
scheduling and space checks: that module's docstring and ``docs/recording.md``).
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys

from pam_interfaces.runtime.scheduling import end_batch, request_batch
from pam_interfaces.runtime.stop_signal import StopFlag, end_now
from pam_sim.bags.durable import COMPRESSIONS
from pam_sim.bags.writer import STORAGES, BagWriter, RecordError, Split
from pam_sim.graph.record import DEFAULT_TOPICS, record
from pam_sim.graph.record_selection import TopicSelection, regex_argument


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``pam-arm record``."""
    parser.add_argument("topics", nargs="*", metavar="TOPIC",
                        help=f"topics to record (default: every suite topic: {' '.join(DEFAULT_TOPICS)})")
    parser.add_argument("-a", "--all", action="store_true",
                        help="also record every other topic of the graph, as it appears")
    parser.add_argument("-e", "--regex", metavar="RE", type=regex_argument,
                        help="also record the graph's topics whose full name matches RE (Python re.search)")
    parser.add_argument("-x", "--exclude", metavar="RE", type=regex_argument,
                        help="record no topic whose full name matches RE (named ones and suite ones included)")
    parser.add_argument("-o", "--output", required=True, type=Path, metavar="BAG",
                        help="bag directory to create (must not exist)")
    parser.add_argument("--storage", choices=STORAGES, default="mcap", help="storage plugin (default: mcap)")
    parser.add_argument("--duration", type=float, metavar="S", help="stop after S seconds [s] (default: until Ctrl-C)")
    parser.add_argument("--max-bag-duration", metavar="S", default="0",
                        help="start a new numbered file (BAG_0, BAG_1, ...) once the open one spans S seconds "
                             "of receive time (0: never; default)")
    parser.add_argument("--max-bag-size", metavar="B", default="0",
                        help="start a new numbered file before the open one would exceed B bytes (0: never; default)")
    parser.add_argument("--compression", choices=COMPRESSIONS,
                        help="compress every MCAP chunk (mcap storage only; default: none)")
    parser.add_argument("--progress", action="store_true",
                        help="log the count of messages safe on disk after each checkpoint (at most every 0.5 s)")


def split_options(duration: str, size: str) -> Split:
    """Build the :class:`Split` of ``--max-bag-duration`` [s] and ``--max-bag-size`` [B] (0: no limit).

    Raises
    ------
    ValueError
        One line naming the option, if a value is not a finite number ≥ 0 (the size: an integer).
    """
    try:
        seconds = float(duration)
    except ValueError:
        seconds = math.nan
    if not 0 <= seconds < math.inf:
        raise ValueError(f"--max-bag-duration must be a finite number of seconds >= 0, got {duration!r}")
    try:
        nbytes = int(size)
    except ValueError:
        nbytes = -1
    if nbytes < 0:
        raise ValueError(f"--max-bag-size must be a whole number of bytes >= 0, got {size!r}")
    return Split(seconds or None, nbytes or None)


def run(args: argparse.Namespace) -> int:
    """Record; 0 on a clean stop, 1 if the bag could not be written, space ran out or messages were lost."""
    if args.duration is not None and not 0 < args.duration < math.inf:
        print(f"pam-arm record: --duration must be a finite number > 0 s, got {args.duration}", file=sys.stderr)
        return 2
    try:
        split = split_options(args.max_bag_duration, args.max_bag_size)
    except ValueError as exc:
        print(f"pam-arm record: {exc}", file=sys.stderr)
        return 2
    if args.compression and args.storage != "mcap":
        print(f"pam-arm record: --compression needs --storage mcap, got {args.storage}", file=sys.stderr)
        return 2
    stop = StopFlag()  # held until the summary is out: a second Ctrl-C never cuts it with a traceback
    # before any DDS thread starts; given back at the end, for a caller that lives on (its children inherit it)
    batch = request_batch()
    print(f"record: {batch.message}", file=sys.stderr, flush=True)
    try:
        named = args.topics or ([] if args.regex and not args.all else DEFAULT_TOPICS)
        bag, stopped_by, ended = record(named, args.output, args.storage, args.duration, progress=args.progress,
                                        stop=stop, selection=TopicSelection(args.all, args.regex, args.exclude),
                                        split=split, compression=args.compression or "")
        status = summarize(bag, stopped_by)
        if not ended:
            end_now(status)
        return status
    except RecordError as exc:
        print(f"pam-arm record: error: {exc}", file=sys.stderr)
        return 1
    finally:
        if batch.granted:
            end_batch()
        stop.restore()


def summarize(bag: BagWriter, stopped_by: str) -> int:
    """Print the closing summary of a recording; its exit status.

    1 if messages of a reliable topic were lost or space ran out; losses on a best-effort topic
    (``/clock``) are reported, not failed: its QoS lets the transport drop them.
    """
    counts = ", ".join(f"{t.name}: {t.count}" + (f" ({t.lost} lost)" if t.lost else "")
                       for t in bag.topics.values()) or "no topics"
    print(f"record: stopped by {stopped_by}; closed {bag.path}: {bag.message_count} messages ({counts})",
          file=sys.stderr)
    failed = False
    lost = {t.name: t.lost for t in bag.topics.values() if t.lost and not t.best_effort}
    dropped = {t.name: t.lost for t in bag.topics.values() if t.lost and t.best_effort}
    if lost:
        print(f"pam-arm record: error: messages published but never received: "
              f"{', '.join(f'{n}: {k}' for n, k in lost.items())}; the bag holds every message that arrived",
              file=sys.stderr)
        failed = True
    if dropped:
        print(f"record: best-effort messages published but never received: "
              f"{', '.join(f'{n}: {k}' for n, k in dropped.items())} (allowed by their QoS)", file=sys.stderr)
    if bag.stop_reason is not None:
        print(f"pam-arm record: error: stopped early because {bag.stop_reason}; the bag is complete "
              f"and holds every message received until then", file=sys.stderr)
        failed = True
    return 1 if failed else 0
