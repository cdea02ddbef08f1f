"""The per-step kernel (pam_model.kernel) equals the numpy reference to 1e-12 relative.

Compiled and as plain Python (its source loaded uncompiled, in the same process).

Bound over random states, gains, 2- and 3-link arms, both laws (ABFTSMC in both virtual-control
forms), both actuator modes, joint stops, slack muscles, pressure lag, the constrained split,
anti-windup, both γ rules (eq 47 and the bounded one) and quantised encoders: kernel.Muscles, Law,
Split, Plant, Encoder and the sampled loop against PlanarArm, PamManipulator,
SlidingModeController.control_array / adapt / gamma_rate, constrained_pressures, Plant.derivative,
Plant.applied, rk4 and the encoder model written out in numpy here. "Relative" is to the size of
the quantity: |a − b| ≤ 1e-12 (|b| + scale), with scale the largest entry of the same vector (a
component that cancels to ~0 is judged against its siblings, not against itself).
"""
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from pam_controller import Gains, NominalModel, Reference, make_controller
from pam_controller.adaptation import PAPER, Adaptation, adapted_gamma
from pam_controller.allocation import PressureSplit, constrained_pressures, saturation_sign
from pam_controller.command import command, evaluate
from pam_controller.valves import PressureLimits
from pam_model import native
from pam_model.config import load_config, manipulator_from_config
from pam_sim.disturbance import HarmonicDisturbance
from pam_sim.plant import Actuators, Plant, rk4
from pam_sim.scenario import load_scenario
from pam_sim.sensors import Sensors
from pam_sim.simulate import kernel_run, sampled_steps, simulate

#: the kernel in use and, where that is the compiled one, its source run as plain Python
MODULES = [native.kernel] + ([native.load_source()] if native.kernel.COMPILED else [])
BUILDS = pytest.mark.parametrize("module", MODULES, ids=lambda m: "compiled" if m.COMPILED else "plain")
RTOL = 1e-12
FAST = settings(max_examples=60, deadline=None)
CONFIG = Path(__file__).resolve().parents[2] / "config"
ARMS = {n: manipulator_from_config(load_config(CONFIG / name))
        for n, name in ((2, "paper.yaml"), (3, "three_link.yaml"))}
LAWS = (("afftsmc", {}), ("abftsmc", {"virtual": "linear"}), ("abftsmc", {"virtual": "terminal"}))
#: γ rules: the paper's, and bounded ones whose cap and dead-zone bind in some draws (γ up to 50 rad/s²)
RULES = st.one_of(st.just(PAPER), st.builds(Adaptation, st.just("bounded"), st.floats(0.05, 2.0), st.floats(0.0, 5.0)))


