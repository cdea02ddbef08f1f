"""The CDR codec of the hot messages against rclpy's own serialize_message/deserialize_message.

Byte for byte: every byte the codec writes that is not alignment padding equals rclpy's (rclpy
leaves its padding bytes uninitialised, so those are compared as padding: the codec writes
zeros); the codec's bytes deserialize through rclpy to the same message; rclpy's bytes decode
through the codec to the same fields. Malformed bytes raise MessageError.
"""
from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from pam_interfaces import cdr
from pam_interfaces.layout import MessageError, unpack_joint_state, unpack_pressures

serialization = pytest.importorskip("rclpy.serialization")
JointState = pytest.importorskip("sensor_msgs.msg").JointState
std_msgs = pytest.importorskip("std_msgs.msg")

names = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=12)
doubles = st.floats(allow_nan=True, allow_infinity=True, width=64)
vectors = st.lists(doubles, max_size=9)


def padding(encode, *args) -> set[int]:
    """Positions of the codec's alignment padding: where two encodings with other pad bytes differ."""
    plain = encode(*args)
    saved = cdr._PAD
    try:
        cdr._PAD = b"\xff"
        marked = encode(*args)
    finally:
        cdr._PAD = saved
    assert len(marked) == len(plain)
    return {i for i, (a, b) in enumerate(zip(plain, marked)) if a != b}


def assert_same_bytes(ours: bytes, theirs: bytes, pad: set[int]) -> None:
    assert len(theirs) >= len(ours) and len(theirs) - len(ours) < 16  # rclpy's buffer: size estimate
    differ = [i for i in range(len(ours)) if ours[i] != theirs[i] and i not in pad]
    assert not differ, f"bytes differ at {differ[:5]}: ours {ours.hex()} rclpy {theirs.hex()}"
    assert all(ours[i] == 0 for i in pad)


def same_floats(a, b) -> bool:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))


def joint_state(frame, joint_names, position, velocity, effort, sec, nanosec):
    msg = JointState(name=joint_names, position=position, velocity=velocity, effort=effort)
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    return msg


@settings(max_examples=300, deadline=None)
@given(frame=names, joint_names=st.lists(names, max_size=7), position=vectors, velocity=vectors, effort=vectors,
       sec=st.integers(-2**31, 2**31 - 1), nanosec=st.integers(0, 2**32 - 1))
def test_joint_state_matches_rclpy_byte_for_byte_both_ways(frame, joint_names, position, velocity, effort,
                                                          sec, nanosec):
    msg = joint_state(frame, joint_names, position, velocity, effort, sec, nanosec)
    args = (joint_names, position, velocity, effort, sec, nanosec, frame)
    ours = cdr.encode_joint_state(*args)
    assert_same_bytes(ours, serialization.serialize_message(msg), padding(cdr.encode_joint_state, *args))
    back = serialization.deserialize_message(ours, JointState)
    assert back.name == joint_names and back.header.frame_id == frame
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == (sec, nanosec)
    for field, values in (("position", position), ("velocity", velocity), ("effort", effort)):
        assert same_floats(getattr(back, field), values)
    view = cdr.decode_joint_state(serialization.serialize_message(msg))
    assert view.name == joint_names and view.header == ((sec, nanosec), frame)
    assert same_floats(view.position, position) and same_floats(view.velocity, velocity)
    assert same_floats(view.effort, effort)


@settings(max_examples=300, deadline=None)
@given(dims=st.lists(st.tuples(names, st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1)), max_size=4),
       offset=st.integers(0, 2**32 - 1), data=vectors)
