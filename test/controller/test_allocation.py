"""Constraint-aware pressure allocation (pam_controller.allocation).

Exact torque inside the envelope, limits respected, nearest achievable torque outside, the
symmetric split unchanged; the symmetric split itself (eq 31), its clipping and its kernel form.
"""

from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st
from law_cases import P0
import numpy as np
import pytest

from pam_controller import NominalModel, make_controller
from pam_controller.allocation import allocate, constrained_pressures
from pam_controller.valves import PressureLimits, muscle_pressures
from pam_model import PamManipulator
from pam_model.envelope import torque_envelope

FAST = settings(max_examples=60, deadline=None)
P_MAX = 8e5
LIMITS = PressureLimits(0.0, P_MAX)


def rig():
    man = PamManipulator.paper()
    return man.with_pre_contraction(man.pre_contractions * 0.5)


def applied_torque(man, q, pressures):
    """Return what the muscles apply: forces floored at zero (a slack muscle pulls nothing)."""
    return man.torque_from_forces(np.maximum(man.muscle_forces(q, pressures), 0.0))


def asked_torque(man, q, dp, p0):
    h, nu = man.h_and_nu(q, p0)
    return h + nu * dp


@FAST
@given(q1=st.floats(-1.0, 1.0), q2=st.floats(-0.3, 0.3), dp=st.lists(st.floats(-9e5, 9e5), min_size=2, max_size=2),
       p0=st.floats(2e5, 6e5))
def test_allocation_applies_the_asked_torque_or_the_nearest_achievable(q1, q2, dp, p0):
    man = rig()
    q, dp, p0 = np.array([q1, q2]), np.array(dp), np.full((2, 2), p0)
    gain, offset = man.gain_and_offset(q)
    out = constrained_pressures(dp, p0, gain, offset, man.spool_radii, 0.0, P_MAX)
    assert np.all((out.pressures >= 0.0) & (out.pressures <= P_MAX))
    env = torque_envelope(man, q, 0.0, P_MAX)
    wanted = asked_torque(man, q, dp, p0)
    np.testing.assert_allclose(applied_torque(man, q, out.pressures), np.clip(wanted, env.tau_min, env.tau_max),
                               atol=1e-9 * (1 + np.abs(wanted).max()))
    np.testing.assert_allclose(out.shortfall, wanted - applied_torque(man, q, out.pressures), atol=1e-8)
    taut = env.taut.all(axis=-1)
    inside = (wanted > env.tau_min) & (wanted < env.tau_max) & taut
    forces = man.muscle_forces(q, out.pressures)
    assert np.all(forces[inside] >= -1e-9)  # both muscles taut wherever the torque is achievable


def test_inside_the_box_the_split_is_bit_identical_to_the_symmetric_one():
    man = rig()
    q, p0 = np.array([0.3, -0.1]), np.full((2, 2), 4e5)
    gain, offset = man.gain_and_offset(q)
    dp = np.array([2.0e4, -3.1e4])
    sym = muscle_pressures(dp, p0, LIMITS)
    con = allocate("constrained", dp, p0, LIMITS, gain, offset, man.spool_radii)
    assert not sym.clipped.any() and not con.clipped.any()
    assert np.array_equal(con.pressures, sym.pressures)
    assert np.array_equal(con.saturation, np.zeros(2))


def test_the_exact_torque_point_is_the_nearest_to_p0_in_the_gain_metric():
    """The low bound binds: the split slides along the exact-torque line.

    Among the line's in-box points it is the one nearest P0 in Σ g_i (P_i − P0_i)² (checked on a
    fine line grid).
    """
    man = rig()
    q, p0 = np.array([0.9, 0.0]), np.full((2, 2), 3e5)
    gain, offset = man.gain_and_offset(q)
    g = -gain[0]
    dp = np.array([-2.8e5, 0.0])  # symmetric point: P_R = 20 kPa, below the right muscle's slack pressure
    out = constrained_pressures(dp, p0, gain, offset, man.spool_radii, 0.0, P_MAX)
    p = out.pressures[0]
    assert out.shortfall[0] == pytest.approx(0.0, abs=1e-9)
    s = p0[0] + dp[0] * np.array([1.0, -1.0])
    t = np.linspace(-4e9, 4e9, 200001)
    line = s[None, :] + t[:, None] * np.array([g[1], g[0]])
    forces = offset[0] - gain[0] * line
    ok = np.all((line >= 0.0) & (line <= P_MAX) & (forces >= 0.0), axis=1)
    dist = np.sum(g * (line - p0[0]) ** 2, axis=1)
    best = line[ok][np.argmin(dist[ok])]
    np.testing.assert_allclose(p, best, atol=abs(t[1] - t[0]) * g.max())
    assert man.muscle_forces(q, out.pressures)[0].min() == pytest.approx(0.0, abs=1e-9)  # on the slack bound


def test_outside_the_envelope_the_extreme_corner_is_chosen_and_saturation_reported():
    man = rig()
    q, p0 = np.array([0.2, 0.1]), np.full((2, 2), 4e5)
    gain, offset = man.gain_and_offset(q)
    env = torque_envelope(man, q, 0.0, P_MAX)
    cmd = allocate("constrained", np.array([5e6, -5e6]), p0, LIMITS, gain, offset, man.spool_radii)
    np.testing.assert_allclose(applied_torque(man, q, cmd.pressures), [env.tau_max[0], env.tau_min[1]], rtol=1e-12)
    assert cmd.pressures[0, 0] == P_MAX and cmd.pressures[1, 1] == P_MAX
    assert np.array_equal(cmd.saturation, [1.0, -1.0])


