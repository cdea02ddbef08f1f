# cython: language_level=3, boundscheck=False, wraparound=False, initializedcheck=False
"""The per-period messages in their fixed layouts: float64 values written into and read out of a template.

:mod:`pam_interfaces.cdr`'s encoders and decoders hand their fast layouts to a :class:`Frame`: the
bytes of one message of the layout (the template), the place of its stamp, if any, and the places
of its float64 values. Every other byte of the template is constant (encapsulation header, names,
sequence counts, padding). Encoding writes finite values and the stamp into a copy of the
template; decoding takes bytes whose constant bytes are the template's and whose values are all
finite, and anything else is left to the full decoder.

Cython pure-Python mode, like :mod:`pam_model.kernel`: compiled at install where Cython and a C
compiler are at hand (:data:`COMPILED`), run as plain Python from this file otherwise. The two
builds differ only in how a value is moved between a double and its 8 bytes (``memcpy`` against
``struct``). Units: stamps [s], values as the layout holds them. No numpy, no rclpy.
"""
from array import array

import cython

if cython.compiled:
    from cython.cimports.cpython.bytearray import PyByteArray_AS_STRING
    from cython.cimports.libc.math import isfinite
    from cython.cimports.libc.string import memcpy
else:
    from math import isfinite
    import struct

    _DOUBLE = struct.Struct("<d")
    _STAMP = struct.Struct("<iI")

COMPILED: bool = cython.compiled
"""Whether this module runs compiled."""
NS_PER_S: cython.double = 1e9
"""Nanoseconds in a second (a stamp's nanosec lies in [0, NS_PER_S))."""


@cython.ccall
@cython.exceptval(check=False)
def seconds(sec: cython.double, nanosec: cython.double) -> cython.double:
    """Return ``sec + nanosec * 1e-9`` [s]: the float seconds of a ``builtin_interfaces/Time``.

    The one place of the formula (:func:`pam_interfaces.layout.time_to_seconds` calls it); the
    caller checks ``nanosec``.
    """
    return sec + nanosec * 1e-9


def _vector(values) -> None:
    """Raise TypeError or ValueError unless ``values`` is None or a vector :meth:`Frame.pack` takes.

    One-dimensional, contiguous, native float64 (read-only allowed): the plain build's check, the
    compiled build's typed arguments (``const double[::1]``) refuse the same buffers.
    """
    if values is not None:
        view = memoryview(values)
        if view.format != "d" or view.ndim != 1 or not view.c_contiguous:
            raise ValueError(f"not a contiguous float64 vector: format {view.format!r}, {view.ndim} dimensions")


@cython.cfunc
@cython.inline
@cython.exceptval(check=False)
def _get(data: bytes, at: cython.Py_ssize_t) -> cython.double:
    """Return the little-endian double at byte ``at`` of ``data`` (in range: checked by the caller)."""
    value: cython.double = 0.0
    if cython.compiled:
        memcpy(cython.address(value), cython.cast(cython.p_const_char, data) + at, 8)
    else:
        (value,) = _DOUBLE.unpack_from(data, at)
    return value


@cython.cfunc
@cython.inline
@cython.exceptval(check=False)
def _put(buf: bytearray, at: cython.Py_ssize_t, value: cython.double) -> cython.int:
    """Write ``value`` as a little-endian double at byte ``at`` of ``buf`` (in range)."""
    if cython.compiled:
        memcpy(PyByteArray_AS_STRING(buf) + at, cython.address(value), 8)
    else:
        _DOUBLE.pack_into(buf, at, value)
    return 0


