"""A Modbus TCP server on a plain socket: the protocol side of the simulated coupler (tests, benchmarks).

:class:`ModbusServer` serves a register device (a :class:`RegisterDevice`: what a read returns,
what a write does) on 127.0.0.1 from one daemon thread, a ``selectors`` loop over the listening
socket and every connection:

* functions 3 and 4 (read holding / input registers), 6 (write single register) and 16 (write
  multiple registers); the device sees reads and writes, not which table;
* a request is answered in the loop turn that received it, and the answers of one turn (a
  period's pipelined requests) leave in one write, so the client wakes once for them, as from
  a coupler that answers a received frame at once;
* exception answers: 1 (illegal function) to any other function code, 3 (illegal data value) to
  a quantity of 0 or over the protocol's limit, a byte count that disagrees with it or a PDU of
  the wrong length, whatever :class:`ModbusError` the device raises (2, illegal data address,
  for registers it does not have), and 4 (server device failure) for any other error of the device;
* a header that is not Modbus TCP (protocol id not 0, a length out of range) closes that
  connection: the stream cannot be framed any more.

Framing constants are :mod:`~pam_sim.nodes.valves.modbus_adu`'s (the client's), the quantity
limits :mod:`~pam_sim.nodes.valves.registers`'.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
import heapq
import itertools
import selectors
import socket
import struct
import threading
import time
from typing import Final, Protocol

from pam_sim.nodes.valves.modbus_adu import HEADER, MAX_LENGTH, READ_FUNCTIONS, WRITE_MULTIPLE
from pam_sim.nodes.valves.registers import MAX_REGISTERS_PER_READ, MAX_REGISTERS_PER_REQUEST

WRITE_SINGLE: Final[int] = 6
_ADDRESS_COUNT: Final = struct.Struct(">HH")
_SEND_TIMEOUT_S: Final[float] = 1.0
"""Longest a write to a client may block (a client that does not read is dropped)."""


class ModbusError(Exception):
    """A request the device refuses; answered as the Modbus exception ``code`` (1-255)."""

    def __init__(self, code: int) -> None:
        super().__init__(code)
        self.code = code


class RegisterDevice(Protocol):
    """What :class:`ModbusServer` serves; either method may raise :class:`ModbusError`."""

    def read(self, address: int, count: int) -> Sequence[int]:
        """Return ``count`` register words from ``address``."""

    def write(self, address: int, values: Sequence[int]) -> None:
        """Store register words from ``address``."""


def _quantity(count: int, limit: int) -> None:
    if not 1 <= count <= limit:
        raise ModbusError(3)


def answer(device: RegisterDevice, pdu: bytes) -> bytes:
    """Return the answer PDU to one request PDU (an exception PDU for a refused request)."""
    function = pdu[0]
    try:
        if function in READ_FUNCTIONS.values():
            if len(pdu) != 5:
                raise ModbusError(3)
            address, count = _ADDRESS_COUNT.unpack_from(pdu, 1)
            _quantity(count, MAX_REGISTERS_PER_READ)
            words = device.read(address, count)
            return struct.pack(f">BB{count}H", function, 2 * count, *words)
        if function == WRITE_SINGLE:
            if len(pdu) != 5:
                raise ModbusError(3)
            address, value = _ADDRESS_COUNT.unpack_from(pdu, 1)
            device.write(address, (value,))
            return pdu
        if function == WRITE_MULTIPLE:
            if len(pdu) < 6:
                raise ModbusError(3)
            address, count = _ADDRESS_COUNT.unpack_from(pdu, 1)
            _quantity(count, MAX_REGISTERS_PER_REQUEST)
            if pdu[5] != 2 * count or len(pdu) != 6 + 2 * count:
                raise ModbusError(3)
            device.write(address, struct.unpack_from(f">{count}H", pdu, 6))
            return pdu[:5]
        raise ModbusError(1)
    except ModbusError as exc:
        return bytes((function | 0x80, exc.code))
    except Exception:  # noqa: BLE001 - a device that fails on a request: its answer, not the server's end
        return bytes((function | 0x80, 4))


class ModbusServer:
    """Serve ``device`` over Modbus TCP on 127.0.0.1 (see the module docstring).

    Parameters
    ----------
    device : RegisterDevice
        The registers; called from the server's thread only.
    port : int, optional
        TCP port (default: one the system picks; see :attr:`port`).
    stall_s : callable, optional
        Delay of the answers [s], asked once per received segment (0: at once).
    """

    def __init__(self, device: RegisterDevice, port: int | None = None,
                 stall_s: Callable[[], float] = lambda: 0.0) -> None:
        self._device, self._stall_s = device, stall_s
        self._listener = socket.socket()
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listener.bind(("127.0.0.1", port or 0))
        self._listener.listen(8)
        self._listener.setblocking(False)
        self.port: int = self._listener.getsockname()[1]
        """The TCP port served."""
        self._wake, self._woken = socket.socketpair()
        self._selector = selectors.DefaultSelector()
        self._selector.register(self._listener, selectors.EVENT_READ)
        self._selector.register(self._woken, selectors.EVENT_READ)
        self._later: list[tuple[float, int, socket.socket, bytes]] = []  # (due, order, connection, answers)
        self._order = itertools.count()
        self._thread = threading.Thread(target=self._serve, name="modbus-server", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Close the server and every connection (idempotent)."""
        if self._thread.is_alive():
            self._wake.send(b"x")
            self._thread.join(5.0)

    def _serve(self) -> None:
        try:
            while True:
                timeout = max(0.0, self._later[0][0] - time.monotonic()) if self._later else None
                for key, _ in self._selector.select(timeout):
                    if key.fileobj is self._woken:
                        return
                    if key.fileobj is self._listener:
                        self._accept()
                    else:
                        self._receive(key.fileobj, key.data)  # type: ignore[arg-type]
                while self._later and self._later[0][0] <= time.monotonic():
                    _, _, conn, data = heapq.heappop(self._later)
                    self._send(conn, data)
        finally:
            for key in list(self._selector.get_map().values()):
                key.fileobj.close()  # type: ignore[union-attr]
            self._selector.close()
            self._wake.close()

    def _accept(self) -> None:
        try:
            conn, _ = self._listener.accept()
        except BlockingIOError:
            return
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.settimeout(_SEND_TIMEOUT_S)
        self._selector.register(conn, selectors.EVENT_READ, bytearray())

    def _drop(self, conn: socket.socket) -> None:
        if conn.fileno() >= 0:
            self._selector.unregister(conn)
            conn.close()

    def _receive(self, conn: socket.socket, rx: bytearray) -> None:
        try:
            data = conn.recv(4096)
        except OSError:
            data = b""
        if not data:
            self._drop(conn)
            return
        rx += data
        answers = []
        while len(rx) >= HEADER.size:
            tid, protocol, length, unit = HEADER.unpack_from(rx)
            if protocol != 0 or not 2 <= length <= MAX_LENGTH:
                self._drop(conn)
                return
            size = 6 + length
            if len(rx) < size:
                break
            pdu = answer(self._device, bytes(rx[HEADER.size:size]))
            del rx[:size]
            answers.append(HEADER.pack(tid, 0, 1 + len(pdu), unit) + pdu)
        if not answers:
            return
        if delay := self._stall_s():
            heapq.heappush(self._later, (time.monotonic() + delay, next(self._order), conn, b"".join(answers)))
        else:
            self._send(conn, b"".join(answers))

    def _send(self, conn: socket.socket, data: bytes) -> None:
        if conn.fileno() < 0:
            return  # closed while its answers were held back
        try:
            conn.sendall(data)
        except OSError:
            self._drop(conn)
