"""``pam-arm env``: shell lines that give a ROS tool the nodes' discovery range and profile."""
import os
import subprocess
import sys

import pytest

from pam_interfaces.runtime.discovery import PROFILE, PROFILE_VARIABLES
from pam_sim.graph.tool_env import tool_environment

SHOW = 'eval "$({python} -m pam_sim.cli env)" && printf "%s\\n" "$ROS_AUTOMATIC_DISCOVERY_RANGE" {names}'


def evaluated(env):
    """Return (the range, each profile variable) after a shell evaluated ``pam-arm env``, and its stderr."""
    names = " ".join(f'"${name}"' for name in PROFILE_VARIABLES)
    done = subprocess.run(["bash", "-c", SHOW.format(python=sys.executable, names=names)], env=env,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return done.stdout.splitlines(), done.stderr


@pytest.fixture
def plain():
    """Return this process's environment without a profile or a discovery range."""
    return {k: v for k, v in os.environ.items() if k not in (*PROFILE_VARIABLES, "ROS_AUTOMATIC_DISCOVERY_RANGE")}


def test_a_shell_that_evaluates_it_names_the_profile_and_the_nodes_range(plain):
    lines, err = evaluated(plain)
    assert lines == ["LOCALHOST", str(PROFILE), str(PROFILE)] and err == ""


@pytest.mark.parametrize("scope", ["OFF", "LOCALHOST"])
def test_a_range_already_set_is_kept(plain, scope):
    assert tool_environment({**plain, "ROS_AUTOMATIC_DISCOVERY_RANGE": scope}) == {
        "ROS_AUTOMATIC_DISCOVERY_RANGE": scope, **{name: str(PROFILE) for name in PROFILE_VARIABLES}}


def test_a_profile_the_user_names_is_kept_and_said_so(plain):
    lines, err = evaluated({**plain, "FASTRTPS_DEFAULT_PROFILES_FILE": "/etc/my fastdds.xml"})
    assert lines == ["LOCALHOST", "/etc/my fastdds.xml", ""]
    assert err.strip() == "# pam-arm env: your own Fast DDS profile file is named; it is kept"
