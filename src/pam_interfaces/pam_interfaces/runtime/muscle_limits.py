"""Per-muscle pressure limits of the command guard: validated once, then clamping on floats.

:class:`MuscleLimits` holds P_min ≤ P0 ≤ P_max [Pa gauge] per muscle of n joints, right then left
per joint, and clamps a command's 2n values to them, naming the muscles it clamped
(:class:`~pam_interfaces.runtime.command_guard.CommandGuard`). Pure Python + numpy: no rclpy.
"""

from __future__ import annotations

import operator
from typing import Any

import numpy as np

from pam_interfaces.runtime.guard_state import BoolArray, FloatArray

__all__ = ["MuscleLimits"]


def _per_muscle(value: Any, n_joints: int, what: str) -> FloatArray:
    """Broadcast a scalar / (2,) / (n, 2) / (2n,) limit to a finite (n, 2) array."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 1 and arr.shape[0] == 2 * n_joints:
        arr = arr.reshape(n_joints, 2)
    try:
        out = np.array(np.broadcast_to(arr, (n_joints, 2)), dtype=np.float64)
    except ValueError:
        raise ValueError(
            f"{what} must be a scalar or broadcastable to ({n_joints}, 2), got shape {arr.shape}"
        ) from None
    if not np.isfinite(out).all():
        raise ValueError(f"{what} must be finite, got {value!r}")
    return out


class MuscleLimits:
    """P_min, P_max and P0 [Pa gauge] per muscle of ``n_joints`` joints, and clamping to [P_min, P_max].

    Parameters
    ----------
    n_joints : int
        Number of joints n (>= 1, checked by the caller).
    p_min_pa, p_max_pa, p0_pa : float or array_like
        A scalar, a (2,) (right, left) pair, or an (n, 2) / (2n,) array each; finite, with
        0 <= P_min <= P0 <= P_max per muscle.

    Raises
    ------
    ValueError
        On a shape that does not broadcast, a non-finite value or inconsistent limits.
    """

    def __init__(self, n_joints: int, p_min_pa: Any, p_max_pa: Any, p0_pa: Any) -> None:
        self.n = n_joints
        self.p_min = _per_muscle(p_min_pa, n_joints, "p_min_pa")
        self.p_max = _per_muscle(p_max_pa, n_joints, "p_max_pa")
        self.p0 = _per_muscle(p0_pa, n_joints, "p0_pa")
        if (self.p_min < 0).any():
            raise ValueError("p_min_pa must be >= 0 Pa gauge (venting is 0 Pa)")
        if (self.p_min > self.p_max).any():
            raise ValueError("p_min_pa must be <= p_max_pa for every muscle")
        if ((self.p0 < self.p_min) | (self.p0 > self.p_max)).any():
            raise ValueError("p0_pa must lie in [p_min_pa, p_max_pa] for every muscle")
        self._lo, self._hi = self.p_min.ravel().tolist(), self.p_max.ravel().tolist()  # per muscle, as floats
        self.unclamped: BoolArray = np.zeros((n_joints, 2), dtype=np.bool_)
        """The mask of a command that clamped nothing (read-only, shared by every such decision)."""
        self.unclamped.flags.writeable = False
        self._reports: dict[tuple[int, ...], tuple[BoolArray, str]] = {}  # muscles clamped -> mask, reason

    def clamp(self, flat: list[float]) -> tuple[FloatArray, tuple[int, ...]]:
        """Return (the command of the 2n finite values ``flat`` [Pa] clamped, as (n, 2); the muscles clamped)."""
        lo, hi = self._lo, self._hi
        if all(map(operator.le, lo, flat)) and all(map(operator.le, flat, hi)):  # the usual case
            return np.array(flat, dtype=np.float64).reshape(self.n, 2), ()
        # np.clip's values (p_min ≤ p_max, values finite) on floats
        which = tuple(m for m, (v, low, high) in enumerate(zip(flat, lo, hi)) if v < low or v > high)
        command = np.array([low if v < low else high if v > high else v for v, low, high in zip(flat, lo, hi)],
                           dtype=np.float64).reshape(self.n, 2)
        return command, which

    def report(self, which: tuple[int, ...]) -> tuple[BoolArray, str]:
        """Return (the read-only (n, 2) mask, the reason) of a command clamped on the muscles ``which`` (kept)."""
        if which not in self._reports:
            mask = np.isin(np.arange(2 * self.n), which).reshape(self.n, 2)
            mask.flags.writeable = False
            where = ", ".join(f"joint {m // 2 + 1} {'right' if m % 2 == 0 else 'left'}" for m in which)
            self._reports[which] = (mask, f"clamped {len(which)} muscle pressure(s) to [P_min, P_max]: {where}")
        return self._reports[which]
