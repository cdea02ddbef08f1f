"""Batch simulation: N variations of one scenario, each a whole kernel run, or advanced together through numpy.

A :class:`Draws` table holds what differs per run: gains, true mass factor, disturbance
amplitudes and phases, initial state, initial pressures P0 and pre-contraction ΔL0. Everything
else (model, controller law and its γ rule, reference, actuators, sensors, rate) comes from one
base :class:`Scenario`; the runs' controllers see what its encoders report (the pressure-sensor
noise touches no batch figure: those are of the applied pressures).
:func:`run_batch` runs the ``sampled`` scheme: where the kernel is compiled, each row as one call
of :func:`pam_model.kernel.run` with its figures drawn by :func:`pam_model.kernel.summarise`
(memory: one run's record at a time); otherwise the whole table at once through
:func:`pam_sim.simulate.sampled_steps`, streaming per-run metrics instead of storing signals
(memory O(N) whatever the duration). Results equal those of the single runs
(:meth:`Draws.scenario`) to round-off (≤ 1e-9 is tested).

Scaling out
-----------
* chunks: at most ``chunk_size`` runs are stepped together (bounds memory); a chunk is a run of
  consecutive table rows, so its result depends on those rows alone;
* executors (:mod:`pam_sim.studies.executors`): chunks run in this process, in local worker
  processes (default: one per core for batches large enough to gain) or as tasks of a Dask
  cluster (``executor=DaskExecutor(client)``); results are merged in row order, so the figures
  are bit-identical whatever the executor, worker count or chunk size;
* machines without a cluster: rows are independent, so any slice of a draw table is a valid
  batch. Build the same table everywhere (same seed) and let process i of k run
  ``draws.shard(i, k)``; results carry their table rows (``BatchResult.index``) and merge with
  :meth:`BatchResult.concatenate` (``pam-arm robustness --shard i/k --save part_i.npz`` then
  ``--merge part_*.npz``).

A run whose state leaves the muscle model's geometric range or stops being finite is retired:
flagged ``failed`` with its failure time, reset to its initial state so it cannot disturb the
batch, and its metrics set to NaN (ISE to +inf). Units: SI, pressures Pa gauge, ISE deg²·s.
"""
from __future__ import annotations

import time
from types import ModuleType
from typing import Callable, Optional

import numpy as np

from pam_controller import make_controller
from pam_controller.nominal import NominalModel
from pam_controller.sliding_mode import SlidingModeController
from pam_model import native
from pam_sim.disturbance import HarmonicDisturbance
from pam_sim.plant import Plant
from pam_sim.scenario import Scenario
from pam_sim.simulate import kernel_record, sampled_steps
from pam_sim.studies.batch_result import BatchResult, MetricStream
from pam_sim.studies.draws import Draws, monte_carlo_draws
from pam_sim.studies.executors import Executor, LocalExecutor, chunk_size_for

__all__ = ["BatchResult", "Draws", "monte_carlo_draws", "run_batch"]

#: Stretch margin kept from the muscle's geometric limits before a run is retired [-].
STRETCH_MARGIN = 5e-3
#: Chunks per parallel worker by default where runs go through the compiled kernel (a chunk costs no
#: fixed time per step there, only its transfer, ~1 ms): a worker slowed by other load then takes
#: fewer chunks instead of holding the batch up at the end.
KERNEL_CHUNKS_PER_SLOT = 8



def _retire_check(plant: Plant, x: np.ndarray, gamma: np.ndarray, window: tuple[np.ndarray, np.ndarray],
                  period: float) -> np.ndarray:
    """Flag runs (batch mask) whose state is not finite or whose joints could leave ``window`` within two samples."""
    q, qd, _ = plant.split(x)
    reach = 2.0 * period * np.abs(qd)
    inside = (q - reach > window[0]) & (q + reach < window[1])
    return ~(np.all(inside, axis=-1) & np.all(np.isfinite(x), axis=-1) & np.all(np.isfinite(gamma), axis=-1))


