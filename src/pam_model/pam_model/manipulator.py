"""A planar arm whose every joint is an antagonistic muscle pair: τ = H(q) + V(q) ΔP (eqs 35–38).

Arrays of per-muscle quantities have shape (..., n, 2) with muscle order (right, left);
units: q [rad], pressures [Pa gauge], forces [N], torques [N·m].
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Final, Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike

from .arm import PlanarArm
from .geometry import FloatArray
from .joint import AntagonisticJoint
from .memo import repeat_memo
from .muscle import Muscle

KERNEL_FORM_KEY: Final[str] = "_kernel_form"
"""Attribute under which :func:`pam_model.native.muscles` keeps a manipulator's kernel form on it
(not pickled)."""


@dataclass(frozen=True)
class PamManipulator:
    """``arm`` plus one :class:`AntagonisticJoint` per joint, all muscles evaluated as one bank.

    ``pre_contraction`` ΔL0 [m], shape (n,) or (..., n) for a batch of runs, replaces the
    joints' own values when given (see :meth:`with_pre_contraction`).
    """

    arm: PlanarArm
    joints: Sequence[AntagonisticJoint]
    pre_contraction: Optional[ArrayLike] = field(default=None, compare=False)

    def __post_init__(self) -> None:
        joints = tuple(self.joints)
        if len(joints) != self.arm.dof:
            raise ValueError(f"the arm has {self.arm.dof} joints but {len(joints)} joint actuators were given")
        object.__setattr__(self, "joints", joints)
        n = len(joints)
        bank = Muscle.stack([m for j in joints for m in (j.right, j.left)], (n, 2))
        object.__setattr__(self, "_bank", bank)
        object.__setattr__(self, "_spool", np.array([j.spool_radius for j in joints]))
        object.__setattr__(self, "_sign", np.array([-1.0, 1.0]))
        self._take_pre_contraction()

    def _take_pre_contraction(self) -> None:
        """Validate and keep ΔL0 in use: the ``pre_contraction`` field, else the joints' own."""
        joints, n = self.joints, len(self.joints)
        own = np.array([j.pre_contraction for j in joints], dtype=float)
        pre = own if self.pre_contraction is None else np.asarray(self.pre_contraction, dtype=float)
        shortest = np.array([min(j.right.length, j.left.length) for j in joints])
        if pre.shape[-1:] != (n,) or not np.all(np.isfinite(pre) & (pre >= 0.0) & (pre < shortest)):
            raise ValueError(f"pre_contraction must be (..., {n}) values in [0, muscle length) m, "
                             f"got {self.pre_contraction!r}")
        object.__setattr__(self, "_pre", pre)

    def _sharing_muscles(self, arm: PlanarArm, pre_contraction: Optional[ArrayLike]) -> "PamManipulator":
        """Return these muscles on ``arm`` with ``pre_contraction``, their bank reused.

        Building a bank solves for every muscle's geometric limits, the costly part of a manipulator;
        a fit or a batch that varies only the arm or ΔL0 builds it once.
        """
        if arm.dof != self.arm.dof:
            raise ValueError(f"the arm has {arm.dof} joints but {self.arm.dof} joint actuators were given")
        new = object.__new__(PamManipulator)
        for name in ("joints", "_bank", "_spool", "_sign"):
            object.__setattr__(new, name, self.__dict__[name])
        object.__setattr__(new, "arm", arm)
        object.__setattr__(new, "pre_contraction", pre_contraction)
        new._take_pre_contraction()
        return new

    def __getstate__(self) -> dict:
        """Pickled without the kernel form a per-step caller keeps on it (:func:`pam_model.native.muscles`).

        A copy in another process builds its own when first needed.
        """
        return {k: v for k, v in self.__dict__.items() if k != KERNEL_FORM_KEY}

    @classmethod
    def paper(cls) -> "PamManipulator":
        """Two-link arm of Table 2 with Table 1 muscles, r_s = 15 mm, ΔL0 = π r_s."""
        return cls(PlanarArm.paper(), (AntagonisticJoint(), AntagonisticJoint()))

    @property
    def dof(self) -> int:
        """Number of joints n."""
        return self.arm.dof

    @property
    def muscles(self) -> Muscle:
        """All muscles as one bank with parameter arrays of shape (n, 2)."""
        return self._bank

    @property
    def spool_radii(self) -> FloatArray:
        """r_s per joint [m], shape (n,)."""
        return self._spool

    @property
    def pre_contractions(self) -> FloatArray:
        """ΔL0 per joint [m] in use, shape (n,) or (..., n)."""
        return self._pre

    def with_arm(self, arm: PlanarArm) -> "PamManipulator":
        """Return the same actuators on another arm (e.g. with true instead of nominal masses)."""
        return self._sharing_muscles(arm, self.pre_contraction)

    def with_pre_contraction(self, pre_contraction: ArrayLike) -> "PamManipulator":
        """Return the same arm and muscles with ΔL0 [m] per joint, shape (n,) or (..., n) for a batch of runs."""
        return self._sharing_muscles(self.arm, pre_contraction)

    def stretches(self, q: ArrayLike) -> FloatArray:
        """Muscle stretches λ, shape (..., n, 2): (L − ΔL0 ∓ q r_s)/L."""
        travel = (np.asarray(q, dtype=float) * self._spool)[..., None] * self._sign
        length = self._bank.length
        return (length - self._pre[..., None] + travel) * (1.0 / length)  # as pam_model.kernel.arm: the same bits

    def joint_window(self, stretch_margin: float = 0.0) -> tuple[FloatArray, FloatArray]:
        """Joint angles (lo, hi) [rad], each (..., n): the model's domain shrunk by ``stretch_margin`` [-].

        There every muscle's stretch λ = (L − ΔL0 ∓ q r_s)/L stays ``stretch_margin`` inside its geometric
        limits (λ_min, λ_max); lo ≥ hi if nothing is left.
        """
        bank = self._bank
        rest = bank.length - self._pre[..., None]  # L − ΔL0, (..., n, 2)
        per_rad = (self._spool[:, None] * self._sign) / bank.length  # dλ/dq, (n, 2)
        ends = [((lam - rest / bank.length) / per_rad)
                for lam in (bank.stretch_min + stretch_margin, bank.stretch_max - stretch_margin)]
        return np.minimum(*ends).max(axis=-1), np.maximum(*ends).min(axis=-1)

    @repeat_memo
    def gain_and_offset(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(Γ [m²], E_p [N]) of every muscle at q, each of shape (..., n, 2).

        Read-only; a repeat call at the same q returns the same arrays.
        """
        return self._bank.gain_and_offset(self.stretches(q))

    def muscle_forces(self, q: ArrayLike, pressures: ArrayLike) -> FloatArray:
        """Model forces E_p − Γ P [N] of every muscle at gauge ``pressures`` (..., n, 2) [Pa]."""
        gain, offset = self.gain_and_offset(q)
        return offset - gain * np.asarray(pressures, dtype=float)

    def torque_from_forces(self, forces: ArrayLike) -> FloatArray:
        """Joint torques (F_R − F_L) r_s [N·m], shape (..., n), from forces (..., n, 2) [N]."""
        f = np.asarray(forces, dtype=float)
        return (f[..., 0] - f[..., 1]) * self._spool

    def h_and_nu(self, q: ArrayLike, p0: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """H(q) [N·m] and the diagonal of V(q) [N·m/Pa], each (..., n), for initial pressures p0 (n, 2) [Pa]."""
        gain, offset = self.gain_and_offset(q)
        held = offset - gain * np.asarray(p0, dtype=float)
        return self.torque_from_forces(held), -(gain[..., 0] + gain[..., 1]) * self._spool
