# The C interface of plant.py to the kernel's other modules (Cython pure-Python mode).
cimport cython

from pam_model.kernel.arm cimport Muscles


@cython.final
cdef class Plant:
    cdef Muscles arm
    cdef readonly int n, nx
    cdef double lag, p_lo, p_hi, f_lo, factor, dist_t
    cdef double[::1] stops, domain, harmonic
    cdef object disturbance
    cdef double[::1] qs, gains, offsets, press, force, model, mass, bias, rhs, dist, k1, k2, k3, k4, y

    cdef int pressures(self, double[::1] x, double[::1] command, double[::1] out) noexcept
    cdef double valve(self, double state, double command) noexcept
    cdef int model_forces(self, double[::1] pressures, double[::1] out) noexcept
    cdef int model_loads(self, double[::1] x, double[::1] command) except -1
    cdef int forces(self, double[::1] pressures, double[::1] forces, double[::1] tau) noexcept
    cdef int at_stops(self, double[::1] x) noexcept
    cdef int derivative(self, double t, double[::1] x, double[::1] command, double[::1] pressures,
                        double[::1] out) except -1
    cdef int torques(self, double t) except -1
    cdef int contact(self, double[::1] x) noexcept
    cdef int step(self, double[::1] x, double t, double[::1] command, double period, int substeps) except -1


@cython.final
cdef class Held:
    cdef Plant plant
    cdef double[::1] x, command, pressures, forces, tau, start

    cpdef int hold(self, double t, double period, int substeps)
    cpdef int loads(self)


cdef double clip(double v, double lo, double hi) noexcept
