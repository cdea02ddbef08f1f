"""The kernel's Muscles keeps its last terms and dynamics: a repeated state gives what a fresh evaluation gives.

Compiled and as plain Python, bit for bit, whatever came before (another state, a state outside the geometry).
"""
from pathlib import Path

import numpy as np
import pytest

from pam_model import native
from pam_model.config import load_config, manipulator_from_config

MODULES = [native.kernel] + ([native.load_source()] if native.kernel.COMPILED else [])
CONFIG = Path(__file__).resolve().parents[2] / "config"
STATES = [([0.2, -0.1], [0.5, -2.0]), ([0.2, -0.1], [0.5, -1.0]), ([0.0, 0.3], [0.0, 0.0]),
          ([-0.0, 0.3], [-0.0, 0.0]), ([0.2, -0.1], [0.5, -2.0]), ([0.2, -0.1], [0.5, -2.0]), ([0.3, 0.3], [1.0, 1.0])]


def fresh(module, q, qd):
    """(Γ, E_p, M, C q̇ + G) at q, q̇ from a Muscles that never evaluated anything."""
    man = manipulator_from_config(load_config(CONFIG / "paper.yaml"))
    return [np.asarray(v) for v in native.muscles(man, module).evaluate(np.array(q), np.array(qd))]


@pytest.mark.parametrize("module", MODULES, ids=lambda m: "compiled" if m.COMPILED else "plain")
def test_repeated_states_equal_fresh_evaluations(module):
    man = manipulator_from_config(load_config(CONFIG / "paper.yaml"))
    arm = native.muscles(man, module)
    for q, qd in STATES:
        for _ in range(2):  # the second from what the first kept
            kept = [np.asarray(v) for v in arm.evaluate(np.array(q), np.array(qd))]
            for a, b in zip(kept, fresh(module, q, qd)):
                assert a.tobytes() == b.tobytes()
        with pytest.raises(module.OutsideGeometry):  # a stretch outside the muscle's range keeps nothing
            arm.evaluate(np.array([q[0], 50.0]), np.array(qd))
