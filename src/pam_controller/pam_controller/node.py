"""The controller node: the sampled-data sliding-mode law over DDS.

For every valid ``joint_states`` message it runs one control period
(:class:`~pam_controller.period.ControlPeriod` on buffers it owns, T_s = 1/control_rate_hz: the
kernel period of the offline loop) against the desired sample matching the state's stamp: the law's
step, then ΔP split into per-muscle pressures within [p_min_pa, p_max_pa] by the configured
``controller.allocation`` (the paper's P0 ± ΔP clipped, or the constrained split of
:mod:`~pam_controller.allocation`); it publishes them on ``pressure_commands`` (Pa gauge,
layout joint × muscle, right then left).

Desired samples come from ``desired_trajectory`` (streamed segments or a whole plan),
buffered by absolute time (:class:`~pam_interfaces.runtime.trajectory_buffer.TrajectoryBuffer`):
the exact grid point when the stamp is on it, a linear interpolation otherwise. When a
state's stamp is not covered yet, the state waits (the newest one only) up to
``trajectory_wait_s`` of wall time for the stream; after that the controller holds
position: the current q if no trajectory ever arrived, the last desired pose if the
stream ended. Waiting, rather than holding at once, is what keeps lockstep runs
deterministic when the trajectory node is discovered after the simulator.

Malformed states (names, lengths, NaN/Inf, no velocities) and repeated ones (stamp equal
to the last one used) are counted and ignored. A state stamped *earlier* than the last one
used is a clock that jumped back (a restarted lockstep simulator, a ``ros2 bag play``
loop): as ROS time sources do on a jump, the controller logs a warning, restarts its
adaptive state γ from γ(0), forgets the last stamp and the hold pose, and answers the new
state; desired samples of the new time line replace the buffered ones as they arrive
(a segment replaces every buffered point from its first stamp on). Gains ``c1 c2 k1 k2 k rho phi_c
gamma0`` and the limits ``p_min_pa``/``p_max_pa`` can be changed while running; an
invalid value is rejected with the reason (γ keeps its value; ``gamma0`` only matters
at a restart). ``/diagnostics`` (1 Hz) reports e [rad], s [rad/s], γ and its cap γ_max [rad/s²],
the discrete loop gain T_s(k + γ/φ_c) (the last and the highest since the previous report; WARN
above :data:`~pam_controller.sliding_mode.CHATTER_LOOP_GAIN`), the adaptation rule, compute time
per step, overruns (compute time > T_s) and saturated steps per joint (the command could not give
the torque the law asked) and the fixed-time bound T_max of eq (58) per joint from the live gains
(:func:`~pam_controller.fixed_time.fixed_time_bound`).
"""
from __future__ import annotations

from collections.abc import Sequence
import sys
import time
from typing import Any, Final

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from pam_interfaces import topics
from pam_interfaces.cdr import JointStateDecoder, PressureEncoder
from pam_interfaces.layout import MessageError, unpack_desired, unpack_joint_state
from pam_interfaces.param_spec import ParamSpec
from pam_interfaces.qos import publisher_qos, qos_for
from pam_interfaces.runtime.diagnostics import DIAGNOSTICS_PERIOD_S, Level, make_array, make_status
from pam_interfaces.runtime.loop import run_node, steady_clock
from pam_interfaces.runtime.node_support import config_defaults, declare, joint_names, node_config
from pam_interfaces.runtime.rate_limit import RateLimiter
from pam_interfaces.runtime.step_loop import step_group
from pam_interfaces.runtime.trajectory_buffer import COVERED, Coverage, TrajectoryBuffer

from .config import controller_config
from .fixed_time import fixed_time_bound
from .parameters import GAINS, PARAMETERS, apply_parameters
from .period import ControlPeriod
from .sliding_mode import CHATTER_LOOP_GAIN
from .valves import PressureLimits

