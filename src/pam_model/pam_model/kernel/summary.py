# cython: language_level=3, boundscheck=False, wraparound=False, initializedcheck=False, cdivision=True, cpow=True
"""The figures of one whole run on floats, from the record of :func:`pam_model.kernel.run`.

What :class:`pam_sim.studies.batch_result.MetricStream` (the numpy reference) draws from the signals
of a run, term for term in the same order and with numpy's summation order: trapezoid integrals,
times below zero and extrema, on the pressures and forces the plant applied at each sample.

Part of :mod:`pam_model.kernel` (declared in ``summary.pxd``).
"""
import cython

if cython.compiled:
    from cython.cimports.libc.math import M_PI as PI
    from cython.cimports.libc.math import fabs, sqrt
else:
    from math import fabs, sqrt
    from math import pi as PI

    from .plant import Plant

from .scalar import zeros

FIGURES = (("ise_deg2s", 1), ("energy_abs_pas", 1), ("energy_sq", 1), ("rms_dp_pa", 1), ("max_abs_dp_pa", 1),
           ("max_loop_gain", 1), ("min_pressure_pa", 2), ("seconds_below_zero_pressure", 2), ("min_force_n", 2),
           ("seconds_slack", 2), ("min_command_pa", 2), ("max_command_pa", 2), ("min_model_force_n", 2),
           ("seconds_clipped", 0))
"""The figures :func:`summarise` writes, in order, with their values per joint (1: n, 2: n·2 muscles, 0: one)."""
_DEGREES = cython.declare(cython.double, 180.0 / PI)
"""Degrees per radian (np.degrees multiplies by it)."""


def summary_width(n: int) -> int:
    """Return the number of values :func:`summarise` writes for an arm of n joints (:data:`FIGURES`)."""
    return sum(n * size if size else 1 for _, size in FIGURES)


@cython.cfunc
@cython.exceptval(check=False)
def highest(acc: cython.double, v: cython.double) -> cython.double:
    """np.maximum: the larger of acc and v, NaN if either is NaN."""
    return v if (v > acc or v != v) else acc


@cython.cfunc
@cython.exceptval(check=False)
def lowest(acc: cython.double, v: cython.double) -> cython.double:
    """np.minimum: the smaller of acc and v, NaN if either is NaN."""
    return v if (v < acc or v != v) else acc


