"""``pam-arm feasibility``: whether real valves can give the torque a trajectory needs.

Before any controller runs: along the desired trajectory q_d(t), q̇_d(t), q̈_d(t) of a
configuration, the torque the **true** arm needs (inverse dynamics with the plant's masses,
τ = M(q_d) q̈_d + C(q_d, q̇_d) q̇_d + G(q_d)), widened by the disturbance bound |τ_d,i| ≤ A_i to
the band [τ − A, τ + A], is compared with the torque envelope of the muscles at q_d
(:func:`pam_model.envelope.torque_envelope`: pressures in the valve range, muscles that cannot
push). Margin m_i(t) = min(τ_max − (τ + A), (τ − A) − τ_min) [N·m]; m < 0 means no pressure pair
in range gives the torque, whatever the controller. The valve range is the controller's
``p_min_pa``/``p_max_pa`` or, where unset, [0, ``plant.p_max_pa``] (what the ROS graph applies).

It is a necessary condition only: it ignores the pressure lag and the feedback a controller
adds on top of the feed-forward, and it assumes the trajectory is followed exactly.

Prints per joint the worst margin, where and when it occurs, and the fraction of the run that is
infeasible; writes ``feasibility.png`` and ``feasibility.json`` to ``--out``. Exit status: 0
feasible, 1 not, 2 invalid input.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from pam_interfaces.runtime.config_file import default_config_path
from pam_model.envelope import TorqueEnvelope, torque_envelope
from pam_model.schema import ConfigError
from pam_sim.reference import reference_path
from pam_sim.scenario import Scenario, load_scenario


class Feasibility(NamedTuple):
    """Needed torque against the envelope along the trajectory, time-major (K, n)."""

    t: np.ndarray
    q: np.ndarray
    needed: np.ndarray
    """Torque the true arm needs on q_d without disturbance [N·m]."""
    bound: np.ndarray
    """(n,) disturbance bound A [N·m]."""
    envelope: TorqueEnvelope
    margin: np.ndarray
    p_range: tuple[float, float]

    @property
    def feasible(self) -> bool:
        """Every joint's band inside its envelope over the whole run."""
        return bool(np.all(self.margin >= 0.0))


def feasibility(scenario: Scenario) -> Feasibility:
    """Run the check of the module docstring over the scenario's run, at its control rate.

    Raises
    ------
    ValueError
        If the trajectory takes a muscle outside the range where its geometry exists.
    """
    settings = scenario.settings
    t = np.arange(settings.samples + 1) * settings.period
    q, qd, qdd = reference_path(scenario.reference, t)
    man = scenario.control.manipulator
    arm = man.arm.scaled(scenario.mass_factor)
    mass, bias = arm.mass_matrix(q), arm.coriolis(q, qd) + arm.gravity_torque(q)
    needed = np.einsum("kij,kj->ki", mass, qdd) + bias
    bound = np.abs(np.asarray(scenario.disturbance.amplitude, dtype=float)) * np.ones(scenario.dof)
    p_min, p_max = scenario.valve_range
    env = torque_envelope(man, q, p_min, p_max)
    return Feasibility(t, q, needed, bound, env, env.margin(needed - bound, needed + bound), (p_min, p_max))


