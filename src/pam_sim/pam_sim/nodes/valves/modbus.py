"""Modbus TCP backend: proportional pressure regulators behind a fieldbus coupler.

Per period the driver writes all 2n setpoints (one write-multiple-registers request per
contiguous run of the setpoint map, one request in total for a contiguous map) and reads the
2n feedback pressures (one read request per run of the feedback map). :meth:`ModbusBackend.apply`
sends the writes and the period's reads together (pipelined, :mod:`~pam_sim.nodes.valves.modbus_adu`)
and returns once every write is confirmed; :meth:`ModbusBackend.read` then takes the answers to the
reads, already on their way. pymodbus (>= 3.10, the ``device_id`` keyword) connects and writes the
coupler's watchdog register; it is imported when the backend is built, so selecting another backend
needs no pymodbus. Register maps: :mod:`pam_sim.nodes.valves.registers`; docs/valves.md.
"""
from __future__ import annotations

import struct
from typing import Any, Final

import numpy as np

from pam_model.schema import ConfigError, Field, read_section
from pam_sim.nodes.valves.base import BackendFault, FloatArray, read_string
from pam_sim.nodes.valves.modbus_adu import READ_FUNCTIONS, WRITE_MULTIPLE, AduLink
from pam_sim.nodes.valves.registers import FORMATS, TABLES, WORD_ORDERS, RegisterMap, read_addresses

FIELDS: Final = (
    Field("port", 502.0, 1.0, 65535.0, description="Modbus TCP port of the coupler"),
    Field("unit_id", 1.0, 0.0, 255.0),
    Field("connect_timeout_s", 1.0, 0.0, 60.0, low_open=True),
    Field("timeout_s", 0.05, 0.0, 10.0, low_open=True),
)
DEFAULT_HOST: Final = "127.0.0.1"
MAP_FIELDS: Final = (
    Field("format", "uint16", choices=tuple(FORMATS)),
    Field("word_order", "big", choices=WORD_ORDERS),
    Field("counts_min", 0.0, -2.0**31, 2.0**32 - 1),
    Field("counts_max", 65535.0, -2.0**31, 2.0**32 - 1),
    Field("pa_min", 0.0, -1e5, 1e8),
    Field("pa_max", 1e6, -1e5, 1e8),
    Field("table", "holding", choices=TABLES),
)
WATCHDOG_FIELDS: Final = (
    Field("address", required=True, low=0.0, high=65535.0),
    Field("value", required=True, low=0.0, high=65535.0),
)


def _register_map(data: Any, n_values: int, where: str) -> RegisterMap:
    v = read_section(data, MAP_FIELDS, where, nested=("address",))
    if v["address"] is None:
        raise ConfigError(f"{where}.address: required key is missing (first register, or one per muscle)")
    words = FORMATS[v["format"]][0]
    addresses = read_addresses(v["address"], n_values, words, f"{where}.address")
    try:
        return RegisterMap(addresses, v["format"], v["word_order"], int(v["counts_min"]), int(v["counts_max"]),
                           v["pa_min"], v["pa_max"], v["table"])
    except ValueError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def settings(data: Any, n_joints: int, where: str) -> dict[str, Any]:
    """Return validated constructor arguments of :class:`ModbusBackend` from a ``valves.modbus`` mapping.

    Raises
    ------
    ConfigError
        Naming the key (``valves.modbus.setpoint.address`` …) and what is allowed.
    """
    v = read_section(data, FIELDS, where, nested=("host", "setpoint", "feedback", "watchdog"))
    host = read_string(v["host"] if v["host"] is not None else DEFAULT_HOST, f"{where}.host")
    watchdog = None
    if v["watchdog"] is not None:
        w = read_section(v["watchdog"], WATCHDOG_FIELDS, f"{where}.watchdog")
        watchdog = (int(w["address"]), int(w["value"]))
    for key in ("setpoint", "feedback"):
        if v[key] is None:
            raise ConfigError(f"{where}.{key}: required section is missing (address, format, scaling)")
    return {
        "host": host, "port": int(v["port"]), "unit_id": int(v["unit_id"]),
        "connect_timeout_s": v["connect_timeout_s"], "timeout_s": v["timeout_s"],
        "setpoint": _register_map(v["setpoint"], 2 * n_joints, f"{where}.setpoint"),
        "feedback": _register_map(v["feedback"], 2 * n_joints, f"{where}.feedback"),
        "watchdog": watchdog,
    }


