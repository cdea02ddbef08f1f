#!/usr/bin/env python3
"""The per-step kernel (pam_model.kernel): which build runs and what it costs (never fails on timing).

    python bench/bench_kernel.py [--no-paper] [--steps 5000] [--ab TREE [--ab-runs 3]]

In one run, each figure beside its target and, where the machine may be loaded, as CPU time:

* ``kernel.compiled``: 1 where the compiled extension runs (0: its plain-Python source);
* ``kernel.paper_10s_sampled_1khz_{wall,cpu}``: the 10 s paper scenario at 1 kHz (``Scenario.run``,
  signals stored), target ≤ 40 ms; ``..._plain_python_cpu``: the same run on the kernel's
  source uncompiled (in this process), and the ratio;
* ``kernel.paper_10s_continuous_{wall,cpu}``: the continuous (LSODA) run; with ``--ab TREE``
  (another pam_arm source tree, e.g. one from before the kernel), its best CPU in ``--ab-runs``
  child processes of each tree, alternated, and this tree's speed-up over the other (target ≥ 2
  over the tree before the kernel);
* ``kernel.loop_only_cpu``: :func:`pam_model.kernel.run` alone (no recording into arrays);
* ``kernel.controller_step_us``: median of one controller period as the node runs it, on the buffers
  of a :class:`~pam_controller.period.ControlPeriod` with its inputs written in (target ≤ 2 µs;
  :mod:`probe.steps`); with ``--ab TREE`` also its median in child processes of each tree,
  alternated, and the speed-up over the other (target ≥ 7.3/2: 7.3 µs measured before the kernel,
  quiet, to the 2 µs target, as a ratio in one run);
  ``kernel.controller_period_us`` of the kernel call inside it and ``kernel.controller_command_us``
  of the numpy API ``pam_controller.command.command`` (new arrays in and out);
* ``kernel.import_ms``: what importing the kernel adds to a node's start (``-X importtime`` self
  time of ``pam_model.kernel`` with its modules and ``pam_model.native``; target ≤ 30 ms);
* ``kernel.pam_arm_paper_wall`` of the whole Section 5 study (``pam-arm paper --no-figures``, 10 s
  runs, default workers; target :data:`PAPER_TARGET_S`) and its CPU time, also printed;
  ``--no-paper`` skips it.
"""
from __future__ import annotations

import argparse
from pathlib import Path
import re
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
from pam_controller.command import command  # noqa: E402
from pam_model import native  # noqa: E402
from pam_sim.scenario import load_scenario  # noqa: E402
from pam_sim.simulate import kernel_run  # noqa: E402
from probe.steps import STEP_RUN, controller_step_us, per_call_us, scattered_states  # noqa: E402
from probe.trees import alternated, tree_problem  # noqa: E402

RUN_TARGET_S = 0.040
STEP_TARGET_US = 2.0
STEP_SPEEDUP_TARGET = 7.3 / STEP_TARGET_US
"""The step's target as a ratio in one run: 7.3 µs before the kernel (quiet) to 2 µs."""
IMPORT_TARGET_MS = 30.0
PAPER_TARGET_S = 9.0
"""The whole study's target [s]: 5x faster than the numpy float path's 44.8 s (its best, quiet)."""


def bench(name: str, value: float, unit: str, note: str = "") -> None:
    """One figure in the bench/README.md convention."""
    print(f"BENCH {name} {value:.6g} {unit}" + (f" ({note})" if note else ""), flush=True)


def timed(fn, repeat: int = 3) -> tuple[float, float]:
    """(best wall [s], best CPU [s]) of ``repeat`` calls of ``fn``."""
    best, best_cpu = np.inf, np.inf
    for _ in range(repeat):
        start, cpu = time.perf_counter(), time.process_time()
        fn()
        best, best_cpu = min(best, time.perf_counter() - start), min(best_cpu, time.process_time() - cpu)
    return best, best_cpu


CONTINUOUS_RUN = """\
import sys, time
from pathlib import Path
from pam_sim.scenario import load_scenario
sc = load_scenario(Path(sys.argv[1])).replace(duration_s=10.0, rate_hz=1000.0, scheme="continuous")
sc.run()
best = float("inf")
for _ in range(3):
    cpu = time.process_time()
    sc.run()
    best = min(best, time.process_time() - cpu)
print(best)
"""
"""A child process's best CPU [s] of three continuous 10 s runs of the configuration ``argv[1]``."""


def tree_ab(tree: Path, runs: int, steps: int) -> None:
    """Time the continuous paper run and the controller step in ``runs`` child processes of this tree and of ``tree``.

    Alternated (:func:`probe.trees.alternated`); prints each tree's median and this tree's speed-up over ``tree``.
    """
    note = f"median of {runs} processes, alternated"
    config = ROOT / "config" / "paper.yaml"
    this, other = alternated(tree, CONTINUOUS_RUN, config, runs, "the continuous run")
    bench("kernel.paper_10s_continuous_this_cpu", this, "s", note)
    bench("kernel.paper_10s_continuous_tree_cpu", other, "s", f"{tree}, {note}")
    bench("kernel.paper_10s_continuous_speedup_over_tree", other / this, "ratio",
          "target >= 2 over the tree before the kernel")
    code = STEP_RUN.format(bench=str(ROOT / "bench"), steps=steps)
    this, other = alternated(tree, code, config, runs, "the controller step")
    bench("kernel.controller_step_this_us", this, "us", note)
    bench("kernel.controller_step_tree_us", other, "us", f"{tree}, {note}")
    bench("kernel.controller_step_speedup_over_tree", other / this, "ratio",
          f"target >= {STEP_SPEEDUP_TARGET:g} over the tree before the kernel")