def test_float64_multiarray_matches_rclpy_byte_for_byte_both_ways(dims, offset, data):
    msg = std_msgs.Float64MultiArray(data=data)
    msg.layout.dim = [std_msgs.MultiArrayDimension(label=label, size=size, stride=stride)
                      for label, size, stride in dims]
    msg.layout.data_offset = offset
    ours = cdr.encode_float64_multiarray(data, dims, offset)
    assert_same_bytes(ours, serialization.serialize_message(msg),
                      padding(cdr.encode_float64_multiarray, data, dims, offset))
    back = serialization.deserialize_message(ours, std_msgs.Float64MultiArray)
    assert [(d.label, d.size, d.stride) for d in back.layout.dim] == dims and back.layout.data_offset == offset
    assert same_floats(back.data, data)
    view = cdr.decode_float64_multiarray(serialization.serialize_message(msg))
    assert [tuple(d) for d in view.layout.dim] == dims and view.layout.data_offset == offset
    assert same_floats(view.data, data)


def test_a_decoded_view_is_validated_like_the_message():
    """The guard's and the controller's validation take the view as they take the message."""
    from pam_interfaces.layout import pack_pressures

    good = cdr.encode_joint_state(["joint2", "joint1"], [0.2, 0.1], [0.0, 1.0], [], 1, 500)
    sample = unpack_joint_state(cdr.decode_joint_state(good), ["joint1", "joint2"])
    assert sample.q.tolist() == [0.1, 0.2] and sample.qd.tolist() == [1.0, 0.0] and sample.stamp_s == 1.0 + 5e-7
    for bad in (cdr.encode_joint_state(["joint1", "joint2"], [0.1, math.nan], [0.0, 0.0]),
                cdr.encode_joint_state(["joint1", "joint2"], [0.1, 0.2], []),  # no velocity
                cdr.encode_joint_state(["joint1", "joint2"], [0.1], [0.0, 0.0]),  # disagreeing lengths
                cdr.encode_joint_state(["joint1", "joint1"], [0.1, 0.2], [0.0, 0.0])):
        with pytest.raises(MessageError):
            unpack_joint_state(cdr.decode_joint_state(bad), ["joint1", "joint2"])
    msg = pack_pressures(np.full((2, 2), 3e5))
    raw = serialization.serialize_message(msg)
    assert unpack_pressures(cdr.decode_float64_multiarray(raw), 2).tolist() == [[3e5, 3e5], [3e5, 3e5]]
    inf = cdr.encode_float64_multiarray([3e5, math.inf, 3e5, 3e5], cdr.pressure_layout(2))
    with pytest.raises(MessageError):
        unpack_pressures(cdr.decode_float64_multiarray(inf), 2)


@pytest.mark.parametrize("decode, data", [
    (cdr.decode_joint_state, b""),
    (cdr.decode_joint_state, b"\x00\x00\x00\x00" + bytes(40)),  # big-endian header
    (cdr.decode_float64_multiarray, b"\x00\x03\x00\x00" + bytes(12)),  # XCDR2
    (cdr.decode_joint_state, b"\x00\x01\x00\x00\x00"),  # no stamp
    (cdr.decode_float64_multiarray, b"\x00\x01\x00\x00" + (5).to_bytes(4, "little")),  # 5 dims, no data
    (cdr.decode_float64_multiarray, b"\x00\x01\x00\x00" + bytes(4) + bytes(4) + (9).to_bytes(4, "little")),
    (cdr.decode_joint_state, cdr.encode_joint_state(["a\u00e9"], [1.0]).replace("\u00e9".encode(), b"\xff\xfe")),
])
def test_malformed_bytes_are_refused(decode, data):
    with pytest.raises(MessageError):
        decode(data)


