#!/usr/bin/env python3
"""Price of keeping user data off Fast DDS shared memory.

Bare rclpy ping-pong round trips per second with rmw_fastrtps' loopback transports (shared
memory + UDPv4) and with the nodes' participant profile, which puts user data on UDPv4
127.0.0.1 only (``pam_interfaces.runtime.discovery.PROFILE``; docs/interfaces.md, *Restarts and
the DDS transport*).

    python bench/bench_transport.py [--rounds N] [--round-trips N]

Each round runs the ping-pong of ``bench/bench_ros.py`` once per configuration, each in its own
processes (ping and echo), alternating, so both see the same load; the figures are the medians
over the rounds and the median of the per-round ratios. Prints ``BENCH name value unit`` lines;
never fails on a timing. DDS stays on loopback (``LOCALHOST`` forced for every child).
"""
from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import statistics
import subprocess
import sys

HERE = Path(__file__).resolve().parent


def round_trips_per_s(round_trips: int, profile: Path | None) -> float:
    """One ping-pong (bench_ros.ping_pong) in a child process; ``profile`` = XML or rmw's default."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    for var in ("ROS_STATIC_PEERS", "ROS_DISCOVERY_SERVER", "FASTRTPS_DEFAULT_PROFILES_FILE"):
        env.pop(var, None)
    env.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    if profile is not None:
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    code = (f"import sys; sys.path.insert(0, {str(HERE)!r}); import bench_ros; "
            f"print(bench_ros.ping_pong({round_trips}))")
    try:
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    except subprocess.TimeoutExpired:  # a ping-pong that never got going: no figure, not a crash
        return float("nan")
    lines = out.stdout.strip().splitlines()
    return float(lines[-1]) if out.returncode == 0 and lines else float("nan")


def finite_median(values: list[float]) -> float:
    """Median of the finite values (NaN if none)."""
    finite = [v for v in values if math.isfinite(v)]
    return statistics.median(finite) if finite else float("nan")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--round-trips", type=int, default=3000)
    args = parser.parse_args()
    from pam_interfaces.runtime.discovery import PROFILE

    shm, udp = [], []
    for _ in range(args.rounds):
        shm.append(round_trips_per_s(args.round_trips, None))
        udp.append(round_trips_per_s(args.round_trips, PROFILE))
    print(f"BENCH ros.pingpong_shm_round_trips_per_s {finite_median(shm):.6g} round trips/s "
          f"(rmw_fastrtps loopback default; rounds {', '.join(f'{v:.0f}' for v in shm)})")
    print(f"BENCH ros.pingpong_udp_loopback_round_trips_per_s {finite_median(udp):.6g} round trips/s "
          f"(the nodes' profile: UDPv4 127.0.0.1 only; rounds {', '.join(f'{v:.0f}' for v in udp)})")
    pairs = [u / s for u, s in zip(udp, shm) if math.isfinite(u / s)]
    ratio = statistics.median(pairs) if pairs else float("nan")
    print(f"BENCH ros.pingpong_udp_over_shm {ratio:.4g} ratio (median of the per-round ratios)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
