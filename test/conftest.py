"""Session-wide test set-up.

The environment is fixed at import time, before any test module can import rclpy:
DDS discovery stays on loopback (HARD RULE) and each pytest process gets its own
ROS_DOMAIN_ID, so concurrent sessions on one machine don't see each other's nodes; one BLAS thread.
Hypothesis runs without its per-example deadline (see below). Under ``--require-ros``
(``make test``) ROS 2 Python packages that do not import are an error, not skipped tests.
Subprocesses (nodes, colcon builds) inherit os.environ. `make test` collects
src/*/test in the same process, so they get this environment too (not the fixtures).
"""
import importlib
import os
from pathlib import Path
import signal

from hypothesis import Phase, settings
import pytest

from pam_interfaces.runtime.discovery import use_discovery_profile

# No per-example deadline: hypothesis' default 200 ms fails a correct example on a loaded
# machine (a test's verdict must not depend on the load); the example counts stay per test.
settings.register_profile("pam_arm", deadline=None)
# make mutation: one run per mutant, and a mutant's verdict is its first failing example (no
# shrinking, which on a mutant that fails everywhere costs minutes; no example database, which
# would carry one mutant's failures into the next)
settings.register_profile("mutation", deadline=None, max_examples=20, database=None,
                          phases=(Phase.explicit, Phase.generate))
settings.load_profile("pam_arm")

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# One BLAS thread unless one asks otherwise: the tests' arrays are small, and at every process start (each
# xdist worker, CLI and node a test starts) OpenBLAS's helper threads spin about 0.1 s of CPU beside it.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
use_discovery_profile(claim_id=False)  # the nodes' profile for the test processes' own contexts (several at once)

# A suite started in the background of a non-interactive shell (a CI step, `cmd &`) inherits
# SIGINT ignored, and so would every process it starts (an ignored signal survives exec): the
# tests that Ctrl-C a CLI would see their SIGINT ignored and the CLI run to its end. Give the
# children what a terminal's foreground job has.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
for _var in ("ROS_STATIC_PEERS", "ROS_DISCOVERY_SERVER"):  # both reach past loopback
    os.environ.pop(_var, None)


def _domain_id():
    override = os.environ.get("PAM_TEST_DOMAIN_ID")
    if override is None:
        return 1 + os.getpid() % 100  # 1..100, never the default domain 0
    domain = int(override)
    if not 0 <= domain <= 101:
        raise ValueError(f"PAM_TEST_DOMAIN_ID={override!r} is outside 0..101")
    return domain


os.environ["ROS_DOMAIN_ID"] = str(_domain_id())

REPO_ROOT = Path(__file__).resolve().parent.parent

ROS_MODULES = ("rclpy", "rclpy.executors", "builtin_interfaces.msg", "std_msgs.msg", "sensor_msgs.msg",
               "trajectory_msgs.msg", "diagnostic_msgs.msg", "rosgraph_msgs.msg", "std_srvs.srv",
               "rcl_interfaces.msg")
"""What the ROS tests import. Without them those tests skip, unless ``--require-ros``."""

EXTRA_MODULES = ("pymodbus", "serial", "distributed", "yourdfpy")
"""The optional extras ``make setup`` installs (valve backends, Dask) whose tests skip without
them; under ``--require-ros`` a missing one is an install step gone missing, so an error too."""


def pytest_addoption(parser):
    parser.addoption("--require-ros", action="store_true",
                     help="fail at once if rclpy, a message package or an installed extra does not import "
                          "(make test sets it), instead of skipping the tests that need them")


def pytest_configure(config):
    # a pytest-xdist worker skips the check: its controller made it before starting the workers (importing the
    # extras costs a worker about 1.5 s, yourdfpy's trimesh most of it)
    if not config.getoption("--require-ros", default=False) or hasattr(config, "workerinput"):
        return
    broken = []
    for name in ROS_MODULES + EXTRA_MODULES:
        try:
            importlib.import_module(name)
        except Exception as exc:  # a broken install raises more than ImportError
            broken.append(f"{name} ({type(exc).__name__}: {exc})")
    if broken:
        raise pytest.UsageError('--require-ros: packages that make setup installs do not import, so their tests '
                                f'would be skipped: {"; ".join(broken)}')


GRAPH_DIR = Path(__file__).resolve().parent / "graph"


ROS_GROUP = "ros"
"""The pytest-xdist group of every test that may open a DDS participant: one worker runs them all."""


_NAMES_RCLPY: dict[Path, bool] = {}


def _uses_dds(item):
    """Whether ``item`` is marked ``ros`` or its module names rclpy (a context, a node, a fixture)."""
    if item.get_closest_marker("ros") is not None:
        return True
    path = Path(str(item.path))
    if path not in _NAMES_RCLPY:
        _NAMES_RCLPY[path] = "rclpy" in path.read_text(encoding="utf-8")
    return _NAMES_RCLPY[path]


def _shares_a_module_fixture(item):
    """Whether ``item`` uses a module- or class-scoped fixture (computed once per process that runs the module)."""
    info = getattr(item, "_fixtureinfo", None)
    return info is not None and any(defs[-1].scope in ("module", "class") for defs in info.name2fixturedefs.values())


def pytest_collection_modifyitems(config, items):
    """Every test under test/graph starts ROS processes.

    Mark it ``graph``, so that ``pytest -m 'not graph'`` runs the in-process
    suite alone. Under pytest-xdist (``-n 2 --dist loadgroup``) the tests that may open a DDS
    participant share one worker (:data:`ROS_GROUP`): every worker has the same ROS_DOMAIN_ID,
    and two processes' nodes in one domain would see each other. The other tests of a module with a
    module-scoped fixture (an offline run, a LocalCluster) share one worker too, so that the fixture is
    computed once, not once per worker. One group per test: xdist joins several into a new name.
    """
    for item in items:
        if GRAPH_DIR in Path(str(item.path)).parents:
            item.add_marker(pytest.mark.graph)
        if _uses_dds(item):
            item.add_marker(pytest.mark.xdist_group(ROS_GROUP))
        elif _shares_a_module_fixture(item):
            item.add_marker(pytest.mark.xdist_group(f"module {item.path.relative_to(REPO_ROOT)}"))


@pytest.fixture(scope="session")
def repo_root():
    return REPO_ROOT


@pytest.fixture(scope="session")
def config_dir(repo_root):
    return repo_root / "config"


@pytest.fixture(scope="session")
def fifo_permitted():
    """Whether a child of this session may take SCHED_FIFO priority 50.

    Root with CAP_SYS_NICE, or ``ulimit -r`` >= 50; asked of the kernel directly rather than through the
    product.
    """
    import subprocess
    import sys
    probe = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))"
    return subprocess.run([sys.executable, "-c", probe], capture_output=True, timeout=60).returncode == 0
