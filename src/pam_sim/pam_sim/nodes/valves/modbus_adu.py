"""Modbus TCP application data units of the valve driver's per-period requests, over one socket.

An ADU is the MBAP header (transaction id, protocol id 0, length of what follows, unit id;
big-endian 16-bit fields) and the PDU: *write multiple registers* (function 16: address,
quantity, byte count, the words; answered with address and quantity) or *read holding / input
registers* (function 3 / 4: address, quantity; answered with the byte count and the words). An
exception answer carries the function code + 0x80 and one exception code.

:class:`AduLink` sends a period's requests in one ``sendall`` (pipelined: the coupler answers them
in turn while the next is on the wire) and matches the answers by transaction id. It replaces the
per-request Python of a general client (pymodbus: about 0.1 ms a period) for these two fixed
request kinds; set-up (connect, the watchdog write) stays with pymodbus. Faults are
:class:`~pam_sim.nodes.valves.base.BackendFault`: ``timeout`` (no complete answer within
``timeout_s`` of waiting for it), ``link`` (the peer closed or reset the connection), ``frame``
(an answer that is no answer to the request), ``device`` (a Modbus exception). An answer to a
request given up after a fault is skipped when it arrives late.
"""
from __future__ import annotations

import socket
import struct
import time
from typing import Final

from pam_sim.nodes.valves.base import BackendFault

WRITE_MULTIPLE: Final[int] = 16
READ_FUNCTIONS: Final[dict[str, int]] = {"holding": 3, "input": 4}
"""Read function code of each register table."""
EXCEPTIONS: Final[dict[int, str]] = {
    1: "illegal function", 2: "illegal data address", 3: "illegal data value", 4: "server device failure",
    5: "acknowledge", 6: "server device busy", 8: "memory parity error", 10: "gateway path unavailable",
    11: "gateway target device failed to respond",
}
"""Modbus exception codes and their names (Modbus Application Protocol v1.1b3, section 7)."""
HEADER: Final = struct.Struct(">HHHB")
"""MBAP header: transaction id, protocol id (0), length of what follows, unit id."""
MAX_LENGTH: Final[int] = 254
"""Largest MBAP length field: unit id + a PDU of at most 253 bytes."""
_STALE_WINDOW: Final[int] = 1024
"""Transaction ids given up on that are still skipped when their answer arrives late."""