class ModbusBackend:
    """Regulators behind a Modbus TCP coupler (see the module docstring).

    Parameters
    ----------
    n_joints : int
        Number of joints n (2n muscles).
    host : str
        Coupler address (IP or name).
    port : int
        TCP port (502 for Modbus TCP).
    unit_id : int
        Modbus unit (device) id.
    connect_timeout_s, timeout_s : float
        Connect timeout and per-request response timeout [s].
    setpoint, feedback : RegisterMap
        Where the setpoints are written and the measured pressures read.
    watchdog : (int, int) or None
        (register address, value) written once after connecting: the coupler's own fieldbus
        watchdog, which vents when the driver stops writing (see the coupler's manual).

    Raises
    ------
    BackendFault
        ``connect`` when no Modbus TCP peer answers at start.
    """

    def __init__(self, n_joints: int, host: str, port: int, unit_id: int, connect_timeout_s: float,
                 timeout_s: float, setpoint: RegisterMap, feedback: RegisterMap,
                 watchdog: tuple[int, int] | None = None) -> None:
        from pymodbus.client import ModbusTcpClient

        self._shape = (n_joints, 2)
        self._unit = unit_id
        self._setpoint, self._feedback = setpoint, feedback
        self._runs_out = setpoint.runs()
        self._runs_in = feedback.runs()
        self._where = f"{host}:{port} unit {unit_id}"
        self._client = ModbusTcpClient(host, port=port, timeout=connect_timeout_s, retries=0, reconnect_delay=0.0)
        if not self._client.connect():
            self._client.close()
            raise BackendFault("connect", f"no Modbus TCP peer at {self._where} within {connect_timeout_s:g} s "
                                          "(connection refused or unreachable)")
        self._client.comm_params.timeout_connect = timeout_s  # the response timeout from here on
        if self._client.socket is not None:
            self._client.socket.settimeout(timeout_s)
        if watchdog is not None:
            self._call(self._client.write_register, watchdog[0], watchdog[1], what="watchdog write")
        self._link = AduLink(self._client.socket, unit_id, timeout_s, self._where)
        self._read_function = READ_FUNCTIONS[feedback.table]
        self._reads: list[tuple[int, int]] = []  # (transaction id, register count) of reads in flight

    def _call(self, method: Any, *args: Any, what: str, **kwargs: Any) -> Any:
        from pymodbus.exceptions import ConnectionException, ModbusIOException

        try:
            response = method(*args, device_id=self._unit, **kwargs)
        except ModbusIOException as exc:
            raise BackendFault("timeout", f"{what} at {self._where}: {exc}") from None
        except ConnectionException as exc:
            raise BackendFault("link", f"{what} at {self._where}: {exc}") from None
        except Exception as exc:  # noqa: BLE001 - anything else pymodbus raises is a bad frame
            raise BackendFault("frame", f"{what} at {self._where}: {type(exc).__name__}: {exc}") from None
        if response.isError():
            raise BackendFault("device", f"{what} at {self._where}: the coupler answered {response}")
        return response

    def _read_requests(self) -> list[tuple[int, bytes]]:
        requests = []
        for start, idx in self._runs_in:
            count = self._feedback.words * len(idx)
            requests.append(self._link.read(self._read_function, start, count))
            self._reads.append((requests[-1][0], count))
        return requests

    def _write(self, pressures_pa: FloatArray, then_read: bool) -> None:
        """Send the setpoint writes (and the feedback reads), return once every write is confirmed."""
        link = self._link
        writes = [(link.write(start, words), start, len(words)) for (start, _), words
                  in zip(self._runs_out, self._setpoint.pack(self._setpoint.to_counts(pressures_pa)))]
        try:
            link.send([request for request, _, _ in writes] + (self._read_requests() if then_read else []))
            for (tid, _), start, n in writes:
                data = link.answer(tid, WRITE_MULTIPLE, "setpoint write")
                if data != start.to_bytes(2, "big") + n.to_bytes(2, "big"):
                    link.give_up()
                    raise BackendFault("frame", f"setpoint write at {self._where}: the coupler confirmed "
                                                f"{data.hex()}, not {n} registers from {start}")
        except BackendFault:
            self._reads.clear()  # given up with the writes
            raise

    def apply(self, pressures_pa: FloatArray) -> None:
        """Write the setpoints (n, 2) [Pa gauge], one request per contiguous run, and request the feedback."""
        p = np.asarray(pressures_pa, dtype=float)
        if p.shape != self._shape or not np.isfinite(p).all():
            raise ValueError(f"modbus backend expects finite pressures of shape {self._shape}, got {p!r}")
        if self._reads:  # an earlier period's reads never taken: their answers are skipped as they arrive
            self._reads.clear()
            self._link.give_up()
        self._write(p, then_read=True)

    def read(self) -> FloatArray:
        """Read the feedback pressures (n, 2) [Pa gauge], one request per contiguous run."""
        if not self._reads:
            self._link.send(self._read_requests())
        reads, self._reads = self._reads, []
        blocks = []
        for tid, count in reads:
            data = self._link.answer(tid, self._read_function, "feedback read")
            if len(data) != 1 + 2 * count or data[0] != 2 * count:
                self._link.give_up()
                raise BackendFault("frame", f"feedback read at {self._where}: {len(data) - 1} data bytes "
                                            f"(byte count {data[0]}), expected {2 * count}")
            blocks.append(list(struct.unpack(f">{count}H", data[1:])))
        try:
            counts = self._feedback.unpack(blocks)
        except ValueError as exc:
            raise BackendFault("frame", f"feedback read at {self._where}: {exc}") from None
        return self._feedback.to_pa(counts).reshape(self._shape)

    def close(self) -> None:
        """Vent (all setpoints 0 Pa) if the coupler still answers, then close the connection."""
        try:
            self._write(np.zeros(self._shape), then_read=False)
        finally:
            self._client.close()


BACKEND: Final = ModbusBackend
