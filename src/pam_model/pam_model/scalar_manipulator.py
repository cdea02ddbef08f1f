"""The muscle-driven arm on plain floats, for the per-step path of one arm (n ≈ 2–6).

Same formulas and units as :class:`pam_model.manipulator.PamManipulator` (stretch, geometry
of :func:`pam_model.geometry.deformed`, the force model's scalar form, H and V of eqs 35–38),
term for term in the same order, on Python floats: per-muscle lists run (right, left) per
joint, i.e. the row-major order of the numpy (n, 2) arrays. :meth:`ScalarManipulator.build`
returns None where this path does not apply (batched pre-contraction, a force model without
scalar form), and a stretch outside the geometric limits raises :class:`OutsideScalarPath`
so that callers fall back to the numpy path, which raises its own descriptive error.
"""
from __future__ import annotations

import math
from typing import Optional, Sequence

from .force_models import scalar_force_model
from .manipulator import SCALAR_FORM_KEY, PamManipulator
from .scalar_arm import ScalarArm


class OutsideScalarPath(ArithmeticError):
    """A state the scalar path does not evaluate (outside the geometry); use the numpy path."""


class ScalarManipulator:
    """Per-muscle constants of one unbatched :class:`PamManipulator` as Python floats."""

    def __init__(self, manipulator: PamManipulator) -> None:
        bank = manipulator.muscles
        self.n = manipulator.dof
        self.arm = ScalarArm(manipulator.arm)
        self.spool = manipulator.spool_radii.tolist()
        force = scalar_force_model(bank.force_model)
        pre = manipulator.pre_contractions.tolist()
        two_pi_n_sq = ((2.0 * math.pi * bank.turns) ** 2).ravel().tolist()
        length = bank.length.ravel().tolist()
        ro0_sq = (bank.outer_radius ** 2).ravel().tolist()
        # per muscle in (right, left) order per joint: joint index, spool radius with the sign of
        # its travel (λ = (L − ΔL0 ∓ q r_s)/L), constants of the geometry, the stretch limits and
        # the muscle's elastic force E_p(λ, r_o², r_i², Φ, Γ) with its constants bound
        self._muscles = [
            (m // 2, (-1.0 if m % 2 == 0 else 1.0) * self.spool[m // 2], length[m] - pre[m // 2], length[m],
             length[m] ** 2, two_pi_n_sq[m] * ro0_sq[m], two_pi_n_sq[m], ro0_sq[m], lo, hi, wall,
             force(mu, log_psi, wall))
            for m, (lo, hi, mu, wall, log_psi) in enumerate(zip(
                bank.stretch_min.ravel().tolist(), bank.stretch_max.ravel().tolist(),
                bank.shear_modulus.ravel().tolist(), bank.wall_area_factor.ravel().tolist(),
                bank.log_psi.ravel().tolist()))
        ]
        self._last_q: list[float] | None = None
        self._last: tuple[list[float], list[float]] = ([], [])

    @classmethod
    def build(cls, manipulator: PamManipulator) -> Optional["ScalarManipulator"]:
        """The scalar form of ``manipulator``, or None where it does not apply (see module doc).

        One instance per manipulator (kept on it), so that a controller and a plant on the same
        manipulator share the repeat of the sample state (:meth:`gain_and_offset`).
        """
        if manipulator.pre_contractions.ndim != 1 or scalar_force_model(manipulator.muscles.force_model) is None:
            return None
        kept = manipulator.__dict__.get(SCALAR_FORM_KEY)
        if kept is None:
            kept = cls(manipulator)
            object.__setattr__(manipulator, SCALAR_FORM_KEY, kept)
        return kept

    def gain_and_offset(self, q: Sequence[float]) -> tuple[list[float], list[float]]:
        """(Γ [m²], E_p [N]) of every muscle at joint angles q [rad], 2n values each (read-only:
        a repeat call at equal q returns the same lists, as :func:`pam_model.memo.repeat_memo`)."""
        q = list(q)
        if q == self._last_q:
            return self._last
        self._last = out = self._gain_and_offset(q)
        self._last_q = q
        return out

    def _gain_and_offset(self, q: Sequence[float]) -> tuple[list[float], list[float]]:
        """:meth:`gain_and_offset` evaluated afresh (the plant's RK4 stages, which never repeat)."""
        gains, offsets = [], []
        pi = math.pi
        two_pi = 2.0 * pi  # formed first in 2π l²/(2π n)², as in pam_model.geometry.deformed
        for j, signed_spool, free, length, length_sq, b_sq, tpn_sq, ro0_sq, lo, hi, wall, elastic in self._muscles:
            lam = (free + q[j] * signed_spool) / length
            if not lo < lam < hi:
                raise OutsideScalarPath(f"stretch {lam} outside ({lo}, {hi})")
            l = lam * length
            ro_sq = (length_sq * (1.0 - lam * lam) + b_sq) / tpn_sq
            gain = pi * ro_sq - two_pi * l * l / tpn_sq
            gains.append(gain)
            offsets.append(elastic(lam, ro_sq, ro_sq - wall / lam, ro_sq - ro0_sq / lam, gain))
        return gains, offsets

    def h_and_nu(self, gains: Sequence[float], offsets: Sequence[float], p0: Sequence[float]) -> tuple[list[float], list[float]]:
        """H [N·m] and the diagonal of V [N·m/Pa] per joint from :meth:`gain_and_offset` and the
        initial pressures ``p0`` [Pa gauge] (2n values, right then left per joint)."""
        h, nu = [], []
        for i, r in enumerate(self.spool):
            a, b = 2 * i, 2 * i + 1
            h.append(((offsets[a] - gains[a] * p0[a]) - (offsets[b] - gains[b] * p0[b])) * r)
            nu.append(-(gains[a] + gains[b]) * r)
        return h, nu
