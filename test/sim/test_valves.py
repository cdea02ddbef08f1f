"""Valve backends without ROS.

The serial line protocol and the Modbus register maps alone (round trips, test vectors,
garbling), the ``valves`` config section, the feedback monitor, and both real backends
against live simulated peers on loopback (127.0.0.1 / a pty pair), including every link
fault. Bounded: each peer serves for well under a second.
"""
import math
from pathlib import Path
import time

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
import yaml

from pam_model.config import load_valid_config
from pam_model.schema import ConfigError
from pam_sim.nodes.valves import BACKENDS, protocol
from pam_sim.nodes.valves.base import BackendFault, FeedbackMonitor, FirstOrderLag
from pam_sim.nodes.valves.registers import RegisterMap
from pam_sim.nodes.valves.settings import backend_module, read_valves

pytest.importorskip("pymodbus")
pytest.importorskip("serial")
from pam_sim.nodes.valves.peers import ModbusRegulatorPeer, RegulatorBank, SerialBoardPeer, free_port  # noqa: E402

N = 2
CMD = np.array([[4e5, 2e5], [3e5, 1e5]])


# ------------------------------------------------------------------------ line protocol
def test_crc_is_ccitt_false_and_a_frame_round_trips():
    assert protocol.crc16(b"123456789") == 0x29B1  # the published check value of CRC-16/CCITT-FALSE
    line = protocol.encode("S", 65535, [350000, -12, 0, 800000])
    assert line.startswith(b"S,65535,350000,-12,0,800000*") and line.endswith(b"\n")
    assert protocol.decode(line) == protocol.Frame("S", 65535, (350000, -12, 0, 800000))
    assert protocol.next_seq(65535) == 0


@settings(max_examples=200, deadline=None)
@given(kind=st.sampled_from(["S", "M"]), seq=st.integers(0, 65535),
       fields=st.lists(st.integers(-10**8, 10**8), min_size=1, max_size=12))
def test_any_frame_round_trips_and_any_single_bit_flip_is_detected(kind, seq, fields):
    line = protocol.encode(kind, seq, fields)
    assert protocol.decode(line) == (kind, seq, tuple(fields))
    for i in range(len(line) - 1):  # every byte but the terminator, one bit each
        bad = line[:i] + bytes([line[i] ^ (1 << (i % 7))]) + line[i + 1:]
        with pytest.raises(protocol.FrameError):
            protocol.decode(bad)


@pytest.mark.parametrize("bad", [b"", b"\n", b"S,1,2\n", b"S,1,2*0000", b"s,1*0000\n", b"X,1*" + b"0" * 4 + b"\n",
                                 b"S,1,2*zzzz\n", b"S," + b"1," * 300 + b"1*0000\n"])
def test_malformed_lines_are_frame_errors(bad):
    with pytest.raises(protocol.FrameError):
        protocol.decode(bad)


def test_fixed_field_counts_and_status_words():
    with pytest.raises(protocol.FrameError, match="fields"):
        protocol.decode(protocol.encode("I", 1, [4, 1]))
    assert protocol.status_text(0) == "ok"
    assert protocol.status_text(0b101) == "supply pressure low, board watchdog vented the muscles"
    assert "unknown bits 0x100" in protocol.status_text(0x100)


# ---------------------------------------------------------------------- register maps
@pytest.mark.parametrize("fmt", ["uint16", "int16", "uint32", "int32"])
@pytest.mark.parametrize("order", ["big", "little"])
def test_register_map_round_trips_within_one_count(fmt, order):
    probe = RegisterMap((0,), fmt, counts_max=1)
    lo, hi = probe.count_range()
    cmin, cmax = (max(lo, -2000), min(hi, 30000))
    m = RegisterMap((10, 10 + 2 * probe.words, 3, 40), fmt, order, cmin, cmax, -1e4, 9e5)
    p = np.array([-1e4, 0.0, 4.5e5, 9e5])
    back = m.to_pa(m.unpack(m.pack(m.to_counts(p))))
    assert np.max(np.abs(back - p)) <= (9e5 + 1e4) / (cmax - cmin) / 2 + 1e-9


