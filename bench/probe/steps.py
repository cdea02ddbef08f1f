"""One controller period as a tree's controller node runs it, timed per call (bench_kernel.py, in-process or A/B).

Imports the project inside its functions, so a child process of another source tree
(:func:`probe.trees.alternated`) times that tree's own per-period path with this harness.
"""
from __future__ import annotations

from pathlib import Path
import time

import numpy as np

STEP_RUN = """\
import sys
sys.path.insert(0, {bench!r})
from probe.steps import controller_step_us
import numpy as np
print(float(np.median(controller_step_us(sys.argv[1], {steps}))))
"""
"""A child's median controller step [µs] on the configuration ``argv[1]`` (format with bench, steps)."""


def per_call_us(calls) -> np.ndarray:
    """Wall time of each zero-argument call [µs]."""
    out = np.empty(len(calls))
    clock = time.perf_counter_ns
    for i, call in enumerate(calls):
        start = clock()
        call()
        out[i] = (clock() - start) * 1e-3
    return out


def scattered_states(sc, count: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, list]:
    """``count`` (q [rad], q̇ [rad/s], reference) triples near the scenario ``sc``'s trajectory."""
    rng = np.random.default_rng(seed)
    times = rng.uniform(0.0, sc.settings.duration_s, count)
    refs = [sc.reference(t) for t in times]
    q = np.array([r.q for r in refs]) + rng.normal(0.0, 0.02, (count, sc.dof))
    qd = np.array([r.qd for r in refs]) + rng.normal(0.0, 0.1, (count, sc.dof))
    return q, qd, refs


def controller_step_us(config: Path | str, count: int) -> np.ndarray:
    """Per-call time [µs] of ``count`` controller periods as this tree's controller node runs them.

    On the buffers of a :class:`~pam_controller.period.ControlPeriod` with the measured floats and
    the reference sample written in; in a tree from before those buffers, ``command()`` on arrays
    (its node's call then).
    """
    from pam_sim.scenario import load_scenario

    sc = load_scenario(Path(config)).replace(duration_s=10.0, rate_hz=1000.0, scheme="sampled")
    q, qd, refs = scattered_states(sc, count)
    ctrl, dt, limits = sc.build_controller(), sc.settings.period, sc.control.limits
    try:
        from pam_controller.period import ControlPeriod
    except ImportError:
        from pam_controller.command import command

        return per_call_us([lambda i=i: command(ctrl, q[i], qd[i], refs[i], dt, limits) for i in range(count)])
    period = ControlPeriod(ctrl, dt, limits, sc.control.split)
    measured = np.concatenate((q, qd), axis=1).tolist()  # the node reads floats from the state's bytes
    rows = [np.concatenate(ref) for ref in refs]  # a trajectory buffer's rows (q, q̇, q̈)
    reference = period.reference

    def node_step(i: int) -> None:
        period.measured(measured[i])
        reference[:] = rows[i]  # as the node's buffer lookup copies an exact point into it
        period()

    return per_call_us([lambda i=i: node_step(i) for i in range(count)])
