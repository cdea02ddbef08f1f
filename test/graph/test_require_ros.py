"""``make test`` runs with ``--require-ros``.

A ROS install that does not import fails the run instead of turning the ROS tests into
skips (the suite would otherwise pass without them).
"""
import os
from pathlib import Path
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow  # each runs pytest in a subprocess

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def broken_std_msgs(tmp_path):
    """Return a PYTHONPATH entry whose ``std_msgs`` is not found on import, like a missing or half-removed install.

    pytest.importorskip skips on ModuleNotFoundError.
    """
    (tmp_path / "std_msgs").mkdir()
    (tmp_path / "std_msgs" / "__init__.py").write_text("raise ModuleNotFoundError('std_msgs is broken')\n")
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}


def run_layout_tests(env, *options):
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *options,
                           str(REPO / "test" / "interfaces" / "test_interfaces_layout.py")],
                          env=env, capture_output=True, text=True, timeout=300, cwd=REPO)


def test_a_broken_ros_install_skips_without_the_option(broken_std_msgs):
    result = run_layout_tests(broken_std_msgs)
    # 5: nothing else ran
    assert result.returncode in (0, 5) and "1 skipped" in result.stdout, result.stdout + result.stderr


@pytest.mark.parametrize("workers", [[], ["-n", "2"]])  # under xdist the controller checks, before any worker
def test_a_broken_ros_install_fails_under_require_ros(broken_std_msgs, workers):
    result = run_layout_tests(broken_std_msgs, "--require-ros", *workers)
    assert result.returncode != 0, result.stdout + result.stderr
    assert "std_msgs is broken" in result.stderr and "--require-ros" in result.stderr, result.stderr


def test_require_ros_is_set_by_make_test():
    recipe = (REPO / "Makefile").read_text().split("\ntest:", 1)[1].split("\n\n", 1)[0]
    assert "pytest" in recipe and "--require-ros" in recipe