class AduLink:
    """Pipelined Modbus TCP requests to one unit over a connected socket (see the module docstring).

    Parameters
    ----------
    sock : socket.socket
        Connected to the coupler (TCP; any stream socket); its timeout is set per wait.
    unit_id : int
        Modbus unit (device) id.
    timeout_s : float
        Longest wait for one answer [s].
    where : str
        Names the coupler in fault messages.
    """

    def __init__(self, sock: socket.socket, unit_id: int, timeout_s: float, where: str) -> None:
        if sock.family in (socket.AF_INET, socket.AF_INET6):
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # each period's requests leave at once
        sock.settimeout(timeout_s)
        self._sock, self._unit, self._timeout, self._where = sock, unit_id, timeout_s, where
        self._tid = 0
        self._rx = bytearray()
        self._outstanding: set[int] = set()  # sent, not answered yet
        self._early: dict[int, bytes] = {}  # answers that came before the one waited for
        self._abandoned: dict[int, None] = {}  # given up after a fault (insertion order: oldest first)

    def _next_tid(self) -> int:
        self._tid = (self._tid + 1) & 0xFFFF
        return self._tid

    def write(self, address: int, words: list[int]) -> tuple[int, bytes]:
        """Return (transaction id, ADU) of a write-multiple-registers request."""
        tid, n = self._next_tid(), len(words)
        return tid, struct.pack(f">HHHBBHHB{n}H", tid, 0, 7 + 2 * n, self._unit, WRITE_MULTIPLE, address, n, 2 * n,
                                *words)

    def read(self, function: int, address: int, count: int) -> tuple[int, bytes]:
        """Return (transaction id, ADU) of a read-registers request (function 3 or 4)."""
        tid = self._next_tid()
        return tid, struct.pack(">HHHBBHH", tid, 0, 6, self._unit, function, address, count)

    def send(self, requests: list[tuple[int, bytes]]) -> None:
        """Send the (transaction id, ADU) requests in one write; ``link`` fault if the connection is gone."""
        self._outstanding.update(tid for tid, _ in requests)
        try:
            self._sock.sendall(b"".join(adu for _, adu in requests))
        except OSError as exc:
            self.give_up()
            raise BackendFault("link", f"request to {self._where}: {exc.strerror or exc}") from None

    def answer(self, tid: int, function: int, what: str) -> bytes:
        """Wait for the answer to request ``tid`` of ``function``; its PDU data after the function code."""
        try:
            pdu = self._early.pop(tid) if tid in self._early else self._receive(tid, what)
        except BackendFault:
            self.give_up()
            raise
        if pdu[0] == function | 0x80:
            code = pdu[1] if len(pdu) > 1 else -1
            self.give_up()
            raise BackendFault("device", f"{what} at {self._where}: the coupler answered exception {code} "
                                         f"({EXCEPTIONS.get(code, 'unknown')}) to function {function}")
        if pdu[0] != function:
            self.give_up()
            raise BackendFault("frame", f"{what} at {self._where}: answer of function {pdu[0]} to a request "
                                        f"of function {function}")
        return pdu[1:]

    def give_up(self) -> None:
        """Forget every request not answered yet: their answers are skipped when they arrive."""
        for tid in self._outstanding:
            self._abandoned[tid] = None
        while len(self._abandoned) > _STALE_WINDOW:
            del self._abandoned[next(iter(self._abandoned))]
        self._outstanding.clear()
        self._early.clear()

    def _receive(self, tid: int, what: str) -> bytes:
        """Read answers until the one to ``tid`` (keeping the others for later); its PDU."""
        end = time.monotonic() + self._timeout
        while True:
            frame = self._frame()
            while frame is None:
                left = end - time.monotonic()
                if left <= 0.0:
                    raise BackendFault("timeout", f"{what} at {self._where}: no complete answer to transaction "
                                                  f"{tid} within {self._timeout:g} s")
                self._fill(left, what)
                frame = self._frame()
            got, unit, pdu = frame
            if got in self._abandoned:
                del self._abandoned[got]
                continue
            if got not in self._outstanding:
                raise BackendFault("frame", f"{what} at {self._where}: answer to transaction {got}, none such "
                                            f"pending (waiting for {tid})")
            if unit != self._unit or not pdu:
                raise BackendFault("frame", f"{what} at {self._where}: answer from unit {unit} to unit "
                                            f"{self._unit}, {len(pdu)} PDU bytes")
            self._outstanding.discard(got)
            if got == tid:
                return pdu
            self._early[got] = pdu

    def _frame(self) -> tuple[int, int, bytes] | None:
        """Take one complete ADU from the receive buffer: (transaction id, unit id, PDU); None if incomplete."""
        rx = self._rx
        if len(rx) < HEADER.size:
            return None
        tid, protocol, length, unit = HEADER.unpack_from(rx)
        if protocol != 0 or not 2 <= length <= MAX_LENGTH:
            raise BackendFault("frame", f"answer from {self._where}: MBAP header with protocol {protocol}, "
                                        f"length {length} (not Modbus TCP)")
        size = 6 + length
        if len(rx) < size:
            return None
        pdu = bytes(rx[HEADER.size:size])
        del rx[:size]
        return tid, unit, pdu

    def _fill(self, timeout_s: float, what: str) -> None:
        """Receive what has arrived, waiting at most ``timeout_s`` [s] (nothing received is not a fault here)."""
        self._sock.settimeout(timeout_s)
        try:
            data = self._sock.recv(4096)
        except TimeoutError:
            return
        except OSError as exc:
            raise BackendFault("link", f"{what} at {self._where}: {exc.strerror or exc}") from None
        if not data:
            raise BackendFault("link", f"{what} at {self._where}: the coupler closed the connection")
        self._rx += data
