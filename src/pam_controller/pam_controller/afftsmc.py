"""Adaptive fixed-time fast terminal sliding-mode control (AFFTSMC), eqs (39), (44)–(47).

    s  = ė + (c1|e|^k1 + c2|e|^k2) sign(e)                                 (39)
    u  = B_u⁻¹ [−F + q̈_d − (c1 k1|e|^(k1−1) + c2 k2|e|^(k2−1)) ė − k s − γ tanh(s/φ_c)]   (44–46)
    γ̇ = ρ|s|                                                              (47)

|e|^(k2−1) is singular at e = 0; it is replaced by (e² + ε²)^((k2−1)/2) with ε = ``e_reg``.
"""
from __future__ import annotations

from pam_model.geometry import FloatArray

from .sliding_mode import Reference, SlidingModeController


class AFFTSMC(SlidingModeController):
    """The paper's proposed controller."""

    name = "afftsmc"

    def surface(self, e: FloatArray, ed: FloatArray) -> FloatArray:
        """s = ė + c1|e|^k1 sign e + c2|e|^k2 sign e [rad/s]."""
        fast, _ = self._fast_terms(e)
        power, _ = self._power_terms(e)
        return ed + fast + self.gains.c2 * power

    def acceleration(self, e: FloatArray, ed: FloatArray, s: FloatArray, ref: Reference, gamma: FloatArray) -> FloatArray:
        """q̈_d − (c1 k1|e|^(k1−1) + c2 k2|e|^(k2−1)) ė − k s − γ tanh(s/φ_c) [rad/s²]."""
        g = self.gains
        _, fast_slope = self._fast_terms(e)
        _, slope = self._power_terms(e)
        return ref.qdd - (fast_slope + g.c2 * slope) * ed - g.k * s - self._switching(s, gamma)
