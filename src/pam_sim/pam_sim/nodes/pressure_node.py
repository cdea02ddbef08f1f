"""The pressure-applying node: one skeleton for the simulator and the valve driver.

:class:`PressureNode` is the ``rclpy`` node behind everything that applies
``pressure_commands`` to muscles (:mod:`pam_sim.nodes.sim_node`,
:mod:`pam_sim.nodes.valve_driver`). It owns, once for both:

* **start-up** — ``config_file``, the guard's parameters (:data:`GUARD_PARAMETERS`) and
  the node's own, all read-only and validated before any publisher exists;
* **the guard** — one :class:`~pam_interfaces.runtime.command_guard.CommandGuard`, the
  ``pressure_commands`` subscription and the ``~/estop``/``~/reset`` services
  (:mod:`pam_interfaces.runtime.guard_io`);
* **pacing** — a steady-clock deadline at ``control_rate_hz`` that applies the guard's output
  (the accepted command, the safe state, or 0 Pa while e-stopped) for every period due
  (:class:`~pam_sim.nodes.pacing.Pacer`: bounded catch-up, lost periods, jitter; a stall of
  :data:`~pam_sim.nodes.pacing.STALL_WARN_S` or more logged with its likely cause);
* **the watchdog** — a steady-clock deadline, restarted by every accepted command; on expiry (logged
  once) a node waiting for commands (lockstep) paces itself, applying the safe state every period
  until commands resume; an e-stop starts pacing at once;
* **diagnostics** — ``/diagnostics`` at 1 Hz: the guard's status and the node's own;
* **the robot description** — the config's URDF (:mod:`pam_sim.description`) on ``robot_description``;
* **the end** — :meth:`~PressureNode.finish` (exit 0), :meth:`~PressureNode.fail`
  (e-stop latched, ERROR on ``/diagnostics``, exit code 1) and :meth:`~PressureNode.close`
  (outputs made safe, summary logged), read by :func:`pam_interfaces.runtime.loop.run_node`.

A subclass supplies what differs (the simulator: "apply pressures and advance the plant";
the valve driver: "write setpoints, read feedback" through its backend):

=======================  ===============================================================
``configure(cfg, ...)``  validate the config sections it uses; return the number of joints
``setup(params)``        build its plant or backend and its publishers
``describe()``           what it drives, for the start-up log line
``apply(command, k)``    apply (n, 2) pressures [Pa] for k control periods, publish them
``report(now)``          its own diagnostic status (:class:`Report`)
``make_safe()``          bring the outputs to a safe state at shutdown (optional)
``on_accepted(now)``     react to an accepted command (optional; lockstep steps here)
``start(now)``           in the executor's first turn (optional; default: start pacing)
=======================  ===============================================================

The fault path: every call of ``apply`` goes through :meth:`PressureNode.drive`, which turns
an exception of the class's ``APPLY_FAULTS`` into :meth:`PressureNode.fail`. The valve
driver lists every ``Exception`` (a device fault; every backend of
:mod:`pam_sim.nodes.valves` takes this path), the simulator the plant's domain error.

One commander: the node polls the graph's publisher counts and applies the rule of
:mod:`pam_sim.nodes.commanders` (default of ``refuse_multiple_commanders``:
:attr:`PressureNode.REFUSE_MULTIPLE_DEFAULT`, on for the valve driver).
"""
from __future__ import annotations

from abc import ABCMeta, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any, ClassVar, Final, NamedTuple

