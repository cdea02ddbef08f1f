"""Behaviour of CommandGuard, the valve-driver seam (pure Python, no ROS)."""

from __future__ import annotations

import math

from guard_cases import P0, P_MAX, P_MIN, TIMEOUT, make_guard
import numpy as np
import pytest

from pam_interfaces.runtime.command_guard import CommandGuard
from pam_interfaces.runtime.guard_state import Decision, GuardState, SafeState
from pam_interfaces.runtime.rate_limit import RateLimiter


# ------------------------------------------------------------------ before anything
@pytest.mark.parametrize(("policy", "expected"), [("hold", P0), ("vent", 0.0)])
def test_output_before_first_command_is_safe_state(policy: str, expected: float) -> None:
    g = make_guard(3, policy)
    assert g.state(0.0) is GuardState.NO_COMMAND_YET
    np.testing.assert_array_equal(g.output(0.0), np.full((3, 2), expected))
    np.testing.assert_array_equal(g.output(1e6), np.full((3, 2), expected))
    assert g.status(0.0)["last_command_age_s"] is None


# ------------------------------------------------------------------------- accepting
def test_valid_command_is_applied_in_both_shapes() -> None:
    g = make_guard()
    cmd = np.array([[1e5, 2e5], [3e5, 4e5]])
    d = g.offer(cmd, 1.0)
    assert d.accepted and not d.any_clamped and d.reason == ""
    np.testing.assert_array_equal(g.output(1.0), cmd)
    assert g.state(1.0) is GuardState.OK
    d = g.offer(cmd.ravel()[::-1].copy(), 1.01)  # flat (2n,) form, right/left per joint
    assert d.accepted
    np.testing.assert_array_equal(g.output(1.01), [[4e5, 3e5], [2e5, 1e5]])


def test_output_is_a_copy() -> None:
    g = make_guard()
    g.offer(np.full((2, 2), 1e5), 0.0)
    out = g.output(0.0)
    out[:] = 1e9
    np.testing.assert_array_equal(g.output(0.0), np.full((2, 2), 1e5))


def test_clamping_is_reported_per_muscle() -> None:
    g = make_guard()
    d = g.offer([[0.0, 2e5], [3e5, 9e5]], 0.0)
    assert d.accepted and d.any_clamped
    np.testing.assert_array_equal(d.clamped, [[True, False], [False, True]])
    np.testing.assert_array_equal(g.output(0.0), [[P_MIN, 2e5], [3e5, P_MAX]])
    assert "joint 1 right" in d.reason and "joint 2 left" in d.reason
    s = g.status(0.0)
    assert (s["accepted"], s["clamped"], s["clamped_values"], s["rejected"]) == (1, 1, 2, 0)


def test_per_muscle_limits() -> None:
    g = CommandGuard(
        2, [[0.0, 1e5], [0.0, 0.0]], [[2e5, 3e5], [4e5, 5e5]], [[1e5, 2e5], [2e5, 2e5]], 0.1
    )
    g.offer(np.full(4, 1e6), 0.0)
    np.testing.assert_array_equal(g.output(0.0), [[2e5, 3e5], [4e5, 5e5]])
    g.offer(np.zeros(4), 0.01)
    np.testing.assert_array_equal(g.output(0.01), [[0.0, 1e5], [0.0, 0.0]])


# ------------------------------------------------------------------------- rejecting
@pytest.mark.parametrize(
    "bad",
    [
        [[np.nan, 1e5], [1e5, 1e5]],
        [[np.inf, 1e5], [1e5, 1e5]],
        [[-np.inf, 1e5], [1e5, 1e5]],
        [1e5, 1e5, 1e5],  # odd length
        [1e5] * 6,  # 3 joints for a 2-joint guard
        [[1e5, 1e5, 1e5], [1e5, 1e5, 1e5]],  # 3 muscles per joint
        [],
        [["a", "b"], ["c", "d"]],
        None,
    ],
)
def test_malformed_command_keeps_last_safe_command(bad: object) -> None:
    g = make_guard()
    good = np.array([[1e5, 2e5], [3e5, 4e5]])
    g.offer(good, 0.0)
    d = g.offer(bad, 0.01)  # type: ignore[arg-type]
    assert not d.accepted
    assert d.reason
    assert d.command is not None
    np.testing.assert_array_equal(d.command, good)
    np.testing.assert_array_equal(g.output(0.02), good)
    s = g.status(0.02)
    assert s["rejected"] == 1 and s["accepted"] == 1 and s["last_rejection"] == d.reason