def summary_lines(f: Feasibility) -> list[str]:
    """One line per joint and a verdict with the reason at the worst point."""
    lines = []
    dt = f.t[1] - f.t[0] if len(f.t) > 1 else 1.0
    for j in range(f.q.shape[1]):
        k = int(np.argmin(f.margin[:, j]))
        top = (f.envelope.tau_max[k, j] - (f.needed[k, j] + f.bound[j])
               <= f.needed[k, j] - f.bound[j] - f.envelope.tau_min[k, j])
        frac = float(np.mean(f.margin[:, j] < 0.0))
        side = "above τ_max" if top else "below τ_min"
        lines.append(
            f"joint {j + 1}: worst margin {f.margin[k, j]:+.3f} N·m at t = {f.t[k]:.3f} s, q_d = {f.q[k, j]:+.3f} rad "
            f"(needs {f.needed[k, j]:+.3f} ± {f.bound[j]:.3f} N·m, envelope [{f.envelope.tau_min[k, j]:+.3f}, "
            f"{f.envelope.tau_max[k, j]:+.3f}] N·m; nearest limit {side}); infeasible {100 * frac:.1f} % of the run "
            f"({frac * len(f.t) * dt:.2f} s)")
        if f.margin[k, j] < 0.0:
            muscle = 0 if top else 1  # the muscle that must pull harder
            name = ("right", "left")[muscle]
            p_slack = f.envelope.slack_pressure[k, j, muscle]
            reason = (f"the {name} muscle needs {p_slack / 1e3:.0f} kPa just to pull "
                      f"(supply {f.p_range[1] / 1e3:.0f} kPa)"
                      if not f.envelope.taut[k, j, muscle] else
                      f"even at {f.p_range[1] / 1e3:.0f} kPa the {name} muscle against a slack antagonist gives too "
                      "little")
            lines.append(f"  why: at q_d = {f.q[k, j]:+.3f} rad {reason}")
    verdict = "FEASIBLE" if f.feasible else "NOT FEASIBLE"
    lines.append(f"{verdict}: valve range [{f.p_range[0] / 1e3:g}, {f.p_range[1] / 1e3:g}] kPa, true masses, "
                 f"disturbance bound {' / '.join(f'{a:g}' for a in f.bound)} N·m")
    return lines


def plot(f: Feasibility, path: Path) -> Path:
    """Needed torque band inside the envelope band, one panel per joint."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = f.q.shape[1]
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.6 * n), sharex=True, squeeze=False)
    for j, ax in enumerate(axes[:, 0]):
        ax.fill_between(f.t, f.envelope.tau_min[:, j], f.envelope.tau_max[:, j], color="tab:green", alpha=0.25,
                        label="envelope τ_min … τ_max")
        ax.fill_between(f.t, f.needed[:, j] - f.bound[j], f.needed[:, j] + f.bound[j], color="tab:blue", alpha=0.4,
                        label="needed ± disturbance bound")
        bad = f.margin[:, j] < 0.0
        if bad.any():
            ax.plot(f.t[bad], f.needed[bad, j], "r.", ms=2, label="infeasible")
        ax.set_ylabel(f"τ{j + 1} [N·m]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(f"Torque feasibility, valves [{f.p_range[0] / 1e3:g}, {f.p_range[1] / 1e3:g}] kPa")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``pam-arm feasibility``."""
    parser.add_argument("--config", type=Path, default=None, help="scenario YAML (default: config/paper.yaml)")
    parser.add_argument("--out", type=Path, default=None,
                        help="directory for feasibility.png and .json (default: none)")


def run(args: argparse.Namespace) -> int:
    """Print the check; 0 feasible, 1 not (2 for invalid input, via the CLI)."""
    path = args.config or default_config_path()
    scenario = load_scenario(path)
    print(f"pam-arm feasibility: {path}")
    try:
        f = feasibility(scenario)
    except ValueError as exc:  # geometry does not exist along q_d
        print(f"NOT FEASIBLE: the trajectory leaves the muscles' geometric range ({exc})")
        return 1
    lines = summary_lines(f)
    print("\n".join(lines))
    if args.out is not None:
        try:
            args.out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"--out {args.out}: {exc}") from None
        record: dict[str, Any] = {
            "config": str(path), "feasible": f.feasible, "p_range_pa": list(f.p_range), "bound_nm": f.bound.tolist(),
            "worst_margin_nm": f.margin.min(axis=0).tolist(),
            "worst_t_s": f.t[np.argmin(f.margin, axis=0)].tolist(),
            "infeasible_fraction": np.mean(f.margin < 0.0, axis=0).tolist(), "summary": lines,
        }
        (args.out / "feasibility.json").write_text(json.dumps(record, indent=1))
        print(f"plot: {plot(f, args.out / 'feasibility.png')}")
    return 0 if f.feasible else 1