@cython.final
@cython.cclass
class Frame:
    """One fixed message layout: a template's bytes with a stamp and float64 values at known places.

    Parameters
    ----------
    template : bytes
        A message of the layout (serialized CDR); its bytes up to the end of the last value
        are the ones :meth:`matches` requires, but for the stamp and the values.
    stamp_at : int
        Byte offset of a ``builtin_interfaces/Time`` (int32 sec, uint32 nanosec), or −1 for none.
    value_at : sequence of int
        Byte offset of each float64 value, in the order :meth:`pack` takes them and
        :meth:`values` returns them.
    part : int
        How many values each vector given to :meth:`pack` holds (a divisor of their count).
    """

    template: bytes
    fixed: bytes
    at: cython.longlong[::1]
    size: cython.Py_ssize_t
    count: cython.Py_ssize_t
    part: cython.Py_ssize_t
    stamp_at: cython.Py_ssize_t
    buf: bytearray

    def __init__(self, template: bytes, stamp_at: int, value_at, part: int) -> None:
        offsets = array("q", value_at)
        if part <= 0 or len(offsets) % part:
            raise ValueError(f"a frame of {len(offsets)} values cannot take vectors of {part}")
        size = max(offsets) + 8 if len(offsets) else len(template)
        if size > len(template) or min(offsets, default=0) < 0 or stamp_at + 8 > size:
            raise ValueError(f"a frame's stamp and values must lie in its template of {len(template)} bytes")
        constant = bytearray(b"\x01" * size)  # 1 where the template's byte is constant, 0 for the stamp and values
        for start in [stamp_at] * (stamp_at >= 0) + list(offsets):
            constant[start:start + 8] = bytes(8)
        self.template, self.fixed, self.at = bytes(template), bytes(constant), offsets
        self.size, self.count, self.part, self.stamp_at = size, len(offsets), part, stamp_at
        self.buf = bytearray(template)

    @property
    def value_count(self) -> int:
        """How many float64 values the layout holds."""
        return self.count

    @property
    def value_at(self) -> list:
        """The byte offset of each value."""
        return list(self.at)

    @cython.ccall
    def matches(self, data: bytes) -> cython.bint:
        """Whether ``data`` has this layout: long enough, and the template's constant bytes.

        Bytes after the layout are allowed (rclpy's buffers carry a few).
        """
        i: cython.Py_ssize_t
        fixed: bytes = self.fixed
        template: bytes = self.template
        if len(data) < self.size:
            return False
        for i in range(self.size):
            if fixed[i] and data[i] != template[i]:
                return False
        return True

    @cython.cfunc
    def _read(self, data: bytes) -> tuple:
        """Return the values of ``data`` as floats if it :meth:`matches` and all are finite, else None."""
        i: cython.Py_ssize_t
        value: cython.double
        if not self.matches(data):
            return None
        out: list = [0.0] * self.count
        for i in range(self.count):
            value = _get(data, self.at[i])
            if not isfinite(value):
                return None
            out[i] = value
        return tuple(out)

    def values(self, data: bytes):
        """Return the values of ``data`` (a tuple of floats) if it has this layout and all are finite, else None."""
        return self._read(data)

    def stamped(self, data: bytes):
        """Return (stamp [s], values) of ``data`` as :meth:`values` does, also None for an invalid stamp.

        The stamp is :func:`seconds` of its sec and nanosec; nanosec must lie in [0, 1e9).
        """
        values: tuple = self._read(data)
        if values is None or self.stamp_at < 0:
            return None
        sec: cython.int = 0
        nanosec: cython.uint = 0
        if cython.compiled:
            memcpy(cython.address(sec), cython.cast(cython.p_const_char, data) + self.stamp_at, 4)
            memcpy(cython.address(nanosec), cython.cast(cython.p_const_char, data) + self.stamp_at + 4, 4)
        else:
            sec, nanosec = _STAMP.unpack_from(data, self.stamp_at)
        if nanosec >= NS_PER_S:
            return None
        return seconds(sec, nanosec), values

    @cython.cfunc
    @cython.exceptval(check=False)
    def _fill(self, part: cython.const[cython.double][::1], k: cython.Py_ssize_t) -> cython.Py_ssize_t:
        """Write ``part`` into the values from the ``k``-th on; the index after it, or −1 (wrong length, not finite)."""
        i: cython.Py_ssize_t
        n: cython.Py_ssize_t = len(part)
        if n != self.part or k + n > self.count:
            return -1
        for i in range(n):
            if not isfinite(part[i]):
                return -1
            _put(self.buf, self.at[k + i], part[i])
        return k + n

    def pack(self, first: cython.const[cython.double][::1], second: cython.const[cython.double][::1] = None,
             third: cython.const[cython.double][::1] = None, sec: cython.int = 0, nanosec: cython.uint = 0):
        """Return the message bytes of the values ``first``, ``second``, ``third`` (in order) and the stamp.

        None unless each vector given holds ``part`` values, all finite, and together
        :attr:`value_count` (the caller then converts them or raises its error); the stamp is
        written where the layout has one. A vector that is not a one-dimensional contiguous
        native float64 buffer raises TypeError or ValueError, in both builds (:func:`_vector`).
        """
        if not cython.compiled:
            _vector(first), _vector(second), _vector(third)
        k: cython.Py_ssize_t = self._fill(first, 0)
        if second is not None and k >= 0:
            k = self._fill(second, k)
        if third is not None and k >= 0:
            k = self._fill(third, k)
        if k != self.count:
            return None
        if self.stamp_at >= 0:
            if cython.compiled:
                memcpy(PyByteArray_AS_STRING(self.buf) + self.stamp_at, cython.address(sec), 4)
                memcpy(PyByteArray_AS_STRING(self.buf) + self.stamp_at + 4, cython.address(nanosec), 4)
            else:
                _STAMP.pack_into(self.buf, self.stamp_at, sec, nanosec)
        return bytes(self.buf)
