# cython: language_level=3, boundscheck=False, wraparound=False, initializedcheck=False, cdivision=True, cpow=True
"""The arm and its muscles on floats: Γ, E_p per muscle, M(q) and C q̇ + G.

Part of :mod:`pam_model.kernel` (declared in ``arm.pxd``); the numpy reference is
:mod:`pam_model.geometry`, :mod:`pam_model.force_models` and :mod:`pam_model.arm`, operation for operation.
"""
import cython

if cython.compiled:
    from cython.cimports.libc.math import M_PI as PI
    from cython.cimports.libc.math import cos, log, sin
else:
    from math import cos, log, sin
    from math import pi as PI

from .scalar import OutsideGeometry, vector, zeros

FORCE_MODELS = {"neo_hookean": 0, "gaylord": 1}
"""Force models with a float form here (:mod:`pam_model.force_models` holds their numpy form)."""
_WIDTH = cython.declare(cython.int, 16)
"""Constants per muscle in :attr:`Muscles.c` (see :meth:`Muscles.__init__`)."""


@cython.final
@cython.cclass
class Muscles:
    """One unbatched manipulator's arm (W, g·w, J) and muscles, as floats, with scratch buffers.

    Its controller and plant share it: :meth:`terms` and :meth:`dynamics` keep their last arguments and
    results and copy those for the same arguments (the plant's first RK4 stage at the state the law
    has just read), which computing them again would give bit for bit.
    """

    def __init__(self, n: int, model: int, spool, muscles, w, j, gw) -> None:
        """Set the arm's constants.

        ``muscles``: per muscle (stretch limits lo, hi, L, R_o², 2πn, ΔL0 of its joint, μ, ln Ψ, R_o² − R_i²);
        ``w``, ``j``, ``gw``: the arm's W (n·n rows), J and g·w (n each).
        """
        self.n = n
        self.model = model
        self.spool = vector(spool)
        c = []
        for m, (lo, hi, length, ro0_sq, two_pi_n, pre, mu, log_psi, wall) in enumerate(muscles):
            tpn_sq = two_pi_n * two_pi_n
            # joint, spool radius signed by its travel (λ = (L − ΔL0 ∓ q r_s)/L), geometry, limits, force model,
            # the reciprocals of L and (2πn)²
            c += [m // 2, (-1.0 if m % 2 == 0 else 1.0) * spool[m // 2], length - pre, length, length * length,
                  tpn_sq * ro0_sq, tpn_sq, ro0_sq, lo, hi, wall, 0.5 * log_psi, PI * mu, mu, 1.0 / length,
                  1.0 / tpn_sq]
        self.c = vector(c)
        self.diag = vector([w[r * n + r] + j[r] for r in range(n)])
        self.pairs = vector([v for r in range(n) for k in range(r + 1, n) for v in (r, k, w[r * n + k], w[k * n + r])])
        self.gw = vector(gw)
        self.th, self.om2, self.cor = zeros(n), zeros(n), zeros(n)
        self.work = zeros(10 * n)  # λ, 1/λ, 1/R_o², 1/R_i², φ per muscle between the passes of terms()
        self.kept_terms = zeros(5 * n)  # q, Γ, E_p of the last terms()
        self.kept_dynamics = zeros(n * n + 3 * n)  # q, q̇, M, C q̇ + G of the last dynamics()
        self.terms_kept = self.dynamics_kept = False

    @cython.cfunc
    @cython.exceptval(-1, check=False)
    def terms(self, q: cython.double[::1], gains: cython.double[::1], offsets: cython.double[::1]) -> cython.int:
        """Write (Γ [m²], E_p [N]) of every muscle at joint angles q [rad] into ``gains``, ``offsets``.

        Operation for operation as pam_model.geometry.deformed and pam_model.force_models.neo_hookean (the
        same bits), in three passes over the muscles: the geometry of each (its divisions independent of the
        other muscles'), the logarithms, the elastic forces; ``offsets`` holds R_o²/R_i², then its logarithm, on
        the way. Both take a division by a constant (L, (2πn)²) as a product with its reciprocal and invert λ,
        R_o² and R_i² once: four divisions a muscle. Only the order between muscles differs, which lets their
        division and libm latencies overlap.
        """
        m: cython.int
        b: cython.int
        w: cython.int
        n: cython.int = self.n
        two_pi: cython.double = 2.0 * PI  # formed first in 2π l²/(2π n)², as in pam_model.geometry.deformed
        if self.terms_kept and same(q, 0, self.kept_terms, 0, n):
            for m in range(2 * n):
                gains[m], offsets[m] = self.kept_terms[n + m], self.kept_terms[3 * n + m]
            return 0
        self.terms_kept = False
        for m in range(2 * n):
            b, w = m * _WIDTH, 5 * m
            lam = (self.c[b + 2] + q[cython.cast(cython.int, self.c[b])] * self.c[b + 1]) * self.c[b + 14]
            if not self.c[b + 8] < lam < self.c[b + 9]:
                raise OutsideGeometry(f"stretch {lam} outside ({self.c[b + 8]}, {self.c[b + 9]})")
            per_tpn_sq: cython.double = self.c[b + 15]
            ell = lam * self.c[b + 3]
            ro_sq = (self.c[b + 4] * (1.0 - lam * lam) + self.c[b + 5]) * per_tpn_sq
            gains[m] = PI * ro_sq - two_pi * ell * ell * per_tpn_sq
            per_lam = 1.0 / lam
            ri_sq = ro_sq - self.c[b + 10] * per_lam
            per_ri_sq = 1.0 / ri_sq
            self.work[w], self.work[w + 1], self.work[w + 2], self.work[w + 3] = lam, per_lam, 1.0 / ro_sq, per_ri_sq
            self.work[w + 4] = ro_sq - self.c[b + 7] * per_lam
            offsets[m] = ro_sq / ri_sq  # divided: exactly 1 for a zero wall (pam_model.force_models)
        if self.model == 0:  # neo-Hookean rubber (gaylord: none)
            for m in range(2 * n):
                offsets[m] = log(offsets[m])
            for m in range(2 * n):
                w = 5 * m
                offsets[m] = self.elastic(m * _WIDTH, self.work[w], self.work[w + 1], self.work[w + 2],
                                          self.work[w + 3], self.work[w + 4], gains[m], 0.5 * offsets[m])
        else:
            for m in range(2 * n):
                offsets[m] = 0.0
        for m in range(n):
            self.kept_terms[m] = q[m]
        for m in range(2 * n):
            self.kept_terms[n + m], self.kept_terms[3 * n + m] = gains[m], offsets[m]
        self.terms_kept = True
        return 0

    @cython.cfunc
    @cython.exceptval(check=False)
    def elastic(self, b: cython.int, lam: cython.double, per_lam: cython.double, per_ro_sq: cython.double,
                per_ri_sq: cython.double, phi: cython.double, gain: cython.double, rho: cython.double) -> cython.double:
        """E_p [N] of the muscle whose constants start at ``b`` (pam_model.force_models' formula).

        At stretch ``lam`` and its reciprocal, 1/R_o², 1/R_i² [1/m²], φ, Γ [m²] and ρ = ½ ln(R_o²/R_i²)
        (:meth:`terms`).
        """
        half_log_psi: cython.double = self.c[b + 11]
        pi_mu: cython.double = self.c[b + 12]
        contact = (self.c[b + 13] * per_lam) * (half_log_psi - rho + 0.5 * phi * (per_ri_sq - per_ro_sq))
        wall: cython.double = self.c[b + 10]
        axial = (pi_mu * phi * per_lam) * (rho - half_log_psi) + pi_mu * (lam * lam - per_lam) * wall * per_lam
        return gain * contact + axial

    @cython.cfunc
    @cython.exceptval(check=False)
    def dynamics(self, q: cython.double[::1], qd: cython.double[::1], at: cython.int, mass: cython.double[::1],
                 bias: cython.double[::1]) -> cython.int:
        """Write M(q) [kg·m²] (n·n rows) and C(q, q̇) q̇ + G(q) [N·m] into ``mass``, ``bias``.

        At q [rad] and q̇ = qd[at:at + n] [rad/s].
        """
        n: cython.int = self.n
        r: cython.int
        k: cython.int
        p: cython.int
        a: cython.double = 0.0
        v: cython.double = 0.0
        if self.dynamics_kept and same(q, 0, self.kept_dynamics, 0, n) and same(qd, at, self.kept_dynamics, n, n):
            for r in range(n * n):
                mass[r] = self.kept_dynamics[2 * n + r]
            for r in range(n):
                bias[r] = self.kept_dynamics[2 * n + n * n + r]
            return 0
        for r in range(n):
            a += q[r]
            v += qd[at + r]
            self.th[r] = a
            self.om2[r] = v * v
            self.cor[r] = 0.0
            for k in range(n):
                mass[r * n + k] = self.diag[r] if k == r else 0.0
        # absolute-angle terms M̃_rk = W_rk cos(θ_r − θ_k) (+ J_r on the diagonal) and the Coriolis
        # torque C̃_r = Σ_k W_rk sin(θ_r − θ_k) ω_k², one cos/sin per pair r < k
        for p in range(0, len(self.pairs), 4):
            r, k = cython.cast(cython.int, self.pairs[p]), cython.cast(cython.int, self.pairs[p + 1])
            d = self.th[r] - self.th[k]
            cd, sd = cos(d), sin(d)
            mass[r * n + k] = self.pairs[p + 2] * cd
            mass[k * n + r] = self.pairs[p + 3] * cd
            self.cor[r] += self.pairs[p + 2] * sd * self.om2[k]
            self.cor[k] += self.pairs[p + 3] * -sd * self.om2[r]
        # M = Sᵀ M̃ S and bias = (C̃ + G̃) S: suffix sums over rows, then over columns
        for k in range(n):
            a = 0.0
            for r in range(n - 1, -1, -1):
                a += mass[r * n + k]
                mass[r * n + k] = a
        for r in range(n):
            a = 0.0
            for k in range(n - 1, -1, -1):
                a += mass[r * n + k]
                mass[r * n + k] = a
        a = 0.0
        for r in range(n - 1, -1, -1):
            a += self.cor[r] + self.gw[r] * sin(self.th[r])
            bias[r] = a
        for r in range(n):  # q, q̇, M, bias
            self.kept_dynamics[r], self.kept_dynamics[n + r] = q[r], qd[at + r]
            self.kept_dynamics[2 * n + n * n + r] = bias[r]
        for r in range(n * n):
            self.kept_dynamics[2 * n + r] = mass[r]
        self.dynamics_kept = True
        return 0

    def evaluate(self, q, qd) -> tuple:
        """Return (Γ [m²], E_p [N] per muscle, M [kg·m²] as n·n rows, C q̇ + G [N·m]) at q [rad], q̇ [rad/s].

        New buffers (:meth:`terms`, :meth:`dynamics`).
        """
        n = self.n
        gains, offsets, mass, bias = zeros(2 * n), zeros(2 * n), zeros(n * n), zeros(n)
        self.terms(q, gains, offsets)
        self.dynamics(q, qd, 0, mass, bias)
        return gains, offsets, mass, bias


@cython.cfunc
@cython.inline
@cython.exceptval(check=False)
def same(a: cython.double[::1], i: cython.int, b: cython.double[::1], j: cython.int, count: cython.int) -> cython.bint:
    """Whether a[i:i + count] equals b[j:j + count] value for value (NaN equals nothing)."""
    k: cython.int
    for k in range(count):
        if not a[i + k] == b[j + k]:
            return False
    return True
