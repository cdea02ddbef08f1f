"""Fixtures the graph tests share, defined in their own modules (graph_harness, ros2cli_harness, test_record).

Re-exported here so that a test module uses one by naming it as a parameter, without importing the
fixture under the parameter's name (which would shadow the import).
"""
import importlib.util

if importlib.util.find_spec("rclpy") is not None:  # else the graph tests skip on their own importorskip
    from graph_harness import graph, probe  # noqa: F401
    from ros2cli_harness import ros2  # noqa: F401
    from test_record import node  # noqa: F401
