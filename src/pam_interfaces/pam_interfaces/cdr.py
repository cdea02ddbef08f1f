"""The hot messages as serialized CDR: ``sensor_msgs/JointState`` and ``std_msgs/Float64MultiArray``.

A node's per-period path takes these messages raw (``create_subscription(..., raw=True)``) and
publishes them as ``bytes`` (``Publisher.publish(bytes)``), skipping rclpy's conversion to and from
Python message objects. The bytes are the ones rclpy's own ``serialize_message`` writes (plain
CDR, little-endian, XCDR1 encapsulation ``00 01 00 00``; padding bytes zero, where rclpy leaves
them uninitialised; bytes after the message are ignored, as rclpy's deserializer does: its own
buffers carry a few), so the wire format
does not change: ``ros2 topic echo``, rosbags and the recorder see ordinary messages
(test/interfaces/test_cdr.py checks every layout against ``serialize_message`` and
``deserialize_message``).

Decoding returns light views with the attributes of the message classes (``name``, ``position``,
``header.stamp.sec``, ``layout.dim[i].size``, ``data`` …), so the validation of
:mod:`pam_interfaces.layout` (``unpack_joint_state``, ``unpack_pressures``) is the same for both
paths. Bytes that are not such a message (truncated, a length beyond the data, a wrong
encapsulation header, names that are not UTF-8) raise
:class:`~pam_interfaces.layout.MessageError`, which the nodes treat like a malformed message.
No rclpy.
"""

from __future__ import annotations

from collections.abc import Sequence
import struct
from typing import Any, Final, NamedTuple

import numpy as np

from pam_interfaces import topics
from pam_interfaces.layout import MessageError, as_pressure_array, pack_joint_state_checks
from pam_interfaces.layout.stamps import WIRE

__all__ = [
    "ENCAPSULATION",
    "JointStateEncoder",
    "PressureDecoder",
    "PressureEncoder",
    "JointStateDecoder",
    "decode_float64_multiarray",
    "decode_joint_state",
    "encode_float64_multiarray",
    "encode_joint_state",
    "pressure_layout",
]

ENCAPSULATION: Final[bytes] = b"\x00\x01\x00\x00"
"""CDR little-endian (XCDR1) encapsulation header, with no options."""
_U32: Final = struct.Struct("<I")
_STAMP: Final = struct.Struct("<iI")
_EMPTY: Final = np.zeros(0)
_PAD = b"\x00"  # the padding byte (a test sets another to find the padding positions)


class Stamp(NamedTuple):
    """``builtin_interfaces/Time``: ``sec`` [s], ``nanosec`` [ns]."""

    sec: int
    nanosec: int


class Header(NamedTuple):
    """``std_msgs/Header``."""

    stamp: Stamp
    frame_id: str


class JointStateView(NamedTuple):
    """A decoded ``sensor_msgs/JointState`` (arrays are read-only views of the bytes)."""

    header: Header
    name: list[str]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


class Dimension(NamedTuple):
    """``std_msgs/MultiArrayDimension``."""

    label: str
    size: int
    stride: int


class Layout(NamedTuple):
    """``std_msgs/MultiArrayLayout``."""

    dim: list[Dimension]
    data_offset: int


class Float64MultiArrayView(NamedTuple):
    """A decoded ``std_msgs/Float64MultiArray`` (``data`` is a read-only view of the bytes)."""

    layout: Layout
    data: np.ndarray


# ------------------------------------------------------------------ decoding
class _Reader:
    """Reads CDR fields; offsets are relative to the end of the encapsulation header."""

    __slots__ = ("buf", "pos", "end")

    def __init__(self, data: bytes) -> None:
        if len(data) < 4 or data[:4] != ENCAPSULATION:
            raise MessageError(f"not little-endian CDR: encapsulation header {bytes(data[:4]).hex() or 'missing'}")
        self.buf = memoryview(data)[4:]
        self.pos = 0
        self.end = len(self.buf)

    def _align(self, n: int) -> None:
        self.pos += -self.pos % n

    def u32(self) -> int:
        self._align(4)
        if self.pos + 4 > self.end:
            raise MessageError(f"CDR message truncated at byte {self.pos + 4} of {self.end + 4}")
        (value,) = _U32.unpack_from(self.buf, self.pos)
        self.pos += 4
        return value

    def string(self) -> str:
        n = self.u32()
        if n == 0 or self.pos + n > self.end:
            raise MessageError(f"CDR string of length {n} beyond the {self.end - self.pos} bytes left")
        raw = self.buf[self.pos:self.pos + n - 1]
        if self.buf[self.pos + n - 1] != 0:
            raise MessageError("CDR string not terminated")
        self.pos += n
        try:
            return bytes(raw).decode("utf-8")
        except UnicodeDecodeError:
            raise MessageError("CDR string is not UTF-8") from None

    def doubles(self) -> np.ndarray:
        n = self.u32()
        if n == 0:
            return _EMPTY
        self._align(8)
        if self.pos + 8 * n > self.end:
            raise MessageError(f"CDR sequence of {n} doubles beyond the {self.end - self.pos} bytes left")
        out = np.frombuffer(self.buf, dtype="<f8", count=n, offset=self.pos)
        self.pos += 8 * n
        return out



