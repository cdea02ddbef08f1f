"""The fixed message layouts (pam_interfaces.wire), compiled and as plain Python, against the full codec.

Both builds run in this process: the installed module (compiled after ``make setup``) and its
source loaded uncompiled. Each must write the bytes of :mod:`pam_interfaces.cdr`'s full encoder,
read back exactly the values and stamp full decoding gives, and refuse the same inputs.
"""
from __future__ import annotations

import importlib.util
import math
import struct

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from pam_interfaces import cdr
from pam_interfaces.layout.stamps import WIRE
from pam_model import builds

PLAIN = builds.module_source("pam_interfaces.wire", "pam_interfaces.wire_test_source")
BUILDS = [pytest.param(WIRE, id="installed"), pytest.param(PLAIN, id="plain")]
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
doubles = st.floats(allow_nan=True, allow_infinity=True, width=64)


def state_frame(wire, n: int):
    """Return a frame of the simulator's joint_states layout for n joints, built from ``wire``."""
    template = cdr.JointStateEncoder([f"joint{i + 1}" for i in range(n)]).frame
    probe = cdr.encode_joint_state([f"joint{i + 1}" for i in range(n)], np.zeros(n), np.zeros(n), np.zeros(n))
    return wire.Frame(probe, 4, template.value_at, n), probe


@pytest.mark.skipif(builds.pure_python(), reason="plain build asked for")
def test_the_installed_module_is_compiled_where_cython_is_installed():
    if importlib.util.find_spec("Cython") is None:
        pytest.skip("no Cython in this environment: the plain build is the installed one")
    assert WIRE.COMPILED and WIRE.__file__.endswith(".so"), builds.build(WIRE)
    assert not PLAIN.COMPILED and PLAIN.__file__.endswith(".py")


def test_the_plain_python_setting_selects_the_source(monkeypatch):
    monkeypatch.setenv(builds.PURE_ENV, "1")
    module = builds.installed_or_source("pam_interfaces.wire")
    assert not module.COMPILED and builds.build(module) == f"plain Python ({builds.PURE_ENV} set)"


@pytest.mark.parametrize("wire", BUILDS)
@settings(max_examples=150, deadline=None)
@given(data=st.data(), n=st.integers(1, 4), sec=st.integers(-2**31, 2**31 - 1), nanosec=st.integers(0, 10**9 - 1))
def test_a_frame_writes_and_reads_the_full_codecs_bytes(wire, data, n, sec, nanosec):
    frame, _ = state_frame(wire, n)
    q, qd, effort = (np.array(data.draw(st.lists(finite, min_size=n, max_size=n))) for _ in range(3))
    names = [f"joint{i + 1}" for i in range(n)]
    raw = frame.pack(q, qd, effort, sec, nanosec)
    assert raw == cdr.encode_joint_state(names, q, qd, effort, sec, nanosec)
    stamp, values = frame.stamped(raw + b"\x00\x00\x00")  # rclpy's buffers carry a few bytes more
    full = cdr.decode_joint_state(raw)
    assert stamp == sec + nanosec * 1e-9
    assert values == (*full.position.tolist(), *full.velocity.tolist(), *full.effort.tolist())


@pytest.mark.parametrize("wire", BUILDS)
@settings(max_examples=150, deadline=None)
@given(data=st.data(), n=st.integers(1, 3))
def test_a_frame_refuses_what_the_full_path_must_decide(wire, data, n):
    """Non-finite values, a changed constant byte, a short message, an invalid nanosec: None, in both builds."""
    frame, probe = state_frame(wire, n)
    vectors = [np.array(data.draw(st.lists(doubles, min_size=n, max_size=n))) for _ in range(3)]
    finite_values = all(math.isfinite(v) for vec in vectors for v in vec)
    raw = frame.pack(*vectors, 1, 2)
    assert (raw is None) == (not finite_values)
    raw = cdr.encode_joint_state([f"joint{i + 1}" for i in range(n)], *vectors, 1, 2)
    assert (frame.stamped(raw) is None) == (not finite_values)
    at = data.draw(st.integers(0, len(probe) - 1))
    changed = bytearray(raw)
    changed[at] ^= 0x01
    constant = at < 4 or at >= 12 and at not in {a + k for a in frame.value_at for k in range(8)}
    if constant:
        assert not frame.matches(bytes(changed)) and frame.stamped(bytes(changed)) is None
    assert frame.stamped(raw[:data.draw(st.integers(0, len(raw) - 1))]) is None
    late = bytearray(raw)
    late[8:12] = struct.pack("<I", data.draw(st.integers(10**9, 2**32 - 1)))
    assert frame.stamped(bytes(late)) is None


@pytest.mark.parametrize("wire", BUILDS)
def test_both_builds_refuse_the_same_vectors(wire):
    """Not a contiguous native float64 vector: TypeError or ValueError; wrong lengths: None."""
    frame, _ = state_frame(wire, 2)
    good = np.zeros(2)
    for bad in ([0.0, 0.0], np.zeros((2, 1)), np.zeros(4)[::2], np.zeros(2, dtype=np.float32),
                np.zeros(2, dtype=">f8"), "ab"):
        with pytest.raises((TypeError, ValueError)):
            frame.pack(good, bad, good, 0, 0)
    assert frame.pack(good, np.zeros(3), np.zeros(1), 0, 0) is None  # the right total, the wrong parts
    assert frame.pack(good, good, None, 0, 0) is None
    read_only = np.frombuffer(np.ones(2).tobytes())
    assert frame.pack(read_only, good, good, 0, 0) is not None


def test_the_stamp_formula_is_the_same_in_both_builds():
    for sec, nanosec in ((0, 0), (1, 1), (-5, 999_999_999), (2**31 - 1, 123_456_789), (1_766_000_000, 1)):
        assert struct.pack("<d", WIRE.seconds(sec, nanosec)) == struct.pack("<d", PLAIN.seconds(sec, nanosec))
