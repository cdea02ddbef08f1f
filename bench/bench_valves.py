#!/usr/bin/env python3
"""Per-period cost of each valve backend and how fast each link fault is detected (never fails on timing).

    python bench/bench_valves.py [--periods 2000] [--realtime-priority P]

* µs per control period (``apply`` + ``read``, 2 joints = 4 muscles) of the mock, the Modbus
  TCP backend against the simulated coupler (pam_sim.nodes.valves.peers, on 127.0.0.1) and the
  serial backend against the simulated board (pseudo-terminal pair): median, 99th percentile
  and the control rate the 99th percentile sustains. Each peer serves from a child process
  (its own interpreter, as a real device has its own CPU), so the figure is the driver's
  side plus the loopback round trip plus the peer's answer time;
* the same transports without a protocol stack (a raw loopback TCP echo of the same byte
  counts; a raw pty echo of one frame), measured in the same run, and the ratio
  backend / raw (protocol and library overhead);
* the driver's own CPU time per period (this thread's, Python and system calls), apart from its
  waits for the peer;
* the Modbus TCP backend against a minimal peer that answers every request at once with fixed
  values (no register bank): the client's own cost plus loopback, as against a coupler that
  answers in hardware; the difference of the medians is the simulated coupler's own answer time
  (its register model and regulator bank in Python);
* time from a fault's injection to the backend raising: peer gone, answer stalled past
  ``timeout_s``, a Modbus exception answer (Modbus TCP), garbled frame (serial).

Targets: a period's p99 within 0.3 ms (Modbus TCP) and 1 ms (serial) at the paper's 1 kHz. Prints
``BENCH name value unit`` lines (bench/README.md).
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import os
from pathlib import Path
import socket
import sys
import time
import tty

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
try:
    import pam_sim  # noqa: F401
except ImportError:  # run from a checkout without installing
    sys.path[:0] = [str(ROOT / "src" / p) for p in ("pam_model", "pam_controller", "pam_sim")]

from pam_sim.nodes.valves import protocol  # noqa: E402
from pam_sim.nodes.valves.base import BackendFault  # noqa: E402
from pam_sim.nodes.valves.peers import MODBUS_MAP, PeerProcess  # noqa: E402
from pam_sim.nodes.valves.settings import backend_module, read_valves  # noqa: E402

N_JOINTS = 2
TARGET_US = {"modbus": 300.0, "serial": 1000.0}
"""p99 targets [µs] of a period: Modbus TCP a third of the paper's 1 kHz period, serial the whole period."""
CMD = np.array([[4e5, 2e5], [3e5, 1e5]])


def modbus_answers(data: bytearray) -> bytes:
    """Answers to the complete Modbus TCP requests at the start of ``data`` (taken from it).

    A write is confirmed, a read answered with register values 0, 1, 2, ...: no register bank, so a
    period against it is the client's own cost plus loopback.
    """
    out = []
    while len(data) >= 12 and len(data) >= 6 + int.from_bytes(data[4:6], "big"):
        size = 6 + int.from_bytes(data[4:6], "big")
        tid_unit, function, body = bytes(data[:2]) + b"\x00\x00", data[7], bytes(data[8:12])
        del data[:size]
        if function == 16:
            pdu = bytes([16]) + body
        else:
            count = int.from_bytes(body[2:4], "big")
            pdu = bytes([function, 2 * count]) + b"".join(k.to_bytes(2, "big") for k in range(count))
        out.append(tid_unit + (1 + len(pdu)).to_bytes(2, "big") + b"\x01" + pdu)
    return b"".join(out)