import numpy as np
import numpy.typing as npt
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from pam_interfaces import topics
from pam_interfaces.cdr import PressureDecoder, PressureEncoder
from pam_interfaces.param_spec import ParamSpec
from pam_interfaces.qos import qos_for
from pam_interfaces.runtime.command_guard import CommandGuard
from pam_interfaces.runtime.diagnostics import DIAGNOSTICS_PERIOD_S, Level, make_array, make_guard_status, make_status
from pam_interfaces.runtime.guard_io import create_guard_services, offer_bytes, offer_message, warn_decision
from pam_interfaces.runtime.guard_state import GuardState
from pam_interfaces.runtime.loop import EXIT_FAILURE, EXIT_OK, steady_clock
from pam_interfaces.runtime.node_support import config_defaults, declare, joint_names, node_config
from pam_interfaces.runtime.rate_limit import RateLimiter
from pam_interfaces.runtime.step_loop import step_group
from pam_sim.description import robot_description
from pam_sim.nodes.commanders import GRAPH_POLL_S, REFUSE_MULTIPLE_COMMANDERS, Commanders
from pam_sim.nodes.pacing import Pacer, stall_warning

GUARD_PARAMETERS: Final = (
    "joint_names", "control_rate_hz", "p0_pa", "p_min_pa", "p_max_pa", "watchdog_timeout_s", "safe_state",
)
"""Schema parameters every pressure-applying node declares (read-only)."""
STALL_LOG_S: Final[float] = 10.0
"""Shortest interval [s] between two stall warnings (:func:`~pam_sim.nodes.pacing.stall_warning`)."""


class Report(NamedTuple):
    """A node's own diagnostic status, published beside the guard's.

    Attributes
    ----------
    title : str
        Status name after ``"<node name>: "`` (e.g. ``"simulator"``).
    level : Level
        OK / WARN / ERROR; a fault recorded by :meth:`PressureNode.fail` overrides it (ERROR).
    message : str
        One line; replaced by the fault after a failure.
    values : mapping
        Key/value pairs; ``fault`` (empty unless failed) is added.
    """

    title: str
    level: Level
    message: str
    values: Mapping[str, Any]


