"""Control laws (pam_controller).

The reaching laws they are designed to impose, the nominal model of eq (43) and the sampled/continuous
interface. The anti-windup, the valve split and the input validation have modules of their own.
"""
import dataclasses

from hypothesis import given
from hypothesis import strategies as st
from law_cases import FAST, KINDS, P0
import numpy as np
import pytest

from pam_controller import Gains, NominalModel, Reference, make_controller, muscle_pressures
from pam_controller.adaptation import PAPER
from pam_controller.config import controller_config
from pam_controller.sliding_mode import CHATTER_LOOP_GAIN
from pam_interfaces.runtime.config_file import default_config_path
from pam_model import PamManipulator, load_config
from pam_model.config import ConfigError
from pam_sim.plant import Plant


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
