"""The real ROS 2 command-line tools for the graph tests: one build and install per test session.

ros2cli (jazzy) is not on PyPI: its source archives sit in ``../shared/ros2cli`` beside the
repository (or ``$PAM_ROS2CLI_DIR``). The :func:`ros2` fixture builds ``src/`` with colcon and
installs ros2cli with ``pip --target`` into the session's temporary directory, never into the
project's environment; where the archives are absent (a fresh clone) it skips with that reason.
"""
import os
from pathlib import Path
import subprocess
import sys
import tarfile
import time

import pytest

from pam_interfaces.runtime.discovery import PROFILE_VARIABLES

REPO = Path(__file__).resolve().parents[2]
ARCHIVES = Path(os.environ.get("PAM_ROS2CLI_DIR", REPO.parent / "shared" / "ros2cli"))
MISSING = (f"ros2cli archives not found in {ARCHIVES} (set PAM_ROS2CLI_DIR): the real ROS 2 CLI is not on PyPI"
           if not (ARCHIVES / "ros2cli-jazzy.tar.gz").is_file() else "")
"""Why the ros2cli tests skip here ("" where the archives are present)."""
ROS2CLI_PACKAGES = ["ros2cli", "ros2pkg", "ros2run", "ros2topic", "ros2node", "ros2param", "ros2service",
                    "ros2interface"]
RUNTIME_DEPS = ["psutil", "importlib-metadata", "importlib-resources"]
"""ros2cli's requirements that the project's environment lacks (the others: argcomplete, packaging,
pyyaml, catkin_pkg, empy come with colcon and rclpy)."""
SITE = Path("lib", f"python{sys.version_info.major}.{sys.version_info.minor}", "site-packages")
ATTEMPT_S = 20.0
"""Time limit [s] of one ros2 command; discovery may need a retry."""
RETRY_LIMIT_S = 90.0
"""Total time [s] a command is retried until discovery has completed."""


@pytest.fixture(scope="session")
def ros2(tmp_path_factory):
    """Return a function running ``ros2 ARGS`` in the built workspace's environment -> CompletedProcess.

    ``environ`` replaces the profile variables of the test process's environment (a tool's own
    environment, e.g. ``pam-arm env``'s); ``popen=True`` returns the running process instead.
    """
    if MISSING:
        pytest.skip(MISSING)
    tmp = tmp_path_factory.mktemp("ros2cli")
    colcon = Path(sys.executable).parent / "colcon"
    built = subprocess.run([colcon, "--log-base", tmp / "log", "build", "--base-paths", REPO / "src",
                            "--build-base", tmp / "build", "--install-base", tmp / "install", "--merge-install"],
                           capture_output=True, text=True, timeout=900)
    assert built.returncode == 0, built.stdout[-3000:] + built.stderr[-3000:]
    assert (tmp / "install" / "share" / "pam_model" / "config" / "paper.yaml").is_file()
    sources = tmp / "sources"
    for name in ("ros2cli-jazzy.tar.gz", "rosidl_runtime_py-jazzy.tar.gz"):
        with tarfile.open(ARCHIVES / name) as archive:
            archive.extractall(sources, filter="data")
    tools, target = tmp / "buildtools", tmp / "ros2cli"
    pip = [sys.executable, "-m", "pip", "install", "-q", "--disable-pip-version-check"]
    for cmd, env in (
        ([*pip, "--target", tools, "wheel"], None),
        ([*pip, "--target", target, *RUNTIME_DEPS], None),
        ([*pip, "--target", target, "--no-deps", "--no-build-isolation", sources / "rosidl_runtime_py",
          *(sources / "ros2cli" / p for p in ROS2CLI_PACKAGES)], {**os.environ, "PYTHONPATH": str(tools)}),
    ):
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
        assert done.returncode == 0, done.stderr[-3000:]
    env = dict(os.environ)
    env.update(AMENT_PREFIX_PATH=f"{tmp / 'install'}{os.pathsep}{sys.prefix}",
               PYTHONPATH=f"{target}{os.pathsep}{tmp / 'install' / SITE}",
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("ROS_STATIC_PEERS", None)
    runner = [sys.executable, "-c", "import sys; from ros2cli.cli import main; sys.exit(main())"]

    def run(*args, timeout=ATTEMPT_S, popen=False, environ=None):
        cmd = [*runner, *map(str, args)]
        tool_env = env if environ is None else {
            **{k: v for k, v in env.items() if k not in PROFILE_VARIABLES}, **environ}
        if popen:
            return subprocess.Popen(cmd, env=tool_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                    start_new_session=True)
        try:
            return subprocess.run(cmd, env=tool_env, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired as exc:
            return subprocess.CompletedProcess(cmd, -1, exc.stdout or "", f"timed out after {timeout} s")

    shown = run("interface", "show", "std_srvs/srv/Trigger")
    assert shown.returncode == 0 and "bool success" in shown.stdout, shown.stderr
    yield run
    run("daemon", "stop")


def retry(ros2, *args, ok=lambda r: r.returncode == 0):
    """Run until ``ok`` or :data:`RETRY_LIMIT_S` (discovery can take seconds on a loaded machine); the last result."""
    deadline = time.monotonic() + RETRY_LIMIT_S
    while True:
        result = ros2(*args)
        if ok(result) or time.monotonic() > deadline:
            return result
        time.sleep(1.0)
