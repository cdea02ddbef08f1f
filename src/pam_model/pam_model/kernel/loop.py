# cython: language_level=3, boundscheck=False, wraparound=False, initializedcheck=False, cdivision=True, cpow=True
"""The sampled-data loop of one arm on floats.

With its reference sinusoid and joint encoders, one control period and the continuous scheme's
right-hand side (:mod:`pam_sim.simulate` is the reference).

Part of :mod:`pam_model.kernel` (its cimports in ``loop.pxd``).
"""
import cython

if cython.compiled:
    from cython.cimports.libc.math import INFINITY, cos, fabs, rint, sin
    from cython.cimports.libc.math import M_PI as PI
else:
    from math import cos, fabs, sin
    from math import inf as INFINITY
    from math import pi as PI

    from .law import Law, Split
    from .plant import Plant

    def rint(v: float) -> float:
        """C rint: v rounded to the nearest whole number, halves to even (as np.round)."""
        return float(round(v)) if fabs(v) < INFINITY else v

from .scalar import check_sizes, vector, zeros

COMPILED: bool = cython.compiled
"""Whether the kernel runs compiled (its modules are built together or not at all, docs/native.md)."""


@cython.cfunc
@cython.exceptval(check=False)
def sinusoid(terms: cython.double[::1], t: cython.double, out: cython.double[::1]) -> cython.int:
    """Write the reference q = offset + a sin(ωt + φ), q̇ = a ω cos(…), q̈ = −a ω² sin(…) per joint.

    At t [s] from ``terms`` (a, ω, φ, offset per joint) into ``out`` (q, q̇, q̈: 3n).
    """
    i: cython.int
    n: cython.int = len(terms) // 4
    for i in range(n):
        a, w = terms[4 * i], terms[4 * i + 1]
        arg = w * t + terms[4 * i + 2]
        s = sin(arg)
        out[i] = terms[4 * i + 3] + a * s
        out[n + i] = a * w * cos(arg)
        out[2 * n + i] = -a * w * w * s
    return 0


