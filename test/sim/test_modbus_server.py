"""The simulated coupler's Modbus TCP server (pam_sim.nodes.valves.modbus_server) and its register model.

A general client (pymodbus's) reads and writes the coupler of pam_sim.nodes.valves.peers as a
Modbus server is read and written, and gets the exception answers the protocol defines; malformed
requests, a stalled answer and a vanished server are shown on a raw socket. Bounded: each server
serves for well under a second.
"""
from __future__ import annotations

import socket
import struct
import time

import numpy as np
import pytest

from pam_sim.nodes.valves.modbus_server import ModbusServer, answer
from pam_sim.nodes.valves.peers import MODBUS_MAP, ModbusRegulatorPeer

pytest.importorskip("pymodbus")


@pytest.fixture
def coupler():
    peer = ModbusRegulatorPeer(2, lag_s=0.0)
    yield peer
    peer.stop()


@pytest.fixture
def client(coupler):
    from pymodbus.client import ModbusTcpClient

    c = ModbusTcpClient("127.0.0.1", port=coupler.port, timeout=1.0, retries=0)
    assert c.connect()
    yield c
    c.close()


def raw(port):
    return socket.create_connection(("127.0.0.1", port), timeout=1.0)


def request(tid, pdu, unit=1):
    return struct.pack(">HHHB", tid, 0, 1 + len(pdu), unit) + pdu


def test_a_general_client_writes_setpoints_and_reads_feedback_and_registers(coupler, client):
    assert not client.write_registers(0, [4000, 2000, 3000, 1000], device_id=1).isError()
    np.testing.assert_array_equal(coupler.bank.setpoints(), [4e5, 2e5, 3e5, 1e5])  # 100 Pa per count
    assert client.read_input_registers(100, count=4, device_id=1).registers == [4000, 2000, 3000, 1000]  # lag 0
    assert client.read_holding_registers(0, count=4, device_id=1).registers == [4000, 2000, 3000, 1000]
    assert not client.write_register(1, 500, device_id=7).isError()  # any unit id is served
    assert coupler.bank.setpoints()[1] == 5e4
    assert not client.write_register(MODBUS_MAP["watchdog"]["address"], 150, device_id=1).isError()
    assert coupler.bank.watchdog_s == 0.15
    assert not client.write_registers(250, [1, 2, 3, 4, 5, 6], device_id=1).isError()  # the file's last registers
    assert client.read_holding_registers(250, count=6, device_id=1).registers == [1, 2, 3, 4, 5, 6]


@pytest.mark.parametrize("call, code", [
    (lambda c: c.read_holding_registers(250, count=7, device_id=1), 2),  # past the last register
    (lambda c: c.write_register(256, 1, device_id=1), 2),
    (lambda c: c.read_coils(0, count=1, device_id=1), 1),  # a function the coupler does not have
])
def test_a_refused_request_is_answered_with_its_exception_code(client, call, code):
    response = call(client)
    assert response.isError() and response.exception_code == code


def test_an_injected_exception_answers_every_request_and_changes_nothing(coupler, client):
    coupler.exception = 4
    response = client.write_registers(0, [1, 2, 3, 4], device_id=1)
    assert response.isError() and response.exception_code == 4
    assert not coupler.bank.setpoints().any()
    coupler.exception = 0
    assert not client.write_registers(0, [1, 2, 3, 4], device_id=1).isError()


@pytest.mark.parametrize("pdu, code", [
    (struct.pack(">BHH", 3, 0, 0), 3),  # quantity 0
    (struct.pack(">BHH", 4, 0, 126), 3),  # over the read limit
    (struct.pack(">BHHB", 16, 0, 2, 2) + b"\x00\x01", 3),  # byte count disagrees with the quantity
    (struct.pack(">BHHB", 16, 0, 1, 2) + b"\x00", 3),  # one byte short
    (struct.pack(">BH", 3, 0), 3),  # truncated PDU
    (bytes([0x2B, 0x0E, 1, 0]), 1),  # read device identification: not served
])
def test_a_malformed_request_is_an_exception_answer(pdu, code):
    class Nothing:
        def read(self, address, count):
            raise AssertionError("a malformed request reached the device")

        write = read

    assert answer(Nothing(), pdu) == bytes([pdu[0] | 0x80, code])


def test_pipelined_requests_are_answered_in_order_in_one_write(coupler):
    with raw(coupler.port) as s:
        s.sendall(request(1, struct.pack(">BHHB2H", 16, 0, 2, 4, 7, 8)) + request(2, struct.pack(">BHH", 3, 0, 2)))
        data = b""
        while len(data) < 12 + 13:
            data += s.recv(4096)
    assert data == request(1, struct.pack(">BHH", 16, 0, 2)) + request(2, bytes([3, 4, 0, 7, 0, 8]))


def test_a_header_that_is_not_modbus_tcp_closes_the_connection(coupler):
    with raw(coupler.port) as s:
        s.sendall(struct.pack(">HHHB", 1, 5, 6, 1) + struct.pack(">BHH", 3, 0, 1))  # protocol id 5
        assert s.recv(4096) == b""
    with raw(coupler.port) as s:  # the server still serves other connections
        s.sendall(request(3, struct.pack(">BHH", 3, 0, 1)))
        assert s.recv(4096) == request(3, bytes([3, 2, 0, 0]))


def test_a_stalled_answer_comes_late_and_a_stopped_server_closes_its_connections():
    device = ModbusRegulatorPeer(1, lag_s=0.0)
    stall = [0.2]
    server = ModbusServer(device, stall_s=lambda: stall[0])  # a second server of the same registers
    try:
        with raw(server.port) as s:
            t = time.monotonic()
            s.sendall(request(1, struct.pack(">BHH", 3, 0, 1)))
            assert s.recv(4096) == request(1, bytes([3, 2, 0, 0]))
            assert time.monotonic() - t >= 0.2
            stall[0] = 0.0
            server.stop()
            assert s.recv(4096) == b""
    finally:
        server.stop()
        device.stop()
