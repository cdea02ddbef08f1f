#!/usr/bin/env python3
"""Cost of the constrained pressure allocation per control step, beside the symmetric split.

    python bench/bench_allocation.py [--calls 20000]

On config/rig.yaml's arm at angles scattered over its trajectory, median µs per call of

* ``allocation.symmetric``: ``muscle_pressures`` (P0 ± ΔP clipped, the paper's split);
* ``allocation.constrained_step``: ``allocate('constrained', ...)`` on the (n,) ΔP of one step,
  arrays in and out, Γ and E_p given (the controller step has them already, memoised);
* ``allocation.constrained_kernel``: the per-step kernel's split (``pam_model.kernel.Split``,
  what one arm's controller period runs), Γ and E_p left by the kernel law at the same angle;

and the ratio of each constrained form to the symmetric split measured in the same run; then the
whole controller period ``pam_controller.command.command`` (law, split, γ update, as the node
and the offline loop run it) with each split (``allocation.command_*``) and their ratio. Target: the
constrained split costs the controller period at most half again the symmetric split's period
(``command_constrained_vs_symmetric`` ≤ 1.5), so that a rig keeps the per-step budget of the
paper's loop within that factor. Prints
``BENCH name value unit`` lines (bench/README.md); never fails on timing.
"""
from __future__ import annotations

import argparse
from pathlib import Path
import sys

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
try:
    import pam_sim  # noqa: F401
except ImportError:  # run from a checkout without installing
    sys.path[:0] = [str(ROOT / "src" / p) for p in ("pam_model", "pam_controller", "pam_sim")]

from pam_controller.allocation import PressureSplit, allocate  # noqa: E402
from pam_controller.command import command  # noqa: E402
from pam_controller.valves import muscle_pressures  # noqa: E402
from pam_sim.scenario import load_scenario  # noqa: E402
from probe.steps import per_call_us  # noqa: E402  (bench/ is the script's directory)

RATIO_TARGET = 1.5


def median_us(calls) -> float:
    """Median wall time of the zero-argument calls [µs]."""
    return float(np.median(per_call_us(calls)))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=20000, help="calls timed per form")
    parser.add_argument("--config", type=Path, default=ROOT / "config" / "rig.yaml")
    args = parser.parse_args(argv)
    if args.calls < 1:
        parser.error("--calls must be ≥ 1")
    sc = load_scenario(args.config)
    man, limits, p0 = sc.control.manipulator, sc.control.limits, sc.control.p0
    rng = np.random.default_rng(0)
    times = rng.uniform(0.0, sc.settings.duration_s, args.calls)
    q = np.array([sc.reference(t).q for t in times])
    dp = rng.normal(0.0, 2e5, q.shape)
    terms = [tuple(np.array(a) for a in man.gain_and_offset(qi)) for qi in q]
    spool = man.spool_radii
    sym = median_us([lambda i=i: muscle_pressures(dp[i], p0, limits) for i in range(args.calls)])
    con = median_us([lambda i=i: allocate("constrained", dp[i], p0, limits, *terms[i],
                                          spool) for i in range(args.calls)])
    law = sc.build_controller().native_law()
    split_k = sc.control.split.in_kernel(limits)
    law.output(np.concatenate([q[0], np.zeros_like(q[0])]), np.zeros(3 * sc.dof), np.zeros(sc.dof), 0.0)

    def scalar(i: int) -> None:
        split_k.pressures(law, dp[i])

    sca = median_us([lambda i=i: scalar(i) for i in range(args.calls)])
    refs = [sc.reference(t) for t in times]
    qd = np.array([r.qd for r in refs]) + rng.normal(0.0, 0.1, q.shape)
    period = {}
    for split in (PressureSplit("symmetric"), sc.control.split):
        ctrl = sc.build_controller()
        period[split.kind] = median_us([lambda i=i, c=ctrl, s=split: command(c, q[i], qd[i], refs[i],
                                                                             sc.settings.period, limits, s)
                                        for i in range(args.calls)])
    rows = [("allocation.symmetric", sym, "us/call"), ("allocation.constrained_step", con, "us/call"),
            ("allocation.constrained_kernel", sca, "us/call"),
            ("allocation.constrained_step_vs_symmetric", con / sym, "ratio"),
            ("allocation.constrained_kernel_vs_symmetric", sca / sym, "ratio"),
            ("allocation.command_symmetric", period["symmetric"], "us/step"),
            (f"allocation.command_{sc.control.split.kind}", period[sc.control.split.kind], "us/step"),
            (f"allocation.command_{sc.control.split.kind}_vs_symmetric",
             period[sc.control.split.kind] / period["symmetric"],
             "ratio")]
    ratio = period[sc.control.split.kind] / period["symmetric"]
    print(f"{sc.dof} joints, {args.calls} calls per form; target: controller period with the {sc.control.split.kind} "
          f"split ≤ {RATIO_TARGET:g}× the symmetric one ({'met' if ratio <= RATIO_TARGET else 'MISSED'})")
    for name, value, unit in rows:
        print(f"BENCH {name} {value:.4g} {unit}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
