# The C interface of law.py to the kernel's other modules (Cython pure-Python mode).
cimport cython

from pam_model.kernel.arm cimport Muscles
from pam_model.kernel.plant cimport clip


@cython.final
cdef class Law:
    cdef Muscles arm
    cdef readonly int n
    cdef double[::1] p0, g
    cdef bint backstepping, fast, conditional, bounded
    cdef double loop_gain_max
    cdef double[::1] width, gains, offsets, mass, bias, accel

    cdef int control(self, double[::1] x, double[::1] ref, double[::1] gamma, double dt, double[::1] out) except -1
    cdef double cap(self, int i, double dt) noexcept
    cdef double rate(self, int i, double s, double saturation) noexcept
    cdef int advance(self, double[::1] gamma, double[::1] out, double[::1] alloc, double dt) noexcept


@cython.final
cdef class Split:
    cdef bint constrained, limited
    cdef double lo, hi, min_force

    cdef int apply(self, Law law, double[::1] dp, double[::1] out) noexcept
    cdef int joint(self, Law law, int j, double dp, double[::1] out) noexcept
