"""The valve driver's Modbus TCP framing (pam_sim.nodes.valves.modbus_adu) against a scripted peer.

The peer is the other end of a socket pair: each test writes the exact answer bytes, so every
fault kind (exception, wrong answer, timeout, closed link, late answer to a request given up)
is shown byte for byte. The backend against the simulated coupler (pam_sim.nodes.valves.peers) is
tested in test_valves.py, the coupler's server against pymodbus's client in test_modbus_server.py.
"""
from __future__ import annotations

import socket
import struct

import pytest

from pam_sim.nodes.valves.base import BackendFault
from pam_sim.nodes.valves.modbus_adu import AduLink


@pytest.fixture
def pair():
    ours, peer = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
    yield ours, peer
    ours.close()
    peer.close()


def link_of(sock, timeout_s=0.05):
    return AduLink(sock, 1, timeout_s, "peer")


def adu(tid, pdu, unit=1, protocol=0):
    return struct.pack(">HHHB", tid, protocol, 1 + len(pdu), unit) + pdu


def test_requests_are_the_modbus_tcp_bytes():
    link = link_of(socket.socket(socket.AF_UNIX))
    assert link.write(3, [1, 0xABCD]) == (1, bytes.fromhex("0001 0000 000b 01 10 0003 0002 04 0001 abcd"))
    assert link.read(4, 100, 4) == (2, bytes.fromhex("0002 0000 0006 01 04 0064 0004"))


def test_answers_are_matched_by_transaction_id_whatever_their_order_and_split(pair):
    ours, peer = pair
    link = link_of(ours)
    write, read = link.write(0, [7]), link.read(3, 10, 1)
    link.send([write, read])
    assert peer.recv(100) == write[1] + read[1]
    answers = adu(2, bytes([3, 2, 0, 9])) + adu(1, bytes([16, 0, 0, 0, 1]))
    peer.sendall(answers[:5])  # a header split across segments
    peer.sendall(answers[5:])
    assert link.answer(1, 16, "setpoint write") == bytes([0, 0, 0, 1])
    assert link.answer(2, 3, "feedback read") == bytes([2, 0, 9])


def test_an_exception_answer_is_a_device_fault_naming_the_code(pair):
    ours, peer = pair
    link = link_of(ours)
    link.send([link.write(0, [7])])
    peer.sendall(adu(1, bytes([0x90, 2])))
    with pytest.raises(BackendFault, match="exception 2 \\(illegal data address\\)") as info:
        link.answer(1, 16, "setpoint write")
    assert info.value.kind == "device"


@pytest.mark.parametrize("answer, match", [
    (adu(9, bytes([16, 0, 0, 0, 1])), "transaction 9, none such pending"),
    (adu(1, bytes([16, 0, 0, 0, 1]), protocol=7), "not Modbus TCP"),
    (adu(1, bytes([16, 0, 0, 0, 1]), unit=5), "unit 5"),
    (adu(1, bytes([3, 2, 0, 0])), "function 3 to a request of function 16"),
])
def test_an_answer_that_is_no_answer_to_the_request_is_a_frame_fault(pair, answer, match):
    ours, peer = pair
    link = link_of(ours)
    link.send([link.write(0, [7])])
    peer.sendall(answer)
    with pytest.raises(BackendFault, match=match) as info:
        link.answer(1, 16, "setpoint write")
    assert info.value.kind == "frame"


def test_no_answer_is_a_timeout_and_its_late_answer_is_skipped(pair):
    ours, peer = pair
    link = link_of(ours)
    link.send([link.write(0, [7])])
    with pytest.raises(BackendFault, match="no complete answer to transaction 1") as info:
        link.answer(1, 16, "setpoint write")
    assert info.value.kind == "timeout"
    link.send([link.write(0, [8])])
    peer.sendall(adu(1, bytes([16, 0, 0, 0, 1])) + adu(2, bytes([16, 0, 0, 0, 1])))  # the late one first
    assert link.answer(2, 16, "setpoint write") == bytes([0, 0, 0, 1])


def test_a_closed_connection_is_a_link_fault(pair):
    ours, peer = pair
    link = link_of(ours)
    link.send([link.write(0, [7])])
    peer.recv(100)
    peer.close()
    with pytest.raises(BackendFault, match="closed the connection") as info:
        link.answer(1, 16, "setpoint write")
    assert info.value.kind == "link"
    with pytest.raises(BackendFault) as info:
        for _ in range(10):  # the first writes after the peer closed may still be buffered
            link.send([link.write(0, [7])])
    assert info.value.kind == "link"


def test_a_period_whose_feedback_was_never_taken_does_not_shift_the_next_one():
    pytest.importorskip("pymodbus")
    from pam_sim.nodes.valves.peers import ModbusRegulatorPeer
    from pam_sim.nodes.valves.settings import backend_module, read_valves

    peer = ModbusRegulatorPeer(1, lag_s=0.0)
    try:
        s = read_valves(peer.valves_config(timeout_s=1.0), 1)
        backend = backend_module("modbus").BACKEND(1, **s.options)
        backend.apply([[1e5, 2e5]])  # its reads stay unanswered by read()
        backend.apply([[3e5, 4e5]])
        assert backend.read().tolist() == [[3e5, 4e5]]
        assert backend.read().tolist() == [[3e5, 4e5]]  # a read on its own requests the feedback itself
        backend.close()
        assert not peer.bank.setpoints().any()
    finally:
        peer.stop()