def import_ms() -> float:
    """Self import time [ms] of pam_model.kernel (with its modules) and pam_model.native.

    What they add to a node's start, in a fresh interpreter importing pam_controller, as
    ``-X importtime`` reports it.
    """
    out = subprocess.run([sys.executable, "-X", "importtime", "-c", "import pam_controller"],
                         capture_output=True, text=True, check=True).stderr
    rows = re.findall(r"import time:\s+(\d+) \|\s+\d+ \|\s+pam_model\.(kernel(?:\.\w+)?|native)$", out, re.M)
    names = {name for _, name in rows}
    return sum(int(us) for us, _ in rows) * 1e-3 if {"kernel", "native"} <= names else float("nan")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="controller periods timed")
    parser.add_argument("--no-paper", dest="paper", action="store_false", help="skip timing the `pam-arm paper` study")
    parser.add_argument("--ab", type=Path, metavar="TREE",
                        help="another pam_arm source tree: continuous runs and controller steps alternated "
                             "with this one's")
    parser.add_argument("--ab-runs", type=int, default=3, help="child processes of each tree with --ab (default 3)")
    args = parser.parse_args(argv)
    if tree_problem(args.ab):
        parser.error(f"--ab {tree_problem(args.ab)}")
    if args.ab_runs < 1:
        parser.error(f"--ab-runs must be >= 1, got {args.ab_runs}")
    print(f"kernel: {native.describe()}", flush=True)
    bench("kernel.compiled", float(native.kernel.COMPILED), "bool")
    sc = load_scenario(ROOT / "config" / "paper.yaml").replace(duration_s=10.0, rate_hz=1000.0, scheme="sampled")
    sc.run()  # warm: imports, model constants
    wall, cpu = timed(sc.run)
    bench("kernel.paper_10s_sampled_1khz_wall", wall, "s", f"target <= {RUN_TARGET_S:g}")
    bench("kernel.paper_10s_sampled_1khz_cpu", cpu, "s")
    if native.kernel.COMPILED:
        plain = native.load_source()
        plant, ctrl = sc.build_plant(), sc.build_controller()

        def plain_run() -> None:
            ctrl.gamma = ctrl.initial_gamma()
            kernel_run(plant, ctrl, sc.reference, plant.initial_state(sc.q0, sc.qd0, ctrl.model.p0), sc.settings,
                       sc.control.limits, sc.control.split, module=plain)

        _, plain_cpu = timed(plain_run, 1)
        bench("kernel.paper_10s_sampled_1khz_plain_python_cpu", plain_cpu, "s", "the same loop uncompiled")
        bench("kernel.compiled_over_plain_python", plain_cpu / cpu, "ratio")
    wall, cpu = timed(sc.replace(scheme="continuous").run)
    bench("kernel.paper_10s_continuous_wall", wall, "s")
    bench("kernel.paper_10s_continuous_cpu", cpu, "s")
    if args.ab is not None:
        tree_ab(args.ab.resolve(), args.ab_runs, args.steps)

    plant, ctrl = sc.build_plant(), sc.build_controller()
    k = native.kernel
    x0 = plant.initial_state(sc.q0, sc.qd0, ctrl.model.p0)
    width = k.record_width(sc.dof, x0.size)
    table = k.sinusoid_table(k.vector(sc.reference.terms()), np.arange(sc.settings.samples + 1) * sc.settings.period)
    split = sc.control.split.in_kernel(sc.control.limits)
    record = np.empty(width * (sc.settings.samples + 1))
    _, loop = timed(lambda: k.run(plant.native, ctrl.native_law(), split, np.array(x0),
                                  np.array(ctrl.gamma, dtype=float), table, sc.settings.period,
                                  sc.settings.samples + 1, 1, np.zeros(0), record))
    bench("kernel.loop_only_cpu", loop, "s", f"{loop / (sc.settings.samples + 1) * 1e6:.3g} us/step")

    step = controller_step_us(ROOT / "config" / "paper.yaml", args.steps)
    bench("kernel.controller_step_us", float(np.median(step)), "us",
          f"ControlPeriod with its inputs written, target <= {STEP_TARGET_US:g}")
    q, qd, refs = scattered_states(sc, args.steps)
    dt, limits = sc.settings.period, sc.control.limits
    n = sc.dof
    inner_period = k.Period(ctrl.native_law(), split, np.concatenate((q[0], qd[0])), np.concatenate(refs[0]),
                            np.array(ctrl.gamma, dtype=float), np.empty(4 * n), np.empty(5 * n))
    inner = per_call_us([lambda: inner_period.run(dt)] * args.steps)
    bench("kernel.controller_period_us", float(np.median(inner)), "us", "the kernel call inside it")
    numpy_api = per_call_us([lambda i=i: command(ctrl, q[i], qd[i], refs[i], dt, limits) for i in range(args.steps)])
    bench("kernel.controller_command_us", float(np.median(numpy_api)), "us", "command(), numpy arrays in and out")
    bench("kernel.import_ms", import_ms(), "ms", f"added to a node start, target <= {IMPORT_TARGET_MS:g}")

    if args.paper:
        with tempfile.TemporaryDirectory() as out:
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            start = time.perf_counter()
            subprocess.run([sys.executable, "-m", "pam_sim.cli", "paper", "--no-figures", "--out", out],
                           check=True, stdout=subprocess.DEVNULL)
            seconds = time.perf_counter() - start
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
        print(f"pam-arm paper (whole Section 5 study, no figures): {seconds:.2f} s wall", flush=True)
        bench("kernel.pam_arm_paper_wall", seconds, "s", f"target <= {PAPER_TARGET_S:g}")
        bench("kernel.pam_arm_paper_cpu", after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime,
              "s", "the study's processes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
