"""The simulator node: the offline plant driven over DDS through the CommandGuard.

The node integrates :class:`pam_sim.plant.Plant` exactly like the offline sampled-data
loop (:func:`pam_sim.simulate.simulate`): per control period T_s = 1/control_rate_hz the
applied pressure command is held and the state advances by ``substeps`` RK4 steps, the kernel's
step of the offline loop (:class:`~pam_sim.plant_period.PlantPeriod`, on buffers the node owns).
The true plant is built from the model, ``plant`` and ``simulation`` sections
(:func:`~pam_sim.scenario.true_plant_from_config`); the ``controller`` section is not
read. Guard, subscription, services, pacing, watchdog and diagnostics are those of
:class:`~pam_sim.nodes.pressure_node.PressureNode`, the skeleton the valve driver shares:
every command passes through one :class:`~pam_interfaces.runtime.command_guard.CommandGuard`
(clamping to [P_min, P_max], rejection of malformed commands, steady-clock watchdog,
e-stop latch). This module supplies "apply pressures and advance the plant".

Modes (parameter ``mode``)
--------------------------
``lockstep``
    Deterministic and as fast as the loop allows. The node owns time (publishes
    ``/clock``; stamps are simulation time k·T_s). It publishes ``joint_states`` for
    t_k and waits; each *accepted* pressure command advances it exactly one period to
    t_{k+1} and it publishes ``joint_states`` and ``muscle_pressures``; ``/clock`` goes
    out at ``clock_rate_hz`` of simulation time (default 100 Hz, every 10th step at 1 kHz;
    always at t_0 and at the end of the run), since each one wakes every ``use_sim_time``
    node, and no node needs it per step: the controller follows the states' stamps.
    Before the first accepted command it waits at t_0, republishing the state every
    :data:`T0_REPUBLISH_S` so a controller that joins late (or that DDS matched after the first
    publication, which a volatile topic never delivers) gets it. Later, while it waits for a
    command, it republishes ``/clock`` at that interval (for a ``use_sim_time`` node that joined
    late: a restarted trajectory node) and, once a new commander has appeared on the graph
    (a restarted controller), the state it waits at as well. The watchdog stays on
    the wall clock: once started, if no command is accepted for
    ``watchdog_timeout_s`` (controller dead, stuck or sending garbage) or the e-stop
    is latched, the node stops waiting and advances on the wall clock at the control
    rate, applying the guard's output (the safe state, or 0 Pa when e-stopped), as the
    real arm would keep moving; it returns to lockstep at the next accepted command.
    Such a run is no longer deterministic, and the node says so loudly: an ERROR log at
    the first self-paced period, ``deterministic: false`` and the count of self-paced
    periods (WARN) on ``/diagnostics``, and "NOT deterministic" in its final log line
    (``pam-arm up`` therefore gives lockstep a watchdog far above any scheduling delay).
``realtime``
    A steady-clock timer at the control rate; each period the latest guarded command
    (zero-order hold) is applied. If a tick is late the node integrates every period
    that is due (at most :data:`~pam_sim.nodes.pacing.MAX_CATCH_UP` per tick; beyond
    that the lost periods are counted and simulation time falls behind) and publishes
    the final state once.
    Stamps are the ROS time at start + k·T_s.

A step that fails (a ``ValueError`` of the model — the joint stops of the plant keep the
state inside its domain, so this is a bug, not an operating condition; a non-finite state
fails the same domain check — or an arithmetic error) is a fault: the e-stop latches, ERROR is published on
``/diagnostics`` at once and the node ends with exit code 1 (:meth:`PressureNode.fail`).

Topics: publishes ``joint_states`` (q [rad], q̇ [rad/s] as the sensors report them, muscle
torque [N·m]), ``muscle_pressures`` (applied gauge pressures [Pa], with the sensors' noise; the
sensors of ``plant.sensors`` read once per period, by :mod:`pam_sim.sensors` as offline), ``/clock`` (lockstep only),
``/diagnostics`` (1 Hz); subscribes ``pressure_commands``. Services ``~/estop`` and
``~/reset`` (``std_srvs/Trigger``). Parameters: see ``docs/nodes.md``.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
import sys
from typing import Any, Final

import numpy as np

from pam_interfaces import topics
from pam_interfaces.cdr import JointStateEncoder
from pam_interfaces.param_spec import ParamSpec
from pam_interfaces.qos import publisher_qos, qos_for
from pam_interfaces.runtime.diagnostics import Level
from pam_interfaces.runtime.loop import run_node, steady_clock
from pam_sim.nodes.pressure_node import PressureNode, Report
from pam_sim.plant_period import PlantPeriod
from pam_sim.scenario import TruePlant, true_plant_from_config

DURATION: Final = ParamSpec(
    "duration_s", "double", 0.0,
    "Simulated time after which the node exits with code 0 (0 = run until stopped)", "s",
    min=0.0, max=1e6, read_only=True,
)
CLOCK_RATE: Final = ParamSpec(
    "clock_rate_hz", "double", 100.0,
    "Rate of /clock in lockstep, in simulation time (every step where it is at least control_rate_hz)", "Hz",
    min=0.0, max=1e6, min_exclusive=True, read_only=True,
)
_NS: Final[int] = 1_000_000_000
FIRST_COMMAND_LOG: Final[str] = "lockstep: first command"
"""Start of the line a lockstep simulator logs when the first command arrives (and how long it waited)."""
RESUMED_LOG: Final[str] = "lockstep: a new commander resumed the run"
"""Start of the line a lockstep simulator logs when a commander that appeared while it waited steps it."""
T0_REPUBLISH_S: Final[float] = 0.1
"""Interval [s] (steady clock) at which a waiting lockstep simulator republishes t_0 (before the first command)
or ``/clock`` (after it)."""


class SimNode(PressureNode):
    """Simulated PAM arm (see the module docstring)."""

    REFUSE_MULTIPLE_DEFAULT = False  # a simulated arm reports a second commander, it does not refuse
    APPLY_FAULTS = (ValueError, ArithmeticError)  # the plant left its domain (cannot, with its stops) or blew up

    def __init__(self, node_name: str = "sim_node", **node_options: Any) -> None:
        super().__init__(node_name, ("mode",), (DURATION, CLOCK_RATE), **node_options)

    # ------------------------------------------------------------------ PressureNode hooks
    def configure(self, cfg: Mapping[str, Any], defaults: Mapping[str, Any]) -> int:
        """Build the true plant of ``cfg``; its number of joints."""
        self._true: TruePlant = true_plant_from_config(cfg)
        self._plant = self._true.plant
        return self._plant.manipulator.dof

    def setup(self, params: Mapping[str, Any]) -> None:
        """Set up the initial state at P0, the run's end, and the state, pressure and clock publishers."""
        self._mode = params["mode"]
        self._lockstep = self._mode == "lockstep"
        duration = params["duration_s"]
        self._end_k = max(1, round(duration / self.period_s)) if duration > 0 else None
        # /clock every that many steps: each message wakes every use_sim_time node (1.3–1.7 ms of
        # CPU per message in the trajectory node on a slow machine, docs/nodes.md)
        self._clock_every = max(1, round(1.0 / (params["clock_rate_hz"] * self.period_s)))
        # the state advanced in place, the held command written in, the feedback read out (the kernel's buffers)
        self._run = PlantPeriod(self._plant, self._plant.initial_state(self._true.q0, self._true.qd0, self.guard.p0))
        self._k = 0
        self._states_published = 0
        self._sensors = self._true.sensors.start(self._true.q0, self._true.qd0)
        self._read: tuple[int, Any] = (-1, None)  # (k, sensor readings) of the last reading
        self._t0_ns = 0 if self._lockstep else self.get_clock().now().nanoseconds
        self._started = not self._lockstep  # lockstep waits at t_0 for the first command
        self._waiting_since = steady_clock()  # [s], steady: since t_0 was first published (start)
        self._stepped_at = self._waiting_since  # [s], steady: the last accepted command (lockstep)
        self._diag_k, self._diag_t = 0, steady_clock()
        self._encode_state = JointStateEncoder(self.joint_names)  # joint_states as CDR bytes
        self._self_paced = 0  # lockstep periods advanced on the wall clock, not by a command
        self._new_commander = False  # lockstep: a commander appeared while the run waited for a command
        self._commander_gids: set[bytes] = set()  # lockstep: the pressure_commands writers on the graph
        self._self_paced_from = 0.0
        if self._lockstep:
            from rclpy.clock import Clock, ClockType

            self._t0_timer = self.create_timer(T0_REPUBLISH_S, self._republish_t0,
                                               clock=Clock(clock_type=ClockType.STEADY_TIME))

        from rosgraph_msgs.msg import Clock as ClockMsg
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        self._clock_msg = ClockMsg
        self._pub_state = self.create_publisher(
            JointState, topics.JOINT_STATES, publisher_qos(topics.JOINT_STATES).to_rclpy())
        self._pub_pressure = self.create_publisher(
            Float64MultiArray, topics.MUSCLE_PRESSURES, publisher_qos(topics.MUSCLE_PRESSURES).to_rclpy())
        self._pub_clock = (self.create_publisher(ClockMsg, topics.CLOCK, qos_for(topics.CLOCK).to_rclpy())
                           if self._lockstep else None)

    def describe(self) -> str:
        """Mode, joints and substeps."""
        return (f"{self._mode} simulation of {len(self.joint_names)} joints {list(self.joint_names)} "
                f"({self._true.substeps} RK4 substep(s))")

    def start(self, now_s: float) -> None:
        """Publish the state of t_0; realtime starts pacing, lockstep waits for a command."""
        self._waiting_since = now_s
        self._publish(self.guard.output(now_s))
        if not self._lockstep:
            super().start(now_s)

    def apply(self, command: np.ndarray, periods: int) -> None:
        """Hold ``command`` (n, 2) [Pa] for ``periods`` control periods, publish the final state.

        Each period is integrated like the offline loop; the node finishes at the end of the run.
        """
        if self._end_k is not None:
            periods = min(periods, self._end_k - self._k)
        self._run.command[...] = command
        for _ in range(periods):
            self._run.hold(self.sim_time_s, self.period_s, self._true.substeps)
            self._k += 1
        self._publish()
        if self._end_k is not None and self._k >= self._end_k:
            self.finish()

    def drive(self, now_s: float, periods: int = 1) -> None:
        """Apply the guard's output (base).

        In lockstep a period the node paces itself is counted (and reported) as non-deterministic.
        """
        if self._lockstep and self.pacing and not self.finished:
            if self._self_paced == 0:
                self._self_paced_from = self.sim_time_s
                self.get_logger().error(
                    f"lockstep run no longer deterministic from t = {self.sim_time_s:.6f} s: advancing on the "
                    f"wall clock with the guard's output (guard {self.guard.state(now_s).value}"
                    f"{', commands refused' if self.commanders.refusing else ''})")
            self._self_paced += periods
        super().drive(now_s, periods)

    def on_accepted(self, now_s: float) -> None:
        """Lockstep: an accepted command advances exactly one period (pacing stops)."""
        if not self._lockstep:
            return
        if not self._started:
            waited = now_s - self._waiting_since
            self.get_logger().info(f"{FIRST_COMMAND_LOG} {waited:.3f} s after t_0 was first published")
        elif self._new_commander:
            self.get_logger().info(f"{RESUMED_LOG} at t = {self.sim_time_s:.6f} s, "
                                   f"{now_s - self._stepped_at:.3f} s after the last step")
        self._started = True
        self._stepped_at = now_s
        self._new_commander = False
        if self.pacing:
            self.stop_pacing()
        self.drive(now_s)

    def _on_graph(self) -> None:
        """Poll the graph (base); lockstep: note a commander writer that appeared while the run waited.

        A restarted controller is one (by its writer's GID: the dead one's stays on the graph until
        its DDS lease ends). It needs the state the run waits at, published before it had matched.
        """
        if self._lockstep:
            gids = {bytes(info.endpoint_gid) for info in self.get_publishers_info_by_topic(topics.PRESSURE_COMMANDS)}
            if gids - self._commander_gids and self._started and steady_clock() - self._stepped_at >= T0_REPUBLISH_S:
                self._new_commander = True
            self._commander_gids = gids
        super()._on_graph()

    def _republish_t0(self) -> None:
        """Lockstep, every :data:`T0_REPUBLISH_S` while waiting: before the first command, the state of t_0.

        Later, when no command has come for that long, ``/clock`` at the current step: a use_sim_time
        node whose ``/clock`` reader matched after the last clock message (discovery on a loaded machine)
        would otherwise wait for a time that never comes, and the run with it; after a new commander
        appeared, the state of the current step too (its answer steps the run, as at t_0).
        """
        now = steady_clock()
        if self.finished:
            self._t0_timer.cancel()
        elif not self._started:
            self._publish(self.guard.output(now))
        elif now - self._stepped_at >= T0_REPUBLISH_S and not self.pacing:
            self._pub_clock.publish(self._clock_msg(clock=self.stamp()))
            if self._new_commander:
                self._publish_state(self.guard.output(now))

    def on_watchdog(self, now_s: float) -> None:
        """Do nothing in lockstep before the first command, afterwards self-pace (base).

        Before the first command t_0 is republished on its own timer.
        """
        if self._started:
            super().on_watchdog(now_s)

    def on_estop(self) -> None:
        """Lockstep: an e-stop must act now, so stop waiting for commands and self-pace."""
        self._started = True
        super().on_estop()

    def stamp(self) -> Any:
        """Return the simulation time t_0 + k·T_s (t_0 = 0 in lockstep, the ROS time at start otherwise)."""
        from builtin_interfaces.msg import Time

        sec, nanosec = self._sec_nanosec()
        return Time(sec=sec, nanosec=nanosec)

    def _sec_nanosec(self) -> tuple[int, int]:
        """Return the stamp t_0 + k·T_s as (sec, nanosec) (= ``seconds_to_time(k·T_s)`` in lockstep)."""
        return divmod(self._t0_ns + round(self.sim_time_s * _NS), _NS)

    def report(self, now_s: float) -> Report:
        """Report simulation time, steps, steps/s, self-pacing, late ticks, lost periods and jitter."""
        rate = (self._k - self._diag_k) / max(now_s - self._diag_t, 1e-9)
        self._diag_k, self._diag_t = self._k, now_s
        values = {
            "mode": self._mode,
            "sim_time_s": self.sim_time_s,
            "steps": self._k,
            "steps_per_s": rate,
            "self_paced": self.pacing,
            **self.pacer.summary(),
        }
        if self._lockstep:
            values.update(deterministic=not self._self_paced, self_paced_periods=self._self_paced)
        level = Level.WARN if self.pacer.lost_periods or self._self_paced else Level.OK
        message = f"t = {self.sim_time_s:.3f} s, {rate:.0f} steps/s" + (" (self-paced)" if self.pacing else "")
        if self._self_paced:
            message += f"; NOT deterministic ({self._self_paced} self-paced periods)"
        return Report("simulator", level, message, values)

    def summary(self) -> str:
        """One line: final time, steps, (lockstep) whether the run stayed deterministic, the guard, states published."""
        verdict = ""
        if self._lockstep:
            verdict = (f"NOT deterministic: {self._self_paced} self-paced periods from t = "
                       f"{self._self_paced_from:.6f} s; " if self._self_paced else "deterministic; ")
        return (f"t = {self.sim_time_s:.6f} s after {self._k} steps; {verdict}{super().summary()}; "
                f"states published {self._states_published}")

    # ------------------------------------------------------------------ stepping
    @property
    def sim_time_s(self) -> float:
        """Simulation time t_k = k·T_s [s] (since the start of the run)."""
        return self._k * self.period_s

    def _publish(self, command: np.ndarray | None = None) -> None:
        """Publish joint_states and muscle_pressures for the current state, and /clock (lockstep).

        Under the held ``command`` (n, 2) [Pa] (None: the one :meth:`apply` just held).

        /clock goes out at t_0, every ``clock_rate_hz`` of simulation time and at the end of the
        run.
        """
        if self._pub_clock is not None and (self._k % self._clock_every == 0 or self._k == self._end_k):
            self._pub_clock.publish(self._clock_msg(clock=self.stamp()))
        self._publish_state(command)

    def _publish_state(self, command: np.ndarray | None) -> None:
        """Publish joint_states and muscle_pressures for the current state (the sensors read once per step)."""
        sec, nanosec = self._sec_nanosec()
        k, reading = self._read
        if k != self._k:  # the sensors read once per period reached (a republished state repeats it)
            run = self._run
            if command is not None:
                run.command[...] = command
            run.feedback()  # the views below are refilled at the next period reached, not before
            q, qd = self._sensors.joints(run.q, run.qd, (self._k - k) * self.period_s)
            reading = (q, qd, run.torques, self._sensors.pressures(run.pressures))
            self._read = (self._k, reading)
        q, qd, torque, pressures = reading
        self._pub_state.publish(self._encode_state(q, qd, torque, sec, nanosec))
        self._pub_pressure.publish(self.encode_pressures(pressures))
        self._states_published += 1


def main(args: Sequence[str] | None = None) -> int:
    """Console entry point ``sim_node`` (``ros2 run pam_sim sim_node``)."""
    return run_node(SimNode, "sim_node", args)


if __name__ == "__main__":
    sys.exit(main())