def _build(base: Scenario, draws: Draws) -> tuple[Plant, SlidingModeController]:
    """Build the batched plant and controller of ``draws`` (ValueError on invalid per-run values)."""
    man = base.control.manipulator.with_pre_contraction(draws.pre_contraction)
    options = {"virtual": base.control.abftsmc_virtual} if base.control.kind == "abftsmc" else {}
    controller = make_controller(base.control.kind, NominalModel(man, draws.p0), draws.gains_of(),
                                 anti_windup=base.control.anti_windup, adaptation=base.control.adaptation, **options)
    disturbance = HarmonicDisturbance(draws.amplitude, base.disturbance.frequency, draws.phase)
    return Plant(man, base.actuators, disturbance, draws.mass_factor), controller


def _simulate_chunk(base: Scenario, draws: Draws, plant: Plant, controller: SlidingModeController) -> BatchResult:
    """All runs of ``draws`` stepped together (the heart of :func:`run_batch`)."""
    start = time.perf_counter()
    man = plant.manipulator
    settings = base.settings
    x0 = plant.initial_state(draws.q0, draws.qd0, draws.p0)
    gamma0 = np.broadcast_to(controller.initial_gamma(), draws.q0.shape).copy()
    controller.gamma = gamma0.copy()
    failed = np.zeros(len(draws), dtype=bool)
    failed_at = np.full(len(draws), np.nan)
    stream = MetricStream()
    window = man.joint_window(STRETCH_MARGIN)
    with np.errstate(all="ignore"):
        for s in sampled_steps(plant, controller, base.reference, x0, settings, base.control.limits,
                               base.control.split, base.sensors.start(draws.q0, draws.qd0)):
            retire = _retire_check(plant, s.x, controller.gamma, window, settings.period)
            if retire.any():
                new = retire & ~failed
                failed |= retire
                failed_at[new] = s.t
                s.x[retire] = x0[retire]
                controller.gamma[retire] = gamma0[retire]
                s.cmd.pressures[retire] = draws.p0[retire]
            act = plant.applied(s.x, s.cmd.pressures)
            stream.add([s.t], {
                "error": s.out.error[None], "dp": s.out.dp[None], "pressure": act.pressures[None],
                "force": act.forces[None], "command": s.cmd.pressures[None], "model_force": act.model_forces[None],
                "loop_gain": s.out.loop_gain[None], "clipped": s.cmd.clipped[None],
            })
        q, qd, _ = plant.split(s.x)
    metrics = stream.result()
    metrics.update(final_q=q.copy(), final_qd=qd.copy(), final_gamma=np.array(s.out.gamma, dtype=float))
    for key, value in metrics.items():
        value[failed] = np.nan
    metrics["ise_deg2s"][failed] = np.inf
    metrics.update(failed=failed, failed_at_s=failed_at)
    return BatchResult(draws.index.copy(), metrics, {"wall_s": time.perf_counter() - start})


def _metric_shapes(n: int) -> dict[str, tuple[int, ...]]:
    """Per-run shape of every metric of a :class:`BatchResult` for n joints."""
    joint = ("ise_deg2s", "energy_abs_pas", "energy_sq", "rms_dp_pa", "max_abs_dp_pa", "max_loop_gain",
             "final_q", "final_qd", "final_gamma")
    muscle = ("min_pressure_pa", "seconds_below_zero_pressure", "min_force_n", "seconds_slack",
              "min_command_pa", "max_command_pa", "min_model_force_n")
    return {**{k: (n,) for k in joint}, **{k: (n, 2) for k in muscle}, "seconds_clipped": (), "failed_at_s": ()}


