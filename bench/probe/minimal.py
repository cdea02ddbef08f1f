#!/usr/bin/env python3
"""Minimal rclpy probes (no project code) that bench_ros.py measures beside the project's graph.

* :func:`ping_pong`: this process publishes a ``JointState``, an echo process (this file run as a
  script) answers with a ``Float64MultiArray``; plain ``rclpy.create_node`` nodes (parameter
  services and all), deserializing callbacks, ``SingleThreadedExecutor`` on both sides, the
  loop's QoS. With ``busy_s`` > 0 each side busy-waits half of it per message: a minimal
  lockstep whose compute is that of a project step.
* :func:`minimal_loop`: a 1 kHz (any rate) steady-clock timer publishing a ``JointState`` to the
  echo process, with the |tick interval − period| percentiles the simulator reports and the
  fraction of periods whose ping the echo answered (the echo returns its count of answers as
  the pong's first value).

Imports nothing of pam_arm: these are the floors the project's figures are compared with.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np

PING, PONG = "bench_ping", "bench_pong"


def _qos():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def _busy(seconds: float) -> None:
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def echo(busy_s: float) -> int:
    """Return the far side: answer every ping with a pong after busy-waiting ``busy_s`` [s]."""
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    rclpy.init()
    node = rclpy.create_node("bench_echo")
    pub = node.create_publisher(Float64MultiArray, PONG, _qos())
    pong = Float64MultiArray(data=[0.0] + [3e5] * 3)

    def answer(_msg) -> None:
        _busy(busy_s)
        pong.data[0] += 1.0  # the pings answered so far
        pub.publish(pong)

    node.create_subscription(JointState, PING, answer, _qos())
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


class _Session:
    """rclpy, a node, an echo process and the ping publisher, for one probe."""

    def __init__(self, busy_s: float) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState

        self.proc = subprocess.Popen([sys.executable, __file__, f"{busy_s:.9f}"], env=dict(os.environ))
        rclpy.init()
        self.node = rclpy.create_node("bench_ping")
        self.pub = self.node.create_publisher(JointState, PING, _qos())
        self.ping = JointState(name=["joint1", "joint2"], position=[0.1, 0.2], velocity=[0.0, 0.0])
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)

    def connect(self, timeout_s: float = 60.0) -> None:
        deadline = time.monotonic() + timeout_s
        while ((self.pub.get_subscription_count() == 0 or self.node.count_publishers(PONG) == 0)
               and time.monotonic() < deadline):
            self.executor.spin_once(timeout_sec=0.05)
        time.sleep(0.5)  # let discovery settle in both directions

    def close(self) -> None:
        import rclpy

        self.node.destroy_node()
        rclpy.try_shutdown()
        self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:  # seen once: an echo spinning on past its signal
            self.proc.kill()
            self.proc.wait(timeout=10)


def ping_pong(round_trips: int, busy_s: float = 0.0) -> float:
    """Round trips per second; with ``busy_s`` [s] of compute per round trip (half on each side)."""
    from std_msgs.msg import Float64MultiArray

    session = _Session(busy_s / 2)
    warmup, count, marks = 200, [0], {}

    def on_pong(_msg) -> None:
        count[0] += 1
        if count[0] in (warmup, warmup + round_trips):
            marks[count[0]] = time.perf_counter()
        if count[0] < warmup + round_trips:
            _busy(busy_s / 2)
            session.pub.publish(session.ping)

    session.node.create_subscription(Float64MultiArray, PONG, on_pong, _qos())
    try:
        session.connect()
        session.pub.publish(session.ping)
        deadline = time.monotonic() + 180
        while count[0] < warmup + round_trips and time.monotonic() < deadline:
            session.executor.spin_once(timeout_sec=1.0)
    finally:
        session.close()
    if len(marks) < 2:
        return float("nan")
    return round_trips / (marks[warmup + round_trips] - marks[warmup])


def _schedule(pid: int, policy: int, priority: int) -> None:
    """Put every thread of process ``pid`` under ``policy`` at ``priority`` (PermissionError if refused)."""
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            os.sched_setscheduler(int(tid), policy, os.sched_param(priority))
        except ProcessLookupError:
            continue


def minimal_loop(rate_hz: float, seconds: float, priority: int = 0, catch_up: int = 10) -> dict[str, float]:
    """Return a steady-clock timer at ``rate_hz`` publishing to the echo for ``seconds``.

    ``ticks`` and ``jitter_p50_us``/``jitter_p99_us``/``jitter_max_us`` of |tick interval −
    period|; ``periods_beyond_catch_up``: the whole periods of each interval beyond ``catch_up``,
    summed (the periods a node that applies at most ``catch_up`` per tick would lose to these
    gaps); ``answered_fraction``: the pings the echo answered (its count in the newest pong) over
    the periods from the first tick to the last, as the controller's ``answered_fraction`` counts
    its commands over the periods its states span (a ping replaced in the echo's depth-1 reader
    before it was taken goes unanswered). ``priority`` > 0: both processes run under
    ``SCHED_FIFO`` at that priority meanwhile.
    """
    from rclpy.clock import Clock, ClockType
    from std_msgs.msg import Float64MultiArray

    session = _Session(0.0)
    ticks: list[float] = []
    answered = [0.0]  # the echo's count of answers in the newest pong

    def on_pong(msg) -> None:
        answered[0] = max(answered[0], msg.data[0])

    session.node.create_subscription(Float64MultiArray, PONG, on_pong, _qos())

    def tick() -> None:
        ticks.append(time.monotonic())
        session.pub.publish(session.ping)

    try:
        session.connect()
        if priority > 0:
            try:
                for pid in (os.getpid(), session.proc.pid):
                    _schedule(pid, os.SCHED_FIFO, priority)
            except PermissionError as exc:
                print(f"minimal loop: SCHED_FIFO {priority} refused ({exc.strerror}); normal priority", file=sys.stderr)
        timer = session.node.create_timer(1.0 / rate_hz, tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            session.executor.spin_once(timeout_sec=0.1)
        timer.cancel()
        settle = time.monotonic() + 1.0  # the last answers on their way
        while time.monotonic() < settle:
            session.executor.spin_once(timeout_sec=0.05)
    finally:
        if priority > 0:
            _schedule(os.getpid(), os.SCHED_OTHER, 0)
        session.close()
    intervals = np.diff(ticks)
    dev = np.abs(intervals - 1.0 / rate_hz) * 1e6
    if dev.size == 0:
        raise RuntimeError("the minimal loop ticked less than twice")
    p50, p99 = np.percentile(dev, [50, 99])
    beyond = np.maximum(0.0, np.floor(intervals * rate_hz) - catch_up).sum()
    periods = max(1.0, round((ticks[-1] - ticks[0]) * rate_hz))
    return {"ticks": float(len(ticks)), "jitter_p50_us": float(p50), "jitter_p99_us": float(p99),
            "jitter_max_us": float(dev.max()), "periods_beyond_catch_up": float(beyond),
            "answered_fraction": min(answered[0], len(ticks)) / periods}


if __name__ == "__main__":
    sys.exit(echo(float(sys.argv[1])))
