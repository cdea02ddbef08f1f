# cython: language_level=3, boundscheck=False, wraparound=False, initializedcheck=False, cdivision=True, cpow=True
"""The laws and the pressure split of one controller on floats.

AFFTSMC / ABFTSMC with the nominal inverse and the γ update (:mod:`pam_controller.sliding_mode`),
the symmetric and the constrained split (:mod:`pam_controller.allocation`).

Part of :mod:`pam_model.kernel` (declared in ``law.pxd``).
"""
import cython

if cython.compiled:
    from cython.cimports.libc.math import INFINITY, copysign, fabs, isnan, tanh
else:
    from math import copysign, fabs, isnan, tanh
    from math import inf as INFINITY

    from .arm import Muscles
    from .plant import clip

from .scalar import vector, zeros

SATURATION_TOL_NM = 1e-9
"""|shortfall| [N·m] below which a joint counts as unsaturated (rounding of the slack floor)."""
_TOL = cython.declare(cython.double, 1e-9)  # SATURATION_TOL_NM


@cython.final
@cython.cclass
class Law:
    """AFFTSMC / ABFTSMC of one unbatched controller (:class:`pam_controller.sliding_mode.SlidingModeController`).

    Surface, asked acceleration, nominal inverse u = V⁻¹(C q̇ + G − H + M a), the pressure split
    and the γ update. Units: e [rad], ė and s [rad/s], γ [rad/s²], ΔP [Pa].
    """

    def __init__(self, arm: Muscles, p0, gains, backstepping: bool, fast: bool, conditional: bool,
                 bounded: bool = False, loop_gain_max: float = 0.0, dead_zone: float = 0.0) -> None:
        """Set the law's constants.

        ``p0``: 2n pressures [Pa]; ``gains``: per joint (c1, c2, k1, k2, k, ρ, φ_c, e_reg);
        ``backstepping``: the asked q̈ carries −e (ABFTSMC); ``fast``: the c1 term is c1|e|^k1 sign e
        (else c1 e); ``conditional``: anti-windup holds γ against the saturation; ``bounded``: the
        bounded γ rule with L_max = ``loop_gain_max`` [-] and dead-zone ``dead_zone`` δ [boundary
        layers] (:mod:`pam_controller.adaptation`; else eq 47).
        """
        n = self.n = arm.n
        self.arm = arm
        self.p0 = vector(p0)
        # per joint, with the constants of the slopes hoisted (the same products, same order)
        self.g = vector([v for c1, c2, k1, k2, k, rho, phi_c, e_reg in gains
                         for v in (c1, c2, k1, k2, k, rho, phi_c, c1 * k1, k1 - 1.0, 0.5 * (k2 - 1.0), e_reg * e_reg)])
        self.backstepping, self.fast, self.conditional = backstepping, fast, conditional
        self.bounded, self.loop_gain_max = bounded, loop_gain_max
        self.width = vector([joint[6] * (dead_zone if bounded else 0.0) for joint in gains])  # δ φ_c
        self.gains, self.offsets = zeros(2 * n), zeros(2 * n)
        self.mass, self.bias, self.accel = zeros(n * n), zeros(n), zeros(n)

    @cython.cfunc
    @cython.exceptval(-1, check=False)
    def control(self, x: cython.double[::1], ref: cython.double[::1], gamma: cython.double[::1], dt: cython.double,
                out: cython.double[::1]) -> cython.int:
        """Write the law at q = x[:n], q̇ = x[n:2n], ``ref`` (q, q̇, q̈: 3n) and γ into ``out``.

        ``out``: ΔP, e, s, T_s·(k + γ/φ_c) (4n); leaves Γ, E_p at q in :attr:`gains`, :attr:`offsets`.
        """
        n: cython.int = self.n
        i: cython.int
        j: cython.int
        a: cython.int
        b: cython.int
        self.arm.terms(x, self.gains, self.offsets)
        self.arm.dynamics(x, x, n, self.mass, self.bias)
        for i in range(n):
            b = 11 * i
            c1, c2, k1, k2 = self.g[b], self.g[b + 1], self.g[b + 2], self.g[b + 3]
            k, phi_c = self.g[b + 4], self.g[b + 6]
            e = x[i] - ref[i]
            ed = x[n + i] - ref[n + i]
            abs_e = fabs(e)
            if self.fast:
                first = c1 * abs_e ** k1 * sign(e)
                first_slope = self.g[b + 7] * power(abs_e, self.g[b + 8])
            else:
                first, first_slope = c1 * e, c1
            s = ed + first + c2 * (abs_e ** k2 * sign(e))
            accel = ref[2 * n + i] - (first_slope + c2 * (k2 * power(e * e + self.g[b + 10], self.g[b + 9]))) * ed
            if self.backstepping:
                accel = accel - e
            self.accel[i] = accel - k * s - gamma[i] * tanh(s / phi_c)
            out[n + i], out[2 * n + i], out[3 * n + i] = e, s, dt * (k + gamma[i] / phi_c)
        for i in range(n):
            a = 2 * i
            r = self.arm.spool[i]
            h = ((self.offsets[a] - self.gains[a] * self.p0[a])
                 - (self.offsets[a + 1] - self.gains[a + 1] * self.p0[a + 1])) * r
            nu = -(self.gains[a] + self.gains[a + 1]) * r
            acc = 0.0
            for j in range(n):
                acc += self.mass[i * n + j] * self.accel[j]
            out[i] = (self.bias[i] - h + acc) / nu
        return 0

    @cython.cfunc
    @cython.exceptval(check=False)
    def cap(self, i: cython.int, dt: cython.double) -> cython.double:
        """Return γ_max = max(φ_c (L_max/T_s − k), 0) [rad/s²] of joint i at period ``dt`` = T_s [s].

        +inf for eq 47 or dt ≤ 0 (:meth:`pam_controller.adaptation.Adaptation.cap`).
        """
        if not self.bounded or dt <= 0.0:
            return INFINITY
        return greatest(self.g[11 * i + 6] * (self.loop_gain_max / dt - self.g[11 * i + 4]), 0.0)

    @cython.cfunc
    @cython.exceptval(check=False)
    def rate(self, i: cython.int, s: cython.double, saturation: cython.double) -> cython.double:
        """γ̇ [rad/s³] of joint i (:func:`gamma_rate` with its gains and dead-zone)."""
        return gamma_rate(self.g[11 * i + 5], s, self.width[i], saturation, self.conditional)

    @cython.cfunc
    @cython.exceptval(check=False)
    def advance(self, gamma: cython.double[::1], out: cython.double[::1], alloc: cython.double[::1],
                dt: cython.double) -> cython.int:
        """Advance γ ← min(γ + γ̇·T_s, γ_max) per joint in place (forward Euler projected onto the cap).

        Over one period (:meth:`rate`, :meth:`cap`), from the surface s in ``out`` (:meth:`control`)
        and the saturation signs in ``alloc`` (:meth:`Split.apply`).
        """
        i: cython.int
        n: cython.int = self.n
        for i in range(n):
            gamma[i] = least(gamma[i] + self.rate(i, out[2 * n + i], alloc[4 * n + i]) * dt, self.cap(i, dt))
        return 0

    def output(self, x, ref, gamma, dt: float):
        """(ΔP, e, s, loop gain) as one 4n buffer for state x, reference (3n) and γ (:meth:`control`)."""
        out = zeros(4 * self.n)
        self.control(x, ref, gamma, dt, out)
        return out

    def rates(self, surface, saturation, gamma, period: float):
        """Return γ̇ [rad/s³] per joint as a new buffer (:meth:`rate`).

        0 where γ [rad/s²] has reached the γ_max of ``period`` [s] (the continuous scheme's projection).
        """
        return vector([0.0 if gamma[i] >= self.cap(i, period) else self.rate(i, surface[i], saturation[i])
                       for i in range(self.n)])

    def caps(self, dt: float):
        """γ_max [rad/s²] per joint at period ``dt`` [s] as a new buffer (:meth:`cap`)."""
        return vector([self.cap(i, dt) for i in range(self.n)])