def test_malformed_first_command_leaves_safe_state() -> None:
    g = make_guard()
    d = g.offer([[np.nan, 0.0], [0.0, 0.0]], 0.0)
    assert not d.accepted and d.command is None
    assert g.state(0.0) is GuardState.NO_COMMAND_YET
    np.testing.assert_array_equal(g.output(0.0), np.full((2, 2), P0))


def test_external_reject_is_counted() -> None:
    g = make_guard()
    d = g.reject("dims label 'foo'", 0.0)
    assert not d.accepted and d.warn
    assert g.status(0.0)["rejected"] == 1
    assert g.status(0.0)["last_rejection"] == "dims label 'foo'"


def test_rejected_commands_do_not_feed_the_watchdog() -> None:
    g = make_guard()
    g.offer(np.full((2, 2), 1e5), 0.0)
    for i in range(1, 30):  # a garbage stream every 10 ms for 0.29 s
        g.offer([np.nan] * 4, 0.01 * i)
    assert g.state(0.29) is GuardState.WATCHDOG
    np.testing.assert_array_equal(g.output(0.29), np.full((2, 2), P0))


def test_warnings_are_rate_limited() -> None:
    g = make_guard(warn_interval_s=1.0)
    warns = [g.offer([np.nan] * 4, 0.001 * i) for i in range(1500)]
    flags = [d.warn for d in warns]
    assert flags[0] and flags[1000]
    assert sum(flags) == 2
    assert warns[1000].suppressed == 999
    assert g.status(1.5)["rejected"] == 1500


def test_a_zero_warning_interval_warns_on_every_event() -> None:
    g = make_guard(warn_interval_s=0.0)  # allowed: 0 <= warn_interval_s
    assert [g.offer([np.nan] * 4, 0.001 * i).warn for i in range(5)] == [True] * 5


def test_clamp_warnings_have_their_own_limiter() -> None:
    g = make_guard()
    assert g.offer([np.nan] * 4, 0.0).warn
    d = g.offer(np.full(4, 1e9), 0.001)
    assert d.accepted and d.any_clamped and d.warn


# -------------------------------------------------------------------------- watchdog
@pytest.mark.parametrize(("policy", "expected"), [("hold", P0), ("vent", 0.0)])
def test_watchdog_applies_safe_state_then_recovers(policy: str, expected: float) -> None:
    g = make_guard(2, policy)
    cmd = np.full((2, 2), 1.23e5)
    g.offer(cmd, 10.0)
    np.testing.assert_array_equal(g.output(10.0 + TIMEOUT), cmd)  # exactly at the limit: still ok
    assert g.state(10.0 + TIMEOUT) is GuardState.OK
    assert g.state(10.0 + TIMEOUT + 1e-6) is GuardState.WATCHDOG
    np.testing.assert_array_equal(g.output(10.5), np.full((2, 2), expected))
    s = g.status(10.5)
    assert s["state"] == "watchdog" and s["watchdog_trips"] == 1
    assert s["last_command_age_s"] == pytest.approx(0.5)
    # commands return: recovery is immediate
    new = np.full((2, 2), 3.21e5)
    assert g.offer(new, 10.6).accepted
    assert g.state(10.6) is GuardState.OK
    np.testing.assert_array_equal(g.output(10.65), new)
    # a second expiry is a second trip
    g.output(11.0)
    g.output(11.1)
    assert g.status(11.1)["watchdog_trips"] == 2


def test_clock_going_backwards_does_not_expire() -> None:
    g = make_guard()
    g.offer(np.full(4, 1e5), 5.0)
    assert g.state(4.0) is GuardState.OK
    assert g.status(4.0)["last_command_age_s"] == 0.0


def test_non_finite_time_is_a_caller_error() -> None:
    g = make_guard()
    with pytest.raises(ValueError, match="now_s"):
        g.offer(np.full(4, 1e5), math.nan)
    with pytest.raises(ValueError, match="now_s"):
        g.output(math.inf)


