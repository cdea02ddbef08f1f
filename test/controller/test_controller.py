"""Control laws (pam_controller).

The reaching laws they are designed to impose, the nominal model of eq (43), the sampled/continuous
interface, valve split, and input validation.
"""
import copy
import dataclasses
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
import yaml

from pam_controller import (
    CONTROLLERS,
    Gains,
    NominalModel,
    PressureLimits,
    Reference,
    make_controller,
    muscle_pressures,
)
from pam_controller.adaptation import PAPER
from pam_controller.config import controller_config, read_p0
from pam_controller.sliding_mode import ANTI_WINDUP, CHATTER_LOOP_GAIN
from pam_interfaces.runtime.config_file import default_config_path
from pam_model import PamManipulator, load_config
from pam_model.config import ConfigError
from pam_sim.plant import Plant

FAST = settings(max_examples=40, deadline=None)
KINDS = sorted(CONTROLLERS)
P0 = np.array([[3.5e5, 3.0e5], [3.2e5, 3.6e5]])  # deliberately unequal per muscle [Pa]


@pytest.fixture(scope="module")
def model():
    return NominalModel(PamManipulator.paper(), P0)


def angles(bound):
    return st.lists(st.floats(-bound, bound), min_size=2, max_size=2).map(np.array)


def errors():
    """Per-joint tracking errors with |e| ≥ 0.01 rad, far from the regularisation ε = 1e-4."""
    return st.lists(st.tuples(st.floats(0.01, 0.3), st.sampled_from([-1.0, 1.0])), min_size=2, max_size=2).map(
        lambda items: np.array([m * s for m, s in items]))


# -- the nominal model ------------------------------------------------------------------------
@FAST
@given(q=angles(0.9), qd=angles(3.0), accel=angles(50.0))
def test_pressure_for_acceleration_inverts_eq_43(model, q, qd, accel):
    # u = B_u⁻¹ (a − F) is computed without inverting B_u; check F + B_u u = a against eq (43)
    dp = model.pressure_for_acceleration(q, qd, accel)
    drift, gain = model.drift_and_input_gain(q, qd)
    assert drift + gain @ dp == pytest.approx(accel, rel=1e-9, abs=1e-9)


@FAST
@given(q=angles(0.9), qd=angles(3.0), accel=angles(50.0))
def test_nominal_pressures_give_the_acceleration_on_a_perfect_plant(model, q, qd, accel):
    # ties the valve split P0 ± ΔP and the true muscle forces to the nominal H(q) + V(q) ΔP
    plant = Plant(model.manipulator, mass_factor=1.0)
    dp = model.pressure_for_acceleration(q, qd, accel)
    x = np.concatenate([q, qd])
    qdd = plant.derivative(0.0, x, muscle_pressures(dp, model.p0).pressures)[2:]
    assert qdd == pytest.approx(accel, rel=1e-8, abs=1e-8)


# -- the laws ---------------------------------------------------------------------------------
#: ṡ each law imposes on its nominal model (AFFTSMC eqs 44–46; ABFTSMC: the backstepping design,
#: whose extra −e cancels the cross term of V = ½eᵀe + ½sᵀs)
REACHING = {
    "afftsmc": lambda e, s, gamma, g: -g.k * s - gamma * np.tanh(s / g.phi_c),
    "abftsmc": lambda e, s, gamma, g: -e - g.k * s - gamma * np.tanh(s / g.phi_c),
}


@pytest.mark.parametrize("kind", KINDS)
@FAST
@given(qref=angles(0.6), e=errors(), ed=angles(2.0), qdd_ref=angles(5.0), gamma=st.floats(0.0, 30.0))
def test_law_imposes_its_reaching_dynamics(model, kind, qref, e, ed, qdd_ref, gamma):
    ctrl = make_controller(kind, model)
    g = ctrl.gains
    ref = Reference(qref, np.array([0.5, -0.2]), qdd_ref)
    q, qd = qref + e, ref.qd + ed
    out = ctrl.control(q, qd, ref, np.full(2, gamma))
    drift, gain = model.drift_and_input_gain(q, qd)
    edd = drift + gain @ out.dp - ref.qdd  # ë on the nominal model under this ΔP
    h = 1e-7
    ds_de = (ctrl.surface(e + h, ed) - ctrl.surface(e - h, ed)) / (2 * h)  # the surface is per joint
    s_rate = ds_de * ed + edd  # ∂s/∂ė = 1 for both surfaces
    # the law uses (e² + ε²)^((k2−1)/2) for |e|^(k2−1); that leaves exactly this residual in ṡ
    residual = g.c2 * g.k2 * ed * (np.abs(e) ** (g.k2 - 1) - (e * e + g.e_reg**2) ** ((g.k2 - 1) / 2))
    expected = REACHING[kind](e, out.surface, gamma, g) + residual
    scale = 1.0 + np.abs(out.surface).max() * g.k + gamma + np.abs(ed).max() * np.abs(ds_de).max()
    assert s_rate == pytest.approx(expected, abs=1e-7 * scale)
    assert out.error == pytest.approx(e, abs=1e-15)


