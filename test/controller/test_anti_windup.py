"""The γ rule's anti-windup (controller.anti_windup).

The conditional rule holds γ only for a joint whose saturation opposes its surface, on the numpy path,
the kernel and the node's successor hand-over; without it saturation leaves the adaptation alone.
"""
import copy

from law_cases import KINDS
import numpy as np
import pytest
import yaml

from pam_controller import Gains, Reference, make_controller
from pam_controller.adaptation import PAPER
from pam_controller.config import controller_config
from pam_controller.sliding_mode import ANTI_WINDUP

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