def close(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    scale = np.max(np.abs(b))
    assert np.all(np.abs(a - b) <= RTOL * (np.abs(b) + scale)), (a, b)


def vec(data, n, lo, hi):
    return np.array(data.draw(st.lists(st.floats(lo, hi), min_size=n, max_size=n)))


def gains(data, n):
    def per_joint(lo, hi):
        return data.draw(st.one_of(st.floats(lo, hi), st.lists(st.floats(lo, hi), min_size=n, max_size=n)))

    return Gains(c1=per_joint(0.5, 40.0), c2=per_joint(0.1, 5.0), k1=data.draw(st.floats(1.05, 3.0)),
                 k2=data.draw(st.floats(0.1, 0.95)), k=per_joint(0.5, 20.0), rho=per_joint(1.0, 100.0),
                 phi_c=data.draw(st.floats(0.005, 0.2)), gamma0=per_joint(0.0, 30.0),
                 e_reg=data.draw(st.floats(1e-6, 1e-2)))


@BUILDS
@FAST
@given(n=st.sampled_from(sorted(ARMS)), data=st.data())
def test_muscles_and_arm_dynamics_match_numpy(module, n, data):
    man = ARMS[n]
    q, qd = vec(data, n, -1.2, 1.2), vec(data, n, -5.0, 5.0)
    g_k, o_k, m_k, b_k = (np.asarray(v) for v in native.muscles(man, module).evaluate(q, qd))
    gain, offset = man.gain_and_offset(q)
    mass, bias = man.arm.dynamics(q, qd)
    close(g_k, gain.ravel())
    close(o_k, offset.ravel())
    close(m_k.reshape(n, n), mass)
    close(b_k, bias)


@BUILDS
def test_a_stretch_outside_the_geometry_is_declined(module):
    """The geometric limit: the kernel raises OutsideGeometry (an ArithmeticError).

    The callers fall back to the numpy path, whose error names the limits.
    """
    man = ARMS[2]
    with pytest.raises(module.OutsideGeometry):
        native.muscles(man, module).evaluate(np.array([40.0, 0.0]), np.zeros(2))
    with pytest.raises(module.OutsideGeometry):
        Plant(man).in_kernel(module).hold(np.array([40.0, 0.0, 0.0, 0.0]), 0.0, np.full(4, 3.5e5), 1e-3, 1)
    ctrl = make_controller("afftsmc", NominalModel(man, 3.5e5))
    with pytest.raises(module.OutsideGeometry):
        ctrl.native_law(module).output(np.array([40.0, 0.0, 0.0, 0.0]), np.zeros(6), np.zeros(2), 1e-3)
    ref = Reference(np.zeros(2), np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match="outside the geometric limits"):
        ctrl.control(np.array([40.0, 0.0]), np.zeros(2), ref, np.zeros(2))
    with pytest.raises(ValueError, match="outside the geometric limits"):
        Plant(man).hold(np.array([40.0, 0.0, 0.0, 0.0]), 0.0, np.full((2, 2), 3.5e5), 1e-3)


@BUILDS
@FAST
@given(n=st.sampled_from(sorted(ARMS)), law=st.sampled_from(LAWS), rule=RULES, data=st.data())
def test_control_law_matches_numpy(module, n, law, rule, data):
    kind, options = law
    p0 = vec(data, 2 * n, 1e5, 6e5).reshape(n, 2)
    ctrl = make_controller(kind, NominalModel(ARMS[n], p0), gains(data, n), adaptation=rule, **options)
    q, qd = vec(data, n, -1.2, 1.2), vec(data, n, -5.0, 5.0)
    ref = Reference(vec(data, n, -1.2, 1.2), vec(data, n, -5.0, 5.0), vec(data, n, -20.0, 20.0))
    gamma = vec(data, n, 0.0, 40.0)
    dt = data.draw(st.sampled_from([0.0, 1e-3, 2e-3]))
    out = np.asarray(ctrl.native_law(module).output(np.concatenate([q, qd]), np.concatenate(ref), gamma, dt))
    want = ctrl.control_array(q, qd, ref, gamma, dt)
    for i, name in enumerate(("dp", "error", "surface", "loop_gain")):
        close(out[i * n:(i + 1) * n], getattr(want, name))
    caps = np.broadcast_to(ctrl.gamma_cap(1e-3), (n,))
    np.testing.assert_allclose(ctrl.native_law(module).caps(1e-3), caps, rtol=RTOL)  # +inf for eq 47
    # the sampled step advances γ the same way on both paths (dead-zone and projection included)
    twin = make_controller(kind, NominalModel(ARMS[n], p0), ctrl.gains, adaptation=rule, **options)
    twin.gamma, ctrl.gamma = gamma.copy(), gamma.copy()
    ctrl.step(q, qd, ref, 1e-3)
    out = twin.control_array(q, qd, ref, twin.gamma, 1e-3)
    close(ctrl.gamma, adapted_gamma(twin.gamma, twin.gamma_rate(out.surface), 1e-3, twin.gamma_cap(1e-3)))


@BUILDS
@FAST
@given(n=st.sampled_from(sorted(ARMS)), kind=st.sampled_from(["symmetric", "constrained"]),
       anti_windup=st.sampled_from(["none", "conditional"]), p_max=st.sampled_from([None, 3e5, 8e5]), rule=RULES,
       data=st.data())
def test_control_period_matches_numpy(module, n, kind, anti_windup, p_max, rule, data):
    """One period in the kernel (law, split, γ update) against the numpy path.

    Against control_array, the numpy split (symmetric or constrained, slack bound F_min) and adapt()
    with anti-windup and the γ rule.
    """
    p0 = vec(data, 2 * n, 1e5, 6e5).reshape(n, 2)
    ctrl = make_controller("afftsmc", NominalModel(ARMS[n], p0), gains(data, n), anti_windup=anti_windup,
                           adaptation=rule)
    split = PressureSplit(kind, data.draw(st.floats(0.0, 50.0)))
    limits = PressureLimits(None if p_max is None else 0.0, p_max)
    q, qd = vec(data, n, -1.2, 1.2), vec(data, n, -5.0, 5.0)
    ref = Reference(vec(data, n, -1.2, 1.2), vec(data, n, -5.0, 5.0), vec(data, n, -20.0, 20.0))
    gamma = vec(data, n, 0.0, 40.0)
    nxt = gamma.copy()
    out, alloc = np.empty(4 * n), np.empty(5 * n)
    module.Period(ctrl.native_law(module), split.in_kernel(limits, module), np.concatenate((q, qd)),
                  np.concatenate(ref), nxt, out, alloc).run(1e-3)
    want = ctrl.control_array(q, qd, ref, gamma, 1e-3)
    cmd = split(ctrl.model, q, want.dp, limits)
    close(out[:n], want.dp)
    close(alloc[:2 * n], cmd.pressures.ravel())
    # flags and signs compare exactly where the pressures agree bit for bit (they do away from ties)
    if np.array_equal(alloc[:2 * n], cmd.pressures.ravel()):
        assert np.array_equal(alloc[2 * n:4 * n] != 0.0, cmd.clipped.ravel())
        assert np.array_equal(alloc[4 * n:], cmd.saturation)
        ctrl.gamma = gamma.copy()
        ctrl.adapt(want.surface, 1e-3, cmd.saturation)
        close(nxt, ctrl.gamma)


@BUILDS
@FAST
@given(q1=st.floats(-1.0, 1.0), dp=st.floats(-9e5, 9e5), p0r=st.floats(0.0, 8e5), p0l=st.floats(0.0, 8e5),
       f_min=st.floats(0.0, 80.0), p_max=st.floats(2e5, 9e5))
def test_constrained_split_matches_numpy(module, q1, dp, p0r, p0l, f_min, p_max):
    """The kernel's closed-form constrained split of one joint against constrained_pressures."""
    man = ARMS[2]
    q = np.array([q1, 0.0])
    p0 = np.array([[p0r, p0l], [3e5, 3e5]])
    ctrl = make_controller("afftsmc", NominalModel(man, p0))
    law = ctrl.native_law(module)
    law.output(np.concatenate([q, np.zeros(2)]), np.zeros(6), np.zeros(2), 0.0)  # Γ, E_p at q
    got = np.asarray(PressureSplit("constrained", f_min).in_kernel(PressureLimits(0.0, p_max), module).pressures(
        law, np.array([dp, 0.0])))
    gain, offset = man.gain_and_offset(q)
    want = constrained_pressures(np.array([dp, 0.0]), p0, gain, offset, man.spool_radii, 0.0, p_max, f_min)
    close(got[:4], want.pressures.ravel())
    assert np.array_equal(got[8:], saturation_sign(want.shortfall, np.array([dp, 0.0])))


@BUILDS
@FAST
@given(n=st.sampled_from(sorted(ARMS)), mode=st.sampled_from(["ideal", "physical"]), data=st.data())
def test_plant_derivative_and_hold_match_numpy(module, n, mode, data):
    """Derivative, loads and RK4 hold.

    With the joint stops (states on and beyond them), slack muscles (physical mode floors forces at
    0), the pressure lag and the disturbance.
    """
    lag = data.draw(st.sampled_from([0.0, 0.005]))
    disturbance = data.draw(st.sampled_from([None, "harmonic"]))
    if disturbance:
        disturbance = HarmonicDisturbance(vec(data, n, -0.2, 0.2), vec(data, n, 0.1, 5.0), vec(data, n, -3.0, 3.0))
    plant = Plant(ARMS[n], Actuators(mode, p_max=data.draw(st.floats(3e5, 9e5)), lag_s=lag), disturbance,
                  data.draw(st.floats(0.5, 2.0)))
    kernel_plant = plant.in_kernel(module)
    lo, hi = plant.stops
    q = np.clip(vec(data, n, -1.0, 1.0) * (hi - lo) * 0.6 + 0.5 * (hi + lo), plant.domain[0] + 1e-6,
                plant.domain[1] - 1e-6)  # up to 10 % beyond the stops, inside the domain
    x = plant.initial_state(q, vec(data, n, -3.0, 3.0), vec(data, 2 * n, -1e5, 9e5).reshape(n, 2))
    command = vec(data, 2 * n, -2e5, 1.1e6).reshape(n, 2)  # outside the valve range too
    t = data.draw(st.floats(0.0, 10.0))
    close(kernel_plant.rate(t, x, command.ravel()), plant.derivative(t, x, command))
    pressures, forces, torque = np.empty(2 * n), np.empty(2 * n), np.empty(n)
    kernel_plant.loads(x, command.ravel(), pressures, forces, torque)
    applied = plant.applied(x, command)
    close(pressures, applied.pressures.ravel())
    close(forces, applied.forces.ravel())
    close(torque, ARMS[n].torque_from_forces(applied.forces))
    substeps = data.draw(st.integers(1, 3))
    expected = x
    for i in range(substeps):
        expected = plant.contact(rk4(lambda tt, xx: plant.derivative(tt, xx, command), t + i * 1e-3 / substeps,
                                     expected, 1e-3 / substeps, 1))
    close(kernel_plant.hold(np.array(x), t, command.ravel(), 1e-3, substeps), expected)


def test_batches_are_left_to_numpy():
    man = ARMS[2]
    batched = make_controller("afftsmc", NominalModel(man, 3.5e5), Gains(k=np.array([[2.0], [6.0]])))
    assert batched.native_law() is None
    assert Plant(man, mass_factor=np.array([1.0, 1.1])).native is None


@BUILDS
def test_any_disturbance_callable_is_followed(module):
    """A disturbance that is not a HarmonicDisturbance is called as is; replacing it is seen."""
    x, command = np.array([0.3, -0.2, 0.5, 1.0]), np.full((2, 2), 3.5e5)
    plant = Plant(ARMS[2], disturbance=lambda t: np.array([0.1 * t, -0.05]))
    close(plant.in_kernel(module).rate(0.7, x, command.ravel()), plant.derivative(0.7, x, command))
    plant.disturbance = None
    close(plant.hold(x, 0.7, command, 1e-3), rk4(lambda t, xx: plant.derivative(t, xx, command), 0.7, x, 1e-3, 1))
@pytest.mark.parametrize("kind", ["afftsmc", "abftsmc"])
def test_command_is_the_step_then_the_split(kind):
    """command() = step (γ advanced) + P0 ± ΔP clipped; evaluate() leaves γ alone."""
    sc = load_scenario(CONFIG / "three_link.yaml").replace(kind=kind)
    ctrl, twin = sc.build_controller(), sc.build_controller()
    q, qd, ref = np.array([0.3, -0.2, 0.1]), np.array([0.5, 0.0, -1.0]), sc.reference(0.25)
    before = ctrl.gamma.copy()
    still = evaluate(ctrl, q, qd, ref, ctrl.gamma, sc.control.limits)
    assert np.array_equal(ctrl.gamma, before)
    cmd = command(ctrl, q, qd, ref, 1e-3, sc.control.limits)
    out = twin.step(q, qd, ref, 1e-3)
    assert np.array_equal(cmd.output.dp, out.dp) and np.array_equal(ctrl.gamma, twin.gamma)
    assert np.array_equal(still.pressures, cmd.pressures)
    raw = twin.model.p0 + out.dp[:, None] * np.array([1.0, -1.0])
    assert np.array_equal(cmd.pressures, np.clip(raw, sc.control.limits.p_min, sc.control.limits.p_max))
    assert np.array_equal(cmd.clipped, cmd.pressures != raw)


@pytest.mark.parametrize("scheme", ["sampled", "continuous"])
@pytest.mark.parametrize("config, mode", [("paper.yaml", "ideal"), ("three_link.yaml", "physical")])
def test_single_run_matches_a_batch_of_one(config, mode, scheme):
    """A whole run in the kernel against the numpy path (a batch of one), 0.3 s.

    Sampled to 1e-9; continuous to 1e-5, since LSODA's adaptive step choice turns ulp differences
    into differences of the order of its own error control (rtol 1e-6); judged at 10× that.
    """
    tol = 1e-9 if scheme == "sampled" else 1e-5
    sc = load_scenario(CONFIG / config).replace(actuator_mode=mode, scheme=scheme, duration_s=0.3)
    single = sc.run()
    one = simulate(sc.build_plant(), sc.build_controller(), sc.reference, sc.q0[None], sc.qd0, sc.settings,
                   sc.control.limits).select(0)
    for name in ("q", "qd", "gamma", "p_applied"):
        np.testing.assert_allclose(getattr(single, name), getattr(one, name), rtol=tol,
                                   atol=tol * np.max(np.abs(getattr(one, name))))


@FAST
@given(config=st.sampled_from(["paper.yaml", "three_link.yaml"]), kind=st.sampled_from(["afftsmc", "abftsmc"]),
       anti_windup=st.sampled_from(["none", "conditional"]), p_max=st.sampled_from([None, 4e5, 8e5]), rule=RULES,
       data=st.data())
def test_continuous_right_hand_side_in_the_kernel_matches_numpy(config, kind, anti_windup, p_max, rule, data):
    """The continuous scheme's kernel right-hand side against the numpy path.

    The law, P0 ± ΔP clipped, plant derivative, γ̇ with anti-windup, dead-zone and projection
    against evaluate() + gamma_rate() + Plant.derivative on arrays.
    """
    from pam_sim.simulate import SYMMETRIC, _continuous_rhs

    sc = load_scenario(CONFIG / config).replace(kind=kind)
    plant, ctrl = sc.build_plant(), sc.build_controller()
    ctrl.anti_windup, ctrl.adaptation = anti_windup, rule
    limits = PressureLimits(None if p_max is None else 0.0, p_max)
    n = sc.dof
    x0 = plant.initial_state(sc.q0, sc.qd0, ctrl.model.p0)
    ctrl.gamma = ctrl.initial_gamma().copy()
    rhs = _continuous_rhs(plant, ctrl, sc.reference, x0, limits, SYMMETRIC, 1e-3)
    t = data.draw(st.floats(0.0, 10.0))
    x = x0 + np.concatenate([vec(data, n, -0.05, 0.05), vec(data, n, -2.0, 2.0)])
    gamma = vec(data, n, 0.0, 50.0)
    cmd = evaluate(ctrl, x[:n], x[n:], sc.reference(t), gamma, limits)
    want = np.concatenate([plant.derivative(t, x, cmd.pressures),
                           ctrl.gamma_rate(cmd.output.surface, cmd.saturation, gamma, 1e-3)])
    close(rhs(t, np.concatenate([x, gamma])), want)


def test_the_continuous_right_hand_side_returns_a_new_array_each_call():
    """Its scratch buffers are its own: an explicit Runge-Kutta method keeps the last f(t, y) it was given."""
    from pam_sim.simulate import SYMMETRIC, _continuous_rhs

    sc = load_scenario(CONFIG / "paper.yaml")
    plant, ctrl = sc.build_plant(), sc.build_controller()
    x0 = plant.initial_state(sc.q0, sc.qd0, ctrl.model.p0)
    rhs = _continuous_rhs(plant, ctrl, sc.reference, x0, sc.control.limits, SYMMETRIC, 1e-3)
    y0 = np.concatenate([x0, ctrl.initial_gamma()])
    first = rhs(0.0, y0)
    kept = first.copy()
    second = rhs(0.4, y0 + 0.01)
    assert second is not first and not np.shares_memory(first, second)
    assert np.array_equal(first, kept) and not np.array_equal(first, second)


@BUILDS
def test_sinusoid_table_rows_are_the_samples(module):
    """Row k of sinusoid_table is sinusoid_sample at times[k], bit for bit, and a given buffer is written."""
    terms = module.vector([0.5, 1.0, 0.3, 0.1, 0.3, 1.5, -1.0, 0.0, 0.2, 4.0, 2.0, -0.2])
    times = np.random.default_rng(5).uniform(-20.0, 20.0, 300)
    table = np.asarray(module.sinusoid_table(terms, times)).reshape(times.size, 9)
    rows = np.array([np.asarray(module.sinusoid_sample(terms, t)) for t in times])
    assert np.array_equal(table, rows)
    out = module.zeros(9)
    assert module.sinusoid_sample(terms, times[7], out) is out and np.array_equal(np.asarray(out), rows[7])


@pytest.mark.parametrize("config", ["paper.yaml", "rig.yaml"])
def test_the_uncompiled_kernel_runs_the_same_loop(config):
    """The sampled loop of the kernel's plain-Python source gives the compiled loop's run bit for bit.

    Over 0.2 s of the paper's and the rig's scenario: constrained split, anti-windup, lag, the
    bounded γ rule and quantised encoders).
    """
    if not native.kernel.COMPILED:
        pytest.skip("the kernel is not compiled here: only its plain-Python form runs")
    from pam_sim.simulate import kernel_run

    sc = load_scenario(CONFIG / config).replace(duration_s=0.2)
    runs = []
    for module in MODULES:
        plant, ctrl = sc.build_plant(), sc.build_controller()
        runs.append(kernel_run(plant, ctrl, sc.reference, plant.initial_state(sc.q0, sc.qd0, ctrl.model.p0),
                               sc.settings, sc.control.limits, sc.control.split, module=module,
                               sensors=sc.sensors))
    for name, value in runs[0].items():
        assert np.array_equal(value, runs[1][name]), name


def test_the_kernel_law_follows_a_changed_anti_windup():
    """The kernel law kept on a controller is rebuilt when its anti-windup rule changes."""
    ctrl = make_controller("afftsmc", NominalModel(ARMS[2], 3.5e5), anti_windup="none")
    assert ctrl.native_law() is not None
    ctrl.anti_windup = "conditional"
    surface, saturation = np.array([-0.5, 0.25]), np.array([1.0, 0.0])  # joint 1 held: saturation opposes s
    rates = np.asarray(ctrl.native_law().rates(surface, saturation, [1.0, 1.0], 1e-3))
    assert rates.tolist() == ctrl.gamma_rate(surface, saturation).tolist()
    ctrl.adaptation = Adaptation("bounded", 0.5, 2.0)  # and when its γ rule changes
    assert ctrl.native_law().caps(1e-3).tolist() == np.broadcast_to(ctrl.gamma_cap(1e-3), (2,)).tolist()


class NumpyEncoders:
    """The encoder model of pam_sim.sensors written out in numpy (the reference of kernel.Encoder).

    q rounded to whole counts (halves to even), q̇ the low-passed backward difference.
    """

    def __init__(self, counts, tau, qd0):
        self.quantum, self.tau, self.previous, self.velocity = 2.0 * np.pi / counts, tau, None, np.array(qd0, float)

    def joints(self, q, qd, dt):
        measured = np.round(q / self.quantum) * self.quantum
        if self.previous is not None:
            self.velocity = self.velocity + dt / (self.tau + dt) * ((measured - self.previous) / dt - self.velocity)
        self.previous = measured
        return measured, self.velocity


@BUILDS
@FAST
@given(counts=st.sampled_from([360, 4096, 2**20]), tau=st.sampled_from([0.0, 1e-3, 0.02]), data=st.data())
def test_encoders_match_numpy(module, counts, tau, data):
    qd0 = vec(data, 3, -2.0, 2.0)
    encoder, reference = Sensors(counts, tau).encoder(qd0, module), NumpyEncoders(counts, tau, qd0)
    for _ in range(data.draw(st.integers(1, 6))):
        q, dt = vec(data, 3, -1.5, 1.5), data.draw(st.sampled_from([1e-3, 2e-3]))
        got = np.asarray(encoder.joints(q, dt))
        want_q, want_qd = reference.joints(q, None, dt)
        assert np.array_equal(got[:3], want_q)  # whole counts: no rounding slack
        close(got[3:], want_qd)


@BUILDS
@pytest.mark.parametrize("config, counts, tau", [("rig.yaml", 2**20, 0.0), ("three_link.yaml", 4096, 0.005)])
def test_the_quantised_measurement_loop_matches_numpy(module, config, counts, tau):
    """The kernel's sampled loop with encoders in it against the numpy per-sample loop.

    Law and split on the measured q, q̇, against the numpy per-sample loop (a batch of one) with the
    numpy encoders, 0.3 s, to 1e-9.
    """
    sc = load_scenario(CONFIG / config).replace(duration_s=0.3, sensors=Sensors(counts, tau))
    plant, ctrl = sc.build_plant(), sc.build_controller()
    x0 = plant.initial_state(sc.q0, sc.qd0, ctrl.model.p0)
    got = kernel_run(plant, ctrl, sc.reference, x0, sc.settings, sc.control.limits, sc.control.split, module=module,
                     sensors=sc.sensors)
    twin = sc.build_controller()
    twin.gamma = twin.initial_gamma()[None].copy()
    encoders = NumpyEncoders(counts, tau, sc.qd0[None])
    steps = list(sampled_steps(plant, twin, sc.reference, x0[None], sc.settings, sc.control.limits, sc.control.split,
                               encoders))
    n = sc.dof
    want = {"x": [s.x[0] for s in steps], "q_measured": [s.measured[0][0] for s in steps],
            "qd_measured": [s.measured[1][0] for s in steps], "gamma": [s.out.gamma[0] for s in steps],
            "p_cmd": [s.cmd.pressures[0] for s in steps]}
    assert not np.array_equal(got["q_measured"], got["x"][:, :n])  # the law saw quantised angles
    for name, value in want.items():
        np.testing.assert_allclose(got[name], np.array(value), rtol=1e-9, atol=1e-9 * np.max(np.abs(value)))