def serve_echo(kind: str, conn) -> None:
    """Child process: a raw echo (TCP on 127.0.0.1, or the master end of a pty pair), or fixed Modbus answers."""
    if kind in ("tcp", "modbus"):
        srv = socket.socket()
        srv.bind(("127.0.0.1", 0))
        srv.listen(1)
        conn.send(srv.getsockname()[1])
        peer, _ = srv.accept()
        peer.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        pending = bytearray()
        while data := peer.recv(4096):
            if kind == "tcp":
                peer.sendall(data)
            else:
                pending += data
                peer.sendall(modbus_answers(pending))
        return
    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    conn.send(os.ttyname(slave))
    conn.recv()  # the parent has opened its end
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:
            return
        if not data:
            return
        os.write(master, data)


def child(target, kind):
    parent, end = mp.Pipe()
    proc = mp.Process(target=target, args=(kind, end), daemon=True)
    proc.start()
    return proc, parent


def period_cost_us(backend, periods: int) -> tuple[np.ndarray, np.ndarray]:
    """Return µs per period (``apply`` + ``read``): wall time, and the CPU time of this thread in it."""
    wall, cpu = np.empty(periods), np.empty(periods)
    for i in range(periods):
        t, c = time.perf_counter_ns(), time.thread_time_ns()
        backend.apply(CMD)
        backend.read()
        wall[i], cpu[i] = (time.perf_counter_ns() - t) / 1e3, (time.thread_time_ns() - c) / 1e3
    return wall, cpu


def period_us(backend, periods: int) -> np.ndarray:
    """Return wall µs per period (``apply`` + ``read``)."""
    return period_cost_us(backend, periods)[0]


def raw_tcp_us(periods: int) -> np.ndarray:
    """Two request/answer round trips per period, the byte counts of a Modbus write + read."""
    proc, conn = child(serve_echo, "tcp")
    s = socket.create_connection(("127.0.0.1", conn.recv()))
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    out = np.empty(periods)
    for i in range(periods):
        t = time.perf_counter_ns()
        for size in (21, 12):
            s.sendall(b"x" * size)
            got = 0
            while got < size:
                got += len(s.recv(4096))
        out[i] = (time.perf_counter_ns() - t) / 1e3
    s.close()
    proc.join(5)
    return out


def raw_pty_us(periods: int) -> np.ndarray:
    """One frame-sized line out and back per period."""
    proc, conn = child(serve_echo, "pty")
    fd = os.open(conn.recv(), os.O_RDWR | os.O_NOCTTY)
    conn.send("go")
    line = protocol.encode("S", 1, [350000] * 2 * N_JOINTS)
    out = np.empty(periods)
    for i in range(periods):
        t = time.perf_counter_ns()
        os.write(fd, line)
        got = b""
        while not got.endswith(b"\n"):
            got += os.read(fd, 4096)
        out[i] = (time.perf_counter_ns() - t) / 1e3
    os.close(fd)
    proc.kill()
    return out


def minimal_peer_us(periods: int) -> np.ndarray:
    """Return µs per period of the Modbus TCP backend against :func:`modbus_answers`: client + loopback."""
    proc, conn = child(serve_echo, "modbus")
    cfg = {"backend": "modbus", "modbus": {"host": "127.0.0.1", "port": conn.recv(), "timeout_s": 2.0,
                                           **{k: v for k, v in MODBUS_MAP.items() if k != "watchdog"}}}
    backend = open_backend(cfg)
    period_us(backend, 50)
    out = period_us(backend, periods)
    backend.close()
    proc.join(5)
    return out


def open_backend(config):
    s = read_valves(config, N_JOINTS)
    return backend_module(s.backend).BACKEND(N_JOINTS, **s.options)


INJECT = {"stop": lambda peer: peer.vanish(), "stall": lambda peer: peer.set("stall_s", 0.5),
          "silent": lambda peer: peer.set("silent", True), "garble": lambda peer: peer.set("garble_next", True),
          "exception": lambda peer: peer.set("exception", 4)}