LIVE: Final = (*GAINS, "p_min_pa", "p_max_pa")
"""Parameters that may change while the node runs."""
SHARED_PARAMETERS: Final = ("joint_names", "p0_pa", "control_rate_hz", "p_min_pa", "p_max_pa")
"""The shared-schema parameters the controller declares (its own: :data:`pam_controller.parameters.PARAMETERS`)."""
TRAJECTORY_WAIT: Final = ParamSpec(
    "trajectory_wait_s", "double", 2.0,
    "Wall time a state waits for desired samples covering its stamp before the controller "
    "holds position instead", "s", min=0.0, max=60.0, read_only=True,
)
REANSWER_S: Final[float] = 1.0
"""Shortest interval [s] (steady clock) between two answers to states of one stamp
(``ControllerNode._reanswer``): above the simulator's t_0 republication interval and far above a
command's delivery time, so a command merely late is not sent twice (a lockstep simulator would
step twice)."""
WAIT_POLL_S: Final[float] = 0.005
WAITED_LOG: Final[str] = "desired samples came after a wait of"
"""Start of the line the controller logs when a state it held back for desired samples longer than
:data:`WAIT_LOG_S` is answered (a stalled or restarted trajectory node)."""
WAIT_LOG_S: Final[float] = 0.1
"""Shortest wait [s] for desired samples that the controller logs when it ends."""


