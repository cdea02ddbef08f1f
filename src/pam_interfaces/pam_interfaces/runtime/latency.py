"""Wake-up latency of a node at normal priority: a short time slice and a fine timer slack (Linux).

Without ``realtime_priority`` a node's threads are normal (``SCHED_OTHER``) threads. Two hints,
neither a privilege nor a change of priority or nice value, make one of them run sooner after its
wake-up:

* **time slice** (:func:`request_slice`): Linux's fair scheduler (EEVDF, kernel >= 6.12) takes a
  thread's ``sched_runtime`` (``sched_setattr``) as its requested slice. A thread that wakes with a
  shorter slice than the running one preempts it at once; with the default slice (0.7 ms × (1 +
  log2 CPUs), 1.4 ms on 2 CPUs) a waking control thread could wait that long behind a busy
  neighbour (the recorder writing its batch), a tick more than a period late at 1 kHz.
  :data:`SLICE_S` is the kernel's shortest. Older kernels accept the call and ignore it, which the
  read-back tells (the outcome says so).
* **timer slack** (:func:`fine_timer_slack`): a normal thread's timed waits end up to 50 µs late
  by default (``PR_SET_TIMERSLACK``), so the kernel can batch wake-ups; 1 ns for the thread that
  waits for the pacing deadline.

No rclpy: :func:`pam_interfaces.runtime.loop.run_node` calls :func:`request_slice` and logs the
outcome; :class:`~pam_interfaces.runtime.step_loop.StepLoop` calls :func:`fine_timer_slack`.
"""

from __future__ import annotations

import ctypes
import os
import platform
import struct
from typing import Final

from pam_interfaces.runtime.scheduling import SchedulingOutcome, thread_ids

__all__ = ["SLICE_S", "fine_timer_slack", "request_slice", "thread_slices"]

SLICE_S: Final[float] = 1e-4
"""Time slice [s] requested for every thread of a node with per-period work (the kernel's minimum)."""
_SYSCALLS: Final[dict[str, tuple[int, int]]] = {"x86_64": (314, 315), "aarch64": (274, 275)}
"""(sched_setattr, sched_getattr) system call numbers by machine."""
_ATTR: Final = struct.Struct("=IIQiIQQQ")
"""``struct sched_attr`` (SCHED_ATTR_SIZE_VER0): size, policy, flags, nice, priority, runtime, deadline, period."""
_FAIR: Final = (os.SCHED_OTHER, getattr(os, "SCHED_BATCH", 3))
_PR_SET_TIMERSLACK: Final[int] = 29


def _libc() -> ctypes.CDLL | None:
    try:
        return ctypes.CDLL(None, use_errno=True)
    except OSError:  # pragma: no cover - no C library to load
        return None


def _get(libc: ctypes.CDLL, tid: int) -> list[int] | None:
    buf = ctypes.create_string_buffer(_ATTR.size)
    number = ctypes.c_long(_SYSCALLS[platform.machine()][1])
    if libc.syscall(number, ctypes.c_long(tid), buf, ctypes.c_uint(_ATTR.size), ctypes.c_uint(0)) != 0:
        return None
    return list(_ATTR.unpack(buf.raw))


def _set(libc: ctypes.CDLL, tid: int, attr: list[int]) -> int:
    """``sched_setattr`` of thread ``tid``; 0 or the errno."""
    buf = ctypes.create_string_buffer(_ATTR.pack(*attr))
    number = ctypes.c_long(_SYSCALLS[platform.machine()][0])
    return 0 if libc.syscall(number, ctypes.c_long(tid), buf, ctypes.c_uint(0)) == 0 else ctypes.get_errno()


def thread_slices(pid: int | str = "self") -> dict[int, int | None]:
    """Time slice [ns] the kernel reports for each thread of process ``pid`` (None: not readable, or not fair)."""
    libc = _libc()
    out: dict[int, int | None] = {}
    for tid in thread_ids(pid):
        attr = _get(libc, tid) if libc is not None and platform.machine() in _SYSCALLS else None
        out[tid] = attr[5] if attr is not None and attr[1] in _FAIR else None
    return out


def request_slice(slice_s: float = SLICE_S) -> SchedulingOutcome:
    """Request a time slice of ``slice_s`` [s] for every normal thread of this process.

    Policy, nice value and flags of each thread are kept; ``SCHED_FIFO`` threads are left as they
    are. Never raises.

    Returns
    -------
    SchedulingOutcome
        ``granted`` when the kernel reports the slice for every normal thread afterwards.
    """
    libc = _libc()
    if libc is None or platform.machine() not in _SYSCALLS or not os.path.isdir("/proc/self/task"):
        return SchedulingOutcome(False, 0, "time slice hint not available here (needs Linux on x86_64 or aarch64)")
    want = round(slice_s * 1e9)
    switched = fair = 0
    for tid in thread_ids():
        attr = _get(libc, tid)
        if attr is None or attr[1] not in _FAIR:
            continue
        fair += 1
        attr[0], attr[5] = _ATTR.size, want
        if _set(libc, tid, attr) == 0 and (_get(libc, tid) or [0] * 8)[5] == want:
            switched += 1
    if fair and switched == fair:
        return SchedulingOutcome(True, switched, f"time slice {slice_s * 1e3:g} ms on {switched} threads")
    return SchedulingOutcome(False, switched, f"time slice {slice_s * 1e3:g} ms in effect on {switched} of {fair} "
                                              "threads (the fair scheduler takes it from Linux 6.12)")


def fine_timer_slack() -> bool:
    """Set the calling thread's timer slack to 1 ns (threads it starts inherit it); whether it was set."""
    libc = _libc()
    zero = ctypes.c_ulong(0)
    return libc is not None and libc.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(1), zero, zero, zero) == 0
