"""Adaptive backstepping fast terminal sliding-mode control (ABFTSMC).

Reference [30] of the paper, where this comparison controller is defined, is not at hand; this
is a reconstruction from the standard backstepping design with the paper's shared gains
("similar parameters set equally"), documented in docs/experiments.md:

    virtual velocity  α = q̇_d − c1 e − c2|e|^k2 sign(e)
    surface           s = q̇ − α = ė + c1 e + c2|e|^k2 sign(e)
    u = B_u⁻¹ [−F + q̈_d − c1 ė − c2 k2|e|^(k2−1) ė − e − k s − γ̂ tanh(s/φ_c)],   γ̂̇ = ρ|s|

The −e term cancels the cross term of V = ½eᵀe + ½sᵀs (+ adaptation) in the backstepping step.
"""
from __future__ import annotations

import numpy as np

from pam_model.geometry import FloatArray

from .sliding_mode import Reference, SlidingModeController


class ABFTSMC(SlidingModeController):
    """The comparison controller (reconstruction, see module docstring)."""

    name = "abftsmc"

    def surface(self, e: FloatArray, ed: FloatArray) -> FloatArray:
        """s = ė + c1 e + c2|e|^k2 sign e [rad/s]."""
        g = self.gains
        power, _ = self._power_terms(e)
        return ed + g.c1 * e + g.c2 * power

    def acceleration(self, e: FloatArray, ed: FloatArray, s: FloatArray, ref: Reference, gamma: FloatArray) -> FloatArray:
        """q̈_d − c1 ė − c2 k2|e|^(k2−1) ė − e − k s − γ̂ tanh(s/φ_c) [rad/s²]."""
        g = self.gains
        _, slope = self._power_terms(e)
        return ref.qdd - (g.c1 + g.c2 * slope) * ed - e - g.k * s - self._switching(s, gamma)
