#!/usr/bin/env python3
"""Timing of the per-step hot path and of the offline closed loop (prints figures; never fails on timing).

    python bench/bench_control.py [--steps 5000] [--repeat 1] [--ref-duration 1]

Each figure with a target (:data:`STEP_TARGET_US`, :data:`RUN_TARGET_S`) is printed beside it and,
where the machine may be loaded, beside a reference measured in the same run, so that the ratio
stays meaningful:

* µs per controller period, ``pam_controller.command.command`` (law + nominal-model inverse +
  pressure split), 2 links (config/paper.yaml) and 3 links (config/three_link.yaml), both laws:
  median over ``--steps`` calls on states scattered around the trajectory; the numpy path
  (``control_array`` + split, what batches use) is timed on the same states for the ratio;
* µs per plant period, ``Plant.hold`` (RK4, 1 substep, 2 links), against ``rk4`` on the numpy
  ``Plant.derivative``;
* wall and CPU time of the 10 s paper scenario at 1 kHz (sampled) and continuous (LSODA, rtol
  1e-6), per controller (best of ``--repeat``), with its ISE; the numpy path (a batch of one)
  runs ``--ref-duration`` s of the same scenario and is scaled to 10 s for the (CPU-time) ratio;
* ``python_reference_loop``: a fixed pure-Python float loop, the machine's speed in this run
  (divide by it to compare runs).

Every figure is printed in a table and as a line ``BENCH <name> <value> <unit>``.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import platform
import sys
import time

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
try:
    import pam_sim  # noqa: F401
except ImportError:  # run from a checkout without installing
    sys.path[:0] = [str(ROOT / "src" / p) for p in ("pam_model", "pam_controller", "pam_sim")]

from pam_controller import CONTROLLERS  # noqa: E402
from pam_controller.command import command  # noqa: E402
from pam_controller.valves import muscle_pressures  # noqa: E402
from pam_sim.metrics import ise_deg2s  # noqa: E402
from pam_sim.plant import rk4  # noqa: E402
from pam_sim.scenario import Scenario, load_scenario  # noqa: E402
from pam_sim.simulate import simulate  # noqa: E402
from probe.steps import per_call_us, scattered_states  # noqa: E402  (bench/ is the script's directory)

STEP_TARGET_US = {2: 2.0}
"""Target of one controller period [µs] by joint count (3 links: a figure without a target)."""
RUN_TARGET_S = {"sampled": 0.04, "continuous": 0.06}
"""Targets of the 10 s paper scenario [s]: sampled at 1 kHz, and continuous (LSODA, rtol 1e-6)."""


def reference_loop_us() -> float:
    """Best of 20 runs of a fixed 1000-iteration pure-Python float loop [µs]."""
    best = np.inf
    for _ in range(20):
        start = time.perf_counter_ns()
        s = 0.0
        for i in range(1000):
            s += i * 1.0001
        best = min(best, (time.perf_counter_ns() - start) * 1e-3)
    return best


def wall(fn, repeat: int = 1):
    """(best wall time [s], best CPU time [s], last result) of ``repeat`` calls of ``fn``.

    On a loaded machine the CPU time is the run's own cost, the wall time adds the waits for a
    core.
    """
    best, best_cpu, result = np.inf, np.inf, None
    for _ in range(repeat):
        start, cpu = time.perf_counter(), time.process_time()
        result = fn()
        best = min(best, time.perf_counter() - start)
        best_cpu = min(best_cpu, time.process_time() - cpu)
    return best, best_cpu, result


def numpy_path(sc: Scenario):
    """Return the scenario run on the numpy path: a batch of one."""
    return simulate(sc.build_plant(), sc.build_controller(), sc.reference, sc.q0[None], sc.qd0, sc.settings,
                    sc.control.limits)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="controller/plant periods timed per figure")
    parser.add_argument("--repeat", type=int, default=1, help="runs per 10 s scenario (best is reported)")
    parser.add_argument("--ref-duration", type=float, default=1.0,
                        help="seconds of the numpy-path reference runs (0 = skip)")
    parser.add_argument("--config", type=Path, default=ROOT / "config" / "paper.yaml")
    parser.add_argument("--config-3", type=Path, default=ROOT / "config" / "three_link.yaml")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.repeat < 1 or args.ref_duration < 0:
        parser.error("--steps and --repeat must be ≥ 1, --ref-duration ≥ 0")

    rows: list[tuple[str, float, str, str]] = []  # (name, value, unit, note)

    def figure(name: str, value: float, unit: str, target: float | None = None, note: str = "") -> None:
        if target is not None:
            note = (f"target ≤ {target:g} {unit}: {'met' if value <= target else 'MISSED'}"
                    + (f"; {note}" if note else ""))
        rows.append((name, value, unit, note))

    figure("python_reference_loop", reference_loop_us(), "us", note="machine speed in this run")
    paper = load_scenario(args.config)
    for sc in (paper, load_scenario(args.config_3)):
        n = sc.dof
        q, qd, refs = scattered_states(sc, args.steps)
        dt, limits = sc.settings.period, sc.control.limits
        for kind in sorted(CONTROLLERS):
            ctrl = sc.replace(kind=kind).build_controller()
            fast = per_call_us([lambda i=i: command(ctrl, q[i], qd[i], refs[i], dt, limits) for i in range(args.steps)])
            slow = per_call_us([lambda i=i: muscle_pressures(
                                    ctrl.control_array(q[i], qd[i], refs[i], ctrl.gamma, dt).dp, ctrl.model.p0, limits)
                                for i in range(args.steps)])
            name = f"controller_command_{kind}_{n}links"
            figure(f"{name}_median", float(np.median(fast)), "us", STEP_TARGET_US.get(n), f"{args.steps} periods")
            figure(f"{name}_p90", float(np.percentile(fast, 90)), "us")
            figure(f"{name}_numpy_path_median", float(np.median(slow)), "us", note="same states, same run")
            figure(f"{name}_speedup_over_numpy", float(np.median(slow) / np.median(fast)), "ratio")

    plant = paper.build_plant()
    q, qd, _ = scattered_states(paper, args.steps)
    x = np.concatenate([q, qd], axis=1)
    cmd = np.full((paper.dof, 2), 3.5e5)
    dt = paper.settings.period
    fast = per_call_us([lambda i=i: plant.hold(x[i], 0.0, cmd, dt, 1) for i in range(args.steps)])
    slow = per_call_us([lambda i=i: rk4(lambda t, xx: plant.derivative(t, xx, cmd), 0.0, x[i], dt, 1)
                        for i in range(args.steps)])
    # no target of its own: the plant period is inside the 10 s runs and the lockstep compute
    figure("plant_hold_rk4_1substep_2links_median", float(np.median(fast)), "us", note="Plant.hold")
    figure("plant_hold_numpy_path_median", float(np.median(slow)), "us", note="rk4 on Plant.derivative, same run")
    figure("plant_hold_speedup_over_numpy", float(np.median(slow) / np.median(fast)), "ratio")

    for kind in sorted(CONTROLLERS):
        for scheme in ("sampled", "continuous"):
            sc = paper.replace(kind=kind, scheme=scheme, rate_hz=1000.0, duration_s=10.0)
            seconds, cpu, r = wall(sc.run, args.repeat)
            ise = ise_deg2s(r.t, r.error)
            label = f"paper_10s_{'sampled_1khz' if scheme == 'sampled' else scheme}_{kind}"
            figure(f"{label}_wall", seconds, "s", RUN_TARGET_S[scheme], f"ISE {ise[0]:.2f}, {ise[1]:.2f} deg²·s")
            figure(f"{label}_cpu", cpu, "s", RUN_TARGET_S[scheme], "CPU time of the same run")
            if args.ref_duration:
                _, ref_cpu, _ = wall(lambda: numpy_path(sc.replace(duration_s=args.ref_duration)))
                scaled = ref_cpu * 10.0 / args.ref_duration
                figure(f"{label}_numpy_path_cpu", scaled, "s",
                       note=f"batch of one, {args.ref_duration:g} s run × {10.0 / args.ref_duration:g}")
                figure(f"{label}_speedup_over_numpy", scaled / cpu, "ratio", note="CPU time")

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"pam_controller / pam_sim benchmark — Python {platform.python_version()}, numpy {np.__version__}, "
          f"{os.cpu_count()} CPUs, load average {load:.2f}")
    print(f"{'figure':<52} {'value':>10} {'unit':<5} note")
    print("-" * 110)
    for name, value, unit, note in rows:
        print(f"{name:<52} {value:10.4g} {unit:<5} {note}")
    print()
    print(f"BENCH load_average_1min {load:.3g} processes")
    for name, value, unit, _ in rows:
        print(f"BENCH {name} {value:.6g} {unit}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