def sinusoid_sample(terms, t: float, out=None):
    """(q [rad], q̇ [rad/s], q̈ [rad/s²]) of the sinusoid ``terms`` at t [s] as one 3n buffer (:func:`sinusoid`).

    Written into ``out`` where given (3n), else into a new buffer; returns it.
    """
    if out is None:
        out = zeros(3 * (len(terms) // 4))
    sinusoid(terms, t, out)
    return out


def sinusoid_table(terms: cython.double[::1], times: cython.double[::1]):
    """Return the sinusoid ``terms`` at each of ``times`` [s]: one 3n row (q, q̇, q̈) per time, in one new buffer.

    Row k holds :func:`sinusoid_sample` at ``times[k]``, bit for bit.
    """
    j: cython.int
    k: cython.Py_ssize_t
    m: cython.int = 3 * (len(terms) // 4)
    count: cython.Py_ssize_t = len(times)
    row: cython.double[::1] = zeros(m)
    table = zeros(m * count)
    rows: cython.double[::1] = table
    for k in range(count):
        sinusoid(terms, times[k], row)
        for j in range(m):
            rows[k * m + j] = row[j]
    return table


def record_width(n: int, nx: int) -> int:
    """Return the number of values per sample of :func:`run`'s record.

    x (nx), reference q, q̇, q̈ (3n), ΔP, e, s, loop gain (4n), γ (n), pressures and clipped flags (2n each),
    saturation signs (n), measured q, q̇ (2n), the plant's model forces E_p − Γ P [N] at x under the command
    (2n, before the slack floor: :meth:`Plant.model_forces`).
    """
    return nx + 17 * n


@cython.final
@cython.cclass
class Encoder:
    """Joint encoders of ``m`` channels (one arm's joints, or a batch's flattened).

    q quantised to 2π/counts [rad], q̇ the backward difference of successive quantised angles over the period,
    low-passed with time constant τ [s] (backward Euler, a = Δt/(τ + Δt); τ = 0: the plain
    difference); the first reading reports the initial velocity (:mod:`pam_sim.sensors`).
    """

    m = cython.declare(cython.int, visibility="readonly")
    quantum: cython.double
    tau: cython.double
    started: cython.bint
    previous: cython.double[::1]
    velocity: cython.double[::1]

    def __init__(self, counts: int, tau: float, qd0) -> None:
        """Set ``counts`` per revolution (> 0), ``tau`` [s] and the initial velocities q̇0 [rad/s] (m)."""
        self.quantum = 2.0 * PI / counts
        self.tau = tau
        self.started = False
        self.velocity = vector(qd0)
        self.m = len(self.velocity)
        self.previous = zeros(self.m)

    @cython.cfunc
    @cython.exceptval(check=False)
    def read(self, q: cython.double[::1], dt: cython.double, out: cython.double[::1]) -> cython.int:
        """Write measured q into out[:m] and q̇ into out[m:2m] for the true q[:m] [rad].

        ``dt`` [s] since the previous reading (the true velocity is not read: the encoders difference angles).
        """
        j: cython.int
        m: cython.int = self.m
        for j in range(m):
            measured = rint(q[j] / self.quantum) * self.quantum
            if self.started:
                difference = (measured - self.previous[j]) / dt
                self.velocity[j] = self.velocity[j] + dt / (self.tau + dt) * (difference - self.velocity[j])
            self.previous[j] = measured
            out[j], out[m + j] = measured, self.velocity[j]
        self.started = True
        return 0

    def joints(self, q, dt: float):
        """(measured q (m), measured q̇ (m)) as one 2m buffer for the true q [rad] (:meth:`read`)."""
        out = zeros(2 * self.m)
        self.read(q, dt, out)
        return out


@cython.ccall
def run(plant: Plant, law: Law, split: Split, x: cython.double[::1], gamma: cython.double[::1],
        table: cython.double[::1], dt: cython.double, samples: cython.int,
        substeps: cython.int, window: cython.double[::1], record: cython.double[::1],
        encoder: Encoder = None) -> cython.int:
    """Run the sampled-data loop (:func:`pam_sim.simulate.sampled_steps`) from state x and γ.

    Both advanced in place: per sample i at t = i·T_s the reference (row i of ``table``: q, q̇, q̈, n
    each; :func:`sinusoid_table` for a sinusoid), the measured q, q̇ (the ``encoder``'s reading, else
    the true ones), the law and the split on them, one row of ``record`` (:func:`record_width`), the
    γ update and the plant's hold (the last sample: its loads alone). With a ``window`` (lo (n), hi (n)
    [rad]) it stops before the first sample whose state is not finite or could leave the window within
    two samples, and returns its index; else returns ``samples``. A ``table`` or ``record`` too short
    for ``samples`` raises ValueError.
    """
    n: cython.int = law.n
    nx: cython.int = plant.nx
    width: cython.int = nx + 17 * n  # record_width
    i: cython.int
    j: cython.int
    row: cython.Py_ssize_t
    if len(table) < 3 * n * samples or len(record) < width * samples:
        raise ValueError(f"run of {samples} samples: the reference table needs {3 * n * samples} values (has "
                         f"{len(table)}), the record {width * samples} (has {len(record)})")
    ref: cython.double[::1] = zeros(3 * n)  # typed scratch: no buffer acquisition per sample
    out: cython.double[::1] = zeros(4 * n)
    alloc: cython.double[::1] = zeros(5 * n)
    seen: cython.double[::1] = zeros(2 * n)
    for i in range(samples):
        t = i * dt
        for j in range(3 * n):
            ref[j] = table[i * 3 * n + j]
        if len(window) > 0 and leaves(n, nx, x, gamma, window, 2.0 * dt):
            return i
        row = cython.cast(cython.Py_ssize_t, i) * width
        for j in range(nx):
            record[row + j] = x[j]
        for j in range(n):
            record[row + nx + 7 * n + j] = gamma[j]
        if encoder is None:
            for j in range(2 * n):
                seen[j] = x[j]
        else:
            encoder.read(x, dt, seen)
        period(law, split, seen, ref, gamma, dt, out, alloc)
        for j in range(3 * n):
            record[row + nx + j] = ref[j]
        for j in range(4 * n):
            record[row + nx + 3 * n + j] = out[j]
        for j in range(5 * n):
            record[row + nx + 8 * n + j] = alloc[j]
        for j in range(2 * n):
            record[row + nx + 13 * n + j] = seen[j]
        if i + 1 < samples:
            plant.step(x, t, alloc, dt, substeps)  # its first stage leaves the model forces at this sample
        else:
            plant.model_loads(x, alloc)
        for j in range(2 * n):
            record[row + nx + 15 * n + j] = plant.model[j]
    return samples


@cython.cfunc
@cython.exceptval(-1, check=False)
def period(law: Law, split: Split, x: cython.double[::1], ref: cython.double[::1], gamma: cython.double[::1],
           dt: cython.double, out: cython.double[::1], alloc: cython.double[::1]) -> cython.int:
    """Run one control period at state x.

    The law at γ into ``out`` (4n, :meth:`Law.control`), the split into ``alloc`` (5n, :meth:`Split.apply`),
    then γ advanced in place (:meth:`Law.advance`).
    """
    law.control(x, ref, gamma, dt, out)
    split.apply(law, out, alloc)
    law.advance(gamma, out, alloc, dt)
    return 0


@cython.final
@cython.cclass
class Period:
    """One control period of one arm (:func:`period`) on buffers its caller owns: no allocation per period.

    The caller writes q [rad], q̇ [rad/s] into ``x`` (2n) and the reference q, q̇, q̈ into ``ref`` (3n);
    :meth:`run` writes ΔP, e, s, loop gain into ``out`` (4n, :meth:`Law.control`), pressures, clipped flags
    and saturation signs into ``alloc`` (5n, :meth:`Split.apply`) and advances ``gamma`` (n) in place.
    """

    def __init__(self, law: Law, split: Split, x, ref, gamma, out, alloc) -> None:
        """Bind the law, the split and the buffers (float64 vectors of the sizes above, else ValueError)."""
        n = law.n
        check_sizes(f"the period of {n} joints", {"x": (x, 2 * n), "ref": (ref, 3 * n), "gamma": (gamma, n),
                                                  "out": (out, 4 * n), "alloc": (alloc, 5 * n)})
        self.law, self.split = law, split
        self.x, self.ref, self.gamma, self.out, self.alloc = x, ref, gamma, out, alloc

    @cython.ccall
    def run(self, dt: cython.double) -> cython.int:
        """Run the period of T_s = ``dt`` [s] on the bound buffers; returns 0."""
        return period(self.law, self.split, self.x, self.ref, self.gamma, dt, self.out, self.alloc)


@cython.cfunc
@cython.exceptval(check=False)
def leaves(n: cython.int, nx: cython.int, x: cython.double[::1], gamma: cython.double[::1],
           window: cython.double[::1], horizon: cython.double) -> cython.bint:
    """Whether x or γ is not finite or a joint could leave the window within ``horizon`` [s]."""
    j: cython.int
    for j in range(nx):
        if not fabs(x[j]) < INFINITY:
            return True
    for j in range(n):
        reach = horizon * fabs(x[n + j])
        if not (x[j] - reach > window[j] and x[j] + reach < window[n + j] and fabs(gamma[j]) < INFINITY):
            return True
    return False


def flow(plant: Plant, law: Law, split: Split, t: float, y, ref, period: float, out, alloc):
    """Return d[x, γ]/dt of the continuous scheme at t [s] for y = [x, γ] and the reference (3n).

    The law at y's γ, the split, the plant's derivative and γ̇ (:meth:`Law.rate`, 0 where γ has reached
    the γ_max of the output ``period`` [s]), a new buffer. ``out`` (4n) and ``alloc`` (5n) are the
    caller's scratch buffers for the law's outputs and the split's (overwritten).
    """
    j: cython.int
    n: cython.int = law.n
    nx: cython.int = plant.nx
    rate = zeros(nx + n)
    law.control(y, ref, y[nx:nx + n], 0.0, out)
    split.apply(law, out, alloc)
    plant.pressures(y, alloc, plant.press)
    plant.derivative(t, y, alloc, plant.press, rate)
    for j in range(n):
        rate[nx + j] = 0.0 if y[nx + j] >= law.cap(j, period) else law.rate(j, out[2 * n + j], alloc[4 * n + j])
    return rate
