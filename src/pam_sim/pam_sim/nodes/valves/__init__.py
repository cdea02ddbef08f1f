"""Valve backends of the valve driver.

The interface (:mod:`.base`), the mock (:mod:`.mock`), Modbus TCP (:mod:`.modbus`,
register maps in :mod:`.registers`), serial boards (:mod:`.serial_link`, line protocol in
:mod:`.protocol`), the ``valves`` config section (:mod:`.settings`) and simulated peers
for tests and benchmarks (:mod:`.peers`; the coupler's Modbus TCP server in :mod:`.modbus_server`).

:data:`BACKENDS` is the one registry of backend names. Each backend module defines
``settings(data, n_joints, where)`` (validated constructor arguments from its config
sub-section) and ``BACKEND`` (the class, built as ``BACKEND(n_joints, **settings)``); a
backend's third-party library (pymodbus, pyserial) is imported only when it is built.
"""
from __future__ import annotations

from typing import Final

BACKENDS: Final[dict[str, str]] = {
    "mock": "pam_sim.nodes.valves.mock",
    "modbus": "pam_sim.nodes.valves.modbus",
    "serial": "pam_sim.nodes.valves.serial_link",
}
"""Backend name (``valves.backend`` / the driver's ``backend`` parameter) → its module."""
