"""Latency hints at normal priority: a short time slice for every normal thread, a 1 ns timer slack.

Each case runs in a child process, so the test session itself keeps its scheduling attributes.
"""
import json
import subprocess
import sys
import textwrap

from pam_interfaces.runtime.latency import SLICE_S

CHILD = textwrap.dedent("""
    import json, os, threading
    from pam_interfaces.runtime.latency import fine_timer_slack, request_slice, thread_slices
    os.nice(3)                                       # a nice value the hint must keep
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)       # a thread that exists at the request
    other.start()
    before = thread_slices()
    outcome = request_slice()
    after = thread_slices()
    slack = fine_timer_slack()
    with open("/proc/self/timerslack_ns") as f:      # the main thread's, the one that asked
        slack_ns = int(f.read())
    stop.set()
    print(json.dumps({"granted": outcome.granted, "threads": outcome.threads, "message": outcome.message,
                      "before": list(before.values()), "after": list(after.values()), "nice": os.nice(0),
                      "policy": os.sched_getscheduler(0), "slack": slack, "slack_ns": slack_ns}))
""")


def run_child() -> dict:
    result = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def test_every_normal_thread_gets_the_slice_or_the_outcome_says_it_did_not():
    got = run_child()
    want = round(SLICE_S * 1e9)
    assert len(got["after"]) >= 2
    if got["granted"]:  # Linux >= 6.12: the kernel reports the slice asked for, on each thread
        assert got["after"] == [want] * len(got["after"]) and got["threads"] == len(got["after"])
        assert got["message"] == f"time slice {SLICE_S * 1e3:g} ms on {got['threads']} threads"
    else:
        assert want not in got["after"] or got["after"].count(want) < len(got["after"])
        assert "in effect on" in got["message"] or "not available" in got["message"]
    assert got["nice"] == 3 and got["policy"] == 0  # still SCHED_OTHER at its own nice value


def test_the_timer_slack_of_the_asking_thread_is_1_ns():
    got = run_child()
    assert got["slack"] and got["slack_ns"] == 1
