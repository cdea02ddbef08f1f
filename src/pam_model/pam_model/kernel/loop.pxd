# The C interface of loop.py: the classes it drives, cimported, and its Period (Cython pure-Python mode).
cimport cython

from pam_model.kernel.law cimport Law, Split
from pam_model.kernel.plant cimport Plant


@cython.final
cdef class Period:
    cdef Law law
    cdef Split split
    cdef double[::1] x, ref, gamma, out, alloc

    cpdef int run(self, double dt)
