"""The valve-driver seam: validation, clamping, watchdog and e-stop latch.

:class:`CommandGuard` sits between ``pressure_commands`` and whatever applies
pressures (the simulated plant or real proportional valves). The simulator node
and the valve-driver node use it unchanged, so the safety behaviour tested here
in pure Python is the behaviour of the hardware path.

State machine (``state(now_s)``, highest priority first)::

    ESTOP           e-stop latched              -> output 0 Pa (vent) on every muscle
    NO_COMMAND_YET  nothing accepted since start/reset -> output the safe state
    WATCHDOG        last accepted command older than the timeout -> safe state
    OK              a fresh accepted command    -> output it (already clamped)

* ``estop()`` latches ESTOP; only ``reset()`` clears it, and after a reset the
  guard waits for a *new* command (NO_COMMAND_YET) rather than resuming a command
  from before the e-stop. Commands offered while latched are ignored (counted).
* A valid command (finite, right shape) is clamped element-wise to
  [P_min, P_max]; the muscles that were clamped are reported.
* A malformed command is rejected whole; the previous accepted command stays in
  force, and its age keeps growing, so a stream of garbage ends in WATCHDOG.
* The safe state is ``'hold'`` (P0 on every muscle) or ``'vent'`` (0 Pa).

Invariant: every output lies in [P_min, P_max] per muscle, except a vent output,
which is exactly 0 Pa (P_min >= 0 is required, so every output is in [0, P_max]).

Times are passed in by the caller (``now_s``, seconds of a steady/monotonic clock,
or of simulation time in lockstep mode), so the guard is deterministic and
testable; it never reads a clock itself. All methods are thread-safe.

Its states, decisions and counters are :mod:`pam_interfaces.runtime.guard_state`, its per-muscle
limits and their clamping :mod:`pam_interfaces.runtime.muscle_limits`. Pure Python + numpy: no rclpy.
"""

from __future__ import annotations

from collections.abc import Mapping
import math
import numbers
import threading
from typing import Any

import numpy as np
import numpy.typing as npt

from pam_interfaces.layout import MessageError, as_pressure_array
from pam_interfaces.runtime.guard_state import Decision, FloatArray, GuardState, SafeState, _Counters
from pam_interfaces.runtime.muscle_limits import MuscleLimits
from pam_interfaces.runtime.rate_limit import RateLimiter

__all__ = ["CommandGuard"]


def _check_time(now_s: float) -> float:
    """Return now_s as float; a non-finite time is a caller bug."""
    t = float(now_s)
    if not math.isfinite(t):
        raise ValueError(f"now_s must be finite, got {now_s!r}")
    return t


