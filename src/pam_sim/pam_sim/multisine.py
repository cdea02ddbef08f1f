"""The multisine reference: a sum of sines per joint, faded in from rest, for identification runs.

    q_d,i(t) = offset_i + w(t) Σ_k a_ik sin(2π f_k t + φ_ik),   w(t) = s(min(t / T_f, 1)),
    s(x) = 10x³ − 15x⁴ + 6x⁵

Every joint shares the frequency grid f_k [Hz]; a joint that should not carry component k has
a_ik = 0 (``pam-arm excite`` gives each joint its own interleaved components, so the joints'
motions are uncorrelated). The quintic fade-in w starts the run from rest with a continuous
acceleration. Units: rad, rad/s, rad/s², Hz, s. Read from a ``trajectory`` section of type
``multisine`` by :func:`multisine_from_section`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, MutableMapping

import numpy as np

from pam_controller.sliding_mode import Reference
from pam_model.schema import ConfigError, excerpt, read_vector

FADE_S = 1.0
"""Default fade-in time T_f [s] of ``trajectory.fade_s``."""


@dataclass(frozen=True)
class Multisine:
    """The multisine of the module docstring.

    Parameters
    ----------
    frequency : array (K,)
        Component frequencies f_k [Hz], > 0.
    amplitude, phase : array (n, K)
        Amplitude a_ik [rad] and phase φ_ik [rad] of component k on joint i.
    offset : array (n,)
        Offset [rad].
    fade : float
        Fade-in time T_f [s] (0 = none).
    """

    frequency: Any
    amplitude: Any
    phase: Any
    offset: Any
    fade: float = FADE_S

    def __post_init__(self) -> None:
        f = np.atleast_1d(np.asarray(self.frequency, dtype=float))
        a = np.atleast_2d(np.asarray(self.amplitude, dtype=float))
        phase = np.broadcast_to(np.asarray(self.phase, dtype=float), a.shape).copy()
        offset = np.broadcast_to(np.asarray(self.offset, dtype=float), a.shape[:1]).copy()
        if f.ndim != 1 or a.shape[1:] != f.shape:
            raise ValueError(f"multisine amplitudes must have one column per frequency ({f.size}), got shape {a.shape}")
        values = (f, a, phase, offset, np.array([self.fade]))
        if not all(np.all(np.isfinite(v)) for v in values) or np.any(f <= 0.0) or self.fade < 0.0:
            raise ValueError("multisine frequencies must be finite and > 0, amplitudes, phases, offsets finite, "
                             "fade ≥ 0")
        for name, value in zip(("frequency", "amplitude", "phase", "offset"), (f, a, phase, offset)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "fade", float(self.fade))

    def _window(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(w, ẇ, ẅ) of the fade-in at the times t [s], each of t's shape."""
        if self.fade <= 0.0:
            return np.ones_like(t), np.zeros_like(t), np.zeros_like(t)
        x = np.clip(t / self.fade, 0.0, 1.0)  # from 1 on: w = 1, ẇ = ẅ = 0
        return (10 * x**3 - 15 * x**4 + 6 * x**5, (30 * x**2 - 60 * x**3 + 30 * x**4) / self.fade,
                (60 * x - 180 * x**2 + 120 * x**3) / self.fade**2)

    def path(self, t: Any) -> Reference:
        """Return the samples at the times t (K,) [s] at once: q_d, q̇_d, q̈_d each (K, n) (t a number: (n,))."""
        t = np.asarray(t, dtype=float)
        w = 2.0 * np.pi * self.frequency
        arg = w * t[..., None, None] + self.phase  # (..., n, K components)
        sin = np.sin(arg)
        s = np.sum(self.amplitude * sin, axis=-1)
        sd = np.sum(self.amplitude * w * np.cos(arg), axis=-1)
        sdd = -np.sum(self.amplitude * w**2 * sin, axis=-1)
        win, wd, wdd = (v[..., None] for v in self._window(t))
        return Reference(self.offset + win * s, wd * s + win * sd, wdd * s + 2.0 * wd * sd + win * sdd)

    def __call__(self, t: float) -> Reference:
        """Return the sample at t [s]."""
        return self.path(t)


def _rows(value: Any, n: int, k: int, where: str) -> np.ndarray:
    """Return an (n, k) matrix of finite numbers from a list of n rows (one number: every entry)."""
    if not isinstance(value, (list, tuple)):
        return np.full((n, k), read_vector(value, 1, where)[0])
    if len(value) != n:
        raise ConfigError(f"{where}: expected {n} row(s) (one per joint) of {k} number(s), got {excerpt(value)}")
    return np.array([read_vector(row, k, f"{where}[{i}]") for i, row in enumerate(value)])


def multisine_from_section(data: MutableMapping[str, Any], n: int, where: str = "trajectory") -> Multisine:
    """Return a :class:`Multisine` from the keys of a ``multisine`` trajectory section, popped from ``data``.

    ``frequency_hz`` (K numbers), ``amplitude_rad`` and ``phase_rad`` (n rows of K; phase default 0),
    ``offset_rad`` (n, default 0) and ``fade_s`` (default :data:`FADE_S`); ConfigError naming the key.
    """
    freqs = data.pop("frequency_hz", None)
    if not isinstance(freqs, (list, tuple)) or not freqs:
        raise ConfigError(f"{where}.frequency_hz: expected a list of frequencies [Hz], got {excerpt(freqs)}")
    f = read_vector(freqs, len(freqs), f"{where}.frequency_hz")
    if "amplitude_rad" not in data:
        raise ConfigError(f"{where}.amplitude_rad: required for type multisine ({n} row(s) of {len(f)} amplitudes)")
    amplitude = _rows(data.pop("amplitude_rad"), n, len(f), f"{where}.amplitude_rad")
    phase = _rows(data.pop("phase_rad", 0.0), n, len(f), f"{where}.phase_rad")
    offset = read_vector(data.pop("offset_rad", 0.0), n, f"{where}.offset_rad")
    fade = read_vector(data.pop("fade_s", FADE_S), 1, f"{where}.fade_s")[0]
    try:
        return Multisine(f, amplitude, phase, offset, fade)
    except ValueError as exc:
        raise ConfigError(f"{where}: {exc}") from None
