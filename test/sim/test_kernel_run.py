"""kernel.run refuses buffers too short for the samples it is asked to run (it reads them unchecked)."""
from pathlib import Path

import numpy as np
import pytest

from pam_model import native
from pam_sim.scenario import load_scenario

MODULES = [native.kernel] + ([native.load_source()] if native.kernel.COMPILED else [])
BUILDS = pytest.mark.parametrize("module", MODULES, ids=lambda m: "compiled" if m.COMPILED else "plain")
CONFIG = Path(__file__).resolve().parents[2] / "config"


@BUILDS
@pytest.mark.parametrize("short", ["table", "record"])
def test_a_table_or_record_shorter_than_the_samples_is_refused(module, short):
    sc = load_scenario(CONFIG / "paper.yaml").replace(duration_s=0.01)
    plant, ctrl = sc.build_plant(), sc.build_controller()
    x = plant.initial_state(sc.q0, sc.qd0, ctrl.model.p0)
    samples, n = sc.settings.samples + 1, sc.dof
    terms = module.vector(sc.reference.terms())
    table = np.asarray(module.sinusoid_table(terms, np.arange(samples - (short == "table")) * sc.settings.period))
    record = np.empty(module.record_width(n, x.size) * (samples - (short == "record")))
    gamma = np.array(ctrl.initial_gamma(), dtype=float)
    with pytest.raises(ValueError, match=f"run of {samples} samples: the reference table needs {3 * n * samples}"):
        module.run(plant.in_kernel(module), ctrl.native_law(module),
                   sc.control.split.in_kernel(sc.control.limits, module), x, gamma, table, sc.settings.period,
                   samples, 1, np.zeros(0), record)
