#!/usr/bin/env python3
"""Batch-simulation throughput (prints figures; never fails on timing).

    python bench/bench_batch.py [--runs 1000] [--duration 10] [--workers N] [--repeats 4] [--ab TREE [--ab-runs 2]]

1. One 10 s paper run through ``Scenario.run`` (signals stored) and through the batch runner.
2. ``--runs`` Monte-Carlo runs of the paper scenario (mass ± 20 %, disturbance × U[0, 2], random
   phases) at 1 kHz with the default worker count: the target is 1,000 runs of 10 s in ≤ 5 s
   on a 2-core machine (whole runs in the compiled kernel, docs/native.md). Beside the wall time
   the CPU seconds per run of every process (load-independent) and the wall time they imply on
   free cores: all CPU seconds over the workers, plus the pool's start and collection.
3. The same runs over a fifth of the duration in one process and on ``--workers`` processes,
   alternated ``--repeats`` times: the parallel speed-up (target ≥ 1.8 on 2 cores) as measured
   (the best and the median pair; on a loaded machine the workers only get their share of it)
   and as the CPU times imply on free cores (one process's CPU over the slowest worker's share
   plus the pool's fixed cost, measured on a batch of one sample per worker).
4. Alternated with those pairs, what the host gives two busy processes that share nothing: a
   pure-Python arithmetic loop timed in one process, then in ``--workers`` processes at once. On
   a virtual machine whose vCPUs share physical cores this is far below ``--workers`` however
   the batch is written; it is printed beside the batch's speed-up, not as its ceiling (the
   batch's compiled loop overlaps better on shared cores than the interpreter's).

5. With ``--ab TREE`` (another pam_arm source tree, e.g. one from before the kernel): the same
   ``--runs`` batch in ``--ab-runs`` child processes of each tree, alternated, and this tree's
   speed-up over the other. The batch target as a ratio in one run: :data:`SPEEDUP_OVER_TREE_TARGET`,
   21.9 s measured before the kernel (quiet) to 5 s.

Figures are printed as ``BENCH name value unit`` lines (bench/README.md).
"""
from __future__ import annotations

import argparse
import multiprocessing
import os
from pathlib import Path
import resource
import statistics
import time

from pam_interfaces.runtime.config_file import default_config_path
from pam_sim.scenario import load_scenario
from pam_sim.studies.batch import Draws, monte_carlo_draws, run_batch
from pam_sim.studies.executors import default_workers
from probe.trees import alternated, tree_problem

TARGET_S = 5.0
SPEEDUP_TARGET = 1.8
SPEEDUP_OVER_TREE_TARGET = 21.9 / TARGET_S
"""1,000 × 10 s before the kernel (21.9 s, quiet) to the target, as a ratio in one run."""
BATCH_RUN = """\
import sys, time
from pathlib import Path
from pam_sim.scenario import load_scenario
from pam_sim.studies.batch import monte_carlo_draws, run_batch
sc = load_scenario(Path(sys.argv[1])).replace(duration_s={duration}, rate_hz=1000.0, scheme="sampled")
draws = monte_carlo_draws(sc, {runs}, seed=0)
start = time.perf_counter()
run_batch(sc, draws)
print(time.perf_counter() - start)
"""
"""A child's wall time [s] of the Monte-Carlo batch on the configuration ``argv[1]`` (default workers)."""


def bench(name: str, value: float, unit: str) -> None:
    """One figure in the bench/README.md convention."""
    print(f"BENCH {name} {value:.6g} {unit}", flush=True)


