#!/usr/bin/env python3
"""Resident memory of the nodes and of the recorder over a long realtime run (issue 9).

    python bench/bench_memory.py [--config FILE] [--rate HZ] [--duration S] [--warmup S]
                                 [--sample S] [--no-record]

Starts ``pam-arm up``'s three nodes (trajectory, controller, simulator) in realtime mode at
``--rate`` (default 1000 Hz) for ``--duration`` seconds (default 600 s), and beside them
``pam-arm record`` on every suite topic into a temporary MCAP bag (removed at the end). Every
``--sample`` seconds it reads each process's resident set size (``VmRSS`` of
``/proc/PID/status``, Linux). Figures per process: RSS after ``--warmup`` seconds (imports,
DDS discovery and first allocations done), at the end, the growth between them (target: at
most 5 MB for a node after 10 min at 1 kHz), and the growth rate over the second half of the
run (a bounded process tends to 0 MB/min there). The recorder's bag size is printed beside
its RSS, so that a recorder that keeps its messages in memory shows up as growth that
follows the bag.

Prints ``BENCH name value unit`` lines (bench/README.md); never fails on a figure. DDS stays
on loopback: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` is forced and a ``ROS_DOMAIN_ID`` of
its own is set (unless given) before any child starts.
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
for _var in ("ROS_STATIC_PEERS", "ROS_DISCOVERY_SERVER"):
    os.environ.pop(_var, None)
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))

ROOT = Path(__file__).resolve().parent.parent
NODE_TARGET_MB = 5.0


def rss_mb(pid: int) -> float:
    """Resident set size [MB] of process ``pid``; NaN once it has exited."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except (FileNotFoundError, ProcessLookupError):
        pass
    return float("nan")


def bag_mb(path: Path) -> float:
    """Size [MB] of every file under ``path`` (0 before the recorder created it)."""
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file()) / 1e6 if path.exists() else 0.0


def growth_rate(samples: list[tuple[float, float]]) -> float:
    """Least-squares slope [MB/min] of (time [s], RSS [MB]) samples."""
    n = len(samples)
    if n < 2:
        return float("nan")
    mt = sum(t for t, _ in samples) / n
    mr = sum(r for _, r in samples) / n
    den = sum((t - mt) ** 2 for t, _ in samples)
    return 60.0 * sum((t - mt) * (r - mr) for t, r in samples) / den if den > 0 else float("nan")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", type=Path, default=ROOT / "config" / "paper.yaml")
    parser.add_argument("--rate", type=float, default=1000.0, help="realtime control rate [Hz]")
    parser.add_argument("--duration", type=float, default=600.0, help="run length [s]")
    parser.add_argument("--warmup", type=float, default=30.0, help="seconds before the reference sample [s]")
    parser.add_argument("--sample", type=float, default=10.0, help="sampling interval [s]")
    parser.add_argument("--no-record", action="store_true", help="run the nodes without the recorder")
    args = parser.parse_args()
    if not (args.rate > 0 and args.sample > 0 and 0 < args.warmup < args.duration):
        parser.error("need --rate > 0, --sample > 0 and 0 < --warmup < --duration")

    from pam_sim.graph.bringup import node_commands, node_environment, stop_all

    scratch = Path(tempfile.mkdtemp(prefix="pam_bench_memory_"))
    bag = scratch / "bag"
    procs: dict[str, subprocess.Popen] = {}
    series: dict[str, list[tuple[float, float]]] = {}
    bag_series: list[tuple[float, float]] = []
    extra = {name: {"control_rate_hz": args.rate} for name in ("sim_node", "controller_node", "trajectory_node")}
    env = node_environment()
    try:
        for cmd in node_commands(args.config, "realtime", args.duration + 30.0, extra):
            procs[cmd.name] = subprocess.Popen(cmd.argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        if not args.no_record:
            pam_arm = Path(sys.executable).with_name("pam-arm")
            procs["recorder"] = subprocess.Popen([str(pam_arm), "record", "-o", str(bag)], env=env,
                                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        start = time.monotonic()
        next_sample = start
        while (now := time.monotonic()) - start < args.duration:
            dead = [name for name, proc in procs.items() if proc.poll() is not None]
            if dead:
                print(f"bench_memory: {', '.join(dead)} exited early (code "
                      f"{', '.join(str(procs[d].returncode) for d in dead)})", file=sys.stderr)
                break
            if now >= next_sample:
                t = now - start
                for name, proc in procs.items():
                    series.setdefault(name, []).append((t, rss_mb(proc.pid)))
                bag_series.append((t, bag_mb(bag)))
                print(f"t={t:6.0f} s  " + "  ".join(f"{n} {s[-1][1]:.1f} MB" for n, s in series.items())
                      + (f"  bag {bag_series[-1][1]:.0f} MB" if not args.no_record else ""), flush=True)
                next_sample += args.sample
            time.sleep(min(1.0, max(0.0, next_sample - time.monotonic())))
    finally:
        stop_all(procs)
        shutil.rmtree(scratch, ignore_errors=True)

    rate = f"{args.rate:g}hz"
    for name, samples in series.items():
        warm = [r for t, r in samples if t >= args.warmup]
        if not warm:
            continue
        end_t = samples[-1][0]
        late = [(t, r) for t, r in samples if t >= args.warmup + (end_t - args.warmup) / 2]
        target = f"target <= {NODE_TARGET_MB:g} MB" if name != "recorder" else "bounded: tends to 0 MB/min"
        print(f"BENCH memory.{name}_{rate}_rss_warm_mb {warm[0]:.1f} MB (after {args.warmup:g} s)")
        print(f"BENCH memory.{name}_{rate}_rss_end_mb {warm[-1]:.1f} MB (after {end_t:.0f} s)")
        print(f"BENCH memory.{name}_{rate}_rss_growth_mb {warm[-1] - warm[0]:.2f} MB ({target})")
        print(f"BENCH memory.{name}_{rate}_rss_late_slope {growth_rate(late):.3f} MB/min (second half)")
    if bag_series and not args.no_record:
        print(f"BENCH memory.recorder_{rate}_bag_mb {bag_series[-1][1]:.0f} MB (on disk at the end)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
