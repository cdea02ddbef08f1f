"""Watching a graph run from the tool that started it: a child's output lines, and ``/clock``'s progress.

Used by ``pam-arm demo`` (:mod:`pam_sim.graph.demo`): the recorder's first-message lines tell when
it has matched the graph, and the simulation time of ``/clock`` is printed while a lockstep run goes on.
"""
from __future__ import annotations

import sys
import threading
import time
from typing import IO, Any

from pam_interfaces import topics
from pam_interfaces.runtime.discovery import use_discovery_profile


class LineWatcher(threading.Thread):
    """Collects the lines of a stream (a recorder's stderr) and tells when some have appeared."""

    def __init__(self, stream: IO[str]) -> None:
        super().__init__(daemon=True)
        self.stream = stream
        self.lines: list[str] = []
        self.changed = threading.Condition()

    def run(self) -> None:
        for line in self.stream:
            with self.changed:
                self.lines.append(line.rstrip("\n"))
                self.changed.notify_all()

    def wait_for(self, wanted: set[str], timeout_s: float, alive: Any) -> bool:
        """Until every line of ``wanted`` was seen (True), ``timeout_s`` passes or ``alive()`` is false."""
        deadline = time.monotonic() + timeout_s
        with self.changed:
            while not wanted <= set(self.lines):
                if time.monotonic() > deadline or not alive():
                    return False
                self.changed.wait(0.1)
        return True


class ClockProgress:
    """Prints the simulation time of ``/clock`` while a run goes on (a node spun in a thread)."""

    def __init__(self, label: str, duration_s: float) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from rosgraph_msgs.msg import Clock

        from pam_interfaces.layout import time_to_seconds
        from pam_interfaces.qos import qos_for

        self.label, self.duration = label, duration_s
        self.context = rclpy.Context()
        use_discovery_profile()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("pam_demo_progress", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.tty = sys.stdout.isatty()
        self.start = time.monotonic()
        self.next_print = 0.0
        self.sim_s = 0.0

        def on_clock(msg: Any) -> None:
            self.sim_s = time_to_seconds(msg.clock)
            if self.sim_s >= self.next_print:
                self.next_print = self.sim_s + (0.1 if self.tty else 1.0)
                self.show()

        self.node.create_subscription(Clock, topics.CLOCK, on_clock, qos_for(topics.CLOCK).to_rclpy())
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.1)
            except Exception:  # the context is being shut down
                return

    def show(self, end: str = "") -> None:
        """Print the progress line."""
        wall = time.monotonic() - self.start
        text = f"  {self.label}: t = {self.sim_s:6.2f} / {self.duration:g} s simulated, {wall:5.1f} s wall"
        print(("\r" + text) if self.tty else text, end=end if self.tty else "\n", flush=True)

    def close(self) -> None:
        """Stop spinning and print the last line."""
        self.show(end="\n")
        self.context.try_shutdown()
        self.thread.join(timeout=2.0)
