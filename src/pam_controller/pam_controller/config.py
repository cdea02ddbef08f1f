"""Controller settings from the ``controller`` section of a config file (see config/paper.yaml).

Keys: ``type`` ('afftsmc' | 'abftsmc'), ``p0_pa`` (initial pressure: one number, or one
[right, left] pair per joint) [Pa gauge], ``p_min_pa``/``p_max_pa`` command limits [Pa gauge]
(null = none, as in the paper's ideal reproduction), ``gains`` (see :class:`Gains`) and
``abftsmc_virtual`` ('linear' | 'terminal', see :mod:`pam_controller.abftsmc`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from pam_model.config import ConfigError, Field, manipulator_from_config, read_section
from pam_model.manipulator import PamManipulator

from .gains import Gains
from .nominal import NominalModel
from .sliding_mode import SlidingModeController
from .valves import PressureLimits

CONTROLLER_FIELDS = (
    Field("type", "afftsmc", choices=("afftsmc", "abftsmc")),
    Field("p_min_pa", None, -1e7, 1e7),
    Field("p_max_pa", None, 0.0, 1e7, low_open=True),
    Field("abftsmc_virtual", "linear", choices=("linear", "terminal")),
)


@dataclass(frozen=True)
class ControllerConfig:
    """Everything a controller needs: law name, gains, nominal model, initial pressures, limits."""

    kind: str
    gains: Gains
    manipulator: PamManipulator
    p0: np.ndarray
    limits: PressureLimits
    abftsmc_virtual: str = "linear"
    """ABFTSMC virtual control: 'linear' (c1 e, the reconstruction) or 'terminal' (c1|e|^k1 sign e)."""

    def build(self) -> SlidingModeController:
        """A fresh controller (γ = γ0) of this configuration."""
        from . import make_controller

        options = {"virtual": self.abftsmc_virtual} if self.kind == "abftsmc" else {}
        return make_controller(self.kind, NominalModel(self.manipulator, self.p0), self.gains, **options)


def read_p0(value: Any, n: int, where: str) -> np.ndarray:
    """Initial pressures (n, 2) [Pa] from a number or a list of [right, left] pairs."""
    p0 = np.asarray(value, dtype=float) if not isinstance(value, (str, bool)) else np.array(np.nan)
    try:
        p0 = np.broadcast_to(p0, (n, 2)).copy()
    except ValueError:
        raise ConfigError(f"{where}: expected one number or {n} [right, left] pairs, got {value!r}") from None
    if not np.all(np.isfinite(p0)) or np.any(np.abs(p0) > 1e7):
        raise ConfigError(f"{where}: pressures must be finite and within ±1e7 Pa, got {value!r}")
    return p0


def controller_config(cfg: Mapping[str, Any]) -> ControllerConfig:
    """Validate the ``controller`` section together with the model sections of ``cfg``."""
    manipulator = manipulator_from_config(cfg)
    section = dict(cfg.get("controller") or {})
    gains_data = section.pop("gains", None)
    p0_value = section.pop("p0_pa", 350e3)
    values = read_section(section, CONTROLLER_FIELDS, "controller")
    try:
        gains = Gains.from_mapping(gains_data)
        limits = PressureLimits(values["p_min_pa"], values["p_max_pa"])
    except ValueError as exc:
        raise ConfigError(str(exc) if isinstance(exc, ConfigError) else f"controller: {exc}") from None
    p0 = read_p0(p0_value, manipulator.dof, "controller.p0_pa")
    return ControllerConfig(values["type"], gains, manipulator, p0, limits, values["abftsmc_virtual"])