@settings(max_examples=300, deadline=None)
@given(joint_names=st.lists(names, max_size=4), position=vectors, cut=st.integers(0, 200))
def test_every_truncation_is_refused_or_decodes_a_prefix_consistently(joint_names, position, cut):
    """Cutting bytes off the end never crashes: MessageError, or a message whose fields are intact."""
    data = cdr.encode_joint_state(joint_names, position, position)
    cut = min(cut, len(data))
    try:
        view = cdr.decode_joint_state(data[:len(data) - cut])
    except MessageError:
        assert cut > 0
        return
    assert view.name == joint_names and same_floats(view.position, position)


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=200, deadline=None)
@given(data=st.data(), n=st.integers(1, 4), sec=st.integers(0, 2**31 - 1), nanosec=st.integers(0, 10**9 - 1))
def test_the_fixed_layout_encoders_write_rclpy_bytes_from_any_input_form(data, n, sec, nanosec):
    """JointStateEncoder, PressureEncoder: arrays, views, strided, lists, big-endian give serialize_message's bytes."""
    from pam_interfaces.layout import pack_pressures

    joint_names = [f"joint{i + 1}" for i in range(n)]
    q, qd, effort = (data.draw(st.lists(finite, min_size=n, max_size=n)) for _ in range(3))
    want = serialization.serialize_message(joint_state("", joint_names, q, qd, effort, sec, nanosec))
    pad = padding(cdr.encode_joint_state, joint_names, q, qd, effort, sec, nanosec)
    encode = cdr.JointStateEncoder(joint_names)
    for form in (np.array, list, lambda v: np.array(v)[::-1][::-1], lambda v: np.repeat(np.array(v), 2)[::2],
                 lambda v: np.array(v, dtype=">f8")):
        assert_same_bytes(encode(form(q), form(qd), form(effort), sec, nanosec), want, pad)
    p = data.draw(st.lists(finite, min_size=2 * n, max_size=2 * n))
    want = serialization.serialize_message(pack_pressures(p))
    pad = padding(cdr.encode_float64_multiarray, p, cdr.pressure_layout(n))
    strided = np.empty((n, 4))
    strided[:, ::2] = np.reshape(p, (n, 2))  # a non-contiguous (n, 2) view
    for values in (np.array(p), p, np.reshape(p, (n, 2)), strided[:, ::2], np.array(p, dtype=">f8")):
        assert_same_bytes(cdr.PressureEncoder(n)(values), want, pad)
    for bad in (math.nan, math.inf):
        with pytest.raises(MessageError):
            encode(np.array(q), np.full(n, bad), np.array(effort), sec, nanosec)
        with pytest.raises(MessageError):
            cdr.PressureEncoder(n)(np.full(2 * n, bad))


@settings(max_examples=300, deadline=None)
@given(data=st.data(), n=st.integers(1, 3), sec=st.integers(-2**31, 2**31 - 1), nanosec=st.integers(0, 2**32 - 1),
       rclpy_bytes=st.booleans())
def test_the_fast_reads_accept_exactly_what_the_full_validation_accepts_with_its_values(data, n, sec, nanosec,
                                                                                       rclpy_bytes):
    """accepted(): the values and stamp of unpack_* on the decoded message, or None where the full path decides."""
    joint_names = [f"joint{i + 1}" for i in range(n)]
    fields = [data.draw(st.lists(doubles, min_size=n, max_size=n)) for _ in range(3)]
    raw = (serialization.serialize_message(joint_state("", joint_names, *fields, sec, nanosec)) if rclpy_bytes
           else cdr.encode_joint_state(joint_names, *fields, sec, nanosec))
    fast = cdr.JointStateDecoder(joint_names).accepted(raw)
    try:
        full = unpack_joint_state(cdr.decode_joint_state(raw), joint_names)
    except MessageError:
        assert fast is None
    else:  # the simulator's bytes take the fast read (rclpy's leave their padding uninitialised: either path)
        assert fast is not None or rclpy_bytes
        if fast is not None:
            assert fast[0] == full.stamp_s
            assert list(fast[1]) == full.q.tolist() + full.qd.tolist() + full.effort.tolist()
    values = data.draw(st.lists(doubles, min_size=2 * n, max_size=2 * n))
    raw = cdr.encode_float64_multiarray(values, cdr.pressure_layout(n))
    fast = cdr.PressureDecoder(n).accepted(raw)
    try:
        full = unpack_pressures(cdr.decode_float64_multiarray(raw), n)
    except MessageError:
        assert fast is None
    else:
        assert fast is not None and list(fast) == full.ravel().tolist()
    other = cdr.encode_float64_multiarray(values, [("muscle", 2, 2), ("joint", n, 2 * n)])  # not the layout
    assert cdr.PressureDecoder(n).accepted(other) is None
    assert cdr.JointStateDecoder(joint_names).accepted(raw) is None
