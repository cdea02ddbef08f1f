"""One arm's control period on buffers its caller owns: the controller node's per-period path.

:func:`~pam_controller.command.command` takes numpy arrays and returns new ones (the readable
API). :class:`ControlPeriod` runs the same period, :class:`pam_model.kernel.Period`, on float64
buffers bound once: the caller writes the measured state and the reference sample into
:attr:`~ControlPeriod.state` (:meth:`~ControlPeriod.measured` from floats) and
:attr:`~ControlPeriod.reference` (the controller node through its trajectory buffer's
``sample_into``) and reads the results from views
of the output buffers that each call refills, so a period makes no numpy allocation. γ is the
controller's own array, advanced in place. Where the kernel does not apply (no float form of
the model) or declines the state (outside the muscles' geometry), the numpy path answers into the
same buffers. Units: q [rad], q̇ [rad/s], T_s [s], pressures [Pa gauge].
"""
from __future__ import annotations

from collections.abc import Sequence
import struct

import numpy as np

from pam_model import native

from .allocation import PressureSplit
from .command import SYMMETRIC, numpy_command
from .sliding_mode import Reference, SlidingModeController
from .valves import PressureLimits


class ControlPeriod:
    """The sampled period of one arm's controller at T_s = ``period`` [s] on buffers bound once.

    Parameters
    ----------
    controller : SlidingModeController
        One arm's (unbatched) controller; its γ is advanced in place.
    period : float
        T_s [s].
    limits : PressureLimits, optional
        Command limits (:attr:`limits` may be replaced while running).
    split : PressureSplit, optional
        The pressure allocation.
    """

    def __init__(self, controller: SlidingModeController, period: float, limits: PressureLimits = PressureLimits(),
                 split: PressureSplit = SYMMETRIC) -> None:
        n = self.n = controller.model.dof
        self.controller, self.period, self.split = controller, float(period), split
        self._limits = limits
        self.state = np.zeros(2 * n)
        """q (n) then q̇ (n), written by the caller before each call."""
        self.reference = np.zeros(3 * n)
        """The reference sample q, q̇, q̈ (n each), written by the caller before each call."""
        self._out, self._alloc = np.zeros(4 * n), np.zeros(5 * n)
        self.dp, self.error, self.surface, self.loop_gain = (self._out[i * n:(i + 1) * n] for i in range(4))
        """Views of the last period's ΔP [Pa], e [rad], s [rad/s] and loop gain T_s(k + γ/φ_c) per joint."""
        self.pressures = self._alloc[:2 * n]
        """The pressures to send, flat (2n, right then left per joint) [Pa gauge]: a view."""
        self.saturation = self._alloc[4 * n:]
        """Per joint sign of the torque the command could not give (+1 less, −1 more, 0 none): a view."""
        self._bound: tuple[object, np.ndarray, object] | None = None  # (law, γ array, kernel period)
        self._pack_state = struct.Struct(f"<{2 * n}d").pack_into

    def measured(self, values: Sequence[float]) -> None:
        """Write the measured q [rad] then q̇ [rad/s] (the first 2n of ``values``, floats) into :attr:`state`."""
        self._pack_state(self.state, 0, *values[:2 * self.n])

    @property
    def limits(self) -> PressureLimits:
        """The command limits; setting them takes effect at the next call."""
        return self._limits

    @limits.setter
    def limits(self, limits: PressureLimits) -> None:
        self._limits, self._bound = limits, None

    @property
    def clipped(self) -> bool:
        """Whether the last period's allocation changed P0 ± ΔP on any muscle."""
        return bool(self._alloc[2 * self.n:4 * self.n].any())

    def __call__(self) -> None:
        """Run one period from :attr:`state` and :attr:`reference`: the results in :attr:`cmd`, γ advanced."""
        c = self.controller
        bound = self._bound
        law = c.native_law()
        if bound is None or bound[0] is not law or bound[1] is not c.gamma:
            bound = self._bind(law)
        if bound[2] is not None:
            try:
                bound[2].run(self.period)
                return
            except ArithmeticError:
                pass
        self._numpy()

    def _bind(self, law: object | None) -> tuple[object, np.ndarray, object]:
        """Bind the kernel period to the current law, split and γ (made a float64 vector of n if it is not one)."""
        c = self.controller
        gamma = c.gamma
        if not (isinstance(gamma, np.ndarray) and gamma.dtype == np.float64 and gamma.shape == (self.n,)
                and gamma.flags.c_contiguous and gamma.flags.writeable):
            gamma = c.gamma = np.array(np.broadcast_to(gamma, (self.n,)), dtype=float)
        period = None if law is None else native.kernel.Period(law, self.split.in_kernel(self._limits), self.state,
                                                               self.reference, gamma, self._out, self._alloc)
        self._bound = (law, gamma, period)
        return self._bound

    def _numpy(self) -> None:
        """Run the period on the numpy path (:func:`~pam_controller.command.numpy_command`) into the buffers."""
        n = self.n
        ref = Reference(*self.reference.reshape(3, n))
        done = numpy_command(self.controller, self.state[:n], self.state[n:], ref, self.period, self._limits,
                             self.split)
        out = done.output
        for at, values in enumerate((out.dp, out.error, out.surface, out.loop_gain)):
            self._out[at * n:(at + 1) * n] = values
        self._alloc[:2 * n] = done.pressures.ravel()
        self._alloc[2 * n:4 * n] = done.clipped.ravel()
        self._alloc[4 * n:] = done.saturation
