"""From ΔP per joint to per-muscle pressure commands, with reported clipping.

Layout (n, 2), muscle order (right, left), gauge pressure [Pa]: P_R = P0_R + ΔP,
P_L = P0_L − ΔP (eq 31).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Optional

import numpy as np
from numpy.typing import ArrayLike

from pam_model.geometry import FloatArray


class PressureCommand(NamedTuple):
    """Per-muscle pressures after limits, and which muscles were clipped."""

    pressures: FloatArray
    """(..., n, 2) gauge pressures sent to the valves [Pa]."""
    clipped: FloatArray
    """(..., n, 2) booleans: True where the limit changed the value."""
    saturation: FloatArray
    """(..., n) per joint: +1 where the limits leave less torque than the law asked, −1 more,
    0 none (the asked torque is applied; see :mod:`pam_controller.allocation`)."""


@dataclass(frozen=True)
class PressureLimits:
    """Per-muscle gauge pressure limits [Pa]; ``None`` means unlimited (the paper's ideal mode)."""

    p_min: Optional[float] = None
    p_max: Optional[float] = None

    def __post_init__(self) -> None:
        lo = -np.inf if self.p_min is None else self.p_min
        hi = np.inf if self.p_max is None else self.p_max
        if np.isnan(lo) or np.isnan(hi) or np.any(np.asarray(lo) >= np.asarray(hi)):
            raise ValueError(f"pressure limits need p_min < p_max, got [{self.p_min}, {self.p_max}] Pa")


_SPLIT = np.array([1.0, -1.0])
"""Sign of ΔP per muscle (right, left) in eq (31)."""


def muscle_pressures(dp: ArrayLike, p0: ArrayLike, limits: PressureLimits = PressureLimits()) -> PressureCommand:
    """Split ΔP (..., n) [Pa] around p0 (n, 2) [Pa] and clip to ``limits``.

    The one place where ΔP becomes per-muscle pressures under the paper's split: the controller
    node and the offline loop both call it through :func:`pam_controller.command.command`.
    ``saturation`` is the sign of the torque lost to clipping, (raw_R − P_R) − (raw_L − P_L):
    lowering the right pressure or raising the left one lowers the torque.
    """
    dp = np.asarray(dp, dtype=float)
    raw = np.asarray(p0, dtype=float) + dp[..., None] * _SPLIT
    out = raw
    if limits.p_min is not None:
        out = np.maximum(out, limits.p_min)
    if limits.p_max is not None:
        out = np.minimum(out, limits.p_max)
    if out is raw:  # no limits: nothing lost
        return PressureCommand(out, out != raw, np.zeros(dp.shape))
    lost = raw - out
    return PressureCommand(out, out != raw, np.sign(lost[..., 0] - lost[..., 1]))


def split_floats(dp: list[float], p0: list[float], limits: PressureLimits) -> tuple[list[float], list[float]]:
    """:func:`muscle_pressures` of one arm on plain floats, for the continuous scheme's float
    right-hand side: ΔP per joint [Pa], P0 as 2n values (right, left per joint) → (2n clipped
    pressures [Pa], n saturation signs), the same operations per muscle (NaN stays NaN)."""
    lo = -math.inf if limits.p_min is None else limits.p_min
    hi = math.inf if limits.p_max is None else limits.p_max
    unlimited = limits.p_min is None and limits.p_max is None
    pressures, saturation = [], []
    for j, d in enumerate(dp):
        raw_r, raw_l = p0[2 * j] + d, p0[2 * j + 1] - d
        p_r = lo if raw_r < lo else (hi if raw_r > hi else raw_r)
        p_l = lo if raw_l < lo else (hi if raw_l > hi else raw_l)
        pressures += (p_r, p_l)
        lost = 0.0 if unlimited else (raw_r - p_r) - (raw_l - p_l)
        saturation.append(_sign(lost))
    return pressures, saturation


def _sign(v: float) -> float:
    """np.sign of one float (NaN stays NaN, −0.0 stays −0.0)."""
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else v)