def detection_s(kind: str, fault: str) -> float:
    """Seconds from the peer's confirmation of a fault to the backend's BackendFault."""
    peer = PeerProcess(kind, N_JOINTS)
    try:
        backend = open_backend(peer.valves_config(timeout_s=0.05))
        period_us(backend, 20)
        INJECT[fault](peer)
        t = time.perf_counter()
        try:
            for _ in range(1000):
                backend.apply(CMD)
                backend.read()
            return float("nan")
        except BackendFault:
            return time.perf_counter() - t
    finally:
        peer.close()


def figure(name: str, value: float, unit: str) -> None:
    print(f"BENCH {name} {value:.6g} {unit}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--periods", type=int, default=2000)
    ap.add_argument("--realtime-priority", type=int, default=0, metavar="P",
                    help="run under SCHED_FIFO at P (1-99), the peers too, as a valve driver with realtime_priority")
    args = ap.parse_args()
    if args.realtime_priority:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.realtime_priority))  # children inherit it
    figure("valves.realtime_priority", args.realtime_priority, "(SCHED_FIFO priority; 0 = normal)")
    try:
        import pymodbus  # noqa: F401
        import serial  # noqa: F401
    except ImportError as exc:
        print(f"bench_valves: {exc.name} is not installed (pip install 'pam_sim[valves]')", file=sys.stderr)
        return 2
    mp.set_start_method("spawn")
    mock = open_backend({"backend": "mock"})
    figure("valves.mock_period_p50_us", np.median(period_us(mock, args.periods)), "us/period")
    raw = {"modbus": raw_tcp_us(args.periods), "serial": raw_pty_us(args.periods)}
    periods = {}
    for kind in ("modbus", "serial"):
        peer = PeerProcess(kind, N_JOINTS)
        backend = open_backend(peer.valves_config(timeout_s=2.0))  # a slow period is measured, not a fault
        period_us(backend, 50)  # warm up
        t, cpu = period_cost_us(backend, args.periods)
        backend.close()
        peer.close()
        p50, p99 = np.percentile(t, [50, 99])
        periods[kind] = p50
        figure(f"valves.{kind}_client_cpu_p50_us", np.median(cpu), "us/period (the driver's CPU: Python + syscalls)")
        figure(f"valves.{kind}_client_cpu_p99_us", np.percentile(cpu, 99), "us/period (the driver's CPU)")
        figure(f"valves.{kind}_period_p50_us", p50, "us/period (apply + read, 4 muscles)")
        figure(f"valves.{kind}_period_p99_us", p99, f"us/period (target <= {TARGET_US[kind]:g})")
        figure(f"valves.{kind}_sustained_rate_hz", 1e6 / p99, "Hz (1 / p99)")
        figure(f"valves.{kind}_raw_transport_p50_us", np.median(raw[kind]), "us/period (echo, no protocol)")
        figure(f"valves.{kind}_raw_transport_p99_us", np.percentile(raw[kind], 99), "us/period (echo, no protocol)")
        figure(f"valves.{kind}_over_raw_transport", p50 / np.median(raw[kind]), "ratio")
    minimal = minimal_peer_us(args.periods)
    p50, p99 = np.percentile(minimal, [50, 99])
    figure("valves.modbus_minimal_peer_period_p50_us", p50, "us/period (fixed answers: client + loopback)")
    figure("valves.modbus_minimal_peer_period_p99_us", p99, f"us/period (target <= {TARGET_US['modbus']:g})")
    figure("valves.modbus_coupler_answer_p50_us", periods["modbus"] - p50,
           "us/period (the simulated coupler's answers beyond fixed ones: period p50 - minimal peer p50)")
    for kind, faults in (("modbus", ("stop", "stall", "exception")), ("serial", ("stop", "silent", "garble"))):
        for fault in faults:
            name = {"stop": "peer_gone", "stall": "timeout", "silent": "timeout", "garble": "garbled",
                    "exception": "exception"}[fault]
            figure(f"valves.{kind}_detect_{name}_ms", 1e3 * detection_s(kind, fault),
                   "ms from injection to fault (timeout_s 50 ms)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