@cython.cfunc
@cython.exceptval(check=False)
def pairwise(a: cython.double[::1], lo: cython.Py_ssize_t, count: cython.Py_ssize_t) -> cython.double:
    """Return the sum of a[lo:lo + count] in numpy's pairwise order (np.add.reduce of a contiguous 1-D array)."""
    i: cython.Py_ssize_t
    half: cython.Py_ssize_t
    res: cython.double = 0.0
    r0: cython.double
    r1: cython.double
    r2: cython.double
    r3: cython.double
    r4: cython.double
    r5: cython.double
    r6: cython.double
    r7: cython.double
    if count < 8:
        for i in range(count):
            res += a[lo + i]
        return res
    if count <= 128:
        r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
        r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
        i = 8
        while i < count - count % 8:
            r0 += a[lo + i]
            r1 += a[lo + i + 1]
            r2 += a[lo + i + 2]
            r3 += a[lo + i + 3]
            r4 += a[lo + i + 4]
            r5 += a[lo + i + 5]
            r6 += a[lo + i + 6]
            r7 += a[lo + i + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < count:
            res += a[lo + i]
            i += 1
        return res
    half = count // 2
    half -= half % 8
    return pairwise(a, lo, half) + pairwise(a, lo + half, count - half)


@cython.ccall
def summarise(plant: Plant, record: cython.double[:, ::1], dt: cython.double, out: cython.double[::1]) -> cython.int:
    """Write the :data:`FIGURES` of the samples of a :func:`~pam_model.kernel.run` record (one row each) into ``out``.

    Sample i (row i) at t = i·dt [s]; the applied pressures [Pa] and forces [N] are the plant's at each row's state
    under its command (:meth:`Plant.valve`; the row's model forces, which :func:`~pam_model.kernel.run` records,
    floored at the slack limit as :meth:`Plant.forces` floors them).
    ISE [deg²·s], ∫|ΔP| dt [Pa·s], ∫ΔP² dt [Pa²·s] and the times below zero [s] are trapezoid and left
    Riemann sums as np.diff(t) weights them.
    """
    samples: cython.Py_ssize_t = record.shape[0]
    n: cython.int = plant.n
    nx: cython.int = plant.nx
    i: cython.Py_ssize_t
    j: cython.int
    m: cython.int
    x: cython.double[::1] = zeros(nx)
    command: cython.double[::1] = zeros(2 * n)
    press: cython.double[::1] = zeros(2 * n)
    model: cython.double[::1] = zeros(2 * n)
    force: cython.double[::1] = zeros(2 * n)
    value: cython.double[::1] = zeros(3 * n)  # the integrands at this sample: (e [deg])², |ΔP|, ΔP²
    prev: cython.double[::1] = zeros(7 * n)  # those of the last sample (3n), its below-zero flags (2 × 2n)
    clipped: cython.double[::1] = zeros(samples)  # h·[any clipped] per interval, summed pairwise as numpy
    was_clipped: cython.double = 0.0
    any_clipped: cython.bint
    h: cython.double = 0.0
    t_prev: cython.double = 0.0
    for i in range(samples):
        t = cython.cast(cython.double, i) * dt
        h = t - t_prev
        for j in range(nx):
            x[j] = record[i, j]
        for m in range(2 * n):
            command[m] = record[i, nx + 8 * n + m]
            model[m] = record[i, nx + 15 * n + m]
            force[m] = plant.f_lo if model[m] < plant.f_lo else model[m]
            press[m] = plant.valve(x[2 * n + m] if nx > 2 * n else 0.0, command[m])
        for j in range(n):
            e = record[i, nx + 4 * n + j] * _DEGREES
            dp = record[i, nx + 3 * n + j]
            loop_gain = record[i, nx + 6 * n + j]
            value[j], value[n + j], value[2 * n + j] = e * e, fabs(dp), dp * dp
            out[4 * n + j] = fabs(dp) if i == 0 else highest(out[4 * n + j], fabs(dp))
            out[5 * n + j] = loop_gain if i == 0 else highest(out[5 * n + j], loop_gain)
        for j in range(3 * n):
            out[j] = 0.0 if i == 0 else out[j] + (0.5 * h) * (prev[j] + value[j])
            prev[j] = value[j]
        any_clipped = False
        for m in range(2 * n):
            any_clipped = any_clipped or record[i, nx + 10 * n + m] != 0.0
            if i == 0:
                out[6 * n + m], out[10 * n + m], out[14 * n + m] = press[m], force[m], command[m]
                out[16 * n + m], out[18 * n + m] = command[m], model[m]
                out[8 * n + m], out[12 * n + m] = 0.0, 0.0
            else:
                out[6 * n + m] = lowest(out[6 * n + m], press[m])
                out[10 * n + m] = lowest(out[10 * n + m], force[m])
                out[14 * n + m] = lowest(out[14 * n + m], command[m])
                out[16 * n + m] = highest(out[16 * n + m], command[m])
                out[18 * n + m] = lowest(out[18 * n + m], model[m])
                out[8 * n + m] += h * prev[3 * n + m]
                out[12 * n + m] += h * prev[5 * n + m]
            prev[3 * n + m] = 1.0 if press[m] < 0.0 else 0.0
            prev[5 * n + m] = 1.0 if force[m] < 0.0 else 0.0
        if i > 0:
            clipped[i - 1] = h * was_clipped
        was_clipped = 1.0 if any_clipped else 0.0
        t_prev = t
    for j in range(n):
        out[3 * n + j] = sqrt(out[2 * n + j] / (t_prev - 0.0))
    out[20 * n] = 0.0 + pairwise(clipped, 0, samples - 1)
    return 0
