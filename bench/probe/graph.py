"""The ROS graph as bench_ros.py drives it: a run of the three nodes and their diagnostics.

rclpy is imported inside :func:`run_graph` only (another tree's environment: :mod:`probe.trees`).
"""
from __future__ import annotations

from pathlib import Path
import subprocess
import sys
import time


def run_graph(config: Path, mode: str, duration_s: float, extra: dict, timeout_s: float,
              env: dict | None = None, record: Path | None = None) -> tuple[dict[str, list], float]:
    """Run the three nodes until the simulator finishes.

    ({"simulator"|"controller": that node's diagnostics values, in order}, CPU seconds the three
    node processes used, start-up included, from ``RUSAGE_CHILDREN``). ``env`` replaces the nodes'
    environment (an A/B tree); ``record`` starts ``pam-arm record -o record`` beside them.
    """
    import resource

    from diagnostic_msgs.msg import DiagnosticArray
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from pam_interfaces import topics
    from pam_interfaces.qos import qos_for
    from pam_sim.graph.bringup import node_commands, node_environment, stop_all

    rclpy.init()
    node = rclpy.create_node("bench_listener")
    reports: dict[str, list] = {"simulator": [], "controller": []}

    def on_diag(msg):
        for status in msg.status:
            kind = status.name.rpartition(": ")[2]
            if kind in reports:
                reports[kind].append({kv.key: kv.value for kv in status.values})

    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diag, qos_for(topics.DIAGNOSTICS).to_rclpy())
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    procs, recorder = {}, {}
    env = node_environment(env)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    try:
        if record is not None:
            recorder["record"] = subprocess.Popen([sys.executable, "-m", "pam_sim.cli", "record", "-o", str(record)],
                                                  env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            time.sleep(2.0)  # the recorder subscribes before the graph starts
        for cmd in node_commands(config, mode, duration_s, extra):
            procs[cmd.name] = subprocess.Popen(cmd.argv, env=env, stdout=subprocess.DEVNULL,
                                               stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + timeout_s
        while procs["sim_node"].poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
    finally:
        stop_all(procs)  # waits for every process, so their CPU time is in RUSAGE_CHILDREN
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        stop_all(recorder)
        node.destroy_node()
        rclpy.try_shutdown()
    return reports, (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)


def number(report: dict, key: str) -> float:
    """Return a diagnostics value as a float (NaN where it is empty or missing)."""
    value = report.get(key, "")
    return float(value) if value not in ("", None) else float("nan")
