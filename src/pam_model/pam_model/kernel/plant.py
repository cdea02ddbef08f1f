# cython: language_level=3, boundscheck=False, wraparound=False, initializedcheck=False, cdivision=True, cpow=True
"""The true arm of one run on floats.

Derivative, RK4 hold, joint stops, valve and slack limits, pressure lag, mass factor and
disturbance (:class:`pam_sim.plant.Plant` is the numpy reference).

Part of :mod:`pam_model.kernel` (declared in ``plant.pxd``).
"""
import cython

if cython.compiled:
    from cython.cimports.libc.math import NAN, sin
else:
    from math import nan as NAN
    from math import sin

    from .arm import Muscles

from .scalar import OutsideGeometry, check_sizes, vector, zeros


@cython.final
@cython.cclass
class Plant:
    """The true arm of :class:`pam_sim.plant.Plant` for one run.

    Derivative, RK4 hold, joint stops, valve and slack limits, pressure lag, mass factor and disturbance.
    x = [q (n), q̇ (n)[, P (2n)]]. :attr:`model` holds the model forces (:meth:`model_forces`) at the state
    the last :meth:`step` started from, or of the last :meth:`model_loads`.
    """

    def __init__(self, arm: Muscles, lag: float, bounds, factor: float, stops, domain, harmonic=None,
                 disturbance=None) -> None:
        """Set the plant's constants.

        ``bounds`` (p_lo, p_hi [Pa], f_lo [N]); ``stops``, ``domain``: lo (n) then hi (n) [rad];
        ``harmonic``: (a [N·m], ω [rad/s], φ) per joint of τ_d = a sin(ωt + φ), or a callable
        ``disturbance(t)`` -> n torques [N·m] (None for neither).
        """
        n = self.n = arm.n
        self.arm = arm
        self.nx = 4 * n if lag > 0.0 else 2 * n
        self.lag = lag
        self.p_lo, self.p_hi, self.f_lo = bounds
        self.factor = factor
        self.stops, self.domain = vector(stops), vector(domain)
        self.harmonic = vector(harmonic if harmonic is not None else [])
        self.disturbance = disturbance
        self.qs, self.bias, self.rhs, self.dist = zeros(n), zeros(n), zeros(n), zeros(n)
        self.dist_t = NAN  # the t of dist (none yet)
        self.gains, self.offsets, self.press, self.force = zeros(2 * n), zeros(2 * n), zeros(2 * n), zeros(2 * n)
        self.model = zeros(2 * n)
        self.mass = zeros(n * n)
        self.k1, self.k2, self.k3, self.k4, self.y = (zeros(self.nx) for _ in range(5))

    @cython.cfunc
    @cython.exceptval(check=False)
    def pressures(self, x: cython.double[::1], command: cython.double[::1], out: cython.double[::1]) -> cython.int:
        """Write the 2n gauge pressures [Pa] acting at state x into ``out``.

        The lag state, else the held command, limited to what the valves hold (±inf in ideal mode).
        """
        m: cython.int
        n: cython.int = self.n
        for m in range(2 * n):
            out[m] = self.valve(x[2 * n + m] if self.lag > 0.0 else 0.0, command[m])
        return 0

    @cython.cfunc
    @cython.exceptval(check=False)
    def valve(self, state: cython.double, command: cython.double) -> cython.double:
        """Return the gauge pressure [Pa] acting in one muscle (:meth:`pressures`, per muscle, on floats).

        Its lag ``state`` (read only with a lag), else its held ``command``, limited to what the valves hold.
        """
        return clip(state if self.lag > 0.0 else command, self.p_lo, self.p_hi)

    @cython.cfunc
    @cython.exceptval(check=False)
    def model_forces(self, pressures: cython.double[::1], out: cython.double[::1]) -> cython.int:
        """Write the model forces E_p − Γ P [N] of the 2n muscles (before the slack floor) into ``out``.

        From :attr:`gains`, :attr:`offsets`.
        """
        m: cython.int
        for m in range(2 * self.n):
            out[m] = pulled(self.offsets[m], self.gains[m], pressures[m])
        return 0

    @cython.cfunc
    @cython.exceptval(-1, check=False)
    def model_loads(self, x: cython.double[::1], command: cython.double[::1]) -> cython.int:
        """Write the pressures [Pa] at x under ``command`` into :attr:`press`, the model forces into :attr:`model`.

        At the joint angles clipped to the stops, as the first stage of :meth:`step` (which leaves the same).
        """
        self.pressures(x, command, self.press)
        self.at_stops(x)
        self.arm.terms(self.qs, self.gains, self.offsets)
        self.model_forces(self.press, self.model)
        return 0

    @cython.cfunc
    @cython.exceptval(check=False)
    def forces(self, pressures: cython.double[::1], forces: cython.double[::1], tau: cython.double[::1]) -> cython.int:
        """Write muscle forces E_p − Γ P [N] into ``forces`` and joint torques (F_R − F_L) r_s [N·m] into ``tau``.

        Forces (:func:`pulled`, as :meth:`model_forces`) floored at the slack limit (−inf in ideal mode).
        """
        j: cython.int
        for j in range(self.n):
            f_r = pulled(self.offsets[2 * j], self.gains[2 * j], pressures[2 * j])
            f_l = pulled(self.offsets[2 * j + 1], self.gains[2 * j + 1], pressures[2 * j + 1])
            f_r = self.f_lo if f_r < self.f_lo else f_r
            f_l = self.f_lo if f_l < self.f_lo else f_l
            forces[2 * j], forces[2 * j + 1] = f_r, f_l
            tau[j] = (f_r - f_l) * self.arm.spool[j]
        return 0

    @cython.cfunc
    @cython.exceptval(check=False)
    def at_stops(self, x: cython.double[::1]) -> cython.int:
        """Joint angles of x clipped to the stops into :attr:`qs`."""
        j: cython.int
        for j in range(self.n):
            self.qs[j] = clip(x[j], self.stops[j], self.stops[self.n + j])
        return 0

    @cython.cfunc
    @cython.exceptval(-1, check=False)
    def derivative(self, t: cython.double, x: cython.double[::1], command: cython.double[::1],
                   pressures: cython.double[::1], out: cython.double[::1]) -> cython.int:
        """Write ẋ at t [s] for state x, held ``command`` and acting ``pressures`` [Pa] into ``out``.

        (f M) q̈ = τ + τ_d − f (C q̇ + G) solved as M q̈ = (τ + τ_d − f (C q̇ + G)) / f.
        """
        n: cython.int = self.n
        i: cython.int
        self.at_stops(x)
        self.arm.terms(self.qs, self.gains, self.offsets)
        self.arm.dynamics(self.qs, x, n, self.mass, self.bias)
        self.forces(pressures, self.force, self.rhs)
        self.torques(t)
        for i in range(n):
            out[i] = x[n + i]
            self.rhs[i] = ((self.rhs[i] + self.dist[i]) - self.factor * self.bias[i]) / self.factor
        solve(n, self.mass, self.rhs, out, n)
        if self.lag > 0.0:
            for i in range(2 * n):
                out[2 * n + i] = (clip(command[i], self.p_lo, self.p_hi) - x[2 * n + i]) / self.lag
        return 0

    @cython.cfunc
    @cython.exceptval(-1, check=False)
    def torques(self, t: cython.double) -> cython.int:
        """τ_d(t) [N·m] into :attr:`dist` (zeros without a disturbance).

        The harmonic one is kept for the last t (RK4's two midpoint stages share theirs).
        """
        i: cython.int
        if self.disturbance is not None:
            values = self.disturbance(t)
            for i in range(self.n):
                self.dist[i] = values[i]
        elif t != self.dist_t:
            for i in range(len(self.harmonic) // 3):
                self.dist[i] = self.harmonic[3 * i] * sin(self.harmonic[3 * i + 1] * t + self.harmonic[3 * i + 2])
            self.dist_t = t
        return 0

    @cython.cfunc
    @cython.exceptval(check=False)
    def contact(self, x: cython.double[::1]) -> cython.int:
        """Apply the stops' inelastic contact on x, in place: q onto [lo, hi], a q̇ pointing out → 0."""
        j: cython.int
        n: cython.int = self.n
        for j in range(n):
            if x[j] <= self.stops[j]:
                x[j] = self.stops[j]
                x[n + j] = 0.0 if x[n + j] < 0.0 else x[n + j]
            elif x[j] >= self.stops[n + j]:
                x[j] = self.stops[n + j]
                x[n + j] = 0.0 if x[n + j] > 0.0 else x[n + j]
        return 0

    @cython.cfunc
    @cython.exceptval(-1, check=False)
    def step(self, x: cython.double[::1], t: cython.double, command: cython.double[::1], period: cython.double,
             substeps: cython.int) -> cython.int:
        """Advance x by holding ``command`` [Pa] over [t, t + T_s), in place.

        ``substeps`` classical RK4 steps of T_s/substeps (:func:`pam_sim.plant.rk4`), each followed by
        :meth:`contact`; the first stage's model forces (those at x under ``command``) are left in :attr:`model`.
        """
        i: cython.int
        s: cython.int
        nx: cython.int = self.nx
        for i in range(self.n):
            if not self.domain[i] < x[i] < self.domain[self.n + i]:
                raise OutsideGeometry(f"joint angles {[x[j] for j in range(self.n)]} outside the model's domain")
        lagged: cython.bint = self.lag > 0.0
        self.pressures(x, command, self.press)  # without a lag, those of every stage
        dt = period / substeps
        half, sixth = 0.5 * dt, dt / 6.0
        for s in range(substeps):
            ts = t + s * dt
            if lagged:
                self.pressures(x, command, self.press)
            self.derivative(ts, x, command, self.press, self.k1)
            if s == 0:
                self.model_forces(self.press, self.model)
            for i in range(nx):
                self.y[i] = x[i] + half * self.k1[i]
            if lagged:
                self.pressures(self.y, command, self.press)
            self.derivative(ts + 0.5 * dt, self.y, command, self.press, self.k2)
            for i in range(nx):
                self.y[i] = x[i] + half * self.k2[i]
            if lagged:
                self.pressures(self.y, command, self.press)
            self.derivative(ts + 0.5 * dt, self.y, command, self.press, self.k3)
            for i in range(nx):
                self.y[i] = x[i] + dt * self.k3[i]
            if lagged:
                self.pressures(self.y, command, self.press)
            self.derivative(ts + dt, self.y, command, self.press, self.k4)
            for i in range(nx):
                x[i] = x[i] + sixth * (self.k1[i] + 2.0 * self.k2[i] + 2.0 * self.k3[i] + self.k4[i])
            self.contact(x)
        return 0

    def hold(self, x, t: float, command, period: float, substeps: int):
        """:meth:`step` on x (a float64 vector, advanced in place), which it returns."""
        self.step(x, t, command, period, substeps)
        return x

    def rate(self, t: float, x, command):
        """ẋ at t [s] for state x and held ``command`` [Pa] (:meth:`derivative`), a new buffer."""
        out = zeros(self.nx)
        self.pressures(x, command, self.press)
        self.derivative(t, x, command, self.press, out)
        return out

    def loads(self, x, command, pressures, forces, tau) -> None:
        """Write the 2n gauge pressures [Pa], 2n muscle forces [N] and n joint torques [N·m] acting at x.

        Under the held ``command`` (:meth:`pam_sim.plant.Plant.applied`), into the caller's buffers.
        """
        Held(self, x, command, pressures, forces, tau).loads()


@cython.final
@cython.cclass
class Held:
    """One run's plant on buffers its caller owns (the simulator's per-period path): no allocation per period.

    ``x`` (nx) the state, advanced in place; ``command`` (2n) the held pressures [Pa], written by the
    caller; ``pressures`` (2n) [Pa], ``forces`` (2n) [N] and ``tau`` (n) [N·m] written by :meth:`loads`.
    """

    def __init__(self, plant: Plant, x, command, pressures, forces, tau) -> None:
        """Bind the plant and the buffers (float64 vectors of the sizes above, else ValueError)."""
        n = plant.n
        check_sizes(f"the plant of {n} joints", {"x": (x, plant.nx), "command": (command, 2 * n),
                                                 "pressures": (pressures, 2 * n), "forces": (forces, 2 * n),
                                                 "tau": (tau, n)})
        self.plant, self.x, self.command = plant, x, command
        self.pressures, self.forces, self.tau = pressures, forces, tau
        self.start = zeros(plant.nx)

    @cython.ccall
    def hold(self, t: cython.double, period: cython.double, substeps: cython.int) -> cython.int:
        """Advance x over [t, t + ``period``) [s] under the command (:meth:`Plant.step`); returns 0.

        A step that raises leaves x as it was.
        """
        i: cython.int
        for i in range(self.plant.nx):
            self.start[i] = self.x[i]
        try:
            return self.plant.step(self.x, t, self.command, period, substeps)
        except ArithmeticError:
            for i in range(self.plant.nx):
                self.x[i] = self.start[i]
            raise

    @cython.ccall
    def loads(self) -> cython.int:
        """Write the pressures, forces and torques acting at x under the command (:meth:`Plant.loads`); returns 0."""
        self.plant.pressures(self.x, self.command, self.pressures)
        self.plant.at_stops(self.x)
        self.plant.arm.terms(self.plant.qs, self.plant.gains, self.plant.offsets)
        self.plant.forces(self.pressures, self.forces, self.tau)
        return 0


@cython.cfunc
@cython.exceptval(check=False)
def pulled(offset: cython.double, gain: cython.double, pressure: cython.double) -> cython.double:
    """E_p − Γ P [N]: a muscle's model force at gauge ``pressure`` [Pa], before the slack floor (inlined here)."""
    return offset - gain * pressure


@cython.cfunc
@cython.exceptval(check=False)
def clip(v: cython.double, lo: cython.double, hi: cython.double) -> cython.double:
    """Limit v to [lo, hi] (NaN stays NaN).

    The split clips with it too; the C compiler inlines it here, where it runs most (every RK4 stage).
    """
    return lo if v < lo else (hi if v > hi else v)


@cython.cfunc
@cython.exceptval(check=False)
def solve(n: cython.int, a: cython.double[::1], b: cython.double[::1], x: cython.double[::1],
          at: cython.int) -> cython.int:
    """Solve A x = b for x[at:at + n], A symmetric positive definite (n·n rows, the arm's M).

    Gaussian elimination without pivoting (stable for such matrices), A and b overwritten; here, where the
    C compiler inlines it into :meth:`Plant.derivative`.
    """
    c: cython.int
    r: cython.int
    k: cython.int
    f: cython.double
    s: cython.double
    for c in range(n - 1):
        for r in range(c + 1, n):
            f = a[r * n + c] / a[c * n + c]
            for k in range(c + 1, n):
                a[r * n + k] -= f * a[c * n + k]
            b[r] -= f * b[c]
    for r in range(n - 1, -1, -1):
        s = b[r]
        for k in range(r + 1, n):
            s -= a[r * n + k] * x[at + k]
        x[at + r] = s / a[r * n + r]
    return 0
