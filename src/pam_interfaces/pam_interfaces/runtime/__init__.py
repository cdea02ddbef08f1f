"""The node runtime built on the pam_interfaces contract (rclpy imported inside functions only).

* :mod:`~pam_interfaces.runtime.loop` — ``run_node`` (executor loop, exit codes), ``steady_clock``;
* :mod:`~pam_interfaces.runtime.step_loop` — the per-period wait set of a node;
* :mod:`~pam_interfaces.runtime.node_support` — parameter declaration and configuration loading;
* :mod:`~pam_interfaces.runtime.parameters` — ROS descriptors and declaration of a parameter table;
* :mod:`~pam_interfaces.runtime.config_file` — where the default config file is (source tree or ament index);
* :mod:`~pam_interfaces.runtime.command_guard` — ``CommandGuard``: validation, clamping, watchdog, e-stop
  latch applied by every node that drives muscles; :mod:`~pam_interfaces.runtime.guard_state` its states
  and decisions, :mod:`~pam_interfaces.runtime.muscle_limits` its limits and clamping,
  :mod:`~pam_interfaces.runtime.guard_io` its ROS wiring;
* :mod:`~pam_interfaces.runtime.diagnostics` — DiagnosticStatus/DiagnosticArray builders;
* :mod:`~pam_interfaces.runtime.endpoint_watch` — the graph check for incompatible peers;
* :mod:`~pam_interfaces.runtime.scheduling` — SCHED_FIFO for a node process;
* :mod:`~pam_interfaces.runtime.rate_limit` — at most one event (warning) per interval;
* :mod:`~pam_interfaces.runtime.trajectory_buffer` — desired samples buffered by time.

The runtime may import the contract (:mod:`pam_interfaces.topics`, ``qos``, ``layout``, ``params``, ...);
no contract module imports the runtime (``test/project/test_layering.py``).
"""
