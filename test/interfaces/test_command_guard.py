"""Behaviour of CommandGuard, the valve-driver seam (pure Python, no ROS)."""

from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, rule
import numpy as np
import pytest

from pam_interfaces.runtime.command_guard import CommandGuard
from pam_interfaces.runtime.guard_state import Decision, GuardState, SafeState
from pam_interfaces.runtime.rate_limit import RateLimiter

P_MIN = 5.0e4
P_MAX = 5.0e5
P0 = 2.5e5
TIMEOUT = 0.1


def make_guard(n: int = 2, safe_state: str = "hold", **kw: object) -> CommandGuard:
    return CommandGuard(n, P_MIN, P_MAX, P0, TIMEOUT, safe_state, **kw)  # type: ignore[arg-type]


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


# ------------------------------------------------------------ property-based barrage
finite = st.floats(-1e7, 1e7, allow_nan=False)
any_float = st.one_of(finite, st.just(math.nan), st.just(math.inf), st.just(-math.inf))


@st.composite
def commands(draw: st.DrawFn, n: int) -> object:
    kind = draw(st.sampled_from(["good", "good", "good", "flat", "wrong_len", "nonfinite"]))
    if kind == "good":
        return np.array(draw(st.lists(finite, min_size=2 * n, max_size=2 * n))).reshape(n, 2)
    if kind == "flat":
        return draw(st.lists(finite, min_size=2 * n, max_size=2 * n))
    if kind == "wrong_len":
        size = draw(st.integers(0, 3 * n).filter(lambda k: k != 2 * n))
        return draw(st.lists(finite, min_size=size, max_size=size))
    values = draw(st.lists(any_float, min_size=2 * n, max_size=2 * n))
    values[draw(st.integers(0, 2 * n - 1))] = draw(st.sampled_from([math.nan, math.inf, -math.inf]))
    return values


class GuardModel(RuleBasedStateMachine):
    """Compare CommandGuard with a tiny reference model under random operations."""

    @initialize(
        n=st.integers(1, 4),
        p_min=st.floats(0.0, 2e5),
        span=st.floats(1.0, 6e5),
        frac=st.floats(0.0, 1.0),
        policy=st.sampled_from(["hold", "vent"]),
        timeout=st.floats(0.001, 1.0),
    )
    def setup(
        self, n: int, p_min: float, span: float, frac: float, policy: str, timeout: float
    ) -> None:
        self.n = n
        self.p_min, self.p_max = p_min, p_min + span
        self.p0 = min(self.p_max, max(self.p_min, p_min + frac * span))
        self.policy, self.timeout = policy, timeout
        self.guard = CommandGuard(n, self.p_min, self.p_max, self.p0, timeout, policy)
        self.now = 0.0
        self.cmd: np.ndarray | None = None
        self.t_cmd = 0.0
        self.estopped = False

    @rule(data=st.data())
    def offer(self, data: st.DataObject) -> None:
        values = data.draw(commands(self.n))
        d = self.guard.offer(values, self.now)  # type: ignore[arg-type]
        arr = np.asarray(values, dtype=float) if len(np.shape(values)) else None
        valid = arr is not None and arr.size == 2 * self.n and bool(np.isfinite(arr).all())
        if self.estopped:
            assert not d.accepted
        elif valid:
            assert arr is not None
            expected = np.clip(arr.reshape(self.n, 2), self.p_min, self.p_max)
            assert d.accepted
            np.testing.assert_array_equal(d.command, expected)
            np.testing.assert_array_equal(
                d.clamped,
                (arr.reshape(self.n, 2) < self.p_min) | (arr.reshape(self.n, 2) > self.p_max),
            )
            self.cmd, self.t_cmd = expected, self.now
        else:
            assert not d.accepted and d.reason

    @rule(dt=st.floats(0.0, 0.5))
    def advance(self, dt: float) -> None:
        self.now += dt

    @rule()
    def estop(self) -> None:
        self.guard.estop()
        self.estopped = True

    @rule()
    def reset(self) -> None:
        was = self.guard.reset()
        assert was == self.estopped
        if self.estopped:
            self.cmd = None
        self.estopped = False

    @invariant()
    def output_matches_model_and_stays_in_limits(self) -> None:
        if not hasattr(self, "guard"):
            return
        out = self.guard.output(self.now)
        assert out.shape == (self.n, 2) and np.isfinite(out).all()
        if self.estopped:
            expected = np.zeros((self.n, 2))
        elif self.cmd is not None and self.now - self.t_cmd <= self.timeout:
            expected = self.cmd
        else:
            expected = np.full((self.n, 2), self.p0 if self.policy == "hold" else 0.0)
        np.testing.assert_array_equal(out, expected)
        vented = bool((out == 0.0).all())
        in_limits = bool(((out >= self.p_min) & (out <= self.p_max)).all())
        assert in_limits or vented


TestGuardModel = GuardModel.TestCase
# budgets relative to the loaded hypothesis profile: 150 and 200 examples under the default
# (100), 30 and 40 under make mutation's `mutation` profile (20), where every mutant reruns them
TestGuardModel.settings = settings(
    max_examples=3 * settings.default.max_examples // 2,
    stateful_step_count=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)


@settings(max_examples=2 * settings.default.max_examples, deadline=None)
@given(
    barrage=st.lists(st.tuples(commands(2), st.floats(0.0, 0.2)), min_size=1, max_size=60),
    policy=st.sampled_from(["hold", "vent"]),
)
def test_output_never_leaves_limits_under_barrage(
    barrage: list[tuple[object, float]], policy: str
) -> None:
    g = make_guard(2, policy)
    now = 0.0
    for values, dt in barrage:
        now += dt
        g.offer(values, now)  # type: ignore[arg-type]
        out = g.output(now)
        assert np.isfinite(out).all()
        assert ((out >= P_MIN) & (out <= P_MAX)).all() or (policy == "vent" and (out == 0).all())
