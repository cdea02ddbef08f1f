"""``builtin_interfaces`` Time and Duration ↔ float seconds [s], with the int32/nanosecond checks."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from pam_interfaces.layout.checks import MessageError, _msg
from pam_model import builds

if TYPE_CHECKING:  # pragma: no cover - typing only
    from builtin_interfaces.msg import Duration, Time

_NS_PER_S = 1_000_000_000
_INT32_MAX = 2**31 - 1
_INT32_MIN = -(2**31)

WIRE: Final = builds.installed_or_source("pam_interfaces.wire")
"""The fixed message layouts (:mod:`pam_interfaces.wire`) in the build that runs; it holds the stamp formula."""


def time_to_seconds(stamp: Any) -> float:
    """Convert a ``builtin_interfaces/Time`` to float seconds.

    Parameters
    ----------
    stamp : builtin_interfaces.msg.Time
        Anything with integer ``sec`` and ``nanosec`` attributes.

    Returns
    -------
    float
        ``sec + nanosec * 1e-9`` [s]. Float64 keeps ~0.1 µs resolution for stamps
        near the current epoch time and exact nanoseconds for simulation time.

    Raises
    ------
    MessageError
        If ``nanosec`` is not in [0, 1e9).
    """
    sec = int(stamp.sec)
    nanosec = int(stamp.nanosec)
    if not 0 <= nanosec < _NS_PER_S:
        raise MessageError(f"time stamp nanosec must be in [0, 1e9), got {nanosec}")
    return WIRE.seconds(sec, nanosec)


def duration_to_seconds(duration: Any) -> float:
    """Convert a ``builtin_interfaces/Duration`` to float seconds.

    Parameters
    ----------
    duration : builtin_interfaces.msg.Duration
        Anything with integer ``sec`` and ``nanosec`` attributes.

    Returns
    -------
    float
        ``sec + nanosec * 1e-9`` [s] (may be negative if ``sec`` is).

    Raises
    ------
    MessageError
        If ``nanosec`` is not in [0, 1e9).
    """
    return time_to_seconds(duration)


_MAX_NS = _INT32_MAX * _NS_PER_S + _NS_PER_S - 1
"""The largest stamp [ns] the message fields hold: 2^31 − 1 s + 999,999,999 ns."""


def _split_seconds(seconds: float, what: str) -> tuple[int, int]:
    """Split float seconds into (sec, nanosec) with 0 <= nanosec < 1e9 (floor semantics)."""
    if not math.isfinite(seconds):
        raise MessageError(f"{what} must be finite, got {seconds!r}")
    total_ns = round(seconds * _NS_PER_S)
    if total_ns > _MAX_NS and (seconds - math.ulp(seconds)) * _NS_PER_S < _MAX_NS:
        total_ns = _MAX_NS  # the float nearest the largest stamp (2^31 s − 1 ns rounds up to 2^31 s)
    sec, nanosec = divmod(total_ns, _NS_PER_S)
    if not _INT32_MIN <= sec <= _INT32_MAX:
        raise MessageError(f"{what} {seconds!r} s does not fit the int32 seconds field")
    return int(sec), int(nanosec)


def seconds_to_time(seconds: float) -> Time:
    """Convert float seconds to a ``builtin_interfaces/Time``.

    Parameters
    ----------
    seconds : float
        Non-negative time [s] (ROS time cannot be negative).

    Returns
    -------
    builtin_interfaces.msg.Time
        Rounded to the nearest nanosecond.

    Raises
    ------
    MessageError
        If ``seconds`` is negative, non-finite or beyond the int32 range.
    """
    if seconds < 0:
        raise MessageError(f"ROS time must be >= 0 s, got {seconds!r}")
    sec, nanosec = _split_seconds(float(seconds), "time")
    return _msg("builtin_interfaces.msg", "Time")(sec=sec, nanosec=nanosec)


def seconds_to_duration(seconds: float) -> Duration:
    """Convert float seconds to a ``builtin_interfaces/Duration``.

    Parameters
    ----------
    seconds : float
        Duration [s]; negative values are represented with a negative ``sec``
        and ``nanosec`` in [0, 1e9).

    Returns
    -------
    builtin_interfaces.msg.Duration

    Raises
    ------
    MessageError
        If ``seconds`` is non-finite or beyond the int32 range.
    """
    from builtin_interfaces.msg import Duration

    sec, nanosec = _split_seconds(float(seconds), "duration")
    return Duration(sec=sec, nanosec=nanosec)


def _stamp_to_msg(stamp: Any) -> Time:
    """Accept float seconds or a Time message; return a Time message."""
    if isinstance(stamp, (int, float, np.floating, np.integer)) and not isinstance(stamp, bool):
        return seconds_to_time(float(stamp))
    time_to_seconds(stamp)  # validates
    return stamp
