"""Simulated valve hardware on loopback, for tests and benchmarks (not for a real rig).

* :class:`RegulatorBank`: 2n proportional pressure regulators, each reaching its setpoint
  through a first-order lag, with an optional device watchdog and injectable faults
  (a stuck valve, a burst muscle);
* :class:`ModbusRegulatorPeer`: that bank behind a Modbus TCP coupler on 127.0.0.1 (register
  map :data:`MODBUS_MAP`; the protocol in :mod:`~pam_sim.nodes.valves.modbus_server`), which can
  stall its answers, answer with a Modbus exception or vanish;
* :class:`SerialBoardPeer`: that bank behind the line protocol on a pseudo-terminal pair
  (``os.openpty``), which can garble a frame, stop answering or hang up.

Each peer serves from a daemon thread of the calling process, or, wrapped in a
:class:`PeerProcess`, from a child process of its own (the ROS tests and the benchmark: a
busy caller then cannot delay the peer's answers); ``peer.valves_config()`` is the
``valves`` config section that drives it. The tests and ``bench/bench_valves.py`` both use
this module, which is why it lives in the package rather than under test/.
"""
from __future__ import annotations

from collections.abc import Sequence
import os
import select
import socket
import threading
import time
import tty
from typing import Any, Final

import numpy as np

from pam_sim.nodes.valves import protocol
from pam_sim.nodes.valves.base import FirstOrderLag, FloatArray
from pam_sim.nodes.valves.modbus_server import ModbusError, ModbusServer

MODBUS_MAP: Final[dict[str, Any]] = {
    "setpoint": {"address": 0, "format": "uint16", "counts_min": 0, "counts_max": 10000, "pa_min": 0.0,
                 "pa_max": 1e6},
    "feedback": {"address": 100, "format": "uint16", "counts_min": 0, "counts_max": 10000, "pa_min": 0.0,
                 "pa_max": 1e6, "table": "input"},
    "watchdog": {"address": 200, "value": 0},
}
"""The simulated coupler's registers: setpoints from 0, feedback (input registers) from 100,
100 Pa per count; register 200 is its fieldbus watchdog [ms] (0 = off)."""
_PA_PER_COUNT: Final[float] = ((MODBUS_MAP["setpoint"]["pa_max"] - MODBUS_MAP["setpoint"]["pa_min"])
                               / (MODBUS_MAP["setpoint"]["counts_max"] - MODBUS_MAP["setpoint"]["counts_min"]))
"""Scale of the coupler's setpoint and feedback registers [Pa/count], from :data:`MODBUS_MAP`."""
_BANK_SIZE: Final[int] = 256
"""Registers of the simulated coupler (addresses 0..255)."""


class RegulatorBank:
    """2n regulators with a first-order lag (thread-safe).

    Parameters
    ----------
    channels : int
        Number of regulators (2n).
    lag_s : float
        Time constant of each regulator's pressure [s].
    clock : callable, optional
        Steady clock [s].
    """

    def __init__(self, channels: int, lag_s: float, clock: Any = time.monotonic) -> None:
        self._clock = clock
        self._lag = FirstOrderLag((channels,), lag_s, clock())
        self._lock = threading.Lock()
        self._last_write = clock()
        self._faults: dict[int, str] = {}
        self.watchdog_s = 0.0
        """Vent when no setpoints were written for this long [s] (0 = never)."""
        self.watchdog_tripped = False
        self.writes = 0

    def _advance(self, now: float) -> FloatArray:
        expiry = self._last_write + self.watchdog_s
        if self.watchdog_s > 0.0 and now > expiry and np.any(self._lag.target):
            self._lag.advance(expiry)
            self._lag.target[:] = 0.0
            self.watchdog_tripped = True
        p = self._lag.advance(now)
        for ch, mode in self._faults.items():
            if mode == "burst":
                p[ch] = 0.0
        return p

    def write(self, setpoints_pa: FloatArray) -> None:
        """Set new setpoints (2n,) [Pa]; a stuck channel keeps its old one."""
        with self._lock:
            now = self._clock()
            self._advance(now)
            new = np.asarray(setpoints_pa, dtype=float).copy()
            for ch, mode in self._faults.items():
                if mode == "stuck":
                    new[ch] = self._lag.target[ch]
            self._lag.target[:] = new
            self._last_write = now
            self.writes += 1

    def measure(self) -> FloatArray:
        """Pressures now (2n,) [Pa]."""
        with self._lock:
            return self._advance(self._clock()).copy()

    def setpoints(self) -> FloatArray:
        """Setpoints in force (2n,) [Pa] (0 after the watchdog vented)."""
        with self._lock:
            self._advance(self._clock())
            return self._lag.target.copy()

    def fail(self, channel: int, mode: str) -> None:
        """Inject a fault: ``stuck`` (the valve ignores new setpoints) or ``burst`` (0 Pa whatever the setpoint)."""
        if mode not in ("stuck", "burst"):
            raise ValueError(f"unknown regulator fault {mode!r}")
        with self._lock:
            self._faults[channel] = mode


