# The C interface of arm.py to the kernel's other modules (Cython pure-Python mode).
cimport cython


@cython.final
cdef class Muscles:
    cdef readonly int n
    cdef int model
    cdef double[::1] c, spool, diag, pairs, gw, th, om2, cor, work, kept_terms, kept_dynamics
    cdef bint terms_kept, dynamics_kept

    cdef int terms(self, double[::1] q, double[::1] gains, double[::1] offsets) except -1
    cdef double elastic(self, int b, double lam, double per_lam, double per_ro_sq, double per_ri_sq, double phi,
                        double gain, double rho) noexcept
    cdef int dynamics(self, double[::1] q, double[::1] qd, int at, double[::1] mass, double[::1] bias) noexcept