def _run_chunk(base: Scenario, draws: Draws) -> BatchResult:
    """Simulate the runs of ``draws``.

    One whole run at a time in the compiled kernel (:func:`_kernel_run`, each run's figures a row of one
    table), else (or for a run the kernel declines) all together through numpy (:func:`_numpy_chunk`).
    """
    if not native.kernel.COMPILED:
        return _numpy_chunk(base, draws)
    start = time.perf_counter()
    n = draws.dof
    table = np.empty((len(draws), native.kernel.summary_width(n) + 3 * n + 2))
    parts, first = [], 0  # rows first.. run in the kernel and not yet in parts
    for row in range(len(draws)):
        if not _kernel_run(base, draws, row, table[row]):
            parts += [_kernel_rows(draws, table, first, row, n)] if row > first else []
            parts.append(_numpy_chunk(base, draws.take(slice(row, row + 1))))
            first = row + 1
    parts += [_kernel_rows(draws, table, first, len(draws), n)] if first < len(draws) else []
    result = BatchResult.concatenate(parts)
    result.meta["wall_s"] = time.perf_counter() - start
    return result


def _kernel_run(base: Scenario, draws: Draws, row: int, out: np.ndarray) -> bool:
    """Run ``row`` of ``draws`` as one kernel call into ``out``, or return False where the kernel does not apply.

    ``out``: the run's figures (:func:`pam_model.kernel.summarise`), final q, q̇, γ, failed (1.0 or 0.0)
    and failure time [s] (:func:`_kernel_rows` reads them); through :func:`pam_sim.simulate.kernel_record`,
    retired as :func:`_simulate_chunk` does (figures NaN, ISE +inf).
    """
    sc = draws.scenario(base, row)
    plant, controller = sc.build_plant(), sc.build_controller()
    controller.gamma = controller.initial_gamma()
    settings = base.settings
    x0 = plant.initial_state(sc.q0, sc.qd0, controller.model.p0)
    ran = kernel_record(plant, controller, base.reference, x0, settings, base.control.limits, base.control.split,
                        plant.manipulator.joint_window(STRETCH_MARGIN), sensors=base.sensors)
    if ran is None:
        return False
    plant_k, record = ran
    done, n, nx = len(record), plant.n, x0.size
    if done == 0:
        return False  # retired at its initial state: the numpy chunk reports it
    width = native.kernel.summary_width(n)
    if done < settings.samples + 1:
        out[:] = np.nan
        out[:n] = np.inf  # ise_deg2s, the first figure
        out[-2:] = 1.0, done * settings.period
        return True
    native.kernel.summarise(plant_k, record, settings.period, out[:width])
    last = record[-1]
    out[width:width + 2 * n] = last[:2 * n]
    out[width + 2 * n:width + 3 * n] = last[nx + 7 * n:nx + 8 * n]
    out[-2:] = 0.0, np.nan
    return True


def _kernel_rows(draws: Draws, table: np.ndarray, lo: int, hi: int, n: int) -> BatchResult:
    """Return the result of rows lo..hi − 1 of ``draws`` from their rows of ``table`` (:func:`_kernel_run`)."""
    width = native.kernel.summary_width(n)
    metrics = _split_figures(native.kernel.FIGURES, table[lo:hi, :width], n)
    finals = table[lo:hi, width:width + 3 * n].reshape(hi - lo, 3, n)
    metrics.update(final_q=finals[:, 0].copy(), final_qd=finals[:, 1].copy(), final_gamma=finals[:, 2].copy(),
                   failed=table[lo:hi, -2] != 0.0, failed_at_s=table[lo:hi, -1].copy())
    return BatchResult(draws.index[lo:hi].copy(), metrics, {"wall_s": 0.0})


def _split_figures(figures: tuple, values: np.ndarray, n: int) -> dict[str, np.ndarray]:
    """Return the metrics (run axis first) of rows of :func:`pam_model.kernel.summarise` ``values`` (``figures``)."""
    out, at = {}, 0
    for name, size in figures:
        shape = {0: (), 1: (n,), 2: (n, 2)}[size]
        count = int(np.prod(shape))
        out[name] = values[:, at:at + count].reshape((len(values),) + shape).copy()
        at += count
    return out


def _figures(module: ModuleType, plant: object, record: np.ndarray, period: float, n: int) -> dict[str, np.ndarray]:
    """Return the metrics of one whole run (run axis of 1) from its ``module.run`` record (``module.summarise``)."""
    values = np.empty((1, module.summary_width(n)))
    module.summarise(plant, record, period, values[0])
    return _split_figures(module.FIGURES, values, n)


