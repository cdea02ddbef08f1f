"""Buffer of streamed ``desired_trajectory`` samples, looked up by absolute ROS time.

A ``desired_trajectory`` message may be a whole plan or one segment of a stream. A
point's absolute time is ``header.stamp + time_from_start`` (a zero stamp means "on
receipt", the ROS convention). A new message takes over from its first point: older
buffered points before that time are kept, later ones are replaced. Lookups return
the exact point when the time is on the sample grid (within ``match_tol_s``), a
linear interpolation between the two neighbours otherwise.

Each point is stored as one row q_d, q̇_d, q̈_d (3n), so that :meth:`TrajectoryBuffer.sample_into`
copies an exact point into the caller's reference buffer in one step (the controller's per-period
lookup); :meth:`TrajectoryBuffer.sample` returns the same values as new arrays.

Pure Python + numpy (no rclpy), so the controller's lookup logic is testable alone.
Units: s, rad, rad/s, rad/s².
"""

from __future__ import annotations

from enum import StrEnum
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from pam_interfaces.layout import DesiredTrajectory

__all__ = ["COVERED", "Coverage", "DesiredSample", "TrajectoryBuffer"]

FloatArray = npt.NDArray[np.float64]


class Coverage(StrEnum):
    """How a lookup time relates to the buffered samples."""

    EXACT = "exact"
    """On a buffered point (within the match tolerance)."""
    INTERPOLATED = "interpolated"
    """Between two buffered points."""
    BEFORE = "before"
    """Before the first point: the plan has not started; its first pose is held."""
    AFTER = "after"
    """After the last point: the stream has not caught up (or the plan has ended)."""
    EMPTY = "empty"
    """Nothing buffered yet."""


COVERED = frozenset({Coverage.EXACT, Coverage.INTERPOLATED, Coverage.BEFORE})
"""The coverages that give a sample."""


class DesiredSample(NamedTuple):
    """q_d [rad], q̇_d [rad/s], q̈_d [rad/s²], each shape (n,), or ``None`` without coverage."""

    q: FloatArray
    qd: FloatArray
    qdd: FloatArray


class TrajectoryBuffer:
    """Desired samples by absolute time.

    Parameters
    ----------
    n_joints : int
        Number of joints n.
    keep_s : float, optional
        :meth:`prune` keeps this much history before the pruning time [s] (default 1).
    match_tol_s : float, optional
        A lookup within this distance of a point returns that point exactly [s]
        (default 1 µs: stamps are nanosecond integers, float sums differ by ~1 ns).
    """

    def __init__(self, n_joints: int, keep_s: float = 1.0, match_tol_s: float = 1e-6) -> None:
        self._n = n_joints
        self._keep = keep_s
        self._tol = match_tol_s
        self._t = np.empty(0)
        self._rows = np.empty((0, 3 * n_joints))  # per point: q_d, q̇_d, q̈_d
        self._next = 0  # the point a lookup tries first: the one after the last exact one (a stream's next period)

    def __len__(self) -> int:
        """Return the number of buffered points."""
        return int(self._t.size)

    @property
    def end_s(self) -> float | None:
        """Absolute time of the last buffered point [s], or None if empty."""
        return float(self._t[-1]) if self._t.size else None

    def last_position(self) -> FloatArray | None:
        """q_d of the last buffered point [rad], or None if empty."""
        return self._rows[-1, :self._n].copy() if self._t.size else None

    def add(self, desired: DesiredTrajectory, receipt_s: float) -> None:
        """Merge a validated message (``layout.unpack_desired``) received at ``receipt_s`` [s]."""
        start = desired.stamp_s if desired.stamp_s > 0 else receipt_s
        times = start + desired.t
        keep = self._t < times[0] - self._tol
        self._t = np.concatenate([self._t[keep], times])
        self._rows = np.concatenate([self._rows[keep], np.hstack([desired.q, desired.qd, desired.qdd])])

    def prune(self, now_s: float) -> None:
        """Drop points older than ``now_s − keep_s`` [s] (the one before that time is kept)."""
        t, oldest = self._t, now_s - self._keep
        if t.size < 2 or not t.item(1) < oldest:  # at most one point before that time: nothing to drop
            return
        cut = int(t.searchsorted(oldest)) - 1
        self._t, self._rows = t[cut:], self._rows[cut:]
        self._next = max(0, self._next - cut)

    def sample(self, t_s: float) -> tuple[DesiredSample | None, Coverage]:
        """Desired sample at absolute time ``t_s`` [s] and how it was obtained.

        Returns
        -------
        (DesiredSample or None, Coverage)
            A sample (new arrays) for the coverages of :data:`COVERED`: EXACT, INTERPOLATED and
            BEFORE (the first pose with zero velocity and acceleration); ``None`` for AFTER and EMPTY.
        """
        out = np.empty(3 * self._n)
        coverage = self.sample_into(t_s, out)
        return (DesiredSample(*out.reshape(3, self._n)) if coverage in COVERED else None), coverage

    def sample_into(self, t_s: float, out: FloatArray) -> Coverage:
        """Write the desired sample at ``t_s`` [s] into ``out`` (3n: q_d, q̇_d, q̈_d) and say how it was obtained.

        ``out`` is written for the coverages of :data:`COVERED` and left as it was for AFTER and EMPTY.
        The point after the last exact one is tried first; it is taken where it is the only point
        within ``match_tol_s`` of ``t_s``, which is the point the search finds.
        """
        t, tol = self._t, self._tol
        size = t.size
        if size == 0:
            return Coverage.EMPTY
        j = self._next
        if not (j < size and abs(t.item(j) - t_s) <= tol and (j == 0 or t.item(j - 1) < t_s - tol)
                and (j + 1 == size or t.item(j + 1) > t_s + tol)):
            i = int(t.searchsorted(t_s))  # the method: the np.searchsorted wrapper costs more than the search
            j = next((k for k in (i - 1, i) if 0 <= k < size and abs(t[k] - t_s) <= tol), None)
        if j is not None:
            out[:] = self._rows[j]
            self._next = j + 1
            return Coverage.EXACT
        if i == 0:
            out[:self._n] = self._rows[0, :self._n]
            out[self._n:] = 0.0
            return Coverage.BEFORE
        if i == size:
            return Coverage.AFTER
        w = (t_s - t[i - 1]) / (t[i] - t[i - 1])
        out[:] = (1.0 - w) * self._rows[i - 1] + w * self._rows[i]
        return Coverage.INTERPOLATED
