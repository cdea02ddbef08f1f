#!/usr/bin/env python3
"""Wall time of the tests that start no ROS process (what ``make test-fast`` runs).

    python bench/bench_suite.py [--workers N]

Runs ``make test-fast TEST_WORKERS=N`` (the Makefile owns the pytest command and its environment;
``--workers`` 2 by default) in a child process, and prints
its wall time beside the target (under 60 s on this 2-core machine), pytest's own time and the
number of tests passed. A failed test makes the figure meaningless: the script then exits 1.

Prints ``BENCH name value unit`` lines (bench/README.md).
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import re
import subprocess
import sys
import time

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 60.0


def bench(name: str, value: float, unit: str) -> None:
    """One figure in the bench/README.md convention."""
    print(f"BENCH {name} {value:.6g} {unit}", flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2, help="pytest-xdist workers (default 2, as make test-fast)")
    args = parser.parse_args(argv)
    cmd = ["make", "--no-print-directory", "test-fast", f"TEST_WORKERS={args.workers}"]
    bench("suite.load_average_1min", os.getloadavg()[0], "processes")
    start = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - start
    last = proc.stdout.strip().splitlines()[-1] if proc.stdout.strip() else ""
    if proc.returncode != 0:
        print(f"bench_suite: the suite failed (exit {proc.returncode}): {last}", file=sys.stderr)
        return 1
    passed = re.search(r"(\d+) passed", last)
    inside = re.search(r"in ([0-9.]+)s", last)
    bench("suite.no_ros_tests_wall", wall, f"s (target < {TARGET_S:g}; {args.workers} workers)")
    bench("suite.no_ros_tests_pytest", float(inside.group(1)) if inside else float("nan"), "s (pytest's own time)")
    bench("suite.no_ros_tests_passed", int(passed.group(1)) if passed else 0, "tests")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