@cython.final
@cython.cclass
class Split:
    """The pressure split of one arm (:mod:`pam_controller.allocation`).

    Symmetric P0 ± ΔP clipped to [p_min, p_max] (eq 31), or the constrained split with the least pull F_min [N].
    """

    def __init__(self, constrained: bool, lo: float, hi: float, limited: bool, min_force: float) -> None:
        self.constrained, self.lo, self.hi, self.limited, self.min_force = constrained, lo, hi, limited, min_force

    @cython.cfunc
    @cython.exceptval(check=False)
    def apply(self, law: Law, dp: cython.double[::1], out: cython.double[::1]) -> cython.int:
        """Write pressures (2n), clipped flags (2n, 1.0 where changed) and saturation signs (n) into ``out``.

        ``out`` holds 5n values for ΔP per joint; the constrained split reads Γ, E_p from ``law``.
        """
        n: cython.int = law.n
        j: cython.int
        for j in range(n):
            d = dp[j]
            raw_r, raw_l = law.p0[2 * j] + d, law.p0[2 * j + 1] - d
            if self.constrained:
                self.joint(law, j, d, out)
            else:
                p_r, p_l = clip(raw_r, self.lo, self.hi), clip(raw_l, self.lo, self.hi)
                out[2 * j], out[2 * j + 1] = p_r, p_l
                out[4 * n + j] = sign((raw_r - p_r) - (raw_l - p_l)) if self.limited else 0.0
            out[2 * n + 2 * j] = 1.0 if out[2 * j] != raw_r else 0.0
            out[2 * n + 2 * j + 1] = 1.0 if out[2 * j + 1] != raw_l else 0.0
        return 0

    @cython.cfunc
    @cython.exceptval(check=False)
    def joint(self, law: Law, j: cython.int, dp: cython.double, out: cython.double[::1]) -> cython.int:
        """Write the constrained split of joint j (:mod:`pam_controller.allocation`, closed form).

        P_R, P_L into out[2j], out[2j + 1], the saturation sign of the shortfall into out[4n + j].
        """
        a: cython.int = 2 * j
        n: cython.int = law.n
        p_min, p_max = self.lo, self.hi
        e_r, e_l = law.offsets[a], law.offsets[a + 1]
        s_r, s_l = law.p0[a] + dp, law.p0[a + 1] - dp
        g_r, g_l = -law.gains[a], -law.gains[a + 1]
        if not (g_r > 0.0 and g_l > 0.0):  # a muscle past its pulling range: no exact-torque line
            out[a], out[a + 1] = least(greatest(s_r, p_min), p_max), least(greatest(s_l, p_min), p_max)
            out[4 * n + j] = -1.0 if dp < 0.0 else 1.0
            return 0
        a_r = least(greatest(p_min, (self.min_force - e_r) / g_r), p_max)
        a_l = least(greatest(p_min, (self.min_force - e_l) / g_l), p_max)
        t_lo = greatest((a_r - s_r) / g_l, (a_l - s_l) / g_r)
        t_hi = least((p_max - s_r) / g_l, (p_max - s_l) / g_r)
        if t_lo <= t_hi:
            t = least(greatest(0.0, t_lo), t_hi)
            p_r, p_l = (s_r, s_l) if t == 0.0 else (s_r + t * g_l, s_l + t * g_r)
        elif g_r * s_r - g_l * s_l > g_r * p_max - g_l * a_l:
            p_r, p_l = p_max, a_l
        else:
            p_r, p_l = a_r, p_max
        slack = greatest(-(e_r + g_r * p_r), 0.0) - greatest(-(e_l + g_l * p_l), 0.0)
        shortfall = law.arm.spool[j] * (((g_r * s_r - g_l * s_l) - (g_r * p_r - g_l * p_l)) - slack)
        out[a], out[a + 1] = p_r, p_l
        if isnan(shortfall):
            out[4 * n + j] = -1.0 if dp < 0.0 else 1.0
        else:
            out[4 * n + j] = copysign(1.0, shortfall) if fabs(shortfall) > _TOL else 0.0
        return 0

    def pressures(self, law: Law, dp):
        """(pressures, clipped, saturation) as one 5n buffer for ΔP per joint (:meth:`apply`)."""
        out = zeros(5 * law.n)
        self.apply(law, dp, out)
        return out


