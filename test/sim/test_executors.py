"""Executors of the batch runner: local processes and Dask (loopback LocalCluster only).

Same figures bit for bit whatever the executor, worker count or chunk size; a worker killed
mid-study loses and duplicates nothing; an unreachable scheduler is a one-line error (exit 2);
Ctrl-C cancels the study and stops the cluster; the default path never imports Dask.
"""
import importlib.util
import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import yaml

from pam_model.config import ConfigError, load_config
from pam_sim.cli import main
from pam_sim.scenario import scenario_from_config
from pam_sim.studies.batch import monte_carlo_draws, run_batch
from pam_sim.studies.executors import LOOPBACK, LocalExecutor, open_executor, parse_scheduler

# make setup installs it (Makefile DEPS); looked up, not imported: importing it costs every worker that
# collects this module ~0.4 s, and only the tests that start a cluster need it
if importlib.util.find_spec("distributed") is None:
    pytest.skip("distributed is not installed", allow_module_level=True)
import psutil  # noqa: E402  (a dependency of distributed)

#: Generous bound on any subprocess here [s]: a verdict, never a timing.
BOUND_S = 240


def assert_same_result(a, b):
    np.testing.assert_array_equal(a.index, b.index)
    assert set(a.metrics) == set(b.metrics)
    for key, value in a.metrics.items():
        np.testing.assert_array_equal(b[key], value, err_msg=key)


@pytest.fixture(scope="module")
def study(config_dir):
    """Return a short Monte-Carlo table (12 runs of 0.3 s) and its local, in-process result."""
    cfg = load_config(config_dir / "paper.yaml")
    sc = scenario_from_config(cfg).replace(duration_s=0.3, scheme="sampled")
    draws = monte_carlo_draws(sc, 12, seed=7)
    return sc, draws, run_batch(sc, draws, executor=LocalExecutor(1))


@pytest.fixture(scope="module")
def dask_executor():
    with open_executor("local:2") as executor:
        yield executor


def test_parse_scheduler():
    assert parse_scheduler("local") == ("local", None)
    assert parse_scheduler("local:3") == ("local", 3)
    assert parse_scheduler("tcp://10.0.0.5:8786") == ("address", None)
    assert parse_scheduler("tls://head.example.org:8786") == ("address", None)
    for bad in ("local:0", "local:x", "10.0.0.5:8786", "tcp://host", "http://host:8786", ""):
        with pytest.raises(ConfigError, match="--dask"):
            parse_scheduler(bad)


