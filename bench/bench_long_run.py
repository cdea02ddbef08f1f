#!/usr/bin/env python3
"""Long runs of config/rig.yaml: chatter and drift of the adaptive law (prints figures; never fails).

    python bench/bench_long_run.py [--offline-s 600] [--lockstep-s 300] [--config config/rig.yaml]

* offline: ``--offline-s`` s at 1 kHz through ``load_scenario(...).run()``;
* lockstep: ``--lockstep-s`` s through the ROS graph (simulator, controller, trajectory node and
  the recorder, as ``pam-arm demo`` runs them), figures from the bag: chatter from the recorded
  ``pressure_commands``, e² from ``joint_states`` against ``desired_trajectory``, γ from the
  controller's ``/diagnostics`` (1 Hz) and the loop gain T_s(k + γ/φ_c) from that γ
  (``--lockstep-s 0`` skips it; a short one, e.g. 20, checks the path).

Figures per joint over the last 100 s of each run (the last third when shorter), beside the
targets of docs/adaptation.md: max loop gain (≤ 1), mean |ΔP| per control step (≤ 3 kPa), γ
growth (≤ 10 %) and mean e² against its value over 10 s … the window's start (≤ 1.5×).
"""
from __future__ import annotations

import argparse
from pathlib import Path
import sys
import tempfile
import time

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
BENCH_TIMEOUT_S = 2400
"""What ``bench/run_all.py`` allows this script [s]: the lockstep run took 657-1,730 s on a loaded machine."""
try:
    import pam_sim  # noqa: F401
except ImportError:  # run from a checkout without installing
    sys.path[:0] = [str(ROOT / "src" / p) for p in ("pam_model", "pam_controller", "pam_sim")]

from pam_sim.metrics import window_figures  # noqa: E402
from pam_sim.scenario import load_scenario  # noqa: E402


def windows(duration_s: float) -> tuple[float, float]:
    """(start of the judged window, start of the reference window) [s]."""
    start = duration_s - min(100.0, duration_s / 3.0)
    return start, min(10.0, start / 2.0)


def emit(prefix: str, t: np.ndarray, p_cmd: np.ndarray, error: np.ndarray, gamma: np.ndarray,
         loop_gain: np.ndarray) -> None:
    """Print the BENCH lines of one run (per joint, the worst of the joints last)."""
    end = float(t[-1])
    start, ref_start = windows(end)
    late = window_figures(t, p_cmd, error, start, end, gamma, loop_gain)
    early = window_figures(t, p_cmd, error, ref_start, start)
    ratio = np.array(late["mean_e2_deg2"]) / np.array(early["mean_e2_deg2"])
    for name, values, unit in (("max_loop_gain", late["max_loop_gain"], "(target <= 1)"),
                               ("mean_abs_dp_step", late["mean_abs_dp_step_kpa"], "kPa (target <= 3)"),
                               ("gamma_growth", late["gamma_growth"], "ratio (target <= 0.10)"),
                               ("gamma_end", late["gamma_end"], "rad/s^2"),
                               ("mean_e2", late["mean_e2_deg2"], "deg^2"),
                               ("e2_vs_early", ratio.tolist(), "ratio (target <= 1.5)")):
        for j, v in enumerate(values):
            print(f"BENCH {prefix}.{name}_joint{j + 1} {v:.4g} {unit}")


def offline(config: Path, duration_s: float) -> None:
    sc = load_scenario(config).replace(duration_s=duration_s)
    start = time.perf_counter()
    r = sc.run()
    wall = time.perf_counter() - start
    prefix = f"long_run.offline_{duration_s:g}s"
    print(f"BENCH {prefix}.wall {wall:.3g} s")
    emit(prefix, r.t, r.p_cmd, r.error, r.gamma, r.loop_gain)


def lockstep(config: Path, duration_s: float) -> None:
    from pam_sim.bags.report import read_bag, signals_from_bag
    from pam_sim.graph.demo import run_graph

    sc = load_scenario(config)
    gains = sc.control.gains
    with tempfile.TemporaryDirectory(prefix="bench_long_run_") as tmp:
        bag, logs = Path(tmp) / "bag", Path(tmp)
        start = time.perf_counter()
        run_graph(sc.control.kind, config.resolve(), bag, duration_s, logs)
        wall = time.perf_counter() - start
        run = signals_from_bag(read_bag(bag), sc)
    prefix = f"long_run.lockstep_{duration_s:g}s"
    print(f"BENCH {prefix}.wall {wall:.3g} s")
    print(f"BENCH {prefix}.states {run.t.size} messages")
    loop_gain = sc.settings.period * (gains.k + run.gamma / gains.phi_c)
    emit(prefix, run.t, run.p_cmd, run.error, run.gamma, loop_gain)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--offline-s", type=float, default=600.0, help="offline run length [s] (0: skip)")
    parser.add_argument("--lockstep-s", type=float, default=300.0, help="lockstep graph run length [s] (0: skip)")
    parser.add_argument("--config", type=Path, default=ROOT / "config" / "rig.yaml")
    args = parser.parse_args()
    if args.offline_s > 0:
        offline(args.config, args.offline_s)
    if args.lockstep_s > 0:
        lockstep(args.config, args.lockstep_s)
    return 0


if __name__ == "__main__":
    sys.exit(main())