class PressureNode(Node, metaclass=ABCMeta):
    """Skeleton of a node that applies ``pressure_commands`` through a CommandGuard.

    Parameters
    ----------
    node_name : str
        ROS node name.
    parameters : sequence of str, optional
        Schema parameters the subclass uses besides :data:`GUARD_PARAMETERS` (read-only).
    local : sequence of ParamSpec, optional
        The subclass's own parameters.
    **node_options
        Passed to ``rclpy.node.Node`` (e.g. ``context``, ``parameter_overrides`` in tests).

    Raises
    ------
    ParameterError, ConfigError
        On an invalid parameter or configuration, before any publisher exists.
    """

    APPLY_FAULTS: ClassVar[tuple[type[Exception], ...]] = ()
    """Exceptions of :meth:`apply` that :meth:`drive` turns into :meth:`fail`."""
    REFUSE_MULTIPLE_DEFAULT: ClassVar[bool] = True
    """Default of ``refuse_multiple_commanders`` for this node class."""

    def __init__(self, node_name: str, parameters: Sequence[str] = (), local: Sequence[ParamSpec] = (),
                 **node_options: Any) -> None:
        super().__init__(node_name, **node_options)
        # --- every parameter is validated before anything is created or moves
        config_path, cfg = node_config(self)
        defaults = config_defaults(cfg)
        n_joints = self.configure(cfg, defaults)
        names = (*GUARD_PARAMETERS, *parameters)
        refuse = replace(REFUSE_MULTIPLE_COMMANDERS, default=self.REFUSE_MULTIPLE_DEFAULT)
        p = declare(self, names, defaults, fixed=names, local=(*local, refuse))
        self.joint_names = joint_names(p["joint_names"], len(p["joint_names"]) if n_joints is None else n_joints)
        self.guard = CommandGuard.from_parameters(len(self.joint_names), p)
        self._decode_command = PressureDecoder(len(self.joint_names))
        self.encode_pressures = PressureEncoder(len(self.joint_names))
        """Serializes applied pressures (n, 2) [Pa] for ``muscle_pressures`` (``publish(bytes)``)."""
        self.pacer = Pacer(1.0 / p["control_rate_hz"])
        self._stall_log = RateLimiter(STALL_LOG_S)
        self.pacing = False
        self.finished = False
        self.exit_code = EXIT_OK
        self.fault = ""
        self._expiry_logged = False
        self._watchdog_s = p["watchdog_timeout_s"]
        self._watchdog_due = steady_clock() + self._watchdog_s  # restarted by every accepted command
        self.commanders = Commanders(p["refuse_multiple_commanders"])
        self.setup(p)
        description = robot_description(cfg, self.joint_names, str(config_path))

        # --- ROS interfaces
        from diagnostic_msgs.msg import DiagnosticArray
        from std_msgs.msg import Float64MultiArray, String

        self._pub_description = self.create_publisher(
            String, topics.ROBOT_DESCRIPTION, qos_for(topics.ROBOT_DESCRIPTION).to_rclpy())
        self._pub_description.publish(String(data=description))  # transient local: late joiners get it

        self._pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                               qos_for(topics.DIAGNOSTICS).to_rclpy())
        # the per-period path (pam_interfaces.runtime.step_loop): the command subscription (raw CDR,
        # pam_interfaces.cdr) and the deadlines of pacing and watchdog (step_deadline); everything
        # else is housekeeping, served beside it
        self.step_callback_group = step_group()
        self.create_subscription(Float64MultiArray, topics.PRESSURE_COMMANDS, self._on_command,
                                 qos_for(topics.PRESSURE_COMMANDS).to_rclpy(),
                                 callback_group=self.step_callback_group, raw=True)
        create_guard_services(self, self.guard, self.on_estop)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._on_diagnostics, clock=steady)
        self.create_timer(GRAPH_POLL_S, self._on_graph, clock=steady)
        self._start_timer = self.create_timer(0.0, self._on_start, clock=steady)
        self.get_logger().info(
            f"{self.describe()} at {p['control_rate_hz']:g} Hz, watchdog {p['watchdog_timeout_s']:g} s -> "
            f"{p['safe_state']}")

    # ------------------------------------------------------------------ hooks
    @abstractmethod
    def configure(self, cfg: Mapping[str, Any], defaults: Mapping[str, Any]) -> int | None:
        """Validate the configuration sections the node uses (before any parameter).

        Parameters
        ----------
        cfg : mapping
            The loaded ``config_file``.
        defaults : mapping
            The schema defaults taken from it (:func:`~pam_interfaces.runtime.node_support.config_defaults`).

        Returns
        -------
        int or None
            Number of joints n, or None to take the length of ``joint_names``.
        """

    @abstractmethod
    def setup(self, params: Mapping[str, Any]) -> None:
        """Build the plant or backend and the node's publishers from validated parameters."""

    @abstractmethod
    def describe(self) -> str:
        """Return what the node drives, for the start-up log line."""

    @abstractmethod
    def apply(self, command: npt.NDArray[np.float64], periods: int) -> None:
        """Apply per-muscle pressures for ``periods`` control periods and publish them.

        Parameters
        ----------
        command : numpy.ndarray, shape (n, 2)
            The guard's output [Pa gauge], right then left per joint.
        periods : int
            Control periods due (> 1 after a late tick).
        """

    @abstractmethod
    def report(self, now_s: float) -> Report:
        """Return the node's own diagnostic status at steady time ``now_s`` [s]."""

    def make_safe(self) -> None:
        """Bring the outputs to a safe state before the node is destroyed (default: nothing)."""

    def on_accepted(self, now_s: float) -> None:
        """React to an accepted command (default: nothing; the next tick applies it)."""

    def start(self, now_s: float) -> None:
        """Run in the executor's first turn, every interface built (default: start pacing at ``now_s`` [s])."""
        self.start_pacing(now_s)

    def on_estop(self) -> None:
        """After ``~/estop`` latched: an e-stop acts now, so a waiting node starts pacing."""
        if not self.pacing and not self.finished:
            self.start_pacing(steady_clock())

    def on_watchdog(self, now_s: float) -> None:
        """No command accepted for ``watchdog_timeout_s`` (its deadline reached at steady ``now_s`` [s]).

        Logs an expiry once; a node waiting for commands starts pacing itself, so the
        guard's output (the safe state) is applied every period until commands resume.
        """
        state = self.guard.state(now_s)
        if state is GuardState.WATCHDOG and not self._expiry_logged:
            self._expiry_logged = True
            self.get_logger().warning(
                f"no valid pressure command for {self.guard.watchdog_timeout_s:g} s: applying the safe "
                f"state ({self.guard.safe_state.value}) every period until commands resume")
        if not self.pacing:
            self.start_pacing(now_s)

    def stamp(self) -> Any:
        """Stamp of the diagnostics (default: the node's ROS clock now)."""
        return self.get_clock().now().to_msg()

    def summary(self) -> str:
        """One line: the guard counters and the lost periods."""
        s = self.guard.status(steady_clock())
        return (f"guard {s['state']}: accepted {s['accepted']}, rejected {s['rejected']}, clamped "
                f"{s['clamped']}, watchdog trips {s['watchdog_trips']}, e-stops {s['estops']}; "
                f"lost periods {self.pacer.lost_periods}")

    # ------------------------------------------------------------------ skeleton
    @property
    def period_s(self) -> float:
        """Control period T_s = 1/control_rate_hz [s]."""
        return self.pacer.period_s

    def start_pacing(self, now_s: float) -> None:
        """Apply the guard's output every period from steady time ``now_s`` [s] on."""
        self.pacer.start(now_s)
        self.pacing = True

    def stop_pacing(self) -> None:
        """Stop pacing (lockstep: commands drive the node again)."""
        self.pacing = False

    def step_deadline(self) -> float | None:
        """Steady time [s] of the next pacing tick or watchdog expiry (None once finished).

        :class:`~pam_interfaces.runtime.step_loop.StepLoop` waits for it beside the commands.
        """
        if self.finished:
            return None
        if self.pacing:
            return min(self.pacer.next_due_s(), self._watchdog_due)
        return self._watchdog_due

    def on_step_deadline(self, now_s: float) -> None:
        """React when the deadline of :meth:`step_deadline` is reached at steady ``now_s`` [s]: tick, watchdog."""
        if self.pacing and now_s >= self.pacer.next_due_s():
            self._on_tick(now_s)
        if now_s >= self._watchdog_due and not self.finished:
            self._watchdog_due = now_s + self._watchdog_s  # fires every timeout while no command comes
            self.on_watchdog(now_s)

    def check_graph(self, commanders: int, other_writers: int, now_s: float) -> None:
        """Take the publisher counts of the graph (``pressure_commands``; others on ``muscle_pressures``).

        A change of the conflict is logged (error while there is one) and published on
        ``/diagnostics`` at once; while commands are refused a node waiting for commands
        starts pacing, so the safe state is applied.
        """
        if self.commanders.update(commanders, other_writers):
            self._on_diagnostics()  # at once, not at the next 1 Hz report
            if conflict := self.commanders.conflict():
                self.get_logger().error(f"commander conflict: {conflict}")
            else:
                self.get_logger().warning("commander conflict over" + (
                    "; commands are applied from the next fresh one" if self.commanders.refuse_multiple else ""))
        if self.commanders.refusing and not self.pacing and not self.finished:
            self.start_pacing(now_s)

    def drive(self, now_s: float, periods: int = 1) -> None:
        """Apply the guard's output at steady time ``now_s`` [s] for ``periods`` periods.

        While commands are refused, and after it until a fresh command is accepted, the safe state
        (0 Pa when e-stopped) replaces it. An exception of ``APPLY_FAULTS`` from :meth:`apply`
        takes :meth:`fail`.
        """
        command = self.guard.output(now_s)
        if (self.commanders.refusing or self.commanders.need_fresh) and not self.guard.estopped:
            command = self.guard.safe_output()
        try:
            self.apply(command, periods)
        except self.APPLY_FAULTS as exc:
            self.fail(f"{type(exc).__name__}: {exc}")

    def finish(self, exit_code: int = EXIT_OK) -> None:
        """Stop applying and let ``run_node`` end the process with ``exit_code``."""
        self.finished, self.exit_code = True, exit_code
        self.stop_pacing()

    def fail(self, reason: str) -> None:
        """Handle a fault while applying: latch the e-stop, publish ERROR at once, end with exit code 1."""
        self.fault = reason
        self.get_logger().fatal(f"applying pressures failed ({reason}); e-stop latched, venting and stopping")
        self.guard.estop(f"fault: {reason}")
        self.finish(EXIT_FAILURE)
        self._on_diagnostics()  # not only at the next 1 Hz report: the node ends within run_node's linger

    def close(self) -> None:
        """Make the outputs safe (:meth:`make_safe`) and log the summary."""
        self.make_safe()
        outcome = "failed" if self.fault else "finished" if self.finished else "stopped"
        self.get_logger().info(f"{outcome}: {self.summary()}")

    # ------------------------------------------------------------------ callbacks
    def _on_command(self, msg: Any) -> None:
        """Handle a ``pressure_commands`` message: serialized CDR (the subscription's) or a message object."""
        now = steady_clock()
        if self.commanders.refusing:
            self.commanders.refused += 1
            self.guard.reject("refused: more than one commander", now)
            return
        if isinstance(msg, bytes):
            decision = offer_bytes(self.guard, self._decode_command, msg, now)
        else:
            decision = offer_message(self.guard, msg, now)
        warn_decision(self, decision, "pressure command")
        if decision.accepted and not self.finished:
            self.commanders.need_fresh = False
            self._watchdog_due = now + self._watchdog_s
            self._expiry_logged = False
            self.on_accepted(now)

    def _on_start(self) -> None:
        """First turn of the executor.

        A first diagnostics report (its first-call cost, 26–33 ms on a slow machine, is paid before
        pacing, not as a late tick), then :meth:`start`, so that pacing counts periods from here, not
        from the constructor (whatever the runtime does in between would be late ticks: periods lost
        at 1 kHz).
        """
        self.destroy_timer(self._start_timer)
        self._on_diagnostics()
        self.start(steady_clock())

    def _on_tick(self, now_s: float | None = None) -> None:
        now = steady_clock() if now_s is None else now_s
        periods = self.pacer.due(now)
        if self.pacer.last_lost and (line := stall_warning(self.pacer.last_lost, self.period_s)):
            allowed, suppressed = self._stall_log.check(now)
            if allowed:
                self.get_logger().warning(line + (f" ({suppressed} similar suppressed)" if suppressed else ""))
        if periods > 0 and not self.finished:
            self.drive(now, periods)

    def _on_graph(self) -> None:
        writers = self.count_publishers(topics.MUSCLE_PRESSURES)  # this node's own publisher among them
        self.check_graph(self.count_publishers(topics.PRESSURE_COMMANDS), max(0, writers - 1), steady_clock())

    def diagnostics(self, now_s: float) -> list[Any]:
        """Return the statuses published on ``/diagnostics`` at steady time ``now_s`` [s].

        Returns
        -------
        list of diagnostic_msgs.msg.DiagnosticStatus
            ``<node>: command guard`` and ``<node>: <report title>``; the latter is ERROR
            with the fault as message after :meth:`fail`, else ERROR with the commander
            conflict while there is one (:meth:`~pam_sim.nodes.commanders.Commanders.conflict`).
        """
        own = self.report(now_s)
        conflict = self.commanders.conflict()
        level, message = ((Level.ERROR, self.fault) if self.fault else (Level.ERROR, conflict) if conflict
                          else (own.level, own.message))
        name = self.get_name()
        c = self.commanders
        values = {**own.values, "commanders": c.count, "other_pressure_writers": c.other_writers,
                  "refused_commands": c.refused, "fault": self.fault}
        return [make_guard_status(f"{name}: command guard", self.guard.status(now_s)),
                make_status(f"{name}: {own.title}", level, message, values)]

    def _on_diagnostics(self) -> None:
        self._pub_diag.publish(make_array(self.diagnostics(steady_clock()), self.stamp()))