# ----------------------------------------------------------------------------- e-stop
def test_estop_vents_and_latches_until_reset() -> None:
    g = make_guard(2, "hold")
    g.offer(np.full((2, 2), 2e5), 0.0)
    g.estop("operator button")
    assert g.estopped and g.state(0.0) is GuardState.ESTOP
    np.testing.assert_array_equal(g.output(0.0), np.zeros((2, 2)))
    for i in range(1, 20):  # fresh valid commands do not unlatch it
        d = g.offer(np.full((2, 2), 3e5), 0.01 * i)
        assert not d.accepted and "e-stop" in d.reason
        np.testing.assert_array_equal(g.output(0.01 * i), np.zeros((2, 2)))
    s = g.status(0.2)
    assert s["state"] == "estop" and s["estop_reason"] == "operator button"
    assert s["ignored_during_estop"] == 19 and s["rejected"] == 0
    g.estop("second press")  # keeps the first reason, counts once
    assert g.status(0.2)["estop_reason"] == "operator button" and g.status(0.2)["estops"] == 1

    assert g.reset() is True
    # no stale command is resumed: safe state until a new command
    assert g.state(0.21) is GuardState.NO_COMMAND_YET
    np.testing.assert_array_equal(g.output(0.21), np.full((2, 2), P0))
    assert g.offer(np.full((2, 2), 1e5), 0.22).accepted
    np.testing.assert_array_equal(g.output(0.22), np.full((2, 2), 1e5))


def test_estopped_reports_the_latch() -> None:
    g = make_guard()
    assert not g.estopped
    g.estop()
    assert g.estopped
    g.reset()
    assert not g.estopped


def test_estop_beats_the_watchdog_and_reset_without_estop_is_noop() -> None:
    g = make_guard(2, "hold")
    g.offer(np.full(4, 2e5), 0.0)
    assert g.reset() is False
    np.testing.assert_array_equal(g.output(0.01), np.full((2, 2), 2e5))
    g.estop()
    np.testing.assert_array_equal(g.output(100.0), np.zeros((2, 2)))  # not P0
    assert g.state(100.0) is GuardState.ESTOP


