"""Controller inputs (pam_controller): gains, pressure limits, P0 and a config's controller section.

Each invalid value is refused with its key and range.
"""
import copy

import numpy as np
import pytest

from pam_controller import Gains, NominalModel, PressureLimits, make_controller
from pam_controller.config import controller_config, read_p0
from pam_model import PamManipulator
from pam_model.config import ConfigError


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