@FAST
@given(qref=angles(0.6), e=errors(), ed=angles(2.0), gamma=st.floats(0.0, 30.0))
def test_terminal_abftsmc_is_afftsmc_plus_the_backstepping_term(model, qref, e, ed, gamma):
    # same surface as AFFTSMC; the asked acceleration differs exactly by the −e of backstepping
    ref = Reference(qref, np.array([0.5, -0.2]), np.array([1.0, -2.0]))
    af = make_controller("afftsmc", model)
    ab = make_controller("abftsmc", model, virtual="terminal")
    s_af, s_ab = af.surface(e, ed), ab.surface(e, ed)
    assert np.array_equal(s_af, s_ab)
    g = np.full(2, gamma)
    diff = ab.acceleration(e, ed, s_ab, ref, g) - af.acceleration(e, ed, s_af, ref, g)
    assert diff == pytest.approx(-e, abs=1e-12)


@pytest.mark.parametrize(("kind", "options", "fast"), [
    ("afftsmc", {}, True), ("abftsmc", {"virtual": "terminal"}, True), ("abftsmc", {"virtual": "linear"}, False)])
def test_fast_surface_says_which_c1_term_the_surface_has(model, kind, options, fast):
    ctrl = make_controller(kind, model, **options)
    g, e = ctrl.gains, np.array([0.2, -0.05])
    c1_term = g.c1 * np.abs(e) ** g.k1 * np.sign(e) if fast else g.c1 * e
    assert ctrl.fast_surface is fast
    assert ctrl.surface(e, np.zeros(2)) == pytest.approx(c1_term + g.c2 * np.abs(e) ** g.k2 * np.sign(e), rel=1e-14)


def test_abftsmc_virtual_form_is_validated_and_read_from_config():
    with pytest.raises(ValueError, match="virtual control must be one of"):
        make_controller("abftsmc", NominalModel(PamManipulator.paper(), P0), virtual="cubic")
    cfg = load_config(default_config_path())
    cfg["controller"] = {**cfg["controller"], "type": "abftsmc", "abftsmc_virtual": "terminal"}
    assert controller_config(cfg).build().virtual == "terminal"
    cfg["controller"]["abftsmc_virtual"] = "cubic"
    with pytest.raises(ConfigError, match="controller.abftsmc_virtual"):
        controller_config(cfg)


