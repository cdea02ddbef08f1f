"""Joint stops of the true plant.

The window in closed form against the muscles' stretch limits, the inelastic contact law, a
fully driven arm that never leaves the model's domain, and the paper scenario that never
reaches the stops (so it is unchanged).
"""
from pathlib import Path

import numpy as np
import pytest
import yaml

from pam_model.manipulator import PamManipulator
from pam_model.schema import ConfigError
from pam_sim.plant import STOP_STRETCH_MARGIN, Actuators, Plant
from pam_sim.scenario import load_scenario, scenario_from_config, true_plant_from_config

PAPER = Path(__file__).resolve().parents[2] / "config" / "paper.yaml"
MAN = PamManipulator.paper()
PERIOD_S = 1e-3


def hold(plant, x, command, t=0.0, substeps=1):
    """One control period of the sampled loop and of the simulator node: the shared hold."""
    return plant.hold(x, t, command, PERIOD_S, substeps)


@pytest.mark.parametrize("margin", [0.0, STOP_STRETCH_MARGIN, 0.05])
@pytest.mark.parametrize("pre", [None, [0.03, 0.05]])
def test_the_joint_window_puts_the_binding_muscle_exactly_margin_inside_its_stretch_limits(margin, pre):
    man = MAN if pre is None else MAN.with_pre_contraction(np.array(pre))
    lo, hi = man.joint_window(margin)
    bank = man.muscles
    for q_edge in (lo, hi):
        lam = man.stretches(q_edge)  # (n, 2)
        gap = np.minimum(lam - bank.stretch_min, bank.stretch_max - lam)  # distance to the limits
        np.testing.assert_allclose(gap.min(axis=-1), margin, atol=1e-12)  # one muscle exactly at the margin
    inner = np.linspace(lo, hi, 101)[1:-1]
    lam = man.stretches(inner)
    assert np.all((lam > bank.stretch_min + margin) & (lam < bank.stretch_max - margin))
    if pre is None:  # the paper's joints are symmetric: ΔL0 = π r_s, identical muscles
        np.testing.assert_allclose(lo, -hi, rtol=1e-12)


def test_contact_is_perfectly_inelastic_and_the_identity_inside_the_stops():
    plant = Plant(MAN)
    lo, hi = plant.stops
    inside = np.array([0.3, -0.2, 5.0, -7.0])
    assert plant.contact(inside) is not None and np.array_equal(plant.contact(inside), inside)
    beyond = np.array([hi[0] + 0.01, lo[1] - 0.02, 4.0, -3.0])  # both moving outwards
    after = plant.contact(beyond)
    assert after[0] == hi[0] and after[1] == lo[1] and after[2] == 0.0 and after[3] == 0.0
    leaving = np.array([hi[0], lo[1], -4.0, 3.0])  # at the stops, moving inwards: kept
    assert np.array_equal(plant.contact(leaving), leaving)
    assert np.all(plant.energy(after) <= plant.energy(beyond))  # an inelastic impact only removes energy


#: constant one-sided or vented commands (n, 2) [Pa] that throw the arm at its stops
THROWS = [[[8e5, 0.0], [8e5, 0.0]], [[0.0, 8e5], [0.0, 8e5]], [[0.0, 0.0], [0.0, 0.0]]]


def throw(plant, command):
    """Start at 40 rad/s (without stops, out of the domain) and hold ``command`` (..., n, 2) for 2 s at 1 kHz.

    Every step stays inside the stops and the muscles' stretch range, never moves outwards at a stop,
    and each arm reaches a stop at least once.
    """
    lo, hi = plant.stops
    x = plant.initial_state(np.broadcast_to([0.2, 0.2], command.shape[:-1]), [40.0, -40.0], 0.0)
    bank = MAN.muscles
    contacts = np.zeros(x.shape[:-1], dtype=int)
    for k in range(2000):
        x = hold(plant, x, command, k * PERIOD_S)
        q, qd, _ = plant.split(x)
        assert np.all((lo <= q) & (q <= hi)), (k, q)
        lam = MAN.stretches(q)
        assert np.all((lam > bank.stretch_min) & (lam < bank.stretch_max))
        contacts += ((q == lo) | (q == hi)).sum(axis=-1)
        assert not np.any((q == hi) & (qd > 0.0)) and not np.any((q == lo) & (qd < 0.0))  # no velocity outwards
    assert np.all(contacts >= 1), "an arm never reached a stop: the test does not exercise the contact"
    assert np.all(np.isfinite(x))