def decode_joint_state(data: bytes) -> JointStateView:
    """Decode a serialized ``sensor_msgs/JointState``.

    Raises
    ------
    MessageError
        If ``data`` is not one.
    """
    r = _Reader(data)
    if r.end < 8:
        raise MessageError("CDR message truncated in its header stamp")
    sec, nanosec = _STAMP.unpack_from(r.buf, r.pos)
    r.pos += 8
    header = Header(Stamp(sec, nanosec), r.string())
    count = r.u32()
    if count > r.end - r.pos:
        raise MessageError(f"CDR sequence of {count} names beyond the {r.end - r.pos} bytes left")
    names = [r.string() for _ in range(count)]
    return JointStateView(header, names, r.doubles(), r.doubles(), r.doubles())


def decode_float64_multiarray(data: bytes) -> Float64MultiArrayView:
    """Decode a serialized ``std_msgs/Float64MultiArray``.

    Raises
    ------
    MessageError
        If ``data`` is not one.
    """
    r = _Reader(data)
    count = r.u32()
    if count > r.end - r.pos:
        raise MessageError(f"CDR sequence of {count} dimensions beyond the {r.end - r.pos} bytes left")
    dims = []
    for _ in range(count):
        label = r.string()
        size, stride = r.u32(), r.u32()
        dims.append(Dimension(label, size, stride))
    layout = Layout(dims, r.u32())
    return Float64MultiArrayView(layout, r.doubles())


# ------------------------------------------------------------------ encoding
class _Writer:
    __slots__ = ("parts", "pos")

    def __init__(self) -> None:
        self.parts: list[bytes] = [ENCAPSULATION]
        self.pos = 0

    def _pad(self, n: int) -> None:
        pad = -self.pos % n
        if pad:
            self.parts.append(_PAD * pad)
            self.pos += pad

    def raw(self, data: bytes) -> None:
        self.parts.append(data)
        self.pos += len(data)

    def u32(self, value: int) -> None:
        self._pad(4)
        self.raw(_U32.pack(value))

    def string(self, text: str) -> None:
        data = text.encode("utf-8")
        self.u32(len(data) + 1)
        self.raw(data + b"\x00")

    def doubles(self, values: Any) -> None:
        arr = np.ascontiguousarray(values, dtype="<f8").ravel()
        self.u32(arr.size)
        if arr.size:
            self._pad(8)
            self.raw(arr.tobytes())

    def bytes(self) -> bytes:
        return b"".join(self.parts)


def encode_joint_state(names: Sequence[str], position: Any, velocity: Any = (), effort: Any = (),
                       sec: int = 0, nanosec: int = 0, frame_id: str = "") -> bytes:
    """Serialize a ``sensor_msgs/JointState``: names, q [rad], q̇ [rad/s], effort, stamp."""
    w = _Writer()
    w.raw(_STAMP.pack(sec, nanosec))
    w.string(frame_id)
    w.u32(len(names))
    for name in names:
        w.string(name)
    w.doubles(position)
    w.doubles(velocity)
    w.doubles(effort)
    return w.bytes()


def encode_float64_multiarray(data: Any, dims: Sequence[tuple[str, int, int]] = (), data_offset: int = 0) -> bytes:
    """Serialize a ``std_msgs/Float64MultiArray``: ``data`` and its layout ``(label, size, stride)``."""
    w = _Writer()
    w.u32(len(dims))
    for label, size, stride in dims:
        w.string(label)
        w.u32(size)
        w.u32(stride)
    w.u32(data_offset)
    w.doubles(data)
    return w.bytes()


_FAST_FAULTS = (TypeError, ValueError)  # a vector the fast layout refuses (wire.Frame.pack): converted instead


def _pack(frame: Any, first: Any, second: Any = None, third: Any = None, sec: int = 0,
          nanosec: int = 0) -> bytes | None:
    """Return ``frame.pack`` of the vectors as they are, or None where they are not its finite float64 vectors."""
    try:
        return frame.pack(first, second, third, sec, nanosec)
    except _FAST_FAULTS:
        return None