def test_bad_executor_options_are_exit_2(capsys):
    for extra in (["--dask", "localhost"], ["--dask", "local:2", "--workers", "2"], ["--workers", "0"]):
        assert main(["robustness", "--runs", "2", "--duration", "0.05", "--no-plots", *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("pam-arm robustness: invalid configuration:") and "\n" not in err


def test_local_executor_is_independent_of_workers_and_chunks(study):
    sc, draws, reference = study
    assert_same_result(reference, run_batch(sc, draws, executor=LocalExecutor(2), chunk_size=5))


class Replaying(LocalExecutor):
    """Reports chunks out of order, one of them twice (as after a re-run), or drops the last."""

    def __init__(self, drop_last=False):
        super().__init__(1)
        self.drop_last = drop_last

    def map_unordered(self, fn, base, chunks):
        results = list(super().map_unordered(fn, base, chunks))
        if self.drop_last:
            yield from results[:-1]
            return
        yield from results[::-1]
        yield results[0]


def test_chunks_reported_twice_or_out_of_order_count_once(study):
    sc, draws, reference = study
    calls = []
    result = run_batch(sc, draws, executor=Replaying(), chunk_size=5, progress=lambda done, total: calls.append(done))
    assert_same_result(reference, result)
    assert calls == [2, 7, 12]  # chunks of 2, 5, 5 runs arriving last first; the repeat is not counted
    with pytest.raises(RuntimeError, match="10 runs for a 12-run batch"):
        run_batch(sc, draws, executor=Replaying(drop_last=True), chunk_size=5)


@pytest.mark.slow
def test_dask_gives_the_local_figures_bit_for_bit(study, dask_executor):
    sc, draws, reference = study
    for chunk_size in (None, 1, 5, 12):
        result = run_batch(sc, draws, executor=dask_executor, chunk_size=chunk_size)
        assert_same_result(reference, result)
    assert result.meta["workers"] == 2


@pytest.mark.slow
def test_local_cluster_listens_on_loopback_only(dask_executor):
    client = dask_executor.client
    pids = [os.getpid(), *client.run(os.getpid).values()]  # scheduler and nannies live in this process
    listening = [c for pid in pids for c in psutil.Process(pid).net_connections(kind="inet")
                 if c.status == psutil.CONN_LISTEN]
    assert listening, "the cluster listens somewhere"
    assert {c.laddr.ip for c in listening} == {LOOPBACK}


@pytest.mark.slow
def test_worker_killed_mid_study_loses_and_duplicates_nothing(study, dask_executor):
    # runs of 3 s (tens of ms each in the compiled kernel), so that a worker is still busy when
    # the first chunk reports
    sc, draws, _ = study
    sc = sc.replace(duration_s=3.0)
    reference = run_batch(sc, draws, executor=LocalExecutor(1))
    client = dask_executor.client
    calls, killed = [], []

    def kill_a_busy_worker(done, total):
        calls.append(done)
        if killed:
            return
        busy = [address for address, keys in client.processing().items() if keys]
        if busy:
            pid = client.run(os.getpid, workers=busy[:1])[busy[0]]
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    result = run_batch(sc, draws, executor=dask_executor, chunk_size=1, progress=kill_a_busy_worker)
    assert killed, "a worker was busy when the first chunk finished"
    assert calls == list(range(1, len(draws) + 1))  # each chunk counted once, none missing
    assert_same_result(reference, result)
    # the nanny restarts it; the cluster stays whole. The scheduler may still list the killed worker for a while
    # (wait_for_workers(2) then returns at once, and a run on it fails): wait until two live workers answer.
    deadline = time.monotonic() + BOUND_S
    while len(live := set(client.run(os.getpid, on_error="ignore").values())) < 2:
        assert time.monotonic() < deadline, f"the cluster has {len(live)} live worker(s) {BOUND_S} s after the kill"
        client.wait_for_workers(2, timeout=BOUND_S)
        time.sleep(0.05)  # poll interval of the bounded wait
    assert killed[0] not in live and len(live) == 2


@pytest.mark.slow
def test_robustness_on_a_dask_cluster_matches_local_processes(tmp_path, capsys, dask_executor):
    # the module's LocalCluster (what `--dask local:2` starts, dask_executor), reached by its address
    common = ["robustness", "--runs", "6", "--duration", "0.2", "--seed", "2", "--no-plots"]
    assert main([*common, "--workers", "1", "--out", str(tmp_path / "local")]) == 0
    capsys.readouterr()
    address = dask_executor.client.scheduler.address
    assert main([*common, "--dask", address, "--out", str(tmp_path / "dask")]) == 0
    out = capsys.readouterr().out
    assert f"dask: {address}" in out and "afftsmc: 6/6 runs," in out and "runs/s" in out
    local, dask = (json.loads((tmp_path / d / "summary.json").read_text())["controllers"] for d in ("local", "dask"))
    assert local == dask


@pytest.mark.slow
def test_tune_through_a_scheduler_address_matches_local_processes(tmp_path, capsys, dask_executor):
    common = ["tune", "--duration", "0.15", "--draws", "2", "--popsize", "1", "--maxiter", "1"]
    assert main([*common, "--workers", "1", "--out", str(tmp_path / "local.yaml")]) == 0
    capsys.readouterr()
    address = dask_executor.client.scheduler.address  # a running scheduler, reached by its tcp:// address
    assert main([*common, "--dask", address, "--out", str(tmp_path / "dask.yaml")]) == 0
    out = capsys.readouterr().out
    assert f"dask: {address}" in out and "runs/s" in out
    local, dask = (yaml.safe_load((tmp_path / f).read_text()) for f in ("local.yaml", "dask.yaml"))
    assert local == dask


def test_unreachable_scheduler_is_exit_2_naming_the_address(tmp_path):
    with socket.socket() as s:  # a loopback port nobody listens on
        s.bind((LOOPBACK, 0))
        address = f"tcp://{LOOPBACK}:{s.getsockname()[1]}"
    # the CLI as installed, with the connect timeout at 1 s instead of CONNECT_TIMEOUT_S (10 s): the same path
    script = textwrap.dedent(f"""
        import sys
        from pam_sim.cli import main
        from pam_sim.studies import executors
        executors.CONNECT_TIMEOUT_S = 1.0
        sys.exit(main(["robustness", "--runs", "2", "--duration", "0.05", "--no-plots", "--out", {str(tmp_path)!r},
                       "--dask", {address!r}]))
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=BOUND_S)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and address in lines[0] and "within 1 s" in lines[0] and "Traceback" not in proc.stderr


def test_default_path_does_not_import_dask(tmp_path):
    script = textwrap.dedent(f"""
        import sys
        from pam_sim.cli import main
        assert main(["robustness", "--runs", "2", "--duration", "0.05", "--no-plots", "--out", {str(tmp_path)!r}]) == 0
        loaded = sorted(m for m in sys.modules if m.split(".")[0] in ("dask", "distributed"))
        print("DASK_MODULES", loaded)
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=BOUND_S)
    assert proc.returncode == 0, proc.stderr
    assert "DASK_MODULES []" in proc.stdout


@pytest.mark.slow
def test_ctrl_c_cancels_the_study_and_stops_the_cluster(tmp_path):
    # The condition for the SIGINT is the cluster's "dask:" line: the study starts right after it, and it is minutes
    # of work for its one worker (MAX_CHUNK-run chunks of 3 s runs, more than BOUND_S in all), so it cannot have
    # ended before the signal whatever the machine's load or the kernel's speed. It is cancelled, so its length
    # costs nothing.
    proc = subprocess.Popen(
        [sys.executable, "-m", "pam_sim.cli", "robustness", "--runs", "100000", "--duration", "3", "--no-plots",
         "--out", str(tmp_path), "--dask", "local:1"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        for line in proc.stdout:  # the cluster is up once it reports its scheduler
            if line.startswith("dask:"):
                break
        workers = psutil.Process(proc.pid).children(recursive=True)
        assert workers, "the LocalCluster runs worker processes"
        os.kill(proc.pid, signal.SIGINT)
        assert proc.wait(timeout=BOUND_S) == 130
        _, alive = psutil.wait_procs(workers, timeout=BOUND_S)
        assert not alive, f"worker processes left running: {[p.pid for p in alive]}"
        assert not (tmp_path / "summary.json").exists()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