@pytest.mark.parametrize("mode", ["ideal", "physical"])
@pytest.mark.parametrize("command", THROWS)
def test_an_arm_thrown_at_its_stops_hits_them_and_never_leaves_the_domain(mode, command):
    throw(Plant(MAN, Actuators(mode), mass_factor=1.1), np.array(command))  # the float path of one arm


@pytest.mark.parametrize("mode", ["ideal", "physical"])
def test_a_batch_thrown_at_its_stops_hits_them_and_never_leaves_the_domain(mode):
    # the numpy path of a batch, one arm per command: its cost is per step, nearly whatever the rows
    throw(Plant(MAN, [Actuators(mode)] * len(THROWS), mass_factor=[1.1] * len(THROWS)), np.array(THROWS))


def test_both_paths_of_the_hold_agree_across_a_contact():
    """The float path (one arm) and the numpy path (a batch of one) through the same impacts."""
    single = Plant(MAN)
    batch = Plant(MAN, [Actuators()], mass_factor=np.array([1.1]))
    x1 = single.initial_state([0.2, 0.2], [40.0, -40.0], 0.0)
    xb = x1[None, :].copy()
    command = np.array([[8e5, 0.0], [0.0, 8e5]])
    contacts = 0
    for k in range(1500):
        x1 = hold(single, x1, command, k * PERIOD_S, substeps=2)
        xb = hold(batch, xb, command[None], k * PERIOD_S, substeps=2)
        np.testing.assert_allclose(x1, xb[0], rtol=1e-9, atol=1e-9)
        contacts += int(np.sum((x1[:2] == single.stops[0]) | (x1[:2] == single.stops[1])))
    assert contacts >= 1


def test_the_paper_scenario_never_reaches_the_stops_so_its_results_do_not_change():
    scenario = load_scenario(PAPER)
    lo, hi = scenario.build_plant().stops
    result = scenario.run()  # the full 10 s
    q = result.q if hasattr(result, "q") else result.x[..., :2]
    assert np.all(np.abs(q) < 0.5 * np.minimum(-lo, hi)), "the paper's run came near a joint stop"
    # far stops (any window inside the domain) give the same run bit for bit
    near_domain = MAN.joint_window(1e-6)
    short = scenario.replace(duration_s=1.0)
    a = short.run()
    b = short.replace(stops=near_domain).run()
    assert np.array_equal(a.q if hasattr(a, "q") else a.x, b.q if hasattr(b, "q") else b.x)


def test_stops_are_plant_parameters_derived_by_default_and_validated():
    cfg = yaml.safe_load(PAPER.read_text())
    np.testing.assert_array_equal(np.array(load_scenario(PAPER).build_plant().stops),
                                  np.array(MAN.joint_window(STOP_STRETCH_MARGIN)))
    cfg["plant"]["stop_min_rad"] = [-1.0, -1.5]
    cfg["plant"]["stop_max_rad"] = 1.2
    lo, hi = true_plant_from_config(cfg).plant.stops
    assert lo.tolist() == [-1.0, -1.5] and hi.tolist() == [1.2, 1.2]
    cfg["plant"]["stop_max_rad"] = 9.0  # beyond the muscles' stretch limits
    with pytest.raises(ConfigError, match="stop_min_rad/stop_max_rad"):
        scenario_from_config(cfg)
    cfg["plant"]["stop_max_rad"] = 0.1  # below q0 = 0.2
    with pytest.raises(ConfigError, match="q0_rad"):
        scenario_from_config(cfg)
    with pytest.raises(ValueError, match="joint stops"):
        Plant(MAN, stops=([0.5, 0.5], [0.4, 0.6]))