def _numpy_chunk(base: Scenario, draws: Draws) -> BatchResult:
    """Run :func:`_simulate_chunk`, bisecting around runs whose model evaluation raises ValueError.

    Such a run left the muscle geometry within one sample despite the retire check.
    """
    parts = _build(base, draws)
    try:
        return _simulate_chunk(base, draws, *parts)
    except ValueError:
        if len(draws) == 1:
            n = draws.dof
            metrics = {k: np.full((1,) + shape, np.nan) for k, shape in _metric_shapes(n).items()}
            metrics.update(ise_deg2s=np.full((1, n), np.inf), failed=np.ones(1, dtype=bool))
            return BatchResult(draws.index.copy(), metrics, {"wall_s": 0.0})
        half = len(draws) // 2
        return BatchResult.concatenate([_numpy_chunk(base, draws.take(slice(0, half))),
                                        _numpy_chunk(base, draws.take(slice(half, None)))])


def run_batch(
    base: Scenario,
    draws: Draws,
    *,
    chunk_size: Optional[int] = None,
    workers: Optional[int] = None,
    executor: Optional[Executor] = None,
    progress: Optional[Callable[[int, int], None]] = None,
) -> BatchResult:
    """Simulate every run of ``draws`` on ``base`` (sampled scheme) and return per-run metrics.

    Parameters
    ----------
    base : Scenario
        Shared model, controller law, reference, actuators and settings.
    draws : Draws
        Per-run values (see :class:`Draws`).
    chunk_size : int, optional
        Most runs stepped together (default: the batch split evenly over the executor's
        workers, ≤ MAX_CHUNK; in KERNEL_CHUNKS_PER_SLOT chunks per worker where the kernel is
        compiled and the executor runs several).
    workers : int, optional
        Local worker processes (default: one per core when each gets ≥ MIN_RUNS_PER_WORKER
        runs; 1 = in process); shorthand for ``executor=LocalExecutor(workers)``.
    executor : Executor, optional
        Where chunks run (:mod:`pam_sim.studies.executors`); excludes ``workers``.
    progress : callable(done_runs, total_runs), optional
        Called as chunks complete (in completion order).
    """
    if base.settings.scheme != "sampled":
        raise ValueError("batch runs use the sampled scheme; set simulation.scheme: sampled")
    total = len(draws)
    if total == 0:
        raise ValueError("an empty draw table has no runs")
    if executor is not None and workers is not None:
        raise ValueError("give workers or executor, not both")
    if chunk_size is not None and chunk_size < 1:
        raise ValueError(f"chunk_size must be ≥ 1, got {chunk_size}")
    executor = executor or LocalExecutor(workers)
    slots = executor.slots(total)
    per_slot = KERNEL_CHUNKS_PER_SLOT if native.kernel.COMPILED and slots > 1 else 1
    size = chunk_size or chunk_size_for(total, slots * per_slot)
    chunks = [draws.take(slice(i, i + size)) for i in range(0, total, size)]
    start = time.perf_counter()
    done = 0
    parts: dict[int, BatchResult] = {}
    for number, part in executor.map_unordered(_run_chunk, base, chunks):
        if number in parts:  # a chunk re-run after a worker loss and reported twice counts once
            continue
        parts[number] = part
        done += len(part)
        if progress is not None:
            progress(done, total)
    if len(parts) != len(chunks):
        lost = len(chunks) - len(parts)
        raise RuntimeError(f"executor returned {done} runs for a {total}-run batch ({lost} chunk(s) lost)")
    result = BatchResult.concatenate([parts[i] for i in range(len(chunks))])
    result.meta.update(
        runs=total, chunks=len(chunks), workers=slots, elapsed_s=time.perf_counter() - start,
        controller=base.control.kind, actuator_mode=base.actuators.mode, duration_s=base.settings.duration_s,
        rate_hz=base.settings.rate_hz,
    )
    return result
