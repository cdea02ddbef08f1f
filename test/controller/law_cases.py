"""What the controller tests share: the laws, the nominal model at unequal P0, config/paper.yaml.

The fixtures are re-exported by this folder's conftest.py, so a test names one as a parameter.
"""
from hypothesis import settings
import numpy as np
import pytest

from pam_controller import CONTROLLERS, NominalModel
from pam_model import PamManipulator, load_config

FAST = settings(max_examples=40, deadline=None)
KINDS = sorted(CONTROLLERS)
P0 = np.array([[3.5e5, 3.0e5], [3.2e5, 3.6e5]])  # deliberately unequal per muscle [Pa]


@pytest.fixture(scope="module")
def model():
    """Build the paper's arm as the laws' nominal model at :data:`P0`."""
    return NominalModel(PamManipulator.paper(), P0)


@pytest.fixture(scope="module")
def paper_cfg(config_dir):
    """Read config/paper.yaml."""
    return load_config(config_dir / "paper.yaml")
