"""``realtime_priority``: SCHED_FIFO for every thread of a node's process, or a logged refusal; SCHED_BATCH.

Each case runs in a child process, so the test session itself never changes its policy.
"""
import os
import resource
import subprocess
import sys
import textwrap

import pytest

from pam_interfaces.params import MAX_PRIORITY
from pam_interfaces.runtime.scheduling import fifo_threads, request_fifo

CHILD = textwrap.dedent("""
    import os, threading
    from pam_interfaces.runtime.scheduling import fifo_threads, request_fifo
    stop = threading.Event()
    before = threading.Thread(target=stop.wait)      # a thread that exists at the request
    before.start()
    outcome = request_fifo(50)
    after = threading.Thread(target=stop.wait)       # one started afterwards inherits the policy
    after.start()
    fifo, total = fifo_threads(os.getpid())
    stop.set()
    print(outcome.granted, outcome.threads, fifo, total)
    print(outcome.message)
""")


def run_child(preexec_fn=None):
    result = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, timeout=60,
                            preexec_fn=preexec_fn)
    assert result.returncode == 0, result.stderr
    counts, message = result.stdout.splitlines()
    granted, switched, fifo, total = counts.split()
    return granted == "True", int(switched), int(fifo), int(total), message


@pytest.mark.parametrize("priority", [0, -1, MAX_PRIORITY + 1])
def test_a_priority_outside_1_to_99_is_refused_before_any_system_call(priority):
    with pytest.raises(ValueError, match=f"1..{MAX_PRIORITY}, got {priority}"):
        request_fifo(priority)


def test_every_thread_runs_under_fifo_once_granted(fifo_permitted):
    if not fifo_permitted:
        pytest.skip("this session may not take SCHED_FIFO (no CAP_SYS_NICE, `ulimit -r` < 50)")
    granted, switched, fifo, total = run_child()[:4]
    assert granted and switched >= 2  # the main thread and the one started before
    assert fifo == total >= 3  # every thread, including the one started after the request


PR_CAPBSET_DROP, CAP_SYS_NICE = 24, 23  # <linux/prctl.h>, <linux/capability.h>


def unprivileged():
    """In the child before exec.

    No RLIMIT_RTPRIO, and CAP_SYS_NICE out of the bounding set (root regains every capability of
    that set at exec, so dropping it there is what lasts).
    """
    import ctypes

    resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
    if os.geteuid() == 0 and ctypes.CDLL(None, use_errno=True).prctl(PR_CAPBSET_DROP, CAP_SYS_NICE, 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP, CAP_SYS_NICE)")


def test_a_refusal_is_reported_and_leaves_the_process_at_normal_priority():
    granted, switched, fifo, total, message = run_child(unprivileged)
    assert not granted and switched == 0 and fifo == 0 and total >= 3
    assert message.startswith("realtime_priority 50 not granted (") and "running at normal priority" in message


def test_fifo_threads_counts_this_process_at_normal_priority():
    fifo, total = fifo_threads(os.getpid())
    assert fifo == 0 and total >= 1


BATCH_CHILD = textwrap.dedent("""
    import os, threading
    from pam_interfaces.runtime.scheduling import policy_threads, request_batch
    stop = threading.Event()
    before = threading.Thread(target=stop.wait)
    before.start()
    os.nice(3)
    outcome = request_batch()
    after = threading.Thread(target=stop.wait)
    after.start()
    batch, total = policy_threads(os.getpid(), os.SCHED_BATCH)
    stop.set()
    print(outcome.granted, outcome.threads, batch, total, os.getpriority(os.PRIO_PROCESS, 0))
    print(outcome.message)
""")


def test_request_batch_puts_every_thread_under_sched_batch_at_its_nice_value():
    result = subprocess.run([sys.executable, "-c", BATCH_CHILD], capture_output=True, text=True, timeout=60,
                            preexec_fn=unprivileged)  # no privilege needed
    assert result.returncode == 0, result.stderr
    counts, message = result.stdout.splitlines()
    granted, switched, batch, total, nice = counts.split()
    assert granted == "True" and int(switched) >= 2  # the main thread and the one started before
    assert int(batch) == int(total) >= 3  # the one started after inherits it
    assert int(nice) == 3  # the nice value (the CPU share) is kept
    assert message == f"SCHED_BATCH on {switched} threads"
