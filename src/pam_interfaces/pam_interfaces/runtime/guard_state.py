"""The command guard's vocabulary.

Its states, the safe-state policy, the decision on one offered command, and its event counters
(:class:`~pam_interfaces.runtime.command_guard.CommandGuard`).

Pure Python + numpy: no rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

__all__ = ["Decision", "GuardState", "SafeState"]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


class GuardState(StrEnum):
    """What :meth:`CommandGuard.output` is currently returning."""

    OK = "ok"
    WATCHDOG = "watchdog"
    ESTOP = "estop"
    NO_COMMAND_YET = "no_command_yet"


class SafeState(StrEnum):
    """Policy for the pressures applied when there is no valid, fresh command."""

    HOLD = "hold"
    """P0 on every muscle: the arm stays stiff near its pressure-balanced pose."""
    VENT = "vent"
    """0 Pa gauge on every muscle: the arm goes limp and hangs (q = 0 is stable)."""


class Decision(NamedTuple):
    """The outcome of offering one command to the guard (immutable; a named tuple, built once per command).

    Attributes
    ----------
    accepted : bool
        True if the command is now the one in force (possibly clamped).
    command : numpy.ndarray of shape (n, 2), or None
        The command in force after this offer [Pa gauge]: the clamped new one if
        accepted, else the previous accepted one (``None`` if there is none).
        What is actually applied also depends on the state: see ``output()``.
    clamped : numpy.ndarray of bool, shape (n, 2)
        Which muscles were clamped: a read-only array the guard shares between the decisions with the same
        muscles clamped (all False where none was, or rejected).
    reason : str
        Empty if accepted unclamped; else why it was clamped or rejected.
    warn : bool
        True if the caller should log ``reason`` now (rate-limited per kind of
        event to one per ``warn_interval_s``).
    suppressed : int
        With ``warn``, how many similar warnings were suppressed since the last.
    """

    accepted: bool
    command: FloatArray | None
    clamped: BoolArray
    reason: str = ""
    warn: bool = False
    suppressed: int = 0

    @property
    def any_clamped(self) -> bool:
        """True if at least one muscle was clamped."""
        return bool(self.clamped.any())


@dataclass
class _Counters:
    accepted: int = 0
    rejected: int = 0
    clamped_commands: int = 0
    clamped_values: int = 0
    ignored_during_estop: int = 0
    watchdog_trips: int = 0
    estops: int = 0
    last_rejection: str = ""
