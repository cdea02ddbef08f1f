"""The guard decides a command of plain numbers (a decoder's tuple, a list) as it decides them in an array."""
import math

import numpy as np
import pytest

from pam_interfaces.runtime.command_guard import CommandGuard

P_MIN, P_MAX, P0 = 0.0, 6e5, 3e5


def decide(values: object) -> tuple:
    """Return (accepted, command, clamped, reason, rejected count, output) of ``values`` offered to a fresh guard."""
    guard = CommandGuard(2, P_MIN, P_MAX, P0, 1.0)
    guard.offer(np.full(4, 2e5), 0.0)  # a command in force, which a rejected one leaves
    d = guard.offer(values, 0.5)
    return d.accepted, d.command, d.clamped, d.reason, guard.status(0.5)["rejected"], guard.output(0.5)


def assert_same(a: tuple, b: tuple) -> None:
    assert a[0] == b[0] and a[3] == b[3] and a[4] == b[4]
    for x, y in zip(a[1:3] + a[5:], b[1:3] + b[5:]):
        np.testing.assert_array_equal(x, y)
        assert x is None or x.dtype == y.dtype


@pytest.mark.parametrize("values", [
    (1e5, 2e5, 3e5, 4e5),  # in range
    (-1.0, 7e5, 3e5, -0.0),  # clamped, and a negative zero kept as it is (np.clip keeps it too)
    (math.nan, 2e5, 3e5, 4e5),
    (1e5, math.inf, 3e5, 4e5),
    (1e5, 2e5, 3e5, -math.inf),
    (1e5, 2e5, 3e5),  # wrong length
    (1e5, 2e5, 3e5, 4e5, 5e5, 6e5),
    (1e5, "2e5", 3e5, 4e5),  # not all numbers
    (1e5, None, 3e5, 4e5),
    (1, 2e5, True, 10**400),  # ints and bools as numpy reads them; an int beyond float range
    (100000, 200000, 300000, 400000),  # all ints: float pressures all the same
    (-1, 200000, 300000, 700000),
])
@pytest.mark.parametrize("kind", [tuple, list])
def test_plain_numbers_decide_as_the_array_does(values: tuple, kind: type) -> None:
    try:
        as_array = np.array(values, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        as_array = np.array(values, dtype=object)
    assert_same(decide(kind(values)), decide(as_array))


def test_nan_and_wrong_length_are_refused() -> None:
    for values in [(math.nan, 2e5, 3e5, 4e5), [1e5, 2e5, 3e5], (1e5, 2e5, math.inf, 4e5)]:
        accepted, command, _, reason, rejected, output = decide(values)
        assert not accepted and rejected == 1 and reason
        np.testing.assert_array_equal(output, np.full((2, 2), 2e5))  # the previous command stays in force


def test_clamped_report_is_shared_and_read_only() -> None:
    guard = CommandGuard(2, P_MIN, P_MAX, P0, 1.0)
    first = guard.offer((-1.0, 2e5, 3e5, 9e5), 0.0)
    second = guard.offer((-2.0, 2e5, 3e5, 8e5), 0.1)
    np.testing.assert_array_equal(first.clamped, [[True, False], [False, True]])
    assert second.clamped is first.clamped and not first.clamped.flags.writeable
    assert first.reason == "clamped 2 muscle pressure(s) to [P_min, P_max]: joint 1 right, joint 2 left"
    np.testing.assert_array_equal(second.command, [[0.0, 2e5], [3e5, 6e5]])