@pytest.mark.parametrize("kind", KINDS)
def test_on_the_reference_the_law_is_feedforward_only(model, kind):
    # e = ė = 0 exactly: s = 0 and the regularised |e|^(k2−1) stays finite, so ΔP is the
    # pressure that gives q̈_d, whatever γ
    ctrl = make_controller(kind, model)
    ref = Reference(np.array([0.3, -0.2]), np.array([0.4, 1.0]), np.array([-1.0, 2.0]))
    out = ctrl.control(ref.q, ref.qd, ref, np.array([5.0, 20.0]))
    assert np.array_equal(out.surface, np.zeros(2))
    assert out.dp == pytest.approx(model.pressure_for_acceleration(ref.q, ref.qd, ref.qdd), rel=1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_terminal_term_is_finite_at_zero_error_with_motion(model, kind):
    # e = 0, ė ≠ 0, γ = 0: s = ė, the c1 slope is c1 (ABFTSMC's linear virtual control) or
    # c1 k1 |0|^(k1−1) = 0, and the terminal slope is regularised to c2 k2 ε^(k2−1), so the asked
    # acceleration is q̈_d − (c1 slope + c2 k2 ε^(k2−1) + k) ė: finite, and growing as ε shrinks
    ctrl = make_controller(kind, model)
    ref = Reference(np.array([0.3, -0.2]), np.zeros(2), np.zeros(2))
    qd = np.array([0.5, -0.5])
    out = ctrl.control(ref.q, qd, ref, np.zeros(2))
    assert np.all(np.isfinite(out.dp))
    asked = []
    for eps in (ctrl.gains.e_reg, 1e-3, 1e-6):
        finer = make_controller(kind, model, ctrl.gains.replace(e_reg=eps))
        g = finer.gains
        c1_slope = g.c1 if getattr(finer, "virtual", None) == "linear" else 0.0
        accel = ref.qdd - (c1_slope + g.c2 * g.k2 * eps ** (g.k2 - 1.0) + g.k) * qd
        dp = finer.control(ref.q, qd, ref, np.zeros(2)).dp
        assert np.all(np.isfinite(dp))
        assert dp == pytest.approx(model.pressure_for_acceleration(ref.q, qd, accel), rel=1e-12)
        asked.append(np.abs(accel))
    assert np.all(asked[2] > asked[1])  # ε^(k2−1) grows as ε → 0 (0 < k2 < 1)


def test_the_two_surfaces_differ_only_in_their_linear_and_power_terms(model):
    g = Gains.paper()
    e, ed = np.array([0.2, -0.05]), np.array([0.1, 0.3])
    aff = make_controller("afftsmc", model).surface(e, ed)
    abf = make_controller("abftsmc", model).surface(e, ed)
    power = g.c2 * np.abs(e) ** g.k2 * np.sign(e)
    assert aff == pytest.approx(ed + g.c1 * np.abs(e) ** g.k1 * np.sign(e) + power, rel=1e-14)  # eq (39)
    assert abf == pytest.approx(ed + g.c1 * e + power, rel=1e-14)


# -- the interface: continuous (γ as ODE state) and sampled (γ advanced per sample) -------------
@pytest.mark.parametrize("kind", KINDS)
def test_step_outputs_with_current_gamma_then_advances_it(model, kind):
    ctrl = make_controller(kind, model, Gains(gamma0=2.0), adaptation=PAPER)
    ref = Reference(np.array([0.1, 0.0]), np.array([1.0, 0.5]), np.zeros(2))
    q, qd, dt = np.array([0.3, 0.2]), np.array([0.0, 0.1]), 1e-3
    expected = ctrl.control(q, qd, ref, np.full(2, 2.0), dt)
    assert np.array_equal(ctrl.gamma, [2.0, 2.0])  # control() leaves the state alone
    out = ctrl.step(q, qd, ref, dt)
    assert np.array_equal(out.dp, expected.dp) and np.array_equal(out.gamma, [2.0, 2.0])
    assert ctrl.gamma == pytest.approx(2.0 + ctrl.gains.rho * np.abs(out.surface) * dt, rel=1e-15)
    assert np.array_equal(ctrl.gamma_rate(out.surface), ctrl.gains.rho * np.abs(out.surface))
    ctrl.set_gains(ctrl.gains.replace(k=3.0))
    assert ctrl.gamma == pytest.approx(2.0 + ctrl.gains.rho * np.abs(out.surface) * dt)  # kept
    ctrl.reset()
    assert np.array_equal(ctrl.gamma, [2.0, 2.0])


@pytest.mark.parametrize("kind", KINDS)
def test_loop_gain_is_reported_per_joint(model, kind):
    gains = Gains(gamma0=[1.0, 15.0])
    ctrl = make_controller(kind, model, gains)
    ref = Reference(np.zeros(2), np.zeros(2), np.zeros(2))
    out = ctrl.step(np.array([0.1, 0.1]), np.zeros(2), ref, 1e-3)
    expected = 1e-3 * (gains.k + np.array([1.0, 15.0]) / gains.phi_c)  # T_s (k + γ/φ_c)
    assert out.loop_gain == pytest.approx(expected, rel=1e-14)
    assert list(out.chatter_risk) == list(expected > CHATTER_LOOP_GAIN) == [False, True]
    assert not np.any(ctrl.control(np.array([0.1, 0.1]), np.zeros(2), ref, ctrl.gamma).loop_gain)  # continuous


@pytest.mark.parametrize("kind", KINDS)
def test_swapped_gains_govern_the_next_output(model, kind):
    # set_gains at run time (the node's parameter callback): the next output is the new law's
    ctrl = make_controller(kind, model)
    ref = Reference(np.array([0.1, 0.0]), np.array([1.0, 0.5]), np.array([0.5, -1.0]))
    q, qd, gamma = np.array([0.3, 0.2]), np.array([0.0, 0.1]), np.array([4.0, 9.0])
    before = ctrl.control(q, qd, ref, gamma)
    swapped = ctrl.gains.replace(k=3.0 * ctrl.gains.k, c2=0.5 * ctrl.gains.c2)
    ctrl.set_gains(swapped)
    after = ctrl.control(q, qd, ref, gamma)
    fresh = make_controller(kind, model, swapped).control(q, qd, ref, gamma)
    assert np.array_equal(after.dp, fresh.dp) and np.array_equal(after.surface, fresh.surface)
    assert not np.array_equal(after.dp, before.dp)


@pytest.mark.parametrize("kind", KINDS)
def test_a_batch_of_states_under_one_gain_set_equals_each_state(model, kind):
    # unbatched gains, states (and γ) with a leading batch axis: the numpy path answers each row
    # as the single-arm path does, and step() advances γ per row by ρ|s|·T_s
    q = np.array([[0.3, 0.2], [0.1, -0.1], [-0.4, 0.5]])
    qd = np.array([[0.0, 0.1], [1.0, -0.5], [0.2, 0.2]])
    gamma = np.array([[1.0, 2.0], [0.0, 5.0], [3.0, 3.0]])
    ref = Reference(np.array([0.2, 0.0]), np.array([0.5, 0.5]), np.array([-0.2, 1.0]))
    batch = make_controller(kind, model, adaptation=PAPER)
    batch.gamma = gamma.copy()
    out = batch.step(q, qd, ref, 1e-3)
    for i in range(len(q)):
        single = make_controller(kind, model, adaptation=PAPER)
        single.gamma = gamma[i].copy()
        one = single.step(q[i], qd[i], ref, 1e-3)
        assert out.dp[i] == pytest.approx(one.dp, rel=1e-12)
        assert out.surface[i] == pytest.approx(one.surface, rel=1e-12)
        assert batch.gamma[i] == pytest.approx(single.gamma, rel=1e-12)
    assert np.all(batch.gamma > gamma)  # |s| > 0 in every row: γ only grows


@pytest.mark.parametrize("kind", KINDS)
def test_a_batch_of_states_can_share_one_gamma(model, kind):
    # states with a batch axis, γ of shape (n,): every row is answered with that γ
    q = np.array([[0.3, 0.2], [0.1, -0.1]])
    qd = np.array([[0.0, 0.1], [1.0, -0.5]])
    gamma = np.array([4.0, 9.0])
    ref = Reference(np.array([0.2, 0.0]), np.array([0.5, 0.5]), np.array([-0.2, 1.0]))
    ctrl = make_controller(kind, model)
    out = ctrl.control(q, qd, ref, gamma, 1e-3)
    for i in range(len(q)):
        assert out.dp[i] == pytest.approx(ctrl.control(q[i], qd[i], ref, gamma, 1e-3).dp, rel=1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_swapped_per_joint_gains_govern_the_next_output(model, kind):
    ctrl = make_controller(kind, model, Gains(c1=[20.0, 25.0], k=[6.0, 4.0]))
    ref = Reference(np.array([0.1, 0.0]), np.array([1.0, 0.5]), np.array([0.5, -1.0]))
    q, qd, gamma = np.array([0.3, 0.2]), np.array([0.0, 0.1]), np.array([4.0, 9.0])
    ctrl.control(q, qd, ref, gamma)
    swapped = Gains(c1=[20.0, 30.0], k=[6.0, 4.0])
    ctrl.set_gains(swapped)
    fresh = make_controller(kind, model, swapped)
    assert np.array_equal(ctrl.control(q, qd, ref, gamma).dp, fresh.control(q, qd, ref, gamma).dp)


@pytest.mark.parametrize("kind", KINDS)
def test_plain_lists_are_read_as_arrays(model, kind):
    ctrl = make_controller(kind, model)
    ref = Reference([0.1, 0.0], [1.0, 0.5], [0.5, -1.0])
    as_lists = ctrl.control([0.3, 0.2], [0.0, 0.1], ref, [4.0, 9.0], 1e-3)
    as_arrays = ctrl.control(np.array([0.3, 0.2]), np.array([0.0, 0.1]), Reference(*map(np.array, ref)),
                             np.array([4.0, 9.0]), 1e-3)
    for field in dataclasses.fields(as_arrays):
        assert np.array_equal(getattr(as_lists, field.name), getattr(as_arrays, field.name))


@pytest.mark.parametrize("kind", KINDS)
def test_one_gamma_for_all_joints_broadcasts(model, kind):
    ctrl = make_controller(kind, model)
    ref = Reference(np.array([0.1, 0.0]), np.array([1.0, 0.5]), np.array([0.5, -1.0]))
    q, qd = np.array([0.3, 0.2]), np.array([0.0, 0.1])
    one, each = ctrl.control(q, qd, ref, 6.0, 1e-3), ctrl.control(q, qd, ref, np.full(2, 6.0), 1e-3)
    assert one.dp == pytest.approx(each.dp, rel=1e-12)
    assert one.loop_gain == pytest.approx(each.loop_gain, rel=1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_one_arm_is_answered_by_its_kernel_law_built_once(model, kind):
    # control() of an unbatched arm is the kernel law's answer bit for bit; the law is built once
    # per (model, gains) and rebuilt when the gains are swapped
    ctrl = make_controller(kind, model)
    law = ctrl.native_law()
    assert law is not None and ctrl.native_law() is law
    ref = Reference(np.array([0.1, 0.0]), np.array([1.0, 0.5]), np.array([0.5, -1.0]))
    q, qd, gamma = [0.3, 0.2], [0.0, 0.1], [4.0, 9.0]
    out = ctrl.control(np.array(q), np.array(qd), ref, np.array(gamma), 1e-3)
    direct = np.asarray(law.output(np.array(q + qd), np.concatenate(ref), np.array(gamma), 1e-3))
    assert out.dp.tolist() == direct[:2].tolist() and out.surface.tolist() == direct[4:6].tolist()
    ctrl.set_gains(ctrl.gains.replace(k=2.0))
    assert ctrl.native_law() is not law


def test_chatter_risk_is_above_the_limit_not_at_it(model):
    # T_s (k + γ/φ_c) = 0.5 · (1 + 0.5/0.5) = 1 exactly in floats: at the limit, not above it
    ctrl = make_controller("afftsmc", model, Gains(k=1.0, phi_c=0.5))
    ref = Reference(np.zeros(2), np.zeros(2), np.zeros(2))
    out = ctrl.control(np.array([0.1, 0.1]), np.zeros(2), ref, np.array([0.5, 0.5 + 1e-9]), 0.5)
    assert out.loop_gain[0] == CHATTER_LOOP_GAIN and list(out.chatter_risk) == [False, True]


@pytest.mark.parametrize("kind", KINDS)
def test_a_batch_of_p0_equals_separate_models(kind):
    # one P0 per run (batch axis first, more runs than joints): each row is its own model's answer
    p0 = np.stack([P0, 0.8 * P0, 1.2 * P0])
    batch = make_controller(kind, NominalModel(PamManipulator.paper(), p0))
    q, qd = np.array([0.3, 0.2]), np.array([0.0, 0.1])
    ref = Reference(np.array([0.2, 0.0]), np.array([0.5, 0.5]), np.array([-0.2, 1.0]))
    out = batch.control(q, qd, ref, np.full(2, 2.0))  # one state, broadcast against the P0 batch
    for i in range(3):
        one = make_controller(kind, NominalModel(PamManipulator.paper(), p0[i])).control(q, qd, ref, np.full(2, 2.0))
        assert out.dp[i] == pytest.approx(one.dp, rel=1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_one_state_broadcasts_against_a_batch_of_gamma(model, kind):
    # arrays broadcast over leading batch axes: one (n,) state against a (B, n) γ gives B rows
    # (through control's dispatch to the numpy path), each the one-arm answer (float path) for
    # its own γ, every field widened to (B, n)
    ctrl = make_controller(kind, model)
    ref = Reference(np.array([0.1, 0.0]), np.array([1.0, 0.5]), np.array([0.5, -1.0]))
    q, qd = np.array([0.3, 0.2]), np.array([0.0, 0.1])
    gammas = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 60.0]])
    out = ctrl.control(q, qd, ref, gammas, 1e-3)
    for i, gamma in enumerate(gammas):
        one = ctrl.control(q, qd, ref, gamma, 1e-3)
        for field in dataclasses.fields(out):
            assert getattr(out, field.name).shape == (3, 2)
            assert getattr(out, field.name)[i] == pytest.approx(getattr(one, field.name), rel=1e-12)
    assert len({tuple(row) for row in out.dp}) == 3  # γ reaches the answer


@pytest.mark.parametrize("kind", KINDS)
def test_a_batch_of_one_p0_keeps_its_batch_axis(kind):
    batch = make_controller(kind, NominalModel(PamManipulator.paper(), P0[None]))
    one = make_controller(kind, NominalModel(PamManipulator.paper(), P0))
    q, qd = np.array([0.3, 0.2]), np.array([0.0, 0.1])
    ref = Reference(np.array([0.2, 0.0]), np.array([0.5, 0.5]), np.array([-0.2, 1.0]))
    out = batch.control(q, qd, ref, np.full(2, 2.0))
    assert out.dp.shape == (1, 2)
    assert out.dp[0] == pytest.approx(one.control(q, qd, ref, np.full(2, 2.0)).dp, rel=1e-12)


def test_an_output_is_a_value():
    # the node keeps the last output for its diagnostics while the next one is computed
    out = make_controller("afftsmc", NominalModel(PamManipulator.paper(), P0)).control(
        np.zeros(2), np.zeros(2), Reference(np.zeros(2), np.zeros(2), np.zeros(2)), np.zeros(2))
    with pytest.raises(dataclasses.FrozenInstanceError):
        out.dp = np.ones(2)


@pytest.mark.parametrize("kind", KINDS)
def test_batched_gains_equal_separate_controllers_bit_for_bit(model, kind):
    ks = np.array([[2.0], [6.0], [9.0]])  # one k per run, batch axis first
    batch = make_controller(kind, model, Gains(k=ks, gamma0=1.0))
    q = np.array([[0.3, 0.2], [0.1, -0.1], [-0.4, 0.5]])
    qd = np.array([[0.0, 0.1], [1.0, -0.5], [0.2, 0.2]])
    ref = Reference(np.array([0.2, 0.0]), np.array([0.5, 0.5]), np.array([-0.2, 1.0]))
    out = batch.step(q, qd, ref, 1e-3)
    for i, k in enumerate(ks[:, 0]):
        single = make_controller(kind, model, Gains(k=k, gamma0=1.0))
        one = single.step(q[i], qd[i], ref, 1e-3)
        assert np.array_equal(out.dp[i], one.dp)
        assert np.array_equal(batch.gamma[i], single.gamma)


# -- anti-windup (controller.anti_windup) ----------------------------------------------------
# saturation sign per joint: +1 the muscles give less torque than asked, −1 more, 0 neither;
# the switching term −γ tanh(s/φ_c) pushes against sign(s)
HELD = [(1.0, -0.5), (-1.0, 0.5)]  # (saturation, s): the saturation opposes sign(s)
FREE = [(1.0, 0.5), (-1.0, -0.5), (0.0, 0.5), (0.0, -0.5), (1.0, 0.0), (-1.0, 0.0)]  # s = 0: γ̇ = ρ|s| = 0


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize(("saturation", "s"), HELD + FREE)
def test_conditional_anti_windup_holds_gamma_only_against_the_saturation(model, kind, saturation, s):
    gains = Gains(gamma0=2.0, rho=4.0)
    ctrl = make_controller(kind, model, gains, anti_windup="conditional", adaptation=PAPER)
    surface, sat = np.array([s, 0.25]), np.array([saturation, 0.0])  # joint 2 never saturates
    rate = ctrl.gamma_rate(surface, sat)
    held = (saturation, s) in HELD
    assert rate[0] == (0.0 if held else 4.0 * abs(s)) and rate[1] == 4.0 * 0.25
    # the kernel (the continuous scheme's right-hand side, every sampled period) follows the same rule
    assert np.asarray(ctrl.native_law().rates(surface, sat, [2.0, 2.0], 0.0)).tolist() == rate.tolist()
    ctrl.adapt(surface, 0.5, sat)
    assert list(ctrl.gamma) == [2.0 if held else 2.0 + 2.0 * abs(s), 2.5]
    assert np.array_equal(ctrl.gamma_rate(surface), [4.0 * abs(s), 1.0])  # no saturation given: eq 47


@pytest.mark.parametrize("kind", KINDS)
def test_without_anti_windup_saturation_does_not_change_the_adaptation(model, kind):
    ctrl = make_controller(kind, model, Gains(gamma0=2.0, rho=4.0), adaptation=PAPER)
    assert ctrl.anti_windup == "none"
    surface, sat = np.array([-0.5, 0.5]), np.array([1.0, -1.0])  # both opposed: conditional would hold both
    assert np.array_equal(ctrl.gamma_rate(surface, sat), [2.0, 2.0])
    ctrl.adapt(surface, 0.5, sat)
    assert list(ctrl.gamma) == [3.0, 3.0]


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("as_list", [False, True])
def test_one_arm_takes_the_float_path_and_a_batch_the_numpy_path(model, kind, as_list):
    # sample() names the path: the successor γ + ρ|s|·dt comes only from the float path
    ctrl = make_controller(kind, model, adaptation=PAPER)
    ref = Reference(np.array([0.1, 0.0]), np.array([1.0, 0.5]), np.array([0.5, -1.0]))
    form = (lambda x: x) if as_list else np.array
    one, successor = ctrl.sample(form([0.3, 0.2]), form([0.0, 0.1]), ref, 1e-3)
    assert successor is not None
    batch, none = ctrl.sample(form([[0.3, 0.2], [0.1, -0.1]]), form([[0.0, 0.1], [0.2, 0.0]]), ref, 1e-3)
    assert none is None and np.shape(batch.dp) == (2, 2)
    np.testing.assert_allclose(batch.dp[0], one.dp, rtol=1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_adapt_without_a_hold_is_steps_update_bit_for_bit(model, kind):
    # the node outputs with control() and then adapts; offline step() does both: same γ
    ref = Reference(np.array([0.1, 0.0]), np.array([1.0, 0.5]), np.array([0.5, -1.0]))
    q, qd, dt = np.array([0.3, 0.2]), np.array([0.0, 0.1]), 1e-3
    stepped = make_controller(kind, model, anti_windup="conditional", adaptation=PAPER)
    adapted = make_controller(kind, model, anti_windup="conditional", adaptation=PAPER)
    for _ in range(3):
        out = stepped.step(q, qd, ref, dt)
        adapted.adapt(adapted.control(q, qd, ref, adapted.gamma, dt).surface, dt, np.zeros(2))
        assert np.array_equal(stepped.gamma, adapted.gamma) and np.all(stepped.gamma > out.gamma)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize(("saturation", "s"), HELD + FREE)
def test_the_float_paths_successor_is_taken_only_where_the_anti_windup_holds_nothing_back(model, kind, saturation, s):
    # the node's step hands adapt() the successor γ + ρ|s|·dt that sample() formed; where the
    # conditional rule holds a joint, that successor is wrong for it and must not be taken
    gains = Gains(gamma0=2.0, rho=4.0)
    surface, sat, dt = np.array([s, 0.25]), np.array([saturation, 0.0]), 0.5
    held = (saturation, s) in HELD
    for rule, hold in (("conditional", held), ("none", False)):
        ctrl = make_controller(kind, model, gains, anti_windup=rule, adaptation=PAPER)
        successor = ctrl.gamma + gains.rho * np.abs(surface) * dt
        ctrl.adapt(surface, dt, sat, successor)
        assert list(ctrl.gamma) == [2.0 if hold else 2.0 + 2.0 * abs(s), 2.5], rule


@pytest.mark.parametrize("rule", ANTI_WINDUP)
def test_the_anti_windup_rule_read_from_yaml_is_the_rule_named(paper_cfg, rule):
    # a rule parsed from a config file is a str equal to the name, not the same object
    cfg = copy.deepcopy(paper_cfg)
    cfg["controller"].update(yaml.safe_load(f"anti_windup: {rule}"))
    ctrl = controller_config(cfg).build()
    surface, sat = np.array([-0.5, 0.5]), np.array([1.0, -1.0])  # the saturation opposes s on both joints
    assert (ctrl.gamma_rate(surface, sat) == 0.0).tolist() == [rule == "conditional"] * 2


def test_an_unknown_anti_windup_rule_names_the_choices(model):
    with pytest.raises(ValueError, match=r"anti_windup must be one of \('none', 'conditional'\), got 'always'"):
        make_controller("afftsmc", model, anti_windup="always")


# -- valves ----------------------------------------------------------------------------------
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


# -- validation -----------------------------------------------------------------------------
@pytest.mark.parametrize("key, value", [
    ("k1", 1.0), ("k1", 0.5), ("k2", 0.0), ("k2", 1.0), ("k2", 1.5), ("k2", -0.5),
    ("c1", 0.0), ("c1", -20.0), ("c2", -1.0), ("k", 0.0), ("k", -6.0), ("rho", -30.0), ("rho", 0.0),
    ("phi_c", 0.0), ("phi_c", -0.01), ("gamma0", -1.0), ("e_reg", 0.0), ("e_reg", 2.0),
    ("c1", np.nan), ("k2", np.nan), ("rho", np.inf), ("c2", [1.0, -1.0]), ("gamma0", [0.0, np.nan]),
])
def test_invalid_gains_fail_with_the_key_and_range(key, value):
    with pytest.raises(ValueError, match=rf"gains\.{key}: .* outside the allowed range"):
        Gains(**{key: value})


@pytest.mark.parametrize("key, value", [("k1", "abc"), ("rho", {"a": 1})])
def test_non_numeric_gains_name_the_key(key, value):
    with pytest.raises(ValueError, match=rf"gains\.{key}: expected a number"):
        Gains(**{key: value})


def test_paper_gains_are_section_5():
    g = Gains.paper()
    assert (g.c1, g.c2, g.k1, g.k2, g.k, g.rho, g.phi_c) == (20.0, 1.0, 1.4, 0.6, 6.0, 30.0, 0.01)
    with pytest.raises(ValueError, match="gains.k1"):
        g.replace(k1=0.9)


@pytest.mark.parametrize("data, match", [
    ({"kp": 1.0}, "unknown key"),
    ({"k1": "fast"}, r"controller\.gains\.k1: expected a number"),
    ({"c1": [20.0, -1.0]}, r"controller\.gains\.c1\[1\]"),
    ({"kp": [1.0, 2.0]}, "unknown key"),
    ({"k": True}, r"controller\.gains\.k"),
])
def test_invalid_gain_config_fails_with_the_key(data, match):
    with pytest.raises(ConfigError, match=match):
        Gains.from_mapping(data)


def test_unknown_controller_lists_the_choices(model):
    with pytest.raises(ValueError, match="afftsmc.*abftsmc|abftsmc.*afftsmc"):
        make_controller("pid", model)


@pytest.mark.parametrize("lo, hi", [(5e5, 1e5), (1e5, 1e5), (np.nan, None), (None, np.nan)])
def test_invalid_pressure_limits_fail(lo, hi):
    with pytest.raises(ValueError, match="pressure limits"):
        PressureLimits(lo, hi)


def test_nominal_model_rejects_non_finite_p0():
    with pytest.raises(ValueError, match="p0 must be finite"):
        NominalModel(PamManipulator.paper(), [[3e5, np.nan], [3e5, 3e5]])


@pytest.fixture(scope="module")
def paper_cfg(config_dir):
    return load_config(config_dir / "paper.yaml")


def test_controller_section_of_paper_yaml(paper_cfg):
    cc = controller_config(paper_cfg)
    assert cc.kind == "afftsmc" and cc.gains == Gains.paper()
    assert np.array_equal(cc.p0, np.full((2, 2), 350e3))
    assert (cc.limits.p_min, cc.limits.p_max) == (None, None)
    ctrl = cc.build()
    assert ctrl.name == "afftsmc" and np.array_equal(ctrl.gamma, [0.0, 0.0])


@pytest.mark.parametrize("change, match", [
    ({"type": "pid"}, "controller.type"),
    ({"p_max_pa": 0.0}, "controller.p_max_pa"),
    ({"p_max_pa": -1e5}, "controller.p_max_pa"),
    ({"p_min_pa": 5e5, "p_max_pa": 4e5}, "p_min < p_max"),
    ({"p0_pa": [[3e5, 3e5], [3e5, 3e5], [3e5, 3e5]]}, "controller.p0_pa"),
    ({"p0_pa": "high"}, "controller.p0_pa"),
    ({"p0_pa": [[3e5, np.nan], [3e5, 3e5]]}, "controller.p0_pa"),
    ({"gains": {"k2": 1.2}}, "controller.gains.k2"),
    ({"gain": {}}, "unknown key"),
])
def test_invalid_controller_config_fails_clearly(paper_cfg, change, match):
    cfg = copy.deepcopy(paper_cfg)
    cfg["controller"].update(change)
    with pytest.raises(ConfigError, match=match):
        controller_config(cfg)


def test_p0_forms():
    assert np.array_equal(read_p0(2e5, 3, "p0"), np.full((3, 2), 2e5))
    assert np.array_equal(read_p0([[1e5, 2e5], [3e5, 4e5]], 2, "p0"), [[1e5, 2e5], [3e5, 4e5]])
    for bad in (5e7, 2e6, -1e5):  # the range of pam_model.pressures.P0_FIELD: [0, 1 MPa] gauge
        with pytest.raises(ConfigError, match=r"within \[0, 1e\+06\] Pa"):
            read_p0(bad, 2, "p0")