class CommandGuard:
    """Validate, clamp and supervise per-muscle pressure commands.

    Parameters
    ----------
    n_joints : int
        Number of joints n (>= 1, any integer type but bool); commands have shape
        (n, 2) or (2n,).
    p_min_pa, p_max_pa : float or array_like
        Per-muscle limits [Pa gauge]: a scalar, a (2,) (right, left) pair, or an
        (n, 2) / (2n,) array. Require 0 <= P_min <= P_max.
    p0_pa : float or array_like
        Per-muscle nominal pressure P0 [Pa gauge], P_min <= P0 <= P_max; output
        in the ``'hold'`` safe state.
    watchdog_timeout_s : float
        A command older than this (> 0) [s] is no longer applied.
    safe_state : {'hold', 'vent'} or SafeState, optional
        Output before the first command and on watchdog expiry (default 'hold').
    warn_interval_s : float, optional
        Minimum time between two warnings of the same kind [s] (finite, >= 0; default 1).

    Raises
    ------
    ValueError
        On inconsistent or non-finite limits, a non-positive timeout, an invalid warning
        interval or an unknown policy.
    """

    def __init__(
        self,
        n_joints: int,
        p_min_pa: float | npt.ArrayLike,
        p_max_pa: float | npt.ArrayLike,
        p0_pa: float | npt.ArrayLike,
        watchdog_timeout_s: float,
        safe_state: SafeState | str = SafeState.HOLD,
        warn_interval_s: float = 1.0,
    ) -> None:
        if isinstance(n_joints, bool) or not isinstance(n_joints, numbers.Integral) or n_joints < 1:
            raise ValueError(f"n_joints must be an integer >= 1, got {n_joints!r}")
        self._n = n_joints = int(n_joints)
        self._limits = MuscleLimits(n_joints, p_min_pa, p_max_pa, p0_pa)
        if not (math.isfinite(watchdog_timeout_s) and watchdog_timeout_s > 0):
            raise ValueError(
                f"watchdog_timeout_s must be finite and > 0, got {watchdog_timeout_s!r}"
            )
        self._timeout = float(watchdog_timeout_s)
        try:
            self._policy = SafeState(safe_state)
        except ValueError:
            raise ValueError(f"safe_state must be 'hold' or 'vent', got {safe_state!r}") from None
        if not (math.isfinite(warn_interval_s) and warn_interval_s >= 0):
            raise ValueError(f"warn_interval_s must be finite and >= 0, got {warn_interval_s!r}")
        self._warn_interval = float(warn_interval_s)
        self._limiters: dict[str, RateLimiter] = {}
        self._lock = threading.Lock()
        self._command: FloatArray | None = None
        self._t_command: float | None = None
        self._watchdog_latched_trip = False  # this expiry already counted in watchdog_trips
        self._estop = False
        self._estop_reason = ""
        self._c = _Counters()

    # ----------------------------------------------------------------- factory
    @classmethod
    def from_parameters(cls, n_joints: int, params: Mapping[str, Any]) -> CommandGuard:
        """Build a guard from schema parameter values (see :mod:`pam_interfaces.params`).

        Parameters
        ----------
        n_joints : int
        params : mapping
            Must contain ``p_min_pa``, ``p_max_pa``, ``p0_pa``,
            ``watchdog_timeout_s`` and ``safe_state``.
        """
        return cls(
            n_joints,
            params["p_min_pa"],
            params["p_max_pa"],
            params["p0_pa"],
            params["watchdog_timeout_s"],
            params["safe_state"],
        )

    # --------------------------------------------------------------- properties
    @property
    def n_joints(self) -> int:
        """Number of joints n."""
        return self._n

    @property
    def p_min(self) -> FloatArray:
        """Per-muscle lower limits, shape (n, 2) [Pa gauge] (copy)."""
        return self._limits.p_min.copy()

    @property
    def p_max(self) -> FloatArray:
        """Per-muscle upper limits, shape (n, 2) [Pa gauge] (copy)."""
        return self._limits.p_max.copy()

    @property
    def p0(self) -> FloatArray:
        """Per-muscle nominal pressures P0, shape (n, 2) [Pa gauge] (copy)."""
        return self._limits.p0.copy()

    @property
    def watchdog_timeout_s(self) -> float:
        """Watchdog timeout [s]."""
        return self._timeout

    @property
    def safe_state(self) -> SafeState:
        """The safe-state policy."""
        return self._policy

    @property
    def estopped(self) -> bool:
        """True while the e-stop latch is set."""
        with self._lock:
            return self._estop

    def safe_output(self) -> FloatArray:
        """Pressures of the safe state: P0 ('hold') or zeros ('vent'), shape (n, 2) [Pa]."""
        if self._policy is SafeState.HOLD:
            return self._limits.p0.copy()
        return np.zeros((self._n, 2), dtype=np.float64)

    # ------------------------------------------------------------------ helpers
    def _warn(self, kind: str, now_s: float) -> tuple[bool, int]:
        limiter = self._limiters.get(kind)
        if limiter is None:
            limiter = self._limiters[kind] = RateLimiter(self._warn_interval)
        return limiter.check(now_s)

    def _finite_floats(self, values: Any) -> list[float] | None:
        """Return a tuple or list of 2n finite numbers as a list (a decoder's values), else None (checked in full)."""
        if type(values) not in (tuple, list) or len(values) != 2 * self._n:
            return None
        try:
            return list(values) if all(map(math.isfinite, values)) else None
        except (TypeError, OverflowError):  # not all numbers: as_pressure_array gives the error
            return None

    def _held(self) -> FloatArray | None:
        return None if self._command is None else self._command.copy()

    def _state_locked(self, now_s: float) -> GuardState:
        if self._estop:
            return GuardState.ESTOP
        if self._t_command is None:
            return GuardState.NO_COMMAND_YET
        if max(0.0, now_s - self._t_command) > self._timeout:
            if not self._watchdog_latched_trip:
                self._watchdog_latched_trip = True
                self._c.watchdog_trips += 1
            return GuardState.WATCHDOG
        return GuardState.OK

    def _reject_locked(self, reason: str, now_s: float) -> Decision:
        self._c.rejected += 1
        self._c.last_rejection = reason
        warn, suppressed = self._warn("rejected", now_s)
        return Decision(False, self._held(), self._limits.unclamped, reason, warn, suppressed)

    # ---------------------------------------------------------------------- API
    def offer(self, values: npt.ArrayLike, now_s: float) -> Decision:
        """Offer a new command.

        Parameters
        ----------
        values : array_like, shape (n, 2) or (2n,)
            Total pressures P0 + ΔP [Pa gauge], right then left per joint.
        now_s : float
            Receive time [s] on the caller's monotonic (or simulation) clock.

        Returns
        -------
        Decision
            Accepted (possibly clamped; the watchdog restarts) or rejected (the
            previous command stays in force and keeps ageing). While the e-stop is
            latched every command is ignored: ``accepted`` is False and it is
            counted as ``ignored_during_estop``, not as a rejection.
        """
        t = _check_time(now_s)
        with self._lock:
            if self._estop:
                self._c.ignored_during_estop += 1
                warn, suppressed = self._warn("estop", t)
                return Decision(
                    False,
                    self._held(),
                    self._limits.unclamped,
                    "e-stop latched: command ignored until reset",
                    warn,
                    suppressed,
                )
            flat = self._finite_floats(values)
            if flat is None:
                try:
                    flat = as_pressure_array(values, self._n, "pressure command").ravel().tolist()
                except MessageError as exc:
                    return self._reject_locked(str(exc), t)
            self._t_command = t
            self._watchdog_latched_trip = False
            self._c.accepted += 1
            command, which = self._limits.clamp(flat)
            self._command = command
            if not which:
                return Decision(True, command.copy(), self._limits.unclamped)
            clamped, reason = self._limits.report(which)
            self._c.clamped_commands += 1
            self._c.clamped_values += len(which)
            warn, suppressed = self._warn("clamped", t)
            return Decision(True, command.copy(), clamped, reason, warn, suppressed)

    def reject(self, reason: str, now_s: float) -> Decision:
        """Record a command that was malformed before it reached the guard.

        Use this when unpacking the message already failed (e.g.
        :class:`~pam_interfaces.layout.MessageError` from ``unpack_pressures``) so
        that the guard's counters and rate-limited warnings cover every bad input.

        Parameters
        ----------
        reason : str
            Why the message was rejected (shown in diagnostics).
        now_s : float
            Receive time [s].

        Returns
        -------
        Decision
            Always rejected; the previous command stays in force.
        """
        t = _check_time(now_s)
        with self._lock:
            return self._reject_locked(reason, t)

    def output(self, now_s: float) -> FloatArray:
        """Return the pressures to apply now.

        Parameters
        ----------
        now_s : float
            Current time [s] on the same clock as ``offer``.

        Returns
        -------
        numpy.ndarray, shape (n, 2)
            [Pa gauge]: zeros if e-stopped; the safe state if no command has been
            accepted since start/reset or the last one is older than the timeout;
            else the last accepted (clamped) command. A new array each call.
        """
        t = _check_time(now_s)
        with self._lock:
            state = self._state_locked(t)
            if state is GuardState.ESTOP:
                return np.zeros((self._n, 2), dtype=np.float64)
            if state is GuardState.OK:
                assert self._command is not None
                return self._command.copy()
            return self.safe_output()

    def state(self, now_s: float) -> GuardState:
        """Return the current :class:`GuardState` (see the module docstring)."""
        t = _check_time(now_s)
        with self._lock:
            return self._state_locked(t)

    def estop(self, reason: str = "e-stop requested") -> None:
        """Latch the e-stop: vent every muscle until :meth:`reset`.

        Parameters
        ----------
        reason : str, optional
            Shown in ``status()['estop_reason']``. Calling ``estop`` while latched
            keeps the first reason.
        """
        with self._lock:
            if not self._estop:
                self._estop = True
                self._estop_reason = reason
                self._c.estops += 1

    def reset(self) -> bool:
        """Clear the e-stop latch.

        The command from before the e-stop is discarded: the guard returns to
        NO_COMMAND_YET (safe-state output) until a new command is accepted.

        Returns
        -------
        bool
            True if an e-stop was cleared, False if none was latched (then nothing
            changes, and in particular the current command stays in force).
        """
        with self._lock:
            if not self._estop:
                return False
            self._estop = False
            self._estop_reason = ""
            self._command = None
            self._t_command = None
            self._watchdog_latched_trip = False
            return True

    def status(self, now_s: float) -> dict[str, Any]:
        """Return a snapshot for diagnostics.

        Parameters
        ----------
        now_s : float
            Current time [s] on the guard's clock.

        Returns
        -------
        dict
            ``state`` ('ok' | 'watchdog' | 'estop' | 'no_command_yet'),
            ``safe_state``, ``estop_reason``, ``accepted``, ``rejected``,
            ``clamped`` (commands with at least one clamped muscle),
            ``clamped_values``, ``ignored_during_estop``, ``watchdog_trips``,
            ``estops``, ``last_rejection``, ``last_command_age_s`` (float [s] or
            None), ``watchdog_timeout_s``, ``n_joints``. A watchdog expiry is
            counted in ``watchdog_trips`` when first observed by ``output``,
            ``state`` or ``status`` (a node calls ``output`` every tick).
        """
        t = _check_time(now_s)
        with self._lock:
            state = self._state_locked(t)
            age = None if self._t_command is None else max(0.0, t - self._t_command)
            c = self._c
            return {
                "state": state.value,
                "safe_state": self._policy.value,
                "estop_reason": self._estop_reason,
                "accepted": c.accepted,
                "rejected": c.rejected,
                "clamped": c.clamped_commands,
                "clamped_values": c.clamped_values,
                "ignored_during_estop": c.ignored_during_estop,
                "watchdog_trips": c.watchdog_trips,
                "estops": c.estops,
                "last_rejection": c.last_rejection,
                "last_command_age_s": age,
                "watchdog_timeout_s": self._timeout,
                "n_joints": self._n,
            }