def children_cpu() -> float:
    """CPU seconds of the finished child processes so far."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _spin(loops: int) -> float:
    """CPU seconds of ``loops`` float additions in the interpreter: work that shares nothing."""
    start, total = time.process_time(), 0.0
    for i in range(loops):
        total += i * 0.5
    return time.process_time() - start


def host_speedup(workers: int, loops: int = 10_000_000) -> float:
    """Wall of ``loops`` in one process over that of ``workers`` processes doing as much at once, × workers."""
    start = time.perf_counter()
    _spin(loops)
    one = time.perf_counter() - start
    with multiprocessing.get_context("fork").Pool(workers) as pool:
        pool.map(_spin, [1000] * workers)  # the workers are up before the clock starts
        start = time.perf_counter()
        pool.map(_spin, [loops] * workers, chunksize=1)
        together = time.perf_counter() - start
    return workers * one / together


def measured(fn) -> tuple[object, float, float]:
    """Return (result, wall [s], CPU [s] of this process and the children it waited for) of ``fn()``."""
    cpu, kids, start = time.process_time(), children_cpu(), time.perf_counter()
    out = fn()
    return out, time.perf_counter() - start, time.process_time() - cpu + children_cpu() - kids


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1000, help="Monte-Carlo runs (default 1000)")
    parser.add_argument("--duration", type=float, default=10.0, help="run length [s] (default 10)")
    parser.add_argument("--workers", type=int, default=default_workers(), help="processes for the speed-up figure")
    parser.add_argument("--repeats", type=int, default=4, help="alternated one-process/worker pairs (default 4)")
    parser.add_argument("--ab", type=Path, metavar="TREE",
                        help="another pam_arm source tree: its batch alternated with this tree's in child processes")
    parser.add_argument("--ab-runs", type=int, default=2, help="child processes of each tree with --ab (default 2)")
    args = parser.parse_args(argv)
    if tree_problem(args.ab) or args.ab_runs < 1:
        parser.error(f"--ab {tree_problem(args.ab)}" if tree_problem(args.ab) else "--ab-runs must be >= 1")

    scenario = load_scenario(default_config_path()).replace(duration_s=args.duration, rate_hz=1000.0, scheme="sampled")
    steps = scenario.settings.samples
    print(f"batch benchmark: paper scenario, {args.duration:g} s at 1 kHz ({steps} steps), "
          f"{default_workers()} usable core(s)", flush=True)

    bench("batch.load_average_1min", os.getloadavg()[0], "processes")  # other load skews every wall figure
    _, single, _ = measured(scenario.run)
    bench("batch.single_run_stored_wall", single, "s")
    _, one, _ = measured(lambda: run_batch(scenario, Draws.from_scenario(scenario), workers=1))
    bench("batch.single_run_batched_wall", one, "s")

    tiny = scenario.replace(duration_s=scenario.settings.period)
    _, pool_s, _ = measured(lambda: run_batch(tiny, Draws.from_scenario(tiny, args.workers), workers=args.workers))
    bench(f"batch.pool_fixed_{args.workers}_workers_wall", pool_s, "s (start, one sample per worker, collect)")

    draws = monte_carlo_draws(scenario, args.runs, seed=0)
    result, wall, cpu = measured(lambda: run_batch(scenario, draws))
    workers = result.meta["workers"]
    label = f"{args.runs}x{args.duration:g}s"
    bench(f"batch.runs_{label}_wall", wall, "s")
    bench(f"batch.runs_{label}_workers", workers, "processes")
    bench(f"batch.runs_{label}_cpu_per_run", cpu / args.runs * 1e3, "ms (all processes)")
    free = cpu / workers + (pool_s if workers > 1 else 0.0)
    bench(f"batch.runs_{label}_free_cores_wall_estimate", free, f"s (CPU / {workers} + pool)")
    bench("batch.throughput", args.runs / wall, "runs/s")
    bench("batch.us_per_run_step", wall / (args.runs * steps) * 1e6, "us")
    bench("batch.speedup_vs_single_run", single * args.runs / wall, "ratio")
    if args.duration == 10.0:
        bench("batch.target_1000x10s_projected_wall", wall * 1000 / args.runs, f"s (target <= {TARGET_S:g})")
        bench("batch.target_1000x10s_free_cores_estimate", free * 1000 / args.runs, f"s (target <= {TARGET_S:g})")
    bench("batch.failed_runs", int(result["failed"].sum()), "runs")

    short = scenario.replace(duration_s=args.duration / 5)
    ratios, serial_cpu, parallel_cpu, serial_wall, host = [], [], [], [], []
    for _ in range(args.repeats):
        host.append(host_speedup(args.workers))
        _, serial, s_cpu = measured(lambda: run_batch(short, draws, workers=1))
        _, parallel, p_cpu = measured(lambda: run_batch(short, draws, workers=args.workers))
        ratios.append(serial / parallel)
        serial_cpu.append(s_cpu)
        parallel_cpu.append(p_cpu)
        serial_wall.append(serial)
    bench("batch.one_process_us_per_run_step", min(serial_wall) / (len(draws) * short.settings.samples) * 1e6, "us")
    bench("batch.one_process_cpu", statistics.median(serial_cpu), "s")
    bench(f"batch.{args.workers}_workers_cpu", statistics.median(parallel_cpu), "s (all workers together)")
    bench(f"batch.parallel_speedup_{args.workers}_workers", statistics.median(ratios),
          f"ratio (median of {args.repeats} alternated; target >= {SPEEDUP_TARGET:g})")
    bench(f"batch.parallel_speedup_{args.workers}_workers_best", max(ratios), "ratio")
    implied = statistics.median(serial_cpu) / (statistics.median(parallel_cpu) / args.workers + pool_s)
    bench(f"batch.parallel_speedup_{args.workers}_workers_free_cores_estimate", implied,
          f"ratio (one-process CPU / (workers' CPU / {args.workers} + pool); target >= {SPEEDUP_TARGET:g})")
    bench(f"batch.host_python_loop_speedup_{args.workers}_processes", statistics.median(host),
          f"ratio (no shared data; median of {args.repeats}, alternated with the pairs above)")
    if args.ab is not None:
        code = BATCH_RUN.format(duration=args.duration, runs=args.runs)
        this, other = alternated(args.ab.resolve(), code, default_config_path(), args.ab_runs, "the batch")
        note = f"median of {args.ab_runs} processes, alternated"
        bench(f"batch.runs_{label}_this_wall", this, f"s ({note})")
        bench(f"batch.runs_{label}_tree_wall", other, f"s ({args.ab.resolve()}, {note})")
        bench(f"batch.runs_{label}_speedup_over_tree", other / this,
              f"ratio (target >= {SPEEDUP_OVER_TREE_TARGET:.3g} over the tree before the kernel)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