def test_register_runs_group_contiguous_values_and_scaling_clamps():
    m = RegisterMap((0, 1, 2, 3))
    assert m.runs() == [(0, [0, 1, 2, 3])]  # one request per period
    assert RegisterMap((5, 0, 1, 9)).runs() == [(0, [1, 2]), (5, [0]), (9, [3])]
    assert RegisterMap((0, 2, 4, 6), "int32").runs() == [(0, [0, 1, 2, 3])]
    m = RegisterMap((0, 1), counts_min=0, counts_max=10000, pa_min=0.0, pa_max=1e6)
    assert m.to_counts(np.array([-5.0, 2e6])) == [0, 10000]  # the device's range, never wrapped
    words = RegisterMap((0,), "int32", "big").pack([-2])
    assert words == [[0xFFFF, 0xFFFE]] and RegisterMap((0,), "int32", "little").pack([-2]) == [[0xFFFE, 0xFFFF]]


@pytest.mark.parametrize("c0, c1, p0, p1", [(0, 10000, 0.0, 1e6), (30000, -2000, -1e5, 9e5), (3, 7, 123.4, 567.8)])
def test_scaling_rounds_half_to_even_and_clamps_like_the_formula(c0, c1, p0, p1):
    m = RegisterMap(tuple(range(64)), "int16", "big", c0, c1, p0, p1)
    rng = np.random.default_rng(7)
    halves = p0 + (np.arange(-3, 29) + 0.5) * (p1 - p0) / (c1 - c0)  # values exactly between two counts
    p = np.concatenate([halves, rng.uniform(-2e6, 3e6, 32)])
    expected = np.clip(np.rint(c0 + (p - p0) * (c1 - c0) / (p1 - p0)), min(c0, c1), max(c0, c1))
    assert m.to_counts(p) == expected.astype(int).tolist()
    counts = rng.integers(-32768, 32767, 64, endpoint=True).tolist()
    np.testing.assert_array_equal(m.to_pa(counts), p0 + (np.array(counts, float) - c0) * (p1 - p0) / (c1 - c0))


@pytest.mark.parametrize("kwargs, match", [
    ({"addresses": (0, 1), "format": "int32"}, "overlap"),
    ({"addresses": (0,), "counts_max": 70000}, "counts_max"),
    ({"addresses": (0,), "pa_min": 1.0, "pa_max": 1.0}, "different"),
    ({"addresses": (65535,), "format": "uint32"}, "addresses"),
])
def test_invalid_register_maps_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RegisterMap(**kwargs)


# --------------------------------------------------------------- the valves section
def test_no_section_means_the_mock_and_every_backend_is_registered_once():
    s = read_valves(None, N)
    assert (s.backend, s.options, s.feedback_timeout_s) == ("mock", {"lag_s": 0.05}, 0.5)
    assert set(BACKENDS) == {"mock", "modbus", "serial"}
    for name in BACKENDS:
        assert backend_module(name).BACKEND.__module__ == BACKENDS[name]


MODBUS = {"backend": "modbus", "modbus": {"host": "10.0.0.2", "setpoint": {"address": 0},
                                          "feedback": {"address": [7, 6, 5, 4], "table": "input"}}}


def test_a_modbus_section_becomes_register_maps_and_overrides_win():
    s = read_valves(MODBUS, N, overrides={"modbus": {"port": 1502}})
    assert s.options["host"] == "10.0.0.2" and s.options["port"] == 1502 and s.options["unit_id"] == 1
    assert s.options["setpoint"].addresses == (0, 1, 2, 3)
    assert s.options["feedback"].addresses == (7, 6, 5, 4) and s.options["feedback"].table == "input"
    assert read_valves(MODBUS, N, overrides={"backend": {"backend": "mock"}}).backend == "mock"


