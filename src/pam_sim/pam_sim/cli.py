"""``pam-arm``: the suite's command line.

Each sub-command lives in its own module exposing ``configure(parser)`` and ``run(args) -> int``;
:data:`COMMANDS` is the one list of them (imported lazily so that ``pam-arm paper`` does not
load rclpy and ``pam-arm up`` does not load matplotlib).
"""
from __future__ import annotations

import argparse
import importlib
import sys
from typing import Optional, Sequence

from pam_model.schema import ConfigError

#: sub-command -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "paper": ("pam_sim.studies.experiment", "run the paper's Section 5 experiment offline (no ROS)"),
    "record": ("pam_sim.graph.record_command", "record topics into a rosbag2 bag (MCAP or sqlite3)"),
    "echo": ("pam_sim.graph.echo", "print live messages of a topic (like ros2 topic echo)"),
    "env": ("pam_sim.graph.tool_env", "print the shell lines that give ROS tools (ros2, rviz2) the nodes' DDS profile"),
    "up": ("pam_sim.graph.bringup", "start the simulator, controller and trajectory nodes (ROS 2 graph)"),
    "bag": ("pam_sim.bags.command", "repair (recover) or check (verify) a rosbag2 bag"),
    "report": ("pam_sim.bags.report", "metrics and figures of recorded runs (rosbag2 bags)"),
    "demo": ("pam_sim.graph.demo", "the paper's scenario through the ROS 2 graph, recorded, reported vs Table 3"),
    "tune": ("pam_sim.studies.tune", "tune controller gains (and P0, pre-contraction) under constraints"),
    "feasibility": ("pam_sim.studies.feasibility",
                    "can the valves give the torque the trajectory needs? (exit 0 yes, 1 no)"),
    "robustness": ("pam_sim.studies.robustness", "Monte-Carlo robustness of both controllers (ISE spread, violations)"),
    "identify": ("pam_sim.identify.command",
                 "fit the muscle (bench table) or the arm (recorded run) to data; config overlay"),
    "excite": ("pam_sim.identify.excitation",
               "a multisine trajectory within the stops and torque envelope, for identify arm"),
    "move": ("pam_sim.graph.move", "send the arm a goal on joint_trajectory and wait until it is reached (exit 0/1/2)"),
    "urdf": ("pam_sim.description", "print the arm's URDF (robot description) generated from a config"),
}


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser with every sub-command's options."""
    parser = argparse.ArgumentParser(prog="pam-arm", description="PAM-actuated arm: simulation, control and tools.")
    parser.add_argument("--version", action=_Version, nargs=0,
                        help="print the version and the builds of the compiled modules")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, (module, text) in COMMANDS.items():
        p = sub.add_parser(name, help=text, description=text)
        p.set_defaults(_module=module)
        importlib.import_module(module).configure(p)
    return parser


class _Version(argparse.Action):
    """``--version``: the package version and the builds of the per-step kernel and the message layouts."""

    def __call__(self, parser, namespace, values, option_string=None):
        from importlib.metadata import version

        from pam_interfaces.layout.stamps import WIRE
        from pam_model import builds, native

        print(f"pam-arm {version('pam_sim')}; per-step kernel: {native.describe()}; "
              f"message layouts: {builds.build(WIRE)}")
        parser.exit()


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point; returns the process exit code (2 for invalid configuration)."""
    args = build_parser().parse_args(argv)
    try:
        return int(importlib.import_module(args._module).run(args) or 0)
    except ConfigError as exc:
        print(f"pam-arm {args.command}: invalid configuration: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
