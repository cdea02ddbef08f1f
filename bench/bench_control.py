#!/usr/bin/env python3
"""Timing of the control laws and of the offline closed loop (prints figures; never fails on timing).

    python bench/bench_control.py [--steps 5000] [--repeat 1] [--batch 32]

* µs per controller step (2 links, paper gains, AFFTSMC and ABFTSMC): median and 90th
  percentile over ``--steps`` calls of ``step`` on states scattered around the paper's
  trajectory (a new state each call, as in a control loop);
* µs per plant derivative (the sampled scheme evaluates four per period, RK4);
* wall time of the 10 s paper scenario (config/paper.yaml), continuous (law inside the ODE)
  and sampled at 1 kHz, per controller (best of ``--repeat``), with its ISE as a sanity check;
* wall time per run of ``--batch`` sampled 1 kHz 10 s runs simulated as one batch.

Targets (issue 3): controller step ≤ 30 µs median; the 1 kHz 10 s run ≤ 0.3 s. Every figure
is printed in a table and as a line ``BENCH <name> <value> <unit>``.
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
try:
    import pam_sim  # noqa: F401
except ImportError:  # run from a checkout without installing
    sys.path[:0] = [str(ROOT / "src" / p) for p in ("pam_model", "pam_controller", "pam_sim")]

from pam_controller import CONTROLLERS  # noqa: E402
from pam_sim.metrics import ise_deg2s  # noqa: E402
from pam_sim.plant import Plant  # noqa: E402
from pam_sim.scenario import Scenario, load_scenario  # noqa: E402
from pam_sim.simulate import simulate  # noqa: E402

STEP_TARGET_US = 30.0
RUN_TARGET_S = 0.3


def scattered_states(sc: Scenario, count: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, list]:
    """``count`` (q [rad], q̇ [rad/s], reference) triples near the paper trajectory."""
    rng = np.random.default_rng(seed)
    times = rng.uniform(0.0, sc.settings.duration_s, count)
    refs = [sc.reference(t) for t in times]
    q = np.array([r.q for r in refs]) + rng.normal(0.0, 0.02, (count, sc.dof))
    qd = np.array([r.qd for r in refs]) + rng.normal(0.0, 0.1, (count, sc.dof))
    return q, qd, refs


def per_call_us(calls) -> np.ndarray:
    """Wall time of each zero-argument call [µs]."""
    out = np.empty(len(calls))
    clock = time.perf_counter_ns
    for i, call in enumerate(calls):
        start = clock()
        call()
        out[i] = (clock() - start) * 1e-3
    return out


def best_run(sc: Scenario, repeat: int):
    """(best wall time [s], result) of ``repeat`` runs of ``sc``."""
    best, result = np.inf, None
    for _ in range(repeat):
        start = time.perf_counter()
        result = sc.run()
        best = min(best, time.perf_counter() - start)
    return best, result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="controller steps timed per law")
    parser.add_argument("--repeat", type=int, default=1, help="runs per 10 s scenario (best is reported)")
    parser.add_argument("--batch", type=int, default=32, help="runs in the batched figure (0 = skip)")
    parser.add_argument("--config", type=Path, default=ROOT / "config" / "paper.yaml")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.repeat < 1 or args.batch < 0:
        parser.error("--steps and --repeat must be ≥ 1, --batch ≥ 0")

    paper = load_scenario(args.config)
    rows: list[tuple[str, float, str, str]] = []  # (name, value, unit, note)

    def figure(name: str, value: float, unit: str, target: float | None = None, note: str = "") -> None:
        if target is not None:
            note = f"target ≤ {target:g} {unit}: {'met' if value <= target else 'MISSED'}" + (f"; {note}" if note else "")
        rows.append((name, value, unit, note))

    q, qd, refs = scattered_states(paper, args.steps)
    dt = paper.settings.period
    for kind in sorted(CONTROLLERS):
        ctrl = paper.replace(kind=kind).build_controller()
        us = per_call_us([lambda i=i: ctrl.step(q[i], qd[i], refs[i], dt) for i in range(args.steps)])
        figure(f"controller_step_{kind}_median", float(np.median(us)), "us", STEP_TARGET_US, f"{paper.dof} links, {args.steps} steps")
        figure(f"controller_step_{kind}_p90", float(np.percentile(us, 90)), "us")

    plant = paper.build_plant()
    x = np.concatenate([q, qd], axis=1)
    cmd = np.full((paper.dof, 2), 3.5e5)
    us = per_call_us([lambda i=i: plant.derivative(0.0, x[i], cmd) for i in range(args.steps)])
    figure("plant_derivative_median", float(np.median(us)), "us", note="4 per sampled period (RK4)")

    for kind in sorted(CONTROLLERS):
        for scheme in ("continuous", "sampled"):
            sc = paper.replace(kind=kind, scheme=scheme, rate_hz=1000.0, duration_s=10.0)
            wall, r = best_run(sc, args.repeat)
            ise = ise_deg2s(r.t, r.error)
            label = "sampled_1khz" if scheme == "sampled" else scheme
            target = RUN_TARGET_S if scheme == "sampled" else None
            figure(f"paper_10s_{label}_{kind}_wall", wall, "s", target, f"ISE {ise[0]:.2f}, {ise[1]:.2f} deg²·s")

    if args.batch:
        sc = paper.replace(scheme="sampled", rate_hz=1000.0, duration_s=10.0)
        batch_plant = Plant(sc.control.manipulator, sc.actuators, sc.disturbance, np.full(args.batch, sc.mass_factor))
        start = time.perf_counter()
        simulate(batch_plant, sc.build_controller(), sc.reference, np.broadcast_to(sc.q0, (args.batch, sc.dof)), sc.qd0, sc.settings, sc.control.limits)
        per_run = (time.perf_counter() - start) / args.batch
        figure(f"paper_10s_sampled_1khz_batch{args.batch}_per_run_wall", per_run, "s", RUN_TARGET_S, f"{sc.control.kind}, one batch of {args.batch}")

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"pam_controller / pam_sim benchmark — Python {platform.python_version()}, numpy {np.__version__}, "
          f"{os.cpu_count()} CPUs, load average {load:.2f}")
    print(f"{'figure':<48} {'value':>12} {'unit':<5} note")
    print("-" * 100)
    for name, value, unit, note in rows:
        print(f"{name:<48} {value:12.4g} {unit:<5} {note}")
    print()
    for name, value, unit, _ in rows:
        print(f"BENCH {name} {value:.6g} {unit}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