class JointStateEncoder:
    """Serialize the ``joint_states`` of fixed joint names fast: the constant part is built once.

    Parameters
    ----------
    names : sequence of str
        The joint names, n of them (checked by the node at start).
    """

    def __init__(self, names: Sequence[str]) -> None:
        n = len(names)
        if n == 0:
            raise ValueError("a joint state encoder needs at least one joint name")
        probe = encode_joint_state(names, np.zeros(n), np.zeros(n), np.zeros(n))
        self._n = n
        # header, stamp | frame_id, names, count, pad | q | count, pad | q̇ | count, pad | effort
        q_at = len(probe) - 3 * 8 * n - 2 * 8
        self.frame = WIRE.Frame(probe, 4, [q_at + 8 * (i + i // n) for i in range(3 * n)], n)
        """The layout (:class:`pam_interfaces.wire.Frame`): stamp at byte 4, q, q̇ and effort."""

    def __call__(self, q: Any, qd: Any, effort: Any, sec: int, nanosec: int) -> bytes:
        """Return the bytes of a JointState with q [rad], q̇ [rad/s], effort (n each) and the stamp.

        Raises
        ------
        MessageError
            As :func:`~pam_interfaces.layout.pack_joint_state`: wrong lengths, not finite.
        """
        if qd is None or effort is None:
            raise MessageError("the joint state encoder writes velocities and efforts: both are needed")
        data = _pack(self.frame, q, qd, effort, sec, nanosec)
        if data is None:
            checked = pack_joint_state_checks(self._n, q, qd, effort)  # converted, or the error
            data = self.frame.pack(*map(np.ascontiguousarray, checked), sec, nanosec)  # a strided view is copied
        return data


def pressure_layout(n_joints: int) -> list[tuple[str, int, int]]:
    """Return the joint × muscle layout ``(label, size, stride)`` of a pressure array of n joints."""
    return [(topics.JOINT_DIM_LABEL, n_joints, 2 * n_joints), (topics.MUSCLE_DIM_LABEL, 2, 2)]


class PressureEncoder:
    """Serialize ``pressure_commands``/``muscle_pressures`` of n joints fast (layout built once)."""

    def __init__(self, n_joints: int) -> None:
        self._n, self._shape = n_joints, (n_joints, 2)
        probe = encode_float64_multiarray(np.zeros(2 * n_joints), pressure_layout(n_joints))
        at = len(probe) - 16 * n_joints
        self.frame = WIRE.Frame(probe, -1, [at + 8 * i for i in range(2 * n_joints)], 2 * n_joints)
        """The layout (:class:`pam_interfaces.wire.Frame`): the 2n values after the layout."""

    def __call__(self, values: Any) -> bytes:
        """Return the bytes of the message of pressures (n, 2) or (2n,) [Pa gauge].

        Raises
        ------
        MessageError
            As :func:`~pam_interfaces.layout.pack_pressures`: not numeric, wrong shape, not finite.
        """
        if type(values) is np.ndarray and values.shape == self._shape:
            values = values.reshape(-1)
        data = _pack(self.frame, values)
        if data is None:
            values = as_pressure_array(values, self._n, "pressures to pack")  # converted, or the error
            data = self.frame.pack(values.reshape(-1))
        return data


class JointStateDecoder:
    """Decode ``joint_states`` fast with the layout of :class:`JointStateEncoder` for ``names``, else fully.

    The fast layout is the simulator's; the full decoder is :func:`decode_joint_state`.
    """

    def __init__(self, names: Sequence[str]) -> None:
        self._n, self._names = len(names), list(names)
        self._frame = JointStateEncoder(names).frame
        self._q = self._frame.value_at[0]

    def __call__(self, data: bytes) -> JointStateView:
        if self._frame.matches(data):
            n = self._n
            sec, nanosec = _STAMP.unpack_from(data, 4)
            values = np.frombuffer(data, dtype="<f8", count=3 * n + 2, offset=self._q)
            return JointStateView(Header(Stamp(sec, nanosec), ""), self._names, values[:n], values[n + 1:2 * n + 1],
                                  values[2 * n + 2:3 * n + 2])
        return decode_joint_state(data)

    def accepted(self, data: bytes) -> tuple[float, tuple[float, ...]] | None:
        """Return (stamp [s], q, q̇, effort (n floats each)) of bytes that need no full decode, else None.

        Bytes of the fast layout with every value finite and a valid stamp, which
        :func:`~pam_interfaces.layout.unpack_joint_state` of the decoded message accepts with
        the same values; for any other bytes the caller decodes them fully and validates them
        (which gives the error of the message, if any).
        """
        return self._frame.stamped(data)


class PressureDecoder:
    """Decode pressure arrays of n joints fast when their bytes have the layout of :class:`PressureEncoder`.

    Other bytes are decoded fully (:func:`decode_float64_multiarray`).
    """

    def __init__(self, n_joints: int) -> None:
        self._frame = PressureEncoder(n_joints).frame
        self._at = self._frame.value_at[0]
        self._layout = Layout([Dimension(*d) for d in pressure_layout(n_joints)], 0)
        self._size = 2 * n_joints

    def __call__(self, data: bytes) -> Float64MultiArrayView:
        if self._frame.matches(data):
            return Float64MultiArrayView(self._layout, np.frombuffer(data, dtype="<f8", count=self._size,
                                                                    offset=self._at))
        return decode_float64_multiarray(data)

    def accepted(self, data: bytes) -> tuple[float, ...] | None:
        """Return the 2n pressures [Pa gauge] of bytes that need no full decode, else None.

        Bytes of the fast layout with every value finite, which
        :func:`~pam_interfaces.layout.unpack_pressures` of the decoded message accepts with the same
        values (joint-major, right then left); the caller decodes and validates any other bytes fully.
        """
        return self._frame.values(data)