def test_min_force_keeps_both_muscles_pulling_at_least_that_much():
    man = rig()
    q, p0 = np.array([0.5, 0.2]), np.full((2, 2), 2e5)
    gain, offset = man.gain_and_offset(q)
    out = constrained_pressures(np.array([-1.9e5, 1.9e5]), p0, gain, offset, man.spool_radii, 0.0, P_MAX, min_force=5.0)
    assert man.muscle_forces(q, out.pressures).min() >= 5.0 - 1e-9


@FAST
@given(q1=st.floats(-1.0, 1.0), dp=st.floats(-1e6, 1e6), p0r=st.floats(1e5, 7e5), p0l=st.floats(1e5, 7e5),
       f_min=st.sampled_from([0.0, 3.0]))
def test_one_run_and_a_batch_of_one_give_the_same_command(q1, dp, p0r, p0l, f_min):
    man = rig()
    q = np.array([q1, 0.0])
    gain, offset = man.gain_and_offset(q)
    single = allocate("constrained", np.array([dp, 0.0]), np.array([[p0r, p0l], [3e5, 3e5]]), LIMITS, gain, offset,
                      man.spool_radii, f_min)
    batch = allocate("constrained", np.array([[dp, 0.0]]), np.array([[[p0r, p0l], [3e5, 3e5]]]), LIMITS, gain[None],
                     offset[None], man.spool_radii, f_min)
    for a, b in zip(single, batch):
        assert np.array_equal(a, b[0])


def test_symmetric_allocation_is_muscle_pressures_and_unknown_names_are_refused():
    dp, p0 = np.array([5e5, -1e5]), np.full((2, 2), 3.5e5)
    a, b = allocate("symmetric", dp, p0, LIMITS), muscle_pressures(dp, p0, LIMITS)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert np.array_equal(a.saturation, [1.0, 0.0])  # P_R clipped at 800 kPa: less torque than asked
    with pytest.raises(ValueError, match="allocation"):
        allocate("greedy", dp, p0, LIMITS)


def test_one_arm_split_agrees_with_a_batch_of_one():
    """PressureSplit on one arm and on a batch of one: the same command to rounding."""
    from pam_controller.allocation import PressureSplit
    from pam_controller.nominal import NominalModel

    man = rig()
    model = NominalModel(man, np.full((2, 2), 4.6e5))
    split = PressureSplit("constrained", 2.0)
    for q1, dp in ((0.9, [-3e5, 1e5]), (-0.7, [2.5e5, -2e5]), (0.1, [1e4, 0.0])):
        q = np.array([q1, 0.2])
        one = split(model, q, np.array(dp), LIMITS)
        batch = split(model, q[None], np.array([dp]), LIMITS)
        np.testing.assert_allclose(one.pressures, batch.pressures[0], rtol=1e-12, atol=1e-6)
        assert np.array_equal(one.saturation, batch.saturation[0])


def test_valve_split_is_eq_31_per_muscle():
    cmd = muscle_pressures(np.array([1e4, -2e4]), P0)
    assert np.array_equal(cmd.pressures, [[3.6e5, 2.9e5], [3.0e5, 3.8e5]])
    assert not np.any(cmd.clipped)


def test_valve_clipping_is_reported():
    dp = np.array([[4e5, 0.0], [-1e5, 1e3]])  # a batch of two
    cmd = muscle_pressures(dp, P0, PressureLimits(0.0, 6e5))
    assert np.all((cmd.pressures >= 0.0) & (cmd.pressures <= 6e5))
    raw = P0 + dp[..., None] * np.array([1.0, -1.0])
    assert np.array_equal(cmd.clipped, (raw < 0.0) | (raw > 6e5))
    assert cmd.clipped.sum() == 2  # 7.5e5 → 6e5 and −1e5 → 0
    assert np.array_equal(cmd.pressures[~cmd.clipped], raw[~cmd.clipped])


def test_unlimited_valves_pass_everything_through():
    cmd = muscle_pressures(np.array([-9e5, 9e5]), P0)
    assert cmd.pressures.min() < 0 and not np.any(cmd.clipped)


@pytest.mark.parametrize("limits", [PressureLimits(), PressureLimits(0.0, 6e5), PressureLimits(p_min=1e5),
                                    PressureLimits(p_max=4e5)], ids=["none", "both", "min", "max"])
def test_the_kernel_split_of_one_arm_is_muscle_pressures_bit_for_bit(limits):
    from pam_controller.allocation import PressureSplit
    from pam_model.config import load_config, manipulator_from_config

    man = manipulator_from_config(load_config(Path(__file__).resolve().parents[2] / "config" / "three_link.yaml"))
    rng = np.random.default_rng(7)
    for _ in range(50):
        dp = rng.normal(0.0, 3e5, 3)
        dp[rng.integers(3)] = rng.choice([np.nan, np.inf, -np.inf, 0.0, -0.0, 2.5e5])
        p0 = rng.uniform(1e5, 5e5, (3, 2))
        with np.errstate(invalid="ignore"):  # ±inf − ±inf in the reference's lost torque is the case under test
            want = muscle_pressures(dp, p0, limits)
        law = make_controller("afftsmc", NominalModel(man, p0)).native_law()
        out = np.asarray(PressureSplit().in_kernel(limits).pressures(law, dp))
        got = (out[:6].reshape(3, 2), out[12:])
        for a, b in zip(got, (want.pressures, want.saturation)):
            assert np.array_equal(a, b, equal_nan=True) and np.array_equal(np.signbit(a), np.signbit(b))
        assert np.array_equal(out[6:12].reshape(3, 2) != 0.0, want.clipped)
