"""pam_interfaces: the contract between pam_arm nodes.

Submodules (import them directly; none imports rclpy at import time):

* :mod:`pam_interfaces.topics` — default topic/service names, message types, joint naming;
* :mod:`pam_interfaces.qos` — QoS profiles per topic and their rosbag2 description;
* :mod:`pam_interfaces.layout` — validating pack/unpack of every message, time conversions;
* :mod:`pam_interfaces.params` — the shared parameter schema, validation, ROS descriptors;
* :mod:`pam_interfaces.command_guard` — validation, clamping, watchdog and e-stop latch
  applied by every node that drives muscles (simulator and valve driver);
* :mod:`pam_interfaces.diagnostics` — DiagnosticStatus/DiagnosticArray builders.

Units are SI; pressures are gauge [Pa]; muscle order within a joint is (right, left).
"""
