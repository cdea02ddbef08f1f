"""A ROS tool joining the graph again and again: ``python foreign_reader.py JOINS``.

Each join is a plain rclpy context (its own DDS participant, in whatever profile the environment
names) that subscribes to ``joint_states``, waits for one state (at most :data:`WAIT_S`) and
closes. It prints one line per join, ``join <i> got <n>``, and exits 1 if a join got no state.
"""
import sys
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

WAIT_S = 10.0
"""Longest wait [s] for a join's first state."""
PAUSE_S = 0.2
"""Pause [s] between joins: the previous participant's leave is announced before the next one."""


def join(i: int) -> int:
    """Open a participant, wait for one joint state, close it; return the count received."""
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node(f"foreign_reader_{i}", context=context)
    got = []
    node.create_subscription(JointState, "joint_states", got.append, 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    end = time.monotonic() + WAIT_S
    while not got and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    return len(got)


def main() -> int:
    ok = True
    for i in range(int(sys.argv[1])):
        n = join(i)
        print(f"join {i} got {n}", flush=True)
        ok &= n > 0
        time.sleep(PAUSE_S)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
