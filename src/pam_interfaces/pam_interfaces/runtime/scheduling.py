"""Scheduling of a process: SCHED_FIFO for a node, SCHED_BATCH for a recorder, every thread (Linux).

A node started with ``realtime_priority`` > 0 asks for the POSIX ``SCHED_FIFO`` policy at
that priority for every thread of its process (the executor's and the DDS threads; a
thread started later inherits the policy of the thread that starts it). A ``SCHED_FIFO``
thread runs whenever it is ready, ahead of every normal (``SCHED_OTHER``) process, so a
CPU-bound neighbour no longer delays a control tick; the kernel's real-time throttling
(``/proc/sys/kernel/sched_rt_runtime_us``, 95 % by default) still leaves the rest of the
system a share. The request needs ``CAP_SYS_NICE`` or an ``RLIMIT_RTPRIO`` of at least the
priority (``ulimit -r``); a refusal leaves the process as it was and is reported, never
raised: a node that cannot get the priority still runs, at normal priority.

A process that must keep up on average but never be first to a core (``pam-arm record``) asks
for ``SCHED_BATCH`` (:func:`request_batch`): the fair scheduler never lets a waking batch thread
preempt the running one, yet gives it the CPU share of its nice value. No privilege is needed.

No rclpy: :func:`pam_interfaces.runtime.loop.run_node` calls :func:`request_fifo` and logs the outcome.
"""

from __future__ import annotations

from dataclasses import dataclass
import os

from pam_interfaces.params import MAX_PRIORITY

__all__ = ["SchedulingOutcome", "end_batch", "fifo_threads", "policy_threads", "request_batch", "request_fifo",
           "thread_ids"]


@dataclass(frozen=True)
class SchedulingOutcome:
    """What :func:`request_fifo` obtained.

    Attributes
    ----------
    granted : bool
        Every thread of the process runs under ``SCHED_FIFO`` at the priority.
    threads : int
        Threads switched.
    message : str
        One line for the node's log.
    """

    granted: bool
    threads: int
    message: str


def thread_ids(pid: int | str = "self") -> list[int]:
    """Thread ids of process ``pid`` (``/proc/<pid>/task``)."""
    return sorted(int(t) for t in os.listdir(f"/proc/{pid}/task"))


def request_fifo(priority: int) -> SchedulingOutcome:
    """Put every thread of this process under ``SCHED_FIFO`` at ``priority``.

    Parameters
    ----------
    priority : int
        1 … :data:`MAX_PRIORITY`.

    Returns
    -------
    SchedulingOutcome
        ``granted`` False (and the process unchanged) when the system refuses, with the reason.

    Raises
    ------
    ValueError
        If ``priority`` is outside 1 … :data:`MAX_PRIORITY`.
    """
    if not 1 <= priority <= MAX_PRIORITY:
        raise ValueError(f"SCHED_FIFO priority must be 1..{MAX_PRIORITY}, got {priority}")
    if not hasattr(os, "sched_setscheduler") or not os.path.isdir("/proc/self/task"):
        return SchedulingOutcome(False, 0, f"realtime_priority {priority} not granted: SCHED_FIFO needs Linux; "
                                           "running at normal priority")
    param = os.sched_param(priority)
    switched = 0
    for tid in thread_ids():
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
        except ProcessLookupError:  # the thread ended meanwhile
            continue
        except PermissionError as exc:  # the right is per process: the first thread is refused, or none
            return SchedulingOutcome(
                False, 0,
                f"realtime_priority {priority} not granted ({exc.strerror}: needs CAP_SYS_NICE or "
                f"RLIMIT_RTPRIO >= {priority}, see `ulimit -r`); running at normal priority")
        switched += 1
    return SchedulingOutcome(True, switched, f"realtime_priority {priority}: SCHED_FIFO on {switched} threads")


def _batch_available() -> bool:
    """Whether this system has ``SCHED_BATCH`` and per-thread ids in /proc (Linux)."""
    return hasattr(os, "SCHED_BATCH") and os.path.isdir("/proc/self/task")


def request_batch() -> SchedulingOutcome:
    """Put every thread of this process under ``SCHED_BATCH``, each at its nice value.

    A waking batch thread waits for a core to come free or for the running thread's slice to end
    instead of preempting it (a control node's tick); its share of CPU time is that of its nice
    value, so it keeps up as before beside busy neighbours. The rule is the waking thread's own
    policy, so it holds whichever session (autogroup) the neighbours are in. Threads started later
    inherit it. Never raises: where the policy is missing or refused the process stays as it was.
    """
    if not _batch_available():
        return SchedulingOutcome(False, 0, "SCHED_BATCH not available here (needs Linux); normal scheduling")
    if os.sched_getscheduler(0) == os.SCHED_BATCH:  # started so (chrt -b): nothing to switch, nor to give back
        return SchedulingOutcome(False, 0, "SCHED_BATCH already (as started)")
    switched = 0
    for tid in thread_ids():
        try:
            os.sched_setscheduler(tid, os.SCHED_BATCH, os.sched_param(0))
        except ProcessLookupError:  # the thread ended meanwhile
            continue
        except OSError as exc:  # a SCHED_FIFO thread without the right to leave it, a seccomp filter
            return SchedulingOutcome(False, switched, f"SCHED_BATCH refused ({exc.strerror}) after {switched} "
                                                      "threads; the others keep their scheduling")
        switched += 1
    return SchedulingOutcome(True, switched, f"SCHED_BATCH on {switched} threads")


def end_batch() -> None:
    """Put every thread of this process under ``SCHED_BATCH`` back under ``SCHED_OTHER``; never raises.

    For a caller of :func:`request_batch` that lives on after its work (``pam-arm record`` run inside
    another program, a test process): its later threads and child processes would inherit the policy.
    """
    if not _batch_available():
        return
    for tid in thread_ids():
        try:
            if os.sched_getscheduler(tid) == os.SCHED_BATCH:
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        except OSError:  # the thread ended meanwhile, or a filter refuses: it keeps its policy
            continue


def policy_threads(pid: int, policy: int) -> tuple[int, int]:
    """``(threads under scheduling ``policy``, all threads)`` of process ``pid`` (for checks and tests)."""
    matching = total = 0
    for tid in thread_ids(pid):
        try:
            current = os.sched_getscheduler(tid)
        except ProcessLookupError:
            continue
        total += 1
        matching += current == policy
    return matching, total


def fifo_threads(pid: int) -> tuple[int, int]:
    """``(threads under SCHED_FIFO, all threads)`` of process ``pid`` (for checks and tests)."""
    return policy_threads(pid, os.SCHED_FIFO)
