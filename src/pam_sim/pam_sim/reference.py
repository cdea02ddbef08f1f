"""Desired joint trajectories q_d(t) with their first two derivatives.

Each generator is a callable ``ref(t) -> Reference`` (q [rad], q̇ [rad/s], q̈ [rad/s²], each of
shape (n,)); the simulator and the trajectory node share them.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Protocol, Sequence

import numpy as np
from numpy.typing import ArrayLike

from pam_controller.sliding_mode import Reference
from pam_model import native
from pam_model.schema import ConfigError, Field, read_section, read_vector
from pam_sim.multisine import multisine_from_section


class ReferenceTrajectory(Protocol):
    """A desired trajectory: ``ref(t)`` for time t [s]."""

    def __call__(self, t: float) -> Reference: ...


def reference_path(reference: ReferenceTrajectory, t: np.ndarray) -> Reference:
    """q_d, q̇_d, q̈_d at the times t (K,) [s], each (K, n).

    At once where the generator has a ``path`` method (:class:`~pam_sim.multisine.Multisine`), else
    sample by sample.
    """
    path = getattr(reference, "path", None)
    if path is not None:
        return path(t)
    samples = [reference(ti) for ti in t]
    return Reference(*(np.array([s[j] for s in samples], dtype=float).reshape(len(t), -1) for j in range(3)))


def _vector(name: str, value: ArrayLike, n: int) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"trajectory parameter {name} must be finite, got {value!r}")
    return arr


@dataclass(frozen=True)
class Sinusoid:
    """q_d,i = offset_i + amplitude_i sin(ω_i t + phase_i); the paper's eq (59) is the default."""

    amplitude: Sequence[float] = (1.0, 0.25)
    frequency: Sequence[float] = (1.0, 2.0)
    """ω [rad/s]."""
    phase: Sequence[float] = (0.0, 0.0)
    offset: Sequence[float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        n = len(np.atleast_1d(self.amplitude))
        for name in ("amplitude", "frequency", "phase", "offset"):
            object.__setattr__(self, name, _vector(name, getattr(self, name), n))
        object.__setattr__(self, "_terms", native.kernel.vector(self.terms()))

    def terms(self) -> list[float]:
        """Return (a, ω, phase, offset) per joint as floats: the per-step kernel's form."""
        return np.stack([self.amplitude, self.frequency, self.phase, self.offset], axis=-1).ravel().tolist()

    def __call__(self, t: float) -> Reference:
        """Return the sample at t [s]: per joint offset + a sin(ωt + phase), a ω cos(…), −a ω² sin(…).

        As :func:`pam_model.kernel.loop.sinusoid`, which the kernel's sampled loop evaluates too.
        """
        n = len(self.amplitude)
        out = np.asarray(native.kernel.sinusoid_sample(self._terms, t))
        return Reference(out[:n], out[n:2 * n], out[2 * n:])

    def path(self, t: Any) -> Reference:
        """Return the samples at the times t (K,) [s], each (K, n): :meth:`__call__` at each time, bit for bit."""
        n, times = len(self.amplitude), np.ascontiguousarray(t, dtype=np.float64).ravel()
        table = np.asarray(native.kernel.sinusoid_table(self._terms, times)).reshape(times.size, 3, n)
        return Reference(*(table[:, j].copy() for j in range(3)))


@dataclass(frozen=True)
class Hold:
    """Constant position ``position`` [rad] (step to it at t = 0, then hold)."""

    position: Sequence[float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vector("position", self.position, len(np.atleast_1d(self.position))))

    def __call__(self, t: float) -> Reference:
        zero = np.zeros_like(self.position)
        return Reference(self.position.copy(), zero, zero.copy())


@dataclass(frozen=True)
class QuinticWaypoints:
    """Rest-to-rest quintic segments through ``points`` (k, n) [rad] at ``times`` (k,) [s].

    Velocity and acceleration are zero at every waypoint; before the first time the first
    point is held, after the last the last.
    """

    times: Sequence[float]
    points: Sequence[Sequence[float]]

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=float)
        points = np.atleast_2d(np.asarray(self.points, dtype=float))
        if times.ndim != 1 or len(times) < 2 or len(points) != len(times):
            raise ValueError("QuinticWaypoints needs ≥ 2 times and one point (row) per time")
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(points)) and np.all(np.diff(times) > 0)):
            raise ValueError("QuinticWaypoints times must be finite and strictly increasing, points finite")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "points", points)

    def __call__(self, t: float) -> Reference:
        times, points = self.times, self.points
        i = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2))
        span = times[i + 1] - times[i]
        x = float(np.clip((t - times[i]) / span, 0.0, 1.0))
        blend = 10 * x**3 - 15 * x**4 + 6 * x**5
        dblend = (30 * x**2 - 60 * x**3 + 30 * x**4) / span
        ddblend = (60 * x - 180 * x**2 + 120 * x**3) / span**2
        delta = points[i + 1] - points[i]
        return Reference(points[i] + blend * delta, dblend * delta, ddblend * delta)


REFERENCE_KINDS = ("sinusoid", "hold", "quintic", "multisine")
"""The one list of reference kinds (``trajectory.type``; the trajectory node's ``trajectory_type``)."""
TYPE_FIELD = Field(
    "type", "sinusoid", choices=REFERENCE_KINDS,
    description="Reference: 'sinusoid' (offset + amplitude·sin(frequency·t + phase) per joint), 'hold' "
                "(step to position_rad), 'quintic' (rest-to-rest quintic through points_rad at times_s) or "
                "'multisine' (sum of sines at frequency_hz, amplitude_rad/phase_rad per joint, faded in over "
                "fade_s; pam-arm excite)",
)


def reference_from_config(data: Mapping[str, Any] | None, n: int, where: str = "trajectory") -> ReferenceTrajectory:
    """Build a trajectory from a ``trajectory`` section (default: the paper's eq 59 for n = 2)."""
    data = dict(data or {})
    kind = read_section({"type": data.pop("type", TYPE_FIELD.default)}, (TYPE_FIELD,), where)["type"]

    def vec(key: str, default: Any) -> list[float]:
        return read_vector(data.pop(key, default), n, f"{where}.{key}")

    try:
        if kind == "sinusoid":
            paper = n == 2
            ref: ReferenceTrajectory = Sinusoid(
                vec("amplitude_rad", [1.0, 0.25] if paper else 0.5),
                vec("frequency_rad_s", [1.0, 2.0] if paper else 1.0),
                vec("phase_rad", 0.0),
                vec("offset_rad", 0.0),
            )
        elif kind == "hold":
            ref = Hold(vec("position_rad", 0.0))
        elif kind == "multisine":
            ref = multisine_from_section(data, n, where)
        else:
            ref = QuinticWaypoints(data.pop("times_s", None), data.pop("points_rad", None))
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from None
    if data:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(sorted(data))} for type {kind}")
    return ref