def free_port() -> int:
    """Return a TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class ModbusRegulatorPeer:
    """A :class:`RegulatorBank` behind a Modbus TCP coupler on 127.0.0.1 (register map :data:`MODBUS_MAP`).

    The coupler is a file of :data:`_BANK_SIZE` registers, read by functions 3 and 4 alike and
    written by 6 and 16 (:class:`~pam_sim.nodes.valves.modbus_server.ModbusServer`): a write of the
    setpoint registers sets the bank's setpoints, a write of the watchdog register its watchdog
    [ms], a read of the feedback registers measures the bank first; registers outside the file are
    exception 2 (illegal data address).

    Parameters
    ----------
    n_joints : int
        Number of joints n (2n regulators).
    lag_s : float
        Regulator time constant [s].
    port : int, optional
        TCP port (default: a free one).
    """

    def __init__(self, n_joints: int, lag_s: float = 0.02, port: int | None = None) -> None:
        self.channels = 2 * n_joints
        self.bank = RegulatorBank(self.channels, lag_s)
        self.registers = [0] * _BANK_SIZE
        self.stall_s = 0.0
        """Delay of every answer [s] (> the driver's timeout_s = a timeout fault)."""
        self.exception = 0
        """Answer every request with this Modbus exception code (0 = serve normally)."""
        self._server = ModbusServer(self, port, stall_s=lambda: self.stall_s)
        self.port = self._server.port

    def _access(self, address: int, count: int) -> None:
        if self.exception:
            raise ModbusError(self.exception)
        if address + count > _BANK_SIZE:
            raise ModbusError(2)

    def read(self, address: int, count: int) -> list[int]:
        """Return ``count`` registers from ``address``; the feedback registers measure the bank."""
        self._access(address, count)
        fb = MODBUS_MAP["feedback"]["address"]
        if address < fb + self.channels and address + count > fb:
            self.registers[fb:fb + self.channels] = [min(max(round(p / _PA_PER_COUNT), 0), 0xFFFF)
                                                     for p in self.bank.measure().tolist()]
        return self.registers[address:address + count]

    def write(self, address: int, values: Sequence[int]) -> None:
        """Store registers from ``address``; a write from the watchdog or a setpoint register acts on the bank."""
        self._access(address, len(values))
        self.registers[address:address + len(values)] = values
        sp, wd = MODBUS_MAP["setpoint"]["address"], MODBUS_MAP["watchdog"]["address"]
        if address == wd:
            self.bank.watchdog_s = values[0] / 1000.0
        elif sp <= address < sp + self.channels:
            self.bank.write(np.array(self.registers[sp:sp + self.channels], dtype=float) * _PA_PER_COUNT)

    def valves_config(self, timeout_s: float = 0.05) -> dict[str, Any]:
        """Return the ``valves`` section that drives this peer."""
        return {"backend": "modbus", "modbus": {"host": "127.0.0.1", "port": self.port, "timeout_s": timeout_s,
                                                "connect_timeout_s": 1.0, **MODBUS_MAP}}

    def stop(self) -> None:
        """Vanish: close the server and every connection (a peer gone mid-run)."""
        self._server.stop()


class SerialBoardPeer:
    """A :class:`RegulatorBank` behind the line protocol on a pseudo-terminal pair.

    Parameters
    ----------
    n_joints : int
        Number of joints n (2n channels).
    lag_s : float
        Regulator time constant [s].
    watchdog_ms : int
        The board's watchdog [ms] reported in its ``I`` frame (0 = none).
    """

    def __init__(self, n_joints: int, lag_s: float = 0.02, watchdog_ms: int = 0) -> None:
        self.channels = 2 * n_joints
        self.bank = RegulatorBank(self.channels, lag_s)
        self.bank.watchdog_s = watchdog_ms / 1000.0
        self._watchdog_ms = watchdog_ms
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        tty.setraw(self._master)
        self.port = os.ttyname(self._slave)
        self.status = 0
        """Status word sent in every ``M`` frame (set a bit to inject a device fault)."""
        self.garble_next = False
        """Corrupt one byte of the next answer (a garbled frame)."""
        self.silent = False
        """Stop answering (the driver's timeout fault)."""
        self.frames = 0
        self.rejected = 0
        self._running = True
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def valves_config(self, timeout_s: float = 0.05) -> dict[str, Any]:
        """Return the ``valves`` section that drives this peer."""
        return {"backend": "serial", "serial": {"port": self.port, "timeout_s": timeout_s, "connect_timeout_s": 2.0}}

    def answer(self, line: bytes) -> bytes | None:
        """Return the board's answer to one received line (None: nothing to send)."""
        try:
            frame = protocol.decode(line)
        except protocol.FrameError as exc:
            self.rejected += 1
            return protocol.encode("N", 0, [1 if "checksum" in str(exc) else 2])
        if frame.kind == "H":
            return protocol.encode("I", frame.seq, [self.channels, protocol.VERSION, self._watchdog_ms])
        if frame.kind != "S":
            return protocol.encode("N", frame.seq, [2])
        if len(frame.fields) != self.channels:
            self.rejected += 1
            return protocol.encode("N", frame.seq, [3])
        status = self.status | (4 if self.bank.watchdog_tripped else 0)
        self.bank.watchdog_tripped = False
        self.bank.write(np.array(frame.fields, dtype=float))
        self.frames += 1
        measured = np.rint(self.bank.measure()).astype(int)
        return protocol.encode("M", frame.seq, [status, *measured.tolist()])

    def _serve(self) -> None:
        buf = b""
        while self._running:
            try:
                if not select.select([self._master], [], [], 0.05)[0]:
                    continue
                chunk = os.read(self._master, 4096)
            except OSError:
                return
            buf += chunk
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                reply = self.answer(line + b"\n")
                if reply is None or self.silent:
                    continue
                if self.garble_next:
                    self.garble_next = False
                    at = reply.rindex(b"*") - 1  # last digit of the last field: still a digit
                    reply = reply[:at] + bytes([reply[at] ^ 0x01]) + reply[at + 1:]
                try:
                    os.write(self._master, reply)
                except OSError:
                    return

    def hang_up(self) -> None:
        """Vanish: close both ends of the pair (a board unplugged mid-run)."""
        self._running = False
        self._thread.join(1.0)
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass


PEERS: Final[dict[str, type]] = {"modbus": ModbusRegulatorPeer, "serial": SerialBoardPeer}


def _serve(kind: str, n_joints: int, options: dict[str, Any], conn: Any) -> None:
    """Child process body of :class:`PeerProcess`: build the peer, then obey the pipe."""
    peer = PEERS[kind](n_joints, **options)
    conn.send(peer.valves_config())
    while True:
        op, path, args = conn.recv()
        if op == "exit":
            (peer.stop if kind == "modbus" else peer.hang_up)()
            conn.send(None)
            return
        *owners, name = path.split(".")
        target = peer
        for owner in owners:
            target = getattr(target, owner)
        if op == "set":
            setattr(target, name, args[0])
            result = None
        else:
            attr = getattr(target, name)
            result = attr(*args) if callable(attr) else attr
        conn.send(result)


class PeerProcess:
    """A simulated peer served by a child process.

    Its own interpreter (and GIL), as a real device has its own CPU, so a busy test or
    benchmark process cannot delay its answers.

    Parameters
    ----------
    kind : str
        ``"modbus"`` (:class:`ModbusRegulatorPeer`) or ``"serial"`` (:class:`SerialBoardPeer`).
    n_joints : int
        Number of joints n.
    **options
        Passed to the peer (``lag_s``, ``watchdog_ms``, ``port``).
    """

    def __init__(self, kind: str, n_joints: int, **options: Any) -> None:
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")
        self.kind = kind
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(kind, n_joints, options, child), daemon=True)
        self._proc.start()
        self._config = self._conn.recv()

    def valves_config(self, timeout_s: float = 0.05) -> dict[str, Any]:
        """Return the ``valves`` section that drives this peer, with answer timeout ``timeout_s`` [s]."""
        cfg = {k: dict(v) if isinstance(v, dict) else v for k, v in self._config.items()}
        cfg[self.kind]["timeout_s"] = timeout_s
        return cfg

    def get(self, path: str, *args: Any) -> Any:
        """Return the peer's attribute ``path``, called with ``args`` if callable.

        ``path`` is dotted, e.g. ``"bank.setpoints"``.
        """
        self._conn.send(("get", path, args))
        return self._conn.recv()

    def set(self, path: str, value: Any) -> None:
        """Set the peer's attribute ``path`` (e.g. ``"stall_s"``, ``"garble_next"``)."""
        self._conn.send(("set", path, (value,)))
        self._conn.recv()

    def vanish(self) -> None:
        """Make the peer go away mid-run (server closed / pty hung up); its bank stays queryable."""
        self.get("stop" if self.kind == "modbus" else "hang_up")

    def close(self) -> None:
        """Stop the peer and end the child process (idempotent)."""
        if self._proc.is_alive():
            try:
                self._conn.send(("exit", "", ()))
                self._conn.recv()
            except (EOFError, OSError):
                pass
            self._proc.join(5.0)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(5.0)
