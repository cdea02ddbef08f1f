"""``pam-arm env``: the shell lines that let a ROS tool join the nodes' graph without stalling them.

A tool (``ros2 topic echo``, ``ros2 bag record``, rviz2, robot_state_publisher) started with Fast
DDS's defaults announces shared-memory locators, and each node's first send to it can then wait
333 ms in Fast DDS's shared-memory port check, every send of that node with it
(:mod:`pam_interfaces.runtime.discovery`). Started from a shell that evaluated these lines, the tool
names pam_arm's profile and the nodes' discovery range, announces UDP only, and no node waits::

    eval "$(pam-arm env)"
    ros2 daemon stop        # a daemon started before keeps its own environment
    ros2 topic echo /joint_states
"""
from __future__ import annotations

import argparse
from collections.abc import Mapping
import shlex
import sys

from pam_interfaces.runtime.discovery import PROFILE_VARIABLES, RANGE_VARIABLE, tool_profile
from pam_sim.graph.bringup import node_environment


def tool_environment(base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Return the variables a ROS tool started from ``base`` (default ``os.environ``) needs.

    The discovery range the nodes get (``LOCALHOST`` unless ``base`` names one) and, unless
    ``base`` names a profile file of the user's (theirs wins), pam_arm's profile without a
    participant id in both of Fast DDS's profile variables.
    """
    env = node_environment(None if base is None else dict(base))
    out = {RANGE_VARIABLE: env[RANGE_VARIABLE]}
    profile = tool_profile(env)
    if profile is not None:
        out.update({name: str(profile) for name in PROFILE_VARIABLES})
    return out


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``pam-arm env`` (none)."""
    parser.epilog = 'usage in a shell: eval "$(pam-arm env)"'


def run(args: argparse.Namespace) -> int:
    """Print ``export NAME=value`` lines (shell-quoted); 0."""
    env = tool_environment()
    if not any(name in env for name in PROFILE_VARIABLES):
        print("# pam-arm env: your own Fast DDS profile file is named; it is kept", file=sys.stderr)
    for name, value in env.items():
        print(f"export {name}={shlex.quote(value)}")
    return 0
