"""Pacing of a pressure-applying node on the steady clock: periods due, catch-up, tick jitter.

The node calls :meth:`Pacer.due` at each pacing deadline (:meth:`Pacer.next_due_s`); the
pacer answers how many control periods to apply now. No rclpy, no clock of its own.
"""
from __future__ import annotations

import array
from typing import Final

import numpy as np

MAX_CATCH_UP: Final[int] = 10
"""Most periods applied in one late timer tick; beyond that they are counted as lost."""
JITTER_RANGE_US: Final[int] = 20_000
"""Deviations binned at 1 µs up to this [µs]; larger ones share the last bin (the maximum stays exact)."""
STALL_WARN_S: Final[float] = 0.2
"""Periods lost in one tick worth this much time [s] or more are a stall the node logs (:func:`stall_warning`)."""


class TickStats:
    """|tick interval − T_s| since pacing first started, in a 1 µs histogram, as jitter percentiles.

    A histogram rather than a window of samples: a tick costs one increment and a report one
    cumulative sum over the bins, where percentiles over a 65k-sample window took 3.7 ms per
    report on a loaded machine, inside the node's callbacks (a late tick at 1 kHz).

    Parameters
    ----------
    period_s : float
        Nominal tick period T_s [s].
    range_us : int, optional
        Deviations binned at 1 µs up to this [µs] (default :data:`JITTER_RANGE_US`).
    """

    def __init__(self, period_s: float, range_us: int = JITTER_RANGE_US) -> None:
        self._period = period_s
        self._counts = array.array("q", bytes(8 * (range_us + 1)))  # cheap to index, numpy views it
        self._top = range_us
        self._count = 0
        self._max_us = 0.0
        self._last: float | None = None

    def tick(self, now_s: float) -> None:
        """Record a tick at steady time ``now_s`` [s]."""
        if self._last is not None:
            dev_us = abs(now_s - self._last - self._period) * 1e6
            self._counts[min(round(dev_us), self._top)] += 1
            self._count += 1
            if dev_us > self._max_us:
                self._max_us = dev_us
        self._last = now_s

    def restart(self) -> None:
        """Forget the last tick (pacing stopped; the next interval would be meaningless)."""
        self._last = None

    def summary(self) -> dict[str, float | int | None]:
        """``ticks``, ``jitter_p50_us``, ``jitter_p99_us`` (nearest rank, 1 µs bins), ``jitter_max_us``."""
        if self._count == 0:
            return {"ticks": 0, "jitter_p50_us": None, "jitter_p99_us": None, "jitter_max_us": None}
        cumulative = np.cumsum(np.frombuffer(self._counts, dtype=np.int64))
        p50, p99 = np.searchsorted(cumulative, [0.5 * self._count, 0.99 * self._count])
        return {"ticks": self._count, "jitter_p50_us": float(p50), "jitter_p99_us": float(p99),
                "jitter_max_us": self._max_us}


class Pacer:
    """Control periods due on a steady clock since pacing started, with bounded catch-up.

    Parameters
    ----------
    period_s : float
        Control period T_s [s], > 0.
    max_catch_up : int, optional
        Most periods one tick may return (default :data:`MAX_CATCH_UP`).

    Attributes
    ----------
    late_ticks : int
        Ticks that found more than ``max_catch_up`` periods due.
    lost_periods : int
        Periods beyond the catch-up bound, never applied (time falls behind by them).
    last_lost : int
        Periods the last tick lost (0 for a tick within the catch-up bound).
    """

    def __init__(self, period_s: float, max_catch_up: int = MAX_CATCH_UP) -> None:
        if not period_s > 0.0:
            raise ValueError(f"period_s must be > 0 s, got {period_s!r}")
        self.period_s = float(period_s)
        self._max = max_catch_up
        self._origin = 0.0
        self._done = 0
        self.late_ticks = 0
        self.lost_periods = 0
        self.last_lost = 0
        self._ticks = TickStats(self.period_s)

    def start(self, now_s: float) -> None:
        """(Re)start pacing at steady time ``now_s`` [s]: periods are counted from here."""
        self._origin, self._done = now_s, 0
        self._ticks.restart()

    def next_due_s(self) -> float:
        """Steady time [s] at which the next period not yet returned by :meth:`due` is due."""
        return self._origin + (self._done + 1) * self.period_s

    def due(self, now_s: float) -> int:
        """Record a tick at steady time ``now_s`` [s] and return the periods to apply now.

        Returns
        -------
        int
            The whole periods elapsed since :meth:`start` not yet returned, at most
            ``max_catch_up``; the rest are counted in ``lost_periods`` and the count
            restarts at ``now_s``. The caller applies every period returned.
        """
        self._ticks.tick(now_s)
        # + 1e-9 period: a tick at next_due_s() counts its period despite the rounding of the division
        due = int((now_s - self._origin) / self.period_s + 1e-9) - self._done
        if due > self._max:
            self.late_ticks += 1
            self.last_lost = due - self._max
            self.lost_periods += self.last_lost
            self._origin, self._done = now_s, 0
            return self._max
        self.last_lost = 0
        self._done += due
        return due

    def summary(self) -> dict[str, float | int | None]:
        """``late_ticks``, ``lost_periods`` and the jitter of :meth:`TickStats.summary`."""
        return {"late_ticks": self.late_ticks, "lost_periods": self.lost_periods, **self._ticks.summary()}


def stall_warning(lost: int, period_s: float) -> str:
    """Return the log line of a tick that lost ``lost`` periods of ``period_s`` [s]; "" below :data:`STALL_WARN_S`.

    A loop held up this long is rarely the host alone here: a send that waits in Fast DDS's
    shared-memory port check (333 ms) for a participant without pam_arm's profile also does it
    (docs/interfaces.md, *ROS tools beside the nodes*).
    """
    held = lost * period_s
    if held < STALL_WARN_S:
        return ""
    return (f"the loop was held up {held:.2f} s ({lost} periods lost); a ROS tool that joined without "
            f"pam_arm's Fast DDS profile can do this: start tools after eval \"$(pam-arm env)\"")
