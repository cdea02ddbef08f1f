"""Closed-loop simulation (pam_sim.simulate), sampled scheme.

The ε regularisation, actuator modes, command limits, the discrete adaptation and the chatter /
discrete-stability flag.
"""
import dataclasses
import time

import numpy as np
import pytest

from pam_controller import CONTROLLERS, NominalModel, PressureLimits, make_controller
from pam_controller.sliding_mode import CHATTER_LOOP_GAIN
from pam_sim.metrics import ise_deg2s
from pam_sim.reference import Hold
from pam_sim.scenario import load_scenario
from pam_sim.simulate import SimResult, simulate

KINDS = sorted(CONTROLLERS)


@pytest.fixture(scope="module")
def paper(config_dir):
    return load_scenario(config_dir / "paper.yaml")


def with_actuators(sc, **changes):
    return dataclasses.replace(sc, actuators=dataclasses.replace(sc.actuators, **changes))


# -- the regularisation ε of |e|^(k2−1) ---------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_regularisation_does_not_move_results(paper, kind):
    # one batched run, a row per ε (the gains broadcast against the batch axis); 2 s hold
    # > 99.9 % of the 10 s ISE (test_simulate_schemes)
    eps = np.array([1e-3, 1e-4, 1e-5, 1e-6])
    sc = paper.replace(kind=kind, duration_s=2.0)

    def batched(scenario, values):
        ctrl = make_controller(kind, NominalModel(scenario.control.manipulator, scenario.control.p0),
                               scenario.control.gains.replace(e_reg=values[:, None]),
                               adaptation=scenario.control.adaptation)
        return simulate(scenario.build_plant(), ctrl, scenario.reference,
                        np.broadcast_to(scenario.q0, (values.size, 2)), 0.0, scenario.settings, scenario.control.limits)

    batch = batched(sc, eps)
    ise = ise_deg2s(batch.t, batch.error)  # (ε, joint)
    spread = np.ptp(ise, axis=0) / ise.mean(axis=0)
    # well below the 1 kHz discretisation error of the ISE itself (≈ 0.1–0.7 %)
    assert np.all(spread < 1e-3), spread
    # the batched row of the configured ε is the single run on the same (numpy) path, bit for bit
    # (a batch of one is that path for one run); over 0.5 s, which covers the reaching phase
    assert sc.control.gains.e_reg == eps[1]
    short = sc.replace(duration_s=0.5)
    row = batched(short, eps[:2]).select(1)
    single = simulate(short.build_plant(), short.build_controller(), short.reference, short.q0[None], 0.0,
                      short.settings, short.control.limits).select(0)
    for field in dataclasses.fields(SimResult):
        if field.name != "meta":
            assert np.array_equal(getattr(row, field.name), getattr(single, field.name)), field.name
    # the single run itself runs in the per-step kernel (pam_model.kernel):
    # the same ISE to far below the 1 kHz discretisation error
    float_path = sc.run()
    np.testing.assert_allclose(ise_deg2s(float_path.t, float_path.error), ise[1], rtol=1e-9)


# -- actuator modes and command limits ------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
def test_physical_mode_keeps_pressures_and_forces_physical(paper, kind):
    # P0 = 200 kPa: in ideal mode the same run asks for vacuum, for more than p_max and for
    # pushing muscles, so each bound below is exercised
    p_max = 4e5
    sc = with_actuators(paper.replace(kind=kind, p0=2e5, duration_s=1.0), p_max=p_max)
    ideal = sc.run()
    assert ideal.meta["actuator_mode"] == "ideal"
    assert ideal.p_applied.min() < 0.0 and ideal.p_applied.max() > p_max and ideal.force.min() < 0.0
    for lag in (0.0, 0.01):
        r = with_actuators(sc, mode="physical", lag_s=lag).run()
        assert r.meta["actuator_mode"] == "physical"
        assert r.p_applied.min() >= 0.0 and r.p_applied.max() <= p_max
        assert r.force.min() >= 0.0
        assert np.array_equal(r.force, np.maximum(r.model_force, 0.0))
        assert r.model_force.min() < 0.0  # the slack floor did act
        assert np.all(np.isfinite(r.q))


@pytest.mark.parametrize("kind", KINDS)
def test_controller_command_limits_are_reported(paper, kind):
    limits = PressureLimits(0.0, 3.5e5)
    sc = paper.replace(kind=kind, p0=2e5, duration_s=0.5, limits=limits)
    r = sc.run()
    assert r.p_cmd.min() >= 0.0 and r.p_cmd.max() <= 3.5e5
    raw = sc.control.p0 + r.dp[..., None] * np.array([1.0, -1.0])
    assert np.array_equal(r.clipped, (raw < 0.0) | (raw > 3.5e5))
    assert r.clipped.any()
    assert np.array_equal(r.p_cmd[~r.clipped], raw[~r.clipped])


# -- sampled adaptation and the run bookkeeping ---------------------------------------------
@pytest.fixture(scope="module")
def short(paper):
    return {kind: paper.replace(kind=kind, duration_s=0.5).run() for kind in KINDS}


@pytest.mark.parametrize("kind", KINDS)
def test_sampled_adaptation_is_forward_euler_per_period(paper, short, kind):
    r = short[kind]
    g, dt = paper.control.gains, paper.settings.period
    assert np.array_equal(r.gamma[0], [0.0, 0.0])  # γ(0) = gamma0
    assert r.gamma[1:] == pytest.approx(r.gamma[:-1] + g.rho * np.abs(r.surface[:-1]) * dt, rel=1e-14, abs=1e-15)
    assert r.loop_gain == pytest.approx(dt * (g.k + r.gamma / g.phi_c), rel=1e-14)


