#!/usr/bin/env python3
"""Resident memory of the nodes and of the recorder over a long realtime run.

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

Beside the RSS figures it prints, from the nodes' last ``/diagnostics``, the simulator's lost
periods and the controller's states handled and ``lookahead_s`` (newest buffered desired sample
minus the newest state stamp). A simulator that loses periods falls behind the wall clock while
the trajectory node keeps streaming on it, so the controller must buffer every sample between
the arm's time and the stream's end: (1 + 3n) doubles per sample, 56 B for 2 joints, i.e. 56 kB
per second of lag at 1 kHz, plus the heap fragmentation of re-concatenating that buffer per
segment. Such a run's controller growth follows ``lookahead_s``; it is no leak and says nothing
about the target, which holds for a run without lost periods (lookahead at most ``window_s`` +
``publish_period_s`` of the trajectory node).

Prints ``BENCH name value unit`` lines (bench/README.md); never fails on a figure. DDS stays
on loopback: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` is forced and a ``ROS_DOMAIN_ID`` of
its own is set (unless given) before any child starts.
"""
from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile
import time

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


def _number(values: dict[str, str], key: str) -> float:
    """Return a diagnostics value as a float; NaN when missing or not numeric."""
    try:
        return float(values[key])
    except (KeyError, ValueError):
        return float("nan")


def run_parser(doc: str, rate_hz: float, duration_s: float, warmup_s: float) -> argparse.ArgumentParser:
    """Build the options of a long realtime run (this script, bench_soak.py) with these defaults."""
    parser = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    parser.add_argument("--config", type=Path, default=ROOT / "config" / "paper.yaml")
    parser.add_argument("--rate", type=float, default=rate_hz, help="realtime control rate [Hz]")
    parser.add_argument("--duration", type=float, default=duration_s, help="run length [s]")
    parser.add_argument("--warmup", type=float, default=warmup_s, help="seconds before the reference sample [s]")
    parser.add_argument("--sample", type=float, default=10.0, help="sampling interval [s]")
    return parser


def check_run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Refuse a run whose rate, sampling or warm-up cannot work."""
    if not (args.rate > 0 and args.sample > 0 and 0 < args.warmup < args.duration):
        parser.error("need --rate > 0, --sample > 0 and 0 < --warmup < --duration")


def main() -> int:
    parser = run_parser(__doc__, 1000.0, 600.0, 30.0)
    parser.add_argument("--no-record", action="store_true", help="run the nodes without the recorder")
    args = parser.parse_args()
    from pam_interfaces.runtime.discovery import use_discovery_profile

    use_discovery_profile(claim_id=False)  # the nodes' discovery periods for this process's own contexts too
    check_run(parser, args)

    from diagnostic_msgs.msg import DiagnosticArray
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from pam_interfaces import topics
    from pam_interfaces.qos import qos_for
    from pam_sim.graph.bringup import node_commands, node_environment, stop_all

    rclpy.init()
    listener = rclpy.create_node("bench_memory_listener")
    last: dict[str, dict[str, str]] = {}

    def on_diag(msg) -> None:
        for status in msg.status:
            for suffix in (": simulator", ": controller"):
                if status.name.endswith(suffix):
                    last[suffix[2:]] = {kv.key: kv.value for kv in status.values}

    listener.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diag, qos_for(topics.DIAGNOSTICS).to_rclpy())
    executor = SingleThreadedExecutor()
    executor.add_node(listener)

    scratch = Path(tempfile.mkdtemp(prefix="pam_bench_memory_"))
    bag = scratch / "bag"
    procs: dict[str, subprocess.Popen] = {}
    series: dict[str, list[tuple[float, float]]] = {}
    bag_series: list[tuple[float, float]] = []
    state_series: list[tuple[float, float]] = []  # (time [s], controller states handled)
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
                state_series.append((t, _number(last.get("controller", {}), "states")))
                print(f"t={t:6.0f} s  " + "  ".join(f"{n} {s[-1][1]:.1f} MB" for n, s in series.items())
                      + (f"  bag {bag_series[-1][1]:.0f} MB" if not args.no_record else ""), flush=True)
                next_sample += args.sample
            executor.spin_once(timeout_sec=min(1.0, max(0.0, next_sample - time.monotonic())))
    finally:
        stop_all(procs)
        shutil.rmtree(scratch, ignore_errors=True)
        listener.destroy_node()
        rclpy.try_shutdown()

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
    sim, ctl = last.get("simulator", {}), last.get("controller", {})
    print(f"BENCH memory.sim_node_{rate}_lost_periods {_number(sim, 'lost_periods'):.6g} periods "
          "(its time falls behind the wall clock by as many periods)")
    print(f"BENCH memory.controller_node_{rate}_states {_number(ctl, 'states'):.6g} states (handled)")
    # RSS and states sampled together, from the first sample after the warm-up that has a count
    rss_at = dict(series.get("controller_node", []))
    pairs = [(n, rss_at[t]) for t, n in state_series
             if t >= args.warmup and math.isfinite(n) and math.isfinite(rss_at.get(t, math.nan))]
    if len(pairs) >= 2 and pairs[-1][0] > pairs[0][0]:
        per = (pairs[-1][1] - pairs[0][1]) / (pairs[-1][0] - pairs[0][0]) * 1e5
        print(f"BENCH memory.controller_node_{rate}_rss_growth_per_100k_states {per:.3f} MB "
              f"(over {pairs[-1][0] - pairs[0][0]:.0f} states after the warm-up)")
    print(f"BENCH memory.controller_node_{rate}_lookahead_end_s {_number(ctl, 'lookahead_s'):.6g} s "
          "(buffered stream ahead of the arm's time at the end; its samples are held in memory)")
    if bag_series and not args.no_record:
        print(f"BENCH memory.recorder_{rate}_bag_mb {bag_series[-1][1]:.0f} MB (on disk at the end)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
