"""CommandGuard under random operations (Hypothesis): a reference model's output, and its limits.

A stateful machine compares the guard with a tiny model of it; a barrage of good, flat, wrong-length
and non-finite commands never moves the output outside [P_min, P_max] (or a vent).
"""

from __future__ import annotations

import math

from guard_cases import P_MAX, P_MIN, make_guard
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, rule
import numpy as np

from pam_interfaces.runtime.command_guard import CommandGuard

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
