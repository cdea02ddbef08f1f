"""Modbus register maps of a regulator bank: Pa gauge ↔ register words. Plain Python, no I/O.

A :class:`RegisterMap` places the 2n values of one direction (setpoints or feedback) at
register addresses, in muscle order (joint 1 right, joint 1 left, joint 2 right, …), each
value as a 16- or 32-bit integer linearly scaled between (``counts_min``, ``pa_min``) and
(``counts_max``, ``pa_max``). Contiguous values form one *run* that one Modbus request
reads or writes.
"""
from __future__ import annotations

from dataclasses import dataclass
import functools
from typing import Any, Final

import numpy as np

from pam_model.schema import ConfigError
from pam_sim.nodes.valves.base import FloatArray

FORMATS: Final[dict[str, tuple[int, bool]]] = {
    "uint16": (1, False), "int16": (1, True), "uint32": (2, False), "int32": (2, True),
}
"""Register format → (registers per value, signed)."""
WORD_ORDERS: Final = ("big", "little")
"""Order of the two registers of a 32-bit value: ``big`` = high word at the lower address."""
TABLES: Final = ("holding", "input")
"""Where feedback is read: holding registers (function 3) or input registers (function 4)."""
MAX_REGISTERS_PER_REQUEST: Final[int] = 123
"""Modbus limit of one write-multiple-registers request."""
MAX_REGISTERS_PER_READ: Final[int] = 125
"""Modbus limit of one read-registers request."""