@pytest.mark.parametrize("kind", KINDS)
def test_run_metadata(paper, short, kind):
    meta = short[kind].meta
    assert meta["controller"] == kind and meta["scheme"] == "sampled" and meta["rate_hz"] == 1000.0
    assert meta["actuator_mode"] == "ideal" and meta["duration_s"] == 0.5
    assert meta["mass_error"] == pytest.approx(0.1) and meta["p0_pa"] == [[350e3, 350e3]] * 2
    assert meta["wall_s"] > 0.0
    assert short[kind].t[-1] == pytest.approx(0.5) and short[kind].t.size == 501


def test_wall_time_is_the_run_s_own(paper):
    sc = paper.replace(duration_s=0.05)
    start = time.perf_counter()
    r = sc.run()
    elapsed = time.perf_counter() - start
    assert 0.0 < r.meta["wall_s"] <= elapsed  # measured inside the call, on the same clock kind


def test_a_controller_object_can_run_twice(paper):
    sc = paper.replace(duration_s=0.2)
    ctrl = sc.build_controller()
    first = simulate(sc.build_plant(), ctrl, sc.reference, sc.q0, 0.0, sc.settings)
    assert np.any(ctrl.gamma > 0.0)
    second = simulate(sc.build_plant(), ctrl, sc.reference, sc.q0, 0.0, sc.settings)  # restarts from γ(0)
    assert np.array_equal(first.q, second.q) and np.array_equal(first.gamma, second.gamma)


# -- the chatter / discrete-stability diagnostic --------------------------------------------
# Inside the boundary layer |s| < φ_c the switching term is linear, so the closed loop obeys
# ṡ ≈ −(k + γ/φ_c) s. Held over one period T_s (zero-order hold) this is the forward-Euler map
# s⁺ = (1 − L) s with the reported loop gain L = T_s (k + γ/φ_c): for L < 1 s decays
# monotonically, for 1 < L < 2 it flips sign every sample while decaying (the flag,
# CHATTER_LOOP_GAIN = 1), for L > 2 it grows until tanh saturates and then swings across the
# whole layer forever (chatter). In the paper scenario γ climbs to ~12 (joint 1) and ~23
# (joint 2) rad/s², so L ≈ 2.3 at 1 kHz by the end of a 10 s run and ≈ 11 at 200 Hz.


@pytest.mark.parametrize("kind", KINDS)
def test_chatter_flag_predicts_boundary_layer_behaviour(paper, kind):
    g, dt = paper.control.gains, 1e-3
    hold = Hold((0.3, 0.2))
    results = {}
    for loop in (0.5, 1.5, 2.5):
        gamma = g.phi_c * (loop / dt - g.k)  # the γ that gives this loop gain at 1 kHz
        sc = paper.replace(kind=kind, gains=g.replace(gamma0=gamma, rho=1e-9), mass_factor=1.0, disturbance=None,
                           reference=hold, q0=np.array([0.32, 0.21]), duration_s=0.5)
        results[loop] = r = sc.run()  # perfect model, γ frozen (ρ → 0)
        assert r.loop_gain[-1] == pytest.approx([loop, loop], rel=1e-6)
    tail = slice(-100, None)  # the last 0.1 s
    calm, chatter = results[0.5].surface[tail], results[2.5].surface[tail]
    assert np.abs(calm).max() < 0.05 * g.phi_c  # settled deep inside the layer
    assert np.abs(chatter).min() > 0.5 * g.phi_c  # swings across the layer, never settles
    flips = np.mean(chatter[1:] * chatter[:-1] < 0.0, axis=0)
    assert np.all(flips > 0.9)


def sign_flips(s, floor=1e-5):
    """Per joint: sign changes of s [rad/s] between consecutive samples that are both above ``floor``.

    The plant's residual dynamics leave |s| ~ 1e-6 rad/s once it has settled).
    """
    big = np.abs(s) > floor
    return np.sum((s[1:] * s[:-1] < 0.0) & big[1:] & big[:-1], axis=0)


@pytest.mark.parametrize("kind", KINDS)
def test_chatter_flag_is_where_s_starts_to_alternate(paper, kind):
    # s⁺ = (1 − L) s: just below L = 1 s decays without changing sign, just above it flips
    # every sample; the flag must sit there, whatever CHATTER_LOOP_GAIN says
    g, dt = paper.control.gains, 1e-3
    for loop in (0.9, 1.1):
        gamma = g.phi_c * (loop / dt - g.k)
        sc = paper.replace(kind=kind, gains=g.replace(gamma0=gamma, rho=1e-9), mass_factor=1.0, disturbance=None,
                           reference=Hold((0.3, 0.2)), q0=np.array([0.3005, 0.2005]), duration_s=0.05)
        r = sc.run()  # starts at the layer's edge (|s| ≈ φ_c), perfect model, γ frozen
        flips = sign_flips(r.surface)
        alternates = loop > 1.0
        assert np.all(flips >= 2) if alternates else np.all(flips == 0), (loop, flips)
        assert np.all(r.loop_gain[-1] > CHATTER_LOOP_GAIN) == alternates, "the chatter flag misnames the loop"


@pytest.mark.parametrize("kind", KINDS)
def test_chatter_flag_trips_at_a_low_control_rate(paper, kind):
    r = paper.replace(kind=kind, rate_hz=200.0, duration_s=2.0).run()
    g = paper.control.gains
    assert r.loop_gain == pytest.approx(0.005 * (g.k + r.gamma / g.phi_c), rel=1e-14)
    flagged = r.loop_gain > CHATTER_LOOP_GAIN
    # once γ has grown past φ_c (1/T_s − k) ≈ 1.9 rad/s² the flag stays on for good
    assert np.all(flagged[r.t >= 0.5])
    assert np.all(r.gamma[-1] > g.phi_c * (1 / 0.005 - g.k))