@pytest.mark.parametrize("section, key", [
    ({"backend": "can_bus"}, "valves.backend"),
    ({"feedback_tolerance_pa": 0.0}, "valves.feedback_tolerance_pa"),
    ({"backnd": "mock"}, "backnd"),
    ({"backend": "serial"}, "valves.serial.port"),
    ({"backend": "serial", "serial": {"port": "/dev/x", "baud": 10}}, "valves.serial.baud"),
    ({"mock": {"lag_s": -1.0}}, "valves.mock.lag_s"),
    ({"backend": "modbus"}, "valves.modbus.setpoint"),
    ({**MODBUS, "modbus": {**MODBUS["modbus"], "port": 0}}, "valves.modbus.port"),
    ({**MODBUS, "modbus": {**MODBUS["modbus"], "setpoint": {"address": [0, 1]}}}, "valves.modbus.setpoint.address"),
    ({**MODBUS, "modbus": {**MODBUS["modbus"], "setpoint": {"address": 0, "format": "float"}}},
     "valves.modbus.setpoint.format"),
    ({**MODBUS, "modbus": {**MODBUS["modbus"], "feedback": {"address": 0, "counts_max": 0}}}, "valves.modbus.feedback"),
    ({**MODBUS, "modbus": {**MODBUS["modbus"], "watchdog": {"address": 5}}}, "valves.modbus.watchdog.value"),
    ({"serial": {"port": "/dev/x", "parity": "E"}}, "parity"),  # a typo in an unselected backend is caught too
])
def test_invalid_valves_sections_name_the_key(section, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        read_valves(section, N)


# ----------------------------------------------------------------- lag and feedback
def test_first_order_lag_is_exact_and_never_runs_backwards():
    lag = FirstOrderLag((1,), 0.1, 0.0)
    lag.target[:] = 1e5
    np.testing.assert_allclose(lag.advance(0.1), [1e5 * (1 - math.exp(-1))])
    before = lag.advance(0.05).copy()  # an older time changes nothing
    np.testing.assert_array_equal(before, lag.advance(0.1))


def test_feedback_monitor_faults_only_after_a_continuous_deviation_longer_than_its_timeout():
    mon = FeedbackMonitor(5e4, 0.5)
    cmd, far, near = np.full((N, 2), 3e5), np.full((N, 2), 3e5), np.full((N, 2), 3e5)
    far[1, 0] = 0.0  # joint 2 right muscle burst
    for t in (0.0, 0.3, 0.5):
        mon.check(cmd, far, t)  # 0.5 s off: still within the timeout
    mon.check(cmd, near, 0.6)  # back within the tolerance: the clock restarts
    for t in (0.7, 1.0, 1.2):
        mon.check(cmd, far, t)
    with pytest.raises(BackendFault, match="joint 2 right muscle measured 0 Pa") as info:
        mon.check(cmd, far, 1.21)
    assert info.value.kind == "feedback"
    FeedbackMonitor(5e4, 0.0).check(cmd, far * 0, 100.0)  # 0 = no check


# -------------------------------------------------------------------- live peers
def regulator_bank_clock():
    now = [0.0]
    return now, RegulatorBank(2, 0.1, clock=lambda: now[0])


def test_regulator_bank_lags_faults_and_its_watchdog_vents_exactly():
    now, bank = regulator_bank_clock()
    bank.watchdog_s = 0.2
    bank.write(np.array([1e5, 2e5]))
    now[0] = 0.2
    np.testing.assert_allclose(bank.measure(), np.array([1e5, 2e5]) * (1 - math.exp(-2)))
    now[0] = 0.3  # 0.1 s after the watchdog expired: decaying from the value at 0.2 s
    np.testing.assert_allclose(bank.measure(), np.array([1e5, 2e5]) * (1 - math.exp(-2)) * math.exp(-1))
    assert bank.watchdog_tripped and not np.any(bank.setpoints())
    bank.fail(0, "stuck")
    bank.fail(1, "burst")
    bank.write(np.array([5e5, 5e5]))
    assert bank.setpoints()[0] == 0.0 and bank.measure()[1] == 0.0


@pytest.fixture(params=["modbus", "serial"])
def peer(request):
    peer = ModbusRegulatorPeer(N, lag_s=0.01) if request.param == "modbus" else SerialBoardPeer(N, lag_s=0.01)
    yield peer
    if request.param == "modbus":
        peer.stop()
    else:
        peer.hang_up()


def open_backend(peer, timeout_s=0.05):
    s = read_valves(peer.valves_config(timeout_s), N)
    return backend_module(s.backend).BACKEND(N, **s.options)


def hang_up(peer):
    peer.stop() if isinstance(peer, ModbusRegulatorPeer) else peer.hang_up()


def test_backend_reaches_the_command_through_the_lag_and_vents_on_close(peer):
    backend = open_backend(peer)
    end = time.monotonic() + 10.0
    while time.monotonic() < end:  # bounded; ~0.1 s (10 lags) on a quiet machine
        backend.apply(CMD)
        measured = backend.read()
        if np.all(np.abs(measured - CMD) <= 200.0):
            break
    np.testing.assert_allclose(measured, CMD, atol=200.0)  # 100 Pa/count (Modbus), 1 Pa (serial)
    np.testing.assert_allclose(peer.bank.setpoints(), CMD.reshape(-1), atol=100.0)
    backend.close()
    assert not np.any(peer.bank.setpoints()), "close() did not vent"


def test_no_peer_at_start_is_a_connect_fault(tmp_path):
    cfg = {"backend": "modbus", "modbus": {"host": "127.0.0.1", "port": free_port(), "connect_timeout_s": 1.0,
                                           "setpoint": {"address": 0}, "feedback": {"address": 100}}}
    s = read_valves(cfg, N)
    with pytest.raises(BackendFault, match="no Modbus TCP peer") as info:
        backend_module("modbus").BACKEND(N, **s.options)
    assert info.value.kind == "connect"
    s = read_valves({"backend": "serial", "serial": {"port": str(tmp_path / "ttyNONE")}}, N)
    with pytest.raises(BackendFault, match="cannot open") as info:
        backend_module("serial").BACKEND(N, **s.options)
    assert info.value.kind == "connect"


def test_a_board_with_the_wrong_channel_count_is_refused():
    board = SerialBoardPeer(3)
    try:
        with pytest.raises(BackendFault, match="6 channels") as info:
            open_backend(board)
        assert info.value.kind == "connect"
    finally:
        board.hang_up()


def test_peer_gone_mid_run_is_a_link_fault_at_the_next_period(peer):
    backend = open_backend(peer)
    backend.apply(CMD)
    backend.read()
    hang_up(peer)
    with pytest.raises(BackendFault) as info:
        backend.apply(CMD)
        backend.read()
    assert info.value.kind == "link"


def test_an_answer_later_than_the_timeout_is_a_timeout_fault(peer):
    backend = open_backend(peer, timeout_s=0.05)
    backend.apply(CMD)
    backend.read()
    if isinstance(peer, ModbusRegulatorPeer):
        peer.stall_s = 0.5
    else:
        peer.silent = True
    with pytest.raises(BackendFault) as info:
        backend.apply(CMD)
        backend.read()
    assert info.value.kind == "timeout"
    peer.stall_s = 0.0


def test_a_modbus_exception_is_a_device_fault_naming_its_code():
    peer = ModbusRegulatorPeer(N, lag_s=0.01)
    try:
        backend = open_backend(peer)
        backend.apply(CMD)
        backend.read()
        peer.exception = 4
        with pytest.raises(BackendFault, match=r"exception 4 \(server device failure\)") as info:
            backend.apply(CMD)
        assert info.value.kind == "device"
        cfg = peer.valves_config()
        cfg["modbus"]["setpoint"] = {**cfg["modbus"]["setpoint"], "address": 254}  # past the coupler's registers
        peer.exception = 0
        backend = backend_module("modbus").BACKEND(N, **read_valves(cfg, N).options)
        with pytest.raises(BackendFault, match=r"exception 2 \(illegal data address\)") as info:
            backend.apply(CMD)
        assert info.value.kind == "device"
    finally:
        peer.stop()


def test_a_garbled_answer_is_a_frame_fault_and_a_garbled_request_is_never_applied():
    board = SerialBoardPeer(N)
    try:
        backend = open_backend(board)
        backend.apply(CMD)
        backend.read()
        board.garble_next = True
        backend.apply(CMD * 0.5)
        with pytest.raises(BackendFault, match="checksum mismatch") as info:
            backend.read()
        assert info.value.kind == "frame"
        writes = board.bank.writes
        line = bytearray(protocol.encode("S", 9, [1, 2, 3, 4]))
        line[4] ^= 0x02
        assert protocol.decode(board.answer(bytes(line))) == ("N", 0, (1,))  # NAK, checksum
        assert board.bank.writes == writes, "a garbled setpoint frame was applied"
        assert protocol.decode(board.answer(protocol.encode("S", 10, [1, 2])))[2] == (3,)
    finally:
        board.hang_up()


def test_a_status_bit_from_the_board_is_a_device_fault():
    board = SerialBoardPeer(N)
    try:
        backend = open_backend(board)
        board.status = 1
        backend.apply(CMD)
        with pytest.raises(BackendFault, match="supply pressure low") as info:
            backend.read()
        assert info.value.kind == "device"
    finally:
        board.hang_up()


def test_the_coupler_watchdog_register_is_written_at_connect_and_vents_a_silent_driver():
    peer = ModbusRegulatorPeer(N, lag_s=0.01)
    try:
        cfg = peer.valves_config()
        cfg["modbus"]["watchdog"] = {"address": 200, "value": 100}
        s = read_valves(cfg, N)
        backend = backend_module("modbus").BACKEND(N, **s.options)
        assert peer.bank.watchdog_s == 0.1
        backend.apply(CMD)
        assert np.any(peer.bank.setpoints())
        time.sleep(0.15)  # the driver falls silent longer than the coupler's watchdog
        assert not np.any(peer.bank.setpoints()) and peer.bank.watchdog_tripped
    finally:
        peer.stop()


def test_the_valves_section_is_validated_on_load_with_the_whole_file(tmp_path):
    cfg = yaml.safe_load((Path(__file__).resolve().parents[2] / "config" / "paper.yaml").read_text())
    assert read_valves(cfg["valves"], N).backend == "mock"
    cfg["valves"]["modbus"] = {"setpoint": {"address": 0}, "feedback": {"address": 0, "format": "int64"}}
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(cfg))
    with pytest.raises(ConfigError, match=r"valves\.modbus\.feedback\.format"):
        load_valid_config(path)


def test_runner_checks_feedback_counts_periods_and_vents_once():
    from pam_sim.nodes.valves.runner import BackendRunner
    now = [0.0]
    settings = read_valves({"mock": {"lag_s": 0.0}, "feedback_timeout_s": 0.1}, N)
    runner = BackendRunner(settings, N, clock=lambda: now[0])
    assert "never opened" in runner.vent()  # a device that never answered cannot be vented
    runner.open()
    np.testing.assert_array_equal(runner.period(CMD), CMD)  # lag 0: reached at once
    assert runner.status()["periods"] == 1
    assert runner.vent() == "" and runner.vent() == ""  # vented once, then nothing to do
    runner.open()
    runner.backend.read = lambda: np.zeros((N, 2))  # a supply that empties: feedback stays at 0
    for t in (1.0, 1.05, 1.09):
        now[0] = t
        runner.period(CMD)
    now[0] = 1.12
    with pytest.raises(BackendFault) as info:
        runner.period(CMD)
    assert info.value.kind == "feedback"