# -------------------------------------------------------------------- construction
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"p_min_pa": -1.0}, "p_min_pa must be >= 0"),
        ({"p_min_pa": 6e5}, "p_min_pa must be <= p_max_pa"),
        ({"p0_pa": 7e5}, "p0_pa must lie"),
        ({"p_min_pa": 1e5, "p0_pa": 5e4}, "p0_pa must lie"),  # P0 below P_min
        ({"p_max_pa": math.inf}, "p_max_pa must be finite"),
        ({"p_min_pa": [[0.0, math.nan], [0.0, 0.0]]}, "p_min_pa must be finite"),
        ({"p0_pa": [2e5, 2e5, math.inf, 2e5]}, "p0_pa must be finite"),
        ({"warn_interval_s": -1.0}, "warn_interval_s"),
        ({"warn_interval_s": math.nan}, "warn_interval_s"),
        ({"watchdog_timeout_s": 0.0}, "watchdog_timeout_s"),
        ({"watchdog_timeout_s": -0.1}, "watchdog_timeout_s"),
        ({"p_max_pa": [5e5] * 5}, "broadcastable"),  # longer than 2n: not the flat layout
        ({"p_max_pa": [[5e5, 5e5]] * 4}, r"broadcastable to \(2, 2\), got shape \(4, 2\)"),  # 2n rows: not flat either
        ({"watchdog_timeout_s": math.nan}, "watchdog_timeout_s"),
        ({"safe_state": "float"}, "safe_state must be 'hold' or 'vent'"),
        ({"p_max_pa": [1.0, 2.0, 3.0]}, "broadcastable"),
        ({"n_joints": 0}, "n_joints"),
    ],
)
def test_invalid_construction(kwargs: dict[str, object], match: str) -> None:
    args: dict[str, object] = {
        "n_joints": 2,
        "p_min_pa": 0.0,
        "p_max_pa": 5e5,
        "p0_pa": 2e5,
        "watchdog_timeout_s": 0.1,
        "safe_state": "hold",
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        CommandGuard(**args)  # type: ignore[arg-type]


def test_limits_in_the_flat_layout_are_right_then_left_per_joint() -> None:
    flat_max = [1e5, 2e5, 3e5, 4e5, 5e5, 6e5]  # (2n,) = joint 1 right, joint 1 left, joint 2 right, ...
    g = CommandGuard(3, 0.0, flat_max, 5e4, 0.1)
    np.testing.assert_array_equal(g.p_max, [[1e5, 2e5], [3e5, 4e5], [5e5, 6e5]])
    g.offer(np.full((3, 2), 1e6), 0.0)
    np.testing.assert_array_equal(g.output(0.0), [[1e5, 2e5], [3e5, 4e5], [5e5, 6e5]])
    pair = CommandGuard(3, [1e4, 2e4], 5e5, [1e5, 2e5], 0.1)  # a (2,) pair is (right, left) on every joint
    np.testing.assert_array_equal(pair.p_min, [[1e4, 2e4]] * 3)
    np.testing.assert_array_equal(pair.p0, [[1e5, 2e5]] * 3)


def test_the_flat_limit_layout_holds_for_any_joint_count() -> None:
    n = 300  # 2n = 600: beyond the small integers CPython shares, so only an equality test matches
    flat_max = np.arange(1.0, 2 * n + 1) * 1e3
    g = CommandGuard(n, 0.0, flat_max, 0.0, 0.1)
    np.testing.assert_array_equal(g.p_max, flat_max.reshape(n, 2))


def test_decision_fields_of_a_plain_accept_and_a_reject() -> None:
    g = make_guard(3)
    d = g.offer(np.full((3, 2), 2e5), 0.0)  # accepted, nothing clamped: nothing to warn about
    assert d.accepted and (d.reason, d.warn, d.suppressed) == ("", False, 0)
    bad = g.offer([1.0], 0.01)
    assert not bad.accepted and bad.clamped.shape == (3, 2) and not bad.clamped.any()
    assert bad.warn and not g.offer([1.0], 0.5).warn
    assert g.offer([1.0], 1.01).warn  # the default warning interval is 1 s
    plain = Decision(True, None, np.zeros((1, 2), dtype=bool))  # the documented defaults
    assert (plain.reason, plain.warn, plain.suppressed) == ("", False, 0)


def test_a_decision_is_a_value() -> None:
    # a node keeps the last decision for its diagnostics: nobody can rewrite what was decided
    d = make_guard().offer(np.full(4, 1e5), 0.0)
    with pytest.raises(AttributeError):  # immutable
        d.accepted = False  # type: ignore[misc]


def test_equal_limits_pin_every_output() -> None:
    g = CommandGuard(2, 3e5, 3e5, 3e5, 0.1)  # P_min == P_max is allowed (0 <= P_min <= P_max)
    d = g.offer([[1e5, 3e5], [9e5, 3e5]], 0.0)
    assert d.accepted
    np.testing.assert_array_equal(d.clamped, [[True, False], [True, False]])
    np.testing.assert_array_equal(g.output(0.0), np.full((2, 2), 3e5))


def test_watchdog_boundary_at_a_dyadic_timeout() -> None:
    # 0.125 s and 10.0 s are exact in binary, so the age at 10.125 s is exactly the timeout:
    # a command exactly as old as the timeout is still in force, one ulp older is not
    g = CommandGuard(2, P_MIN, P_MAX, P0, 0.125)
    cmd = np.full((2, 2), 1.23e5)
    g.offer(cmd, 10.0)
    assert 10.125 - 10.0 == 0.125
    assert g.state(10.125) is GuardState.OK
    np.testing.assert_array_equal(g.output(10.125), cmd)
    assert g.status(10.125)["watchdog_trips"] == 0
    later = math.nextafter(10.125, math.inf)
    assert g.state(later) is GuardState.WATCHDOG
    np.testing.assert_array_equal(g.output(later), np.full((2, 2), P0))
    assert g.status(later)["watchdog_trips"] == 1


def test_numpy_integer_joint_count_is_accepted() -> None:
    g = CommandGuard(np.int64(2), P_MIN, P_MAX, P0, TIMEOUT)  # type: ignore[arg-type]
    assert g.n_joints == 2 and type(g.n_joints) is int
    with pytest.raises(ValueError, match="n_joints"):
        CommandGuard(True, P_MIN, P_MAX, P0, TIMEOUT)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="n_joints"):
        CommandGuard(2.0, P_MIN, P_MAX, P0, TIMEOUT)  # type: ignore[arg-type]


def test_from_parameters_uses_schema_names() -> None:
    from pam_interfaces.params import validate_parameters

    params = validate_parameters({"safe_state": "vent"}, fill_defaults=True)
    g = CommandGuard.from_parameters(2, params)
    assert g.safe_state is SafeState.VENT
    assert g.watchdog_timeout_s == params["watchdog_timeout_s"]
    np.testing.assert_array_equal(g.p_max, np.full((2, 2), params["p_max_pa"]))
    np.testing.assert_array_equal(g.output(0.0), np.zeros((2, 2)))


def test_rate_limiter() -> None:
    r = RateLimiter(0.5)
    assert r.check(0.0) == (True, 0)
    assert r.check(0.1) == (False, 0)
    assert r.check(0.2) == (False, 0)
    assert r.check(0.5) == (True, 2)
    assert r.check(0.1) == (True, 0)  # clock went back: allowed
    with pytest.raises(ValueError):
        RateLimiter(-1.0)