@dataclass(frozen=True)
class RegisterMap:
    """Addresses and scaling of 2n pressures (see the module docstring).

    Parameters
    ----------
    addresses : tuple of int
        First register of each value, 0-based protocol addresses, muscle order.
    format : str
        One of :data:`FORMATS`.
    word_order : str
        One of :data:`WORD_ORDERS` (32-bit formats only).
    counts_min, counts_max : int
        Register values at the two scaling points.
    pa_min, pa_max : float
        Gauge pressures at the two scaling points [Pa].
    table : str
        One of :data:`TABLES` (meaningful for feedback).
    """

    addresses: tuple[int, ...]
    format: str = "uint16"
    word_order: str = "big"
    counts_min: int = 0
    counts_max: int = 65535
    pa_min: float = 0.0
    pa_max: float = 1e6
    table: str = "holding"

    def __post_init__(self) -> None:
        if self.format not in FORMATS or self.word_order not in WORD_ORDERS or self.table not in TABLES:
            raise ValueError(f"register map: invalid format/word_order/table {self.format!r}, "
                             f"{self.word_order!r}, {self.table!r}")
        lo, hi = self.count_range()
        for name in ("counts_min", "counts_max"):
            value = getattr(self, name)
            if not lo <= value <= hi:
                raise ValueError(f"{name}: {value} does not fit {self.format} ({lo}..{hi})")
        if self.counts_min == self.counts_max or self.pa_min == self.pa_max:
            raise ValueError("counts_min/counts_max and pa_min/pa_max must each be two different values")
        words = self.words
        used = sorted((a, a + words) for a in self.addresses)
        if used and (used[0][0] < 0 or used[-1][1] > 0x10000):
            raise ValueError(f"addresses must lie in 0..{0x10000 - words}")
        for (a0, a1), (b0, _) in zip(used, used[1:]):
            if b0 < a1:
                raise ValueError(f"registers of addresses {a0} and {b0} overlap ({words} register(s) per value)")

    @property
    def words(self) -> int:
        """Registers per value (1 or 2)."""
        return FORMATS[self.format][0]

    def count_range(self) -> tuple[int, int]:
        """Smallest and largest integer of the format."""
        words, signed = FORMATS[self.format]
        bits = 16 * words
        return (-(1 << bits - 1), (1 << bits - 1) - 1) if signed else (0, (1 << bits) - 1)

    def runs(self) -> list[tuple[int, list[int]]]:
        """Contiguous blocks as (first address, indices of the values in it), in address order."""
        return [(start, list(idx)) for start, idx in self._runs]

    @functools.cached_property
    def _runs(self) -> tuple[tuple[int, tuple[int, ...]], ...]:
        order = sorted(range(len(self.addresses)), key=lambda i: self.addresses[i])
        runs: list[tuple[int, list[int]]] = []
        limit = MAX_REGISTERS_PER_REQUEST // self.words
        for i in order:
            a = self.addresses[i]
            if runs and a == runs[-1][0] + self.words * len(runs[-1][1]) and len(runs[-1][1]) < limit:
                runs[-1][1].append(i)
            else:
                runs.append((a, [i]))
        return tuple((start, tuple(idx)) for start, idx in runs)

    def to_counts(self, pressures_pa: FloatArray) -> list[int]:
        """Flat finite pressures [Pa] → register values, rounded (half to even), clamped to [counts_min, counts_max].

        In Python floats, value by value: for a handful of values cheaper than numpy's per-call overhead.
        """
        c0, dc, p0, dp = self.counts_min, self.counts_max - self.counts_min, self.pa_min, self.pa_max - self.pa_min
        lo, hi = sorted((self.counts_min, self.counts_max))
        return [min(max(round(c0 + (p - p0) * dc / dp), lo), hi)
                for p in np.asarray(pressures_pa, dtype=float).reshape(-1).tolist()]

    def to_pa(self, counts: list[int]) -> FloatArray:
        """Register values → flat pressures [Pa] (not clamped)."""
        c0, dc, p0, dp = self.counts_min, self.counts_max - self.counts_min, self.pa_min, self.pa_max - self.pa_min
        return np.array([p0 + (c - c0) * dp / dc for c in counts], dtype=float)

    def pack(self, counts: list[int]) -> list[list[int]]:
        """Register values → the words of each run (:meth:`runs` order)."""
        if self.words == 1:
            return [[counts[i] & 0xFFFF for i in idx] for _, idx in self._runs]
        return [[w for i in idx for w in self._words(counts[i])] for _, idx in self._runs]

    def unpack(self, blocks: list[list[int]]) -> list[int]:
        """Return the words of each run → register values in muscle order; ValueError on a short block."""
        out = [0] * len(self.addresses)
        words = self.words
        signed = FORMATS[self.format][1]
        for (start, idx), block in zip(self._runs, blocks, strict=True):
            if len(block) != words * len(idx):
                raise ValueError(f"run at {start}: {len(block)} registers, expected {words * len(idx)}")
            if words == 1 and not signed:
                for i, w in zip(idx, block):
                    out[i] = w & 0xFFFF
                continue
            for k, i in enumerate(idx):
                out[i] = self._value(block[k * words:(k + 1) * words])
        return out

    def _words(self, value: int) -> list[int]:
        raw = value & ((1 << 16 * self.words) - 1)
        words = [raw >> 16 * k & 0xFFFF for k in reversed(range(self.words))]  # high word first
        return words if self.word_order == "big" else words[::-1]

    def _value(self, words: list[int]) -> int:
        ordered = words if self.word_order == "big" else words[::-1]
        raw = 0
        for w in ordered:
            raw = raw << 16 | (w & 0xFFFF)
        lo, _ = self.count_range()
        return raw - (1 << 16 * self.words) if lo < 0 and raw >> (16 * self.words - 1) else raw


def read_addresses(value: Any, n_values: int, words: int, where: str) -> tuple[int, ...]:
    """Register addresses of ``n_values`` values.

    A first address (consecutive values, ``words`` registers each) or a list of ``n_values``
    addresses; ConfigError otherwise.
    """
    def address(x: Any) -> int:
        if isinstance(x, bool) or not isinstance(x, int) or not 0 <= x <= 0xFFFF:
            raise ConfigError(f"{where}: expected register addresses 0..65535, got {value!r}")
        return x

    if isinstance(value, list):
        if len(value) != n_values:
            raise ConfigError(f"{where}: expected {n_values} addresses (one per muscle), got {len(value)}")
        return tuple(address(x) for x in value)
    first = address(value)
    return tuple(first + words * i for i in range(n_values))