class ControllerNode(Node):
    """Sliding-mode controller over DDS (see the module docstring)."""

    def __init__(self, node_name: str = "controller_node", **node_options: Any) -> None:
        super().__init__(node_name, **node_options)
        _, cfg = node_config(self)
        configured = controller_config(cfg)
        n = configured.manipulator.dof
        fixed = ("joint_names", "p0_pa", "control_rate_hz")
        p = declare(self, SHARED_PARAMETERS, config_defaults(cfg), fixed=fixed,
                    local=(TRAJECTORY_WAIT, *PARAMETERS.values()))
        self._names = joint_names(p["joint_names"], n)
        self._controller = apply_parameters(configured, p).build()  # it holds P0: controller.model.p0
        self._limits = PressureLimits(p["p_min_pa"], p["p_max_pa"])
        self._split = configured.split
        self._period = 1.0 / p["control_rate_hz"]
        self._wait_s = p["trajectory_wait_s"]
        self._buffer = TrajectoryBuffer(n)
        self.finished = False
        self.exit_code = 0
        self._last_stamp: float | None = None
        self._first_stamp: float | None = None  # of this time line: the periods it spans
        self._answered = 0  # commands computed on this time line
        self._pending: tuple[float, Sequence[float], float] | None = None  # (stamp [s], q then q̇, start [s])
        self._gap_since: float | None = None
        self._hold: np.ndarray | None = None
        # the per-period buffers (q, q̇ and the reference written in, results read out) and γ in place
        self._step = ControlPeriod(self._controller, self._period, self._limits, self._split)
        self._stepped = False  # a period has run (its values are in self._step)
        self._decode_state = JointStateDecoder(self._names)  # joint_states and commands as CDR bytes
        self._encode = PressureEncoder(n)
        self._last_answer: tuple[float, float, Any] | None = None  # (stamp [s], steady time [s], message) last sent
        self._first_readers = 0  # readers matched to the command writer after the first answer of a time line
        self._coverage = Coverage.EMPTY
        self._warn = {k: RateLimiter(1.0) for k in ("state", "stale", "trajectory", "output")}
        self._count = dict(states=0, commands=0, bad_states=0, stale_states=0, bad_trajectories=0,
                           trajectories=0, bad_outputs=0, clipped=0, overruns=0, held=0, time_jumps=0,
                           reanswered=0)
        self._saturated = [0] * n  # per joint, counted on floats (a numpy call costs more than a period)
        self._loop_peak = [0.0] * n  # highest loop gain per joint since the last report
        self._compute = []  # seconds per step since the last diagnostics report
        self.add_on_set_parameters_callback(self._check_live)
        self.add_post_set_parameters_callback(self._apply_live)

        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from trajectory_msgs.msg import JointTrajectory

        self._pub = self.create_publisher(
            Float64MultiArray, topics.PRESSURE_COMMANDS, publisher_qos(topics.PRESSURE_COMMANDS).to_rclpy())
        self._pub_diag = self.create_publisher(
            DiagnosticArray, topics.DIAGNOSTICS, qos_for(topics.DIAGNOSTICS).to_rclpy())
        # the per-period path (pam_interfaces.runtime.step_loop): the state subscription (raw CDR,
        # pam_interfaces.cdr); the trajectory, parameters and diagnostics are housekeeping
        self.step_callback_group = step_group()
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_state,
                                 qos_for(topics.JOINT_STATES).to_rclpy(), callback_group=self.step_callback_group,
                                 raw=True)
        self.create_subscription(JointTrajectory, topics.DESIRED_TRAJECTORY, self._on_trajectory,
                                 qos_for(topics.DESIRED_TRAJECTORY).to_rclpy())
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._wait_timer = self.create_timer(WAIT_POLL_S, self._serve, clock=steady, autostart=False)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._on_diagnostics, clock=steady)
        self.get_logger().info(
            f"{self._controller.name} for {n} joints {list(self._names)} at {p['control_rate_hz']:g} Hz, "
            f"P0 = {p['p0_pa']:g} Pa, limits [{p['p_min_pa']:g}, {p['p_max_pa']:g}] Pa, {self._split.kind} allocation, "
            f"anti-windup {self._controller.anti_windup}, {self._controller.adaptation.kind} adaptation")

    # ----------------------------------------------------------------- parameters
    def _check_live(self, params: list[Any]) -> Any:
        """Reject gain/limit changes the control law would refuse, with its reason."""
        from rcl_interfaces.msg import SetParametersResult

        gains = {p.name: p.value for p in params if p.name in GAINS}
        lo = next((p.value for p in params if p.name == "p_min_pa"), self._limits.p_min)
        hi = next((p.value for p in params if p.name == "p_max_pa"), self._limits.p_max)
        try:
            self._controller.gains.replace(**gains)
            PressureLimits(lo, hi)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_live(self, params: list[Any]) -> None:
        gains = {p.name: p.value for p in params if p.name in GAINS}
        if gains:
            self._controller.set_gains(self._controller.gains.replace(**gains))
        names = {p.name: p.value for p in params}
        if "p_min_pa" in names or "p_max_pa" in names:
            self._limits = PressureLimits(names.get("p_min_pa", self._limits.p_min),
                                          names.get("p_max_pa", self._limits.p_max))
            self._step.limits = self._limits
        changed = ", ".join(f"{p.name} = {p.value}" for p in params if p.name in LIVE)
        if changed:
            self.get_logger().info(f"updated {changed}")

    # ----------------------------------------------------------------- callbacks
    def _warn_limited(self, kind: str, text: str) -> None:
        allowed, suppressed = self._warn[kind].check(steady_clock())
        if allowed:
            extra = f" ({suppressed} similar suppressed)" if suppressed else ""
            self.get_logger().warning(text + extra)

    def _arm_time(self) -> float:
        """"Now" on the arm's time line [s]: the newest state stamp (0 before the first state).

        A zero-stamped plan ("start on receipt") starts there, so the controller needs no
        ``/clock`` subscription: its time is the one of the states it answers, simulated
        or real.
        """
        return 0.0 if self._last_stamp is None else self._last_stamp

    def _on_trajectory(self, msg: Any) -> None:
        try:
            desired = unpack_desired(msg, self._names)
        except MessageError as exc:
            self._count["bad_trajectories"] += 1
            self._warn_limited("trajectory", f"desired_trajectory ignored: {exc}")
            return
        self._buffer.add(desired, self._arm_time())
        self._count["trajectories"] += 1
        self._gap_since, self._hold = None, None
        if self._pending is not None:
            stamp_s, _, received = self._pending
            self._serve()
            waited = time.perf_counter() - received
            if self._pending is None and waited >= WAIT_LOG_S:
                self.get_logger().info(f"{WAITED_LOG} {waited:.3f} s for t = {stamp_s:.6f} s; answered")

    def _on_state(self, msg: Any) -> None:
        """Handle a ``joint_states`` message: serialized CDR (the subscription's) or a message object."""
        start = time.perf_counter()
        accepted = self._decode_state.accepted(msg) if isinstance(msg, bytes) else None
        if accepted is None:  # anything but the simulator's own layout: decoded and validated in full
            try:
                state = unpack_joint_state(self._decode_state(msg) if isinstance(msg, bytes) else msg, self._names)
            except MessageError as exc:
                self._count["bad_states"] += 1
                self._warn_limited("state", f"joint_states ignored: {exc}")
                return
            accepted = state.stamp_s, state.q.tolist() + state.qd.tolist()
        stamp_s, values = accepted
        if self._last_stamp is not None and stamp_s == self._last_stamp:
            if self._reanswer(stamp_s):
                return
            self._count["stale_states"] += 1
            self._warn_limited("stale", f"joint_states stamped {stamp_s:.9f} s ignored: the last "
                                        "one used has the same stamp")
            return
        if self._last_stamp is not None and stamp_s < self._last_stamp:
            self._on_time_jump(stamp_s)
        if self._first_stamp is None:
            self._first_stamp = stamp_s
        self._last_stamp = stamp_s
        self._count["states"] += 1
        self._pending = (stamp_s, values, start)
        self._serve()

    def _reanswer(self, stamp_s: float) -> bool:
        """Send the last command again for a state of the stamp it answered, at most every :data:`REANSWER_S`.

        Returns whether it did. A lockstep simulator republishes the state it waits at
        only while no command has reached it: after a restart, a command sent before DDS matched
        the new simulator's reader is never delivered (a volatile topic). The first answer of a
        time line is sent again at once when a reader has been matched to the command writer since:
        it cannot have had it, so it cannot step twice.
        """
        now = steady_clock()
        last = self._last_answer
        if last is None or last[0] != stamp_s:
            return False
        readers = self._pub.get_subscription_count() if self._answered == 1 else 0
        if now - last[1] < REANSWER_S and readers <= self._first_readers:
            return False
        self._first_readers = max(self._first_readers, readers)
        self._pub.publish(last[2])
        self._last_answer = (stamp_s, now, last[2])
        self._count["reanswered"] += 1
        return True

    def _on_time_jump(self, stamp_s: float) -> None:
        """Restart as on a fresh time line: the state's clock jumped back to ``stamp_s`` [s]."""
        self._count["time_jumps"] += 1
        self.get_logger().warning(
            f"joint_states clock jumped back from {self._last_stamp:.9f} s to {stamp_s:.9f} s (restarted "
            "simulator or replayed bag): adaptive state reset to gamma0, last stamp forgotten")
        self._controller.reset()
        self._last_stamp = self._first_stamp = None
        self._answered = 0
        self._pending, self._gap_since, self._hold = None, None, None
        self._wait_timer.cancel()

    def _serve(self) -> None:
        """Answer the pending state if a desired sample is available (or waiting is over)."""
        if self._pending is None:
            self._wait_timer.cancel()
            return
        stamp_s, values, start = self._pending
        if not self._reference(stamp_s, values):
            if self._wait_timer.is_canceled():
                self._wait_timer.reset()
            return
        self._pending = None
        self._wait_timer.cancel()
        self._command(stamp_s, values, start if self._gap_since is None else time.perf_counter())

    def _reference(self, stamp_s: float, values: Sequence[float]) -> bool:
        """Write the desired sample at ``stamp_s`` [s] (or, once waiting is over, the hold pose) into the period.

        Into the period's reference buffer (:attr:`ControlPeriod.reference`); False: wait.
        """
        reference = self._step.reference
        self._coverage = self._buffer.sample_into(stamp_s, reference)
        if self._coverage in COVERED:
            self._gap_since, self._hold = None, None
            return True
        now = steady_clock()
        if self._gap_since is None:
            self._gap_since = now
        if now - self._gap_since < self._wait_s:
            return False
        if self._hold is None:
            last = self._buffer.last_position()
            self._hold = np.array(values[:len(self._names)]) if last is None else last
            self.get_logger().warning(
                f"no desired sample for t = {stamp_s:.6f} s after {self._wait_s:g} s; holding "
                f"{'the current position' if last is None else 'the last desired position'} "
                f"{np.round(self._hold, 4).tolist()} rad")
        self._count["held"] += 1
        n = len(self._names)
        reference[:n], reference[n:] = self._hold, 0.0
        return True

    def _command(self, stamp_s: float, values: Sequence[float], start: float) -> None:
        """One period for the state (q then q̇ first in ``values``) stamped ``stamp_s`` [s]; publish its command.

        The period's reference is the one :meth:`_reference` wrote.
        """
        step = self._step
        step.measured(values)
        step()
        try:
            msg = self._encode(step.pressures)
        except MessageError as exc:
            self._count["bad_outputs"] += 1
            self._warn_limited("output", f"control law produced no valid command ({exc}); nothing sent, "
                                         "the valve side's watchdog will apply its safe state")
            if not np.all(np.isfinite(self._controller.gamma)):
                self._controller.reset()
            return
        self._pub.publish(msg)
        self._last_answer = (stamp_s, steady_clock(), msg)
        if not self._answered:  # the first answer of a time line: a reader matched later never had it
            self._first_readers = self._pub.get_subscription_count()
        elapsed = time.perf_counter() - start
        self._compute.append(elapsed)
        self._count["commands"] += 1
        self._answered += 1
        self._count["clipped"] += step.clipped
        saturation = step.saturation.tolist()
        if any(saturation):
            self._saturated = [count + (s != 0.0) for count, s in zip(self._saturated, saturation)]
        self._loop_peak = list(map(max, self._loop_peak, step.loop_gain.tolist()))
        self._count["overruns"] += int(elapsed > self._period)
        self._stepped = True

    def _on_diagnostics(self) -> None:
        """Report on ``/diagnostics`` (every DIAGNOSTICS_PERIOD_S); prune the trajectory buffer to the newest state."""
        if self._last_stamp is not None:
            self._buffer.prune(self._last_stamp)  # housekeeping, not per period: history is only kept longer
        values: dict[str, Any] = {"controller": self._controller.name, "adaptation": self._controller.adaptation.kind,
                                  "coverage": self._coverage.value,
                                  "waiting": self._pending is not None, "holding": self._hold is not None,
                                  **self._count}
        if self._compute:
            c = np.asarray(self._compute) * 1e6
            values.update(compute_mean_us=float(c.mean()), compute_max_us=float(c.max()))
        self._compute = []
        end = self._buffer.end_s
        if end is not None and self._last_stamp is not None:
            values["lookahead_s"] = end - self._last_stamp
        if self._first_stamp is not None:  # one state per period: the periods the stamps span
            periods = round((self._last_stamp - self._first_stamp) / self._period) + 1
            values["answered_fraction"] = self._answered / periods
        chatter = False
        if self._stepped:  # the last period's values, and γ as it advanced
            step = self._step
            for key, arr in (("e_rad", step.error), ("s_rad_s", step.surface),
                             ("gamma_rad_s2", self._controller.gamma), ("loop_gain", step.loop_gain)):
                for name, v in zip(self._names, np.ravel(arr)):
                    values[f"{key}[{name}]"] = float(v)
            caps = np.broadcast_to(self._controller.gamma_cap(self._period), (len(self._names),))
            for name, cap, peak in zip(self._names, caps, self._loop_peak):
                values[f"gamma_max_rad_s2[{name}]"] = float(cap)
                values[f"loop_gain_peak[{name}]"] = float(peak)
            chatter = bool(np.any(step.loop_gain > CHATTER_LOOP_GAIN) or max(self._loop_peak) > CHATTER_LOOP_GAIN)
            values["chatter_risk"] = chatter
        self._loop_peak = [0.0] * len(self._names)
        for name, count in zip(self._names, self._saturated):
            values[f"saturated_steps[{name}]"] = int(count)
        g = self._controller.gains
        bound = np.broadcast_to(fixed_time_bound(g.c1, g.c2, g.k1, g.k2), (len(self._names),))
        for name, t_max in zip(self._names, bound):
            values[f"fixed_time_bound_s[{name}]"] = float(t_max)  # eq 58 of the live gains
        level = Level.WARN if (self._hold is not None or self._count["overruns"] or chatter) else Level.OK
        if self._hold is not None:
            message = "holding position (no desired sample)"
        elif chatter:
            message = (f"tracking ({self._coverage.value}); chatter risk: T_s·(k + γ/φ_c) > "
                       f"{CHATTER_LOOP_GAIN:g}, raise the rate or φ_c"
                       + (", or bound γ (controller.adaptation: bounded)" if not self._controller.adaptation.bounded
                          else ""))
        else:
            message = f"tracking ({self._coverage.value})"
        self._pub_diag.publish(make_array(
            [make_status(f"{self.get_name()}: controller", level, message, values)],
            self.get_clock().now().to_msg()))

    def close(self) -> None:
        """Log the counters (the controller drives nothing itself)."""
        self.get_logger().info(f"stopped: {self._count}")


def main(args: Sequence[str] | None = None) -> int:
    """Console entry point ``controller_node`` (``ros2 run pam_controller controller_node``)."""
    return run_node(ControllerNode, "controller_node", args)


if __name__ == "__main__":
    sys.exit(main())