@cython.cfunc
@cython.inline
@cython.exceptval(check=False)
def power(base: cython.double, exponent: cython.double) -> cython.double:
    """Return base ** exponent for base ≥ 0, +inf at 0 ** (negative) (C pow; plain Python would raise)."""
    return INFINITY if base == 0.0 and exponent < 0.0 else base ** exponent


@cython.cfunc
@cython.inline
@cython.exceptval(check=False)
def greatest(a: cython.double, b: cython.double) -> cython.double:
    """Python's max(a, b): b only where b > a."""
    return b if b > a else a


@cython.cfunc
@cython.inline
@cython.exceptval(check=False)
def least(a: cython.double, b: cython.double) -> cython.double:
    """Python's min(a, b): b only where b < a."""
    return b if b < a else a


@cython.cfunc
@cython.inline
@cython.exceptval(check=False)
def sign(v: cython.double) -> cython.double:
    """np.sign of one float (NaN stays NaN)."""
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else v)


@cython.cfunc
@cython.inline
@cython.exceptval(check=False)
def gamma_rate(rho: cython.double, s: cython.double, width: cython.double, saturation: cython.double,
               conditional: cython.bint) -> cython.double:
    """Return γ̇ = ρ·max(|s| − w, 0) [rad/s³] with the dead-zone half-width w [rad/s].

    w = 0: ρ|s|, eq 47, bit for bit (:mod:`pam_controller.adaptation`); with ``conditional`` anti-windup 0
    where the ``saturation`` sign (+1 less torque than asked, −1 more) opposes sign(s).
    """
    return 0.0 if conditional and saturation * sign(s) < 0.0 else rho * greatest(fabs(s) - width, 0.0)
