#!/usr/bin/env python3
"""How fast a SIGKILLed node started again rejoins a lockstep run (target: 20 of 20 within 2 s).

    python bench/bench_restart.py [--hog]

Runs the three rejoin tests of ``test/graph/test_restart.py`` (simulator, controller, trajectory
node: each SIGKILLed and started again 20 times in a row) in a child pytest, and prints, per node
kind, how many rejoined within 2 s beside the target, the longest and the median rejoin. The test
holds every rejoin within its 5 s bound and prints the times; this script reads that line, so the
measurement has one source. ``--hog`` runs one busy-looping process beside it for the whole run
(the load the transport choice was measured under, docs/interfaces.md).

Prints ``BENCH name value unit`` lines (bench/README.md); a rejoin over the test's bound is a
figure like any other. Exits 1 only when a node kind printed no figures (the test could not run or did not end).
DDS stays on loopback; the tests take this process's ``ROS_DOMAIN_ID``.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import re
import statistics
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]
KINDS = ("simulator", "controller", "trajectory node")
LINE = re.compile(r"^(?P<kind>[a-z ]+) restarts rejoined after \[(?P<times>[^\]]*)\] s; (?P<within>\d+) of "
                  r"(?P<count>\d+) within (?P<aim>[0-9.]+) s$", re.M)
BENCH_TIMEOUT_S = 1200


def bench(name: str, value: float, unit: str) -> None:
    """One figure in the bench/README.md convention."""
    print(f"BENCH {name} {value:.6g} {unit}", flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hog", action="store_true", help="one busy-looping process beside the tests")
    args = parser.parse_args(argv)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PAM_TEST_DOMAIN_ID=os.environ.get("ROS_DOMAIN_ID", "0"))
    cmd = [sys.executable, "-m", "pytest", "-q", "-rP", "-p", "no:randomly", "--require-ros",
           "test/graph/test_restart.py", "-k", "rejoins"]
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if args.hog else None
    try:
        proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=BENCH_TIMEOUT_S - 60)
    except subprocess.TimeoutExpired:
        print(f"bench_restart: the restart tests did not end within {BENCH_TIMEOUT_S - 60} s", file=sys.stderr)
        return 1
    finally:
        if hog is not None:
            hog.kill()
            hog.wait()
    found = {m["kind"]: m for m in LINE.finditer(proc.stdout)}
    bench("restart.hog", int(args.hog), "(1 = one busy-looping process beside the tests)")
    for kind in KINDS:
        if kind not in found:
            print(f"bench_restart: no rejoin times for the {kind} (pytest exit {proc.returncode}):\n"
                  f"{proc.stdout[-1500:]}{proc.stderr[-500:]}", file=sys.stderr)
            return 1
        m, key = found[kind], kind.replace(" ", "_")
        times = [float(t) for t in m["times"].split(",")]
        bench(f"restart.{key}_within_{m['aim']}s", int(m["within"]),
              f"of {m['count']} restarts (target {m['count']} of {m['count']})")
        bench(f"restart.{key}_longest_s", max(times), "s (ready line to the run going on with it)")
        bench(f"restart.{key}_median_s", statistics.median(times), "s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
