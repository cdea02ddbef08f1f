"""Kinematics of a braided muscle whose bladder stays pressed against an inextensible braid.

Notation (SI units): ``L`` rest length [m], ``R_o``/``R_i`` rest outer/inner bladder radius [m],
``alpha0`` rest braid angle measured from the hoop direction [rad], ``n`` braid turns,
``b`` thread length [m], stretch ``lam = l / L`` [-].

* thread inextensibility (eqs 9–11): ``L² + (2π R_o n)² = l² + (2π r_o n)² = b²``;
* incompressibility (I₃ = 1): ``R² = λ (r² − Φ)`` so ``Φ = r_o² − R_o²/λ`` and
  ``r_i² = r_o² − (R_o² − R_i²)/λ`` (the print has ``r_i`` where ``R_i`` belongs);
* pressure gain (eq 28): ``Γ = π r_o² − l²/(2π n²) = dV_inner/dl`` [m²].
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

#: Braid angle from the muscle axis at which the pressure gain Γ vanishes: atan(√2) ≈ 54.74°.
MAGIC_ANGLE = float(np.arctan(np.sqrt(2.0)))


@dataclass(frozen=True)
class Geometry:
    """Deformed geometry of a muscle at a given stretch; every field broadcasts like the stretch."""

    stretch: FloatArray
    """λ = l / L [-]."""
    length: FloatArray
    """Deformed length l [m]."""
    outer_radius_sq: FloatArray
    """r_o² [m²]."""
    inner_radius_sq: FloatArray
    """r_i² [m²]."""
    phi: FloatArray
    """Incompressibility constant Φ = r_o² − R_o²/λ [m²]."""
    pressure_gain: FloatArray
    """Γ = π r_o² − l²/(2π n²) [m²]; negative while the muscle can pull."""

    @property
    def outer_radius(self) -> FloatArray:
        """r_o [m]."""
        return np.sqrt(self.outer_radius_sq)

    @property
    def inner_radius(self) -> FloatArray:
        """r_i [m]."""
        return np.sqrt(self.inner_radius_sq)


def turns(length: ArrayLike, outer_radius: ArrayLike, braid_angle: ArrayLike) -> FloatArray:
    """Braid turns n = L / (2π R_o tan α0) (eq 10), α0 from the hoop direction [rad]."""
    return np.asarray(length) / (2.0 * np.pi * np.asarray(outer_radius) * np.tan(braid_angle))


def deformed(
    stretch: ArrayLike,
    length: ArrayLike,
    outer_radius: ArrayLike,
    wall: ArrayLike,
    n_turns: ArrayLike,
) -> Geometry:
    """Geometry at stretch λ for rest length L [m], rest outer radius R_o [m], wall factor and n braid turns.

    The wall factor is R_o² − R_i² [m²].
    """
    lam = np.asarray(stretch, dtype=float)
    ro0_sq = np.square(outer_radius)
    two_pi_n_sq = np.square(2.0 * np.pi * np.asarray(n_turns))
    # divisions as products with reciprocals, operation for operation as pam_model.kernel.arm (the same bits)
    per_tpn_sq, per_lam = 1.0 / two_pi_n_sq, 1.0 / lam
    ell = lam * length
    # b² − l² = L²(1 − λ²) + (2π n R_o)²  (eq 11), written to keep full precision near λ = 1
    ro_sq = (length**2 * (1.0 - lam * lam) + two_pi_n_sq * ro0_sq) * per_tpn_sq
    return Geometry(
        stretch=lam,
        length=ell,
        outer_radius_sq=ro_sq,
        inner_radius_sq=ro_sq - wall * per_lam,
        phi=ro_sq - ro0_sq * per_lam,
        pressure_gain=np.pi * ro_sq - 2.0 * np.pi * ell * ell * per_tpn_sq,
    )


def stretch_limits(
    length: float, outer_radius: float, inner_radius: float, n_turns: float
) -> tuple[float, float]:
    """Open interval of stretch in which the bladder geometry exists (r_i² > 0).

    ``λ r_i² (2π n)² = −L² λ³ + b² λ − (2π n)² (R_o² − R_i²)`` is a cubic in λ; the bladder
    exists between its two positive roots (for a zero-thickness wall: (0, b/L)).
    """
    two_pi_n_sq = (2.0 * np.pi * n_turns) ** 2
    b_sq = length**2 + two_pi_n_sq * outer_radius**2
    wall = outer_radius**2 - inner_radius**2
    if wall <= 0.0:
        return 0.0, float(np.sqrt(b_sq) / length)
    roots = np.roots([-(length**2), 0.0, b_sq, -two_pi_n_sq * wall])
    positive = np.sort(roots[(np.abs(roots.imag) < 1e-12) & (roots.real > 0)].real)
    return float(positive[0]), float(positive[-1])
