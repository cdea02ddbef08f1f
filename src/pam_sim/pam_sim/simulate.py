"""Closed-loop simulation of a controller on the plant, continuous-time or sampled-data.

``continuous``  the control law runs inside the ODE (γ is part of the state), integrated by
                scipy (LSODA by default: the boundary layer makes the loop stiff, with
                eigenvalues near −γ/φ_c ≈ −2000 /s, so the stiff switch is ~4× faster than
                DOP853 at equal accuracy; rtol 1e-6 gives the ISE of rtol 1e-8 to 7 digits
                on the paper scenario); signals are sampled at ``rate_hz`` for metrics.
``sampled``     the controller runs every 1/rate_hz s, its pressure command is held (ZOH) and
                the plant is integrated between samples by ``substeps`` classical RK4 steps:
                :func:`pam_controller.command.command` on what the sensors report
                (:mod:`pam_sim.sensors`) then :meth:`pam_sim.plant.Plant.hold`, the same calls
                the controller and simulator nodes make. One arm runs the whole loop in the
                per-step kernel (:func:`pam_model.kernel.run`, the same functions those calls
                reach, the encoders included), a batch sample by sample through numpy.

Both accept batched plants/controllers (leading axes on q0); signals are stored time-major.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
import functools
import time
from types import ModuleType
from typing import Any, Callable, Iterator, NamedTuple, Optional

import numpy as np

from pam_controller.allocation import PressureSplit
from pam_controller.command import SYMMETRIC, Command, command, evaluate
from pam_controller.sliding_mode import ControlOutput, Reference, SlidingModeController
from pam_controller.valves import PressureLimits
from pam_model import native
from pam_sim.plant import Plant
from pam_sim.reference import ReferenceTrajectory, Sinusoid, reference_path
from pam_sim.sensors import Sensors, SensorState

SCHEMES = ("continuous", "sampled")
ODE_METHODS = ("LSODA", "DOP853", "RK45", "Radau", "BDF")


@dataclass(frozen=True)
class SimSettings:
    """How to integrate: ``duration_s`` [s], ``scheme``, control/output ``rate_hz`` and solver settings.

    RK4 ``substeps`` per sample (sampled), and the scipy ``method`` with ``rtol``/``atol``
    (continuous).
    """

    duration_s: float = 10.0
    scheme: str = "sampled"
    rate_hz: float = 1000.0
    substeps: int = 1
    method: str = "LSODA"
    rtol: float = 1e-6
    atol: float = 1e-8

    def __post_init__(self) -> None:
        if self.scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {SCHEMES}, got {self.scheme!r}")
        if not (np.isfinite(self.duration_s) and self.duration_s > 0):
            raise ValueError(f"duration_s must be > 0, got {self.duration_s!r}")
        if not (np.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"rate_hz must be > 0, got {self.rate_hz!r}")
        if self.method not in ODE_METHODS:
            raise ValueError(f"method must be one of {ODE_METHODS}, got {self.method!r}")
        number = isinstance(self.substeps, (int, float, np.integer, np.floating))
        if not (number and float(self.substeps).is_integer() and self.substeps >= 1):
            raise ValueError(f"substeps must be a whole number ≥ 1, got {self.substeps!r}")
        object.__setattr__(self, "substeps", int(self.substeps))  # 2.0 → 2: rk4 loops over range(substeps)
        for name in ("rtol", "atol"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")

    @property
    def period(self) -> float:
        """Sample period T_s [s]."""
        return 1.0 / self.rate_hz

    @property
    def samples(self) -> int:
        """Number of control periods in the run."""
        return int(round(self.duration_s * self.rate_hz))


@dataclass
class SimResult:
    """Signals of one (or a batch of) closed-loop run(s), time-major: shape (K, ..., n[, 2])."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    error: np.ndarray
    surface: np.ndarray
    gamma: np.ndarray
    dp: np.ndarray
    p_cmd: np.ndarray
    clipped: np.ndarray
    saturation: np.ndarray
    """(K, ..., n) sign of the torque the command could not give (+1 less than asked, −1 more, 0 none)."""
    p_applied: np.ndarray
    force: np.ndarray
    model_force: np.ndarray
    loop_gain: np.ndarray
    q_measured: np.ndarray
    """(K, ..., n) joint angles the sensors reported [rad] (= q with exact sensors)."""
    qd_measured: np.ndarray
    """(K, ..., n) joint velocities the sensors reported [rad/s] (= qd with exact sensors)."""
    p_measured: np.ndarray
    """(K, ..., n, 2) muscle pressures the sensors reported [Pa] (= p_applied with exact sensors)."""
    meta: dict[str, Any] = field(default_factory=dict)

    def select(self, index: int) -> "SimResult":
        """Run ``index`` of a batched result (batch axis 1), with its own copy of ``meta``."""
        arrays = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("t", "meta")}
        return SimResult(t=self.t, **{k: v[:, index] for k, v in arrays.items()}, meta=dict(self.meta))


class Sample(NamedTuple):
    """One control period of the sampled scheme.

    Index i, time t [s], state x at t, the measured (q, q̇) the controller saw, reference,
    controller output and the command held over [t, t + T_s).
    """

    i: int
    t: float
    x: np.ndarray
    measured: tuple[np.ndarray, np.ndarray]
    ref: Reference
    out: ControlOutput
    cmd: Command


def sampled_steps(
    plant: Plant, controller: SlidingModeController, reference: ReferenceTrajectory, x0: np.ndarray,
    settings: SimSettings, limits: PressureLimits = PressureLimits(), split: PressureSplit = SYMMETRIC,
    sensors: Optional[SensorState] = None,
) -> Iterator[Sample]:
    """Run the ``sampled`` scheme one period at a time, from state x0 and the controller's current γ.

    ``split`` turns ΔP into muscle pressures (:mod:`pam_controller.allocation`); the controller
    sees what ``sensors`` report (default: the true state).

    Each sample is yielded before the plant is advanced over its hold, so a consumer may edit
    ``sample.x``, ``sample.cmd.pressures`` and ``controller.gamma`` in place (the batch runner
    retires diverged runs that way); untouched, the loop is exactly :func:`simulate`'s.
    """
    dt = settings.period
    k = settings.samples + 1
    n = plant.n
    x = x0
    for i in range(k):
        t = i * dt
        ref = reference(t)
        q, qd = x[..., :n], x[..., n:2 * n]
        if sensors is not None:
            q, qd = sensors.joints(q, qd, dt)
        cmd = command(controller, q, qd, ref, dt, limits, split)
        yield Sample(i, t, x, (q, qd), ref, cmd.output, cmd)
        if i + 1 < k:
            x = plant.hold(x, t, cmd.pressures, dt, settings.substeps)


_SIGNALS = ("t", "x", "q_ref", "qd_ref", "error", "surface", "gamma", "dp", "p_cmd", "clipped", "saturation",
            "loop_gain", "q_measured", "qd_measured")
#: Output samples of a continuous run whose law outputs are evaluated in one numpy call.
_CHUNK = 512


def _fields(t: Any, x: np.ndarray, ref: Reference, cmd: Command,
            measured: tuple[np.ndarray, np.ndarray]) -> tuple[Any, ...]:
    """Return the recorded values of one sample (or one time-major chunk), in :data:`_SIGNALS` order."""
    out = cmd.output
    return (t, x, ref.q, ref.qd, out.error, out.surface, out.gamma, out.dp, cmd.pressures, cmd.clipped, cmd.saturation,
            out.loop_gain, *measured)


def _signals(plant: Plant, data: dict[str, np.ndarray], sensors: SensorState) -> dict[str, np.ndarray]:
    """SimResult fields from time-major recordings.

    What the plant applied (and its pressure sensors report: one draw per period, in time order) is
    evaluated once over all samples (the numpy path broadcasts over the time axis).
    """
    x = data.pop("x")
    q, qd, _ = plant.split(x)
    act = plant.applied(x, data["p_cmd"])
    data["p_measured"] = sensors.pressures(act.pressures)
    for name in ("q_ref", "qd_ref"):  # (K, n) against q of (K, ..., n)
        data[name] = np.broadcast_to(_time_major(data[name], q.ndim), q.shape).copy()
    data.update(q=q, qd=qd, p_applied=act.pressures, force=act.forces, model_force=act.model_forces)
    data["t"] = np.asarray(data["t"], dtype=np.float64)
    data["loop_gain"] = np.ascontiguousarray(data["loop_gain"])
    return data


def _time_major(values: np.ndarray, ndim: int) -> np.ndarray:
    """(K, n) reference samples with axes inserted to broadcast against (K, ..., n) of ``ndim`` axes."""
    return values.reshape(values.shape[:1] + (1,) * (ndim - values.ndim) + values.shape[1:])


def simulate(
    plant: Plant,
    controller: SlidingModeController,
    reference: ReferenceTrajectory,
    q0: np.ndarray,
    qd0: np.ndarray | float = 0.0,
    settings: SimSettings = SimSettings(),
    limits: PressureLimits = PressureLimits(),
    progress: Optional[Callable[[float], None]] = None,
    split: PressureSplit = SYMMETRIC,
    sensors: Sensors = Sensors(),
) -> SimResult:
    """Run ``controller`` on ``plant`` tracking ``reference`` from rest state (q0, q̇0).

    ``limits`` are the controller's own valve-command limits (none in the paper) and ``split``
    how ΔP becomes muscle pressures (the paper's symmetric split by default); the plant applies
    its actuator mode on top. The controller sees what ``sensors`` report (sampled scheme only;
    ValueError for inexact sensors in the continuous scheme). ``progress(fraction)`` is called now and then.
    """
    if settings.scheme != "sampled" and not sensors.exact:
        raise ValueError("sensor models (quantisation, noise) need the sampled scheme")
    p0 = controller.model.p0
    q0 = np.asarray(q0, dtype=float)
    x0 = plant.initial_state(q0, qd0, p0)
    sensing = sensors.start(q0, np.broadcast_to(qd0, q0.shape))
    controller.gamma = np.broadcast_to(controller.initial_gamma(), q0.shape).copy()
    dt = settings.period
    k = settings.samples + 1
    wall = time.perf_counter()

    sampled = settings.scheme == "sampled"
    whole = kernel_run(plant, controller, reference, x0, settings, limits, split, sensors=sensors) if sampled else None
    if whole is not None:
        data = whole
        del data["samples"]
    elif sampled:
        rows: list[tuple[Any, ...]] = []
        for sample in sampled_steps(plant, controller, reference, x0, settings, limits, split, sensing):
            rows.append(_fields(sample.t, sample.x, sample.ref, sample.cmd, sample.measured))
            if progress is not None and sample.i % 1000 == 0:
                progress(sample.i / (k - 1))
        data = {name: np.array(column) for name, column in zip(_SIGNALS, zip(*rows))}
    else:
        rhs = _continuous_rhs(plant, controller, reference, x0, limits, split, dt)
        nx = x0.size
        shape = x0.shape
        from scipy.integrate import solve_ivp  # here: scipy.integrate is most of a node's start-up import time

        t_eval = np.arange(k) * dt
        y0 = np.concatenate([x0.ravel(), controller.gamma.ravel()])
        sol = solve_ivp(rhs, (0.0, t_eval[-1]), y0, method=settings.method, t_eval=t_eval,
                        rtol=settings.rtol, atol=settings.atol)
        if not sol.success:
            raise RuntimeError(f"continuous simulation failed: {sol.message}")
        # the law's outputs at the solver's samples, by the numpy path over time chunks
        n = plant.n
        chunks: list[tuple[Any, ...]] = []
        for start in range(0, sol.t.size, _CHUNK):
            t = sol.t[start:start + _CHUNK]
            x = sol.y[:nx, start:start + _CHUNK].T.reshape(t.shape + shape)
            gamma = sol.y[nx:, start:start + _CHUNK].T.reshape(t.shape + controller.gamma.shape)
            stacked = reference_path(reference, t)  # (chunk, n) each
            ref = Reference(*(_time_major(v, x.ndim) for v in stacked))
            chunks.append(_fields(t, x, stacked, evaluate(controller, x[..., :n], x[..., n:2 * n], ref, gamma, limits,
                                                                 split), (x[..., :n], x[..., n:2 * n])))
        data = {name: np.concatenate(column) for name, column in zip(_SIGNALS, zip(*chunks))}
        controller.gamma = sol.y[nx:, -1].reshape(controller.gamma.shape)
    if progress is not None:
        progress(1.0)
    meta = {
        "controller": controller.name,
        "scheme": settings.scheme,
        "rate_hz": settings.rate_hz,
        "duration_s": settings.duration_s,
        "actuator_mode": plant.modes if len(plant.modes) > 1 else plant.modes[0],
        "wall_s": time.perf_counter() - wall,
    }
    return SimResult(**_signals(plant, data, sensing), meta=meta)


def kernel_record(plant: Plant, controller: SlidingModeController, reference: ReferenceTrajectory, x0: np.ndarray,
                  settings: SimSettings, limits: PressureLimits = PressureLimits(), split: PressureSplit = SYMMETRIC,
                  window: Optional[tuple[np.ndarray, np.ndarray]] = None, module: ModuleType = native.kernel,
                  sensors: Sensors = Sensors()) -> Optional[tuple[object, np.ndarray]]:
    """Run the ``sampled`` scheme of one arm as one kernel call (:func:`pam_model.kernel.run`).

    Returns (the kernel's plant, the record of the samples run: (samples, ``record_width``)) with the
    controller's γ advanced, or None where the kernel does not apply or declines a state (the
    per-sample loop answers). Arguments as :func:`kernel_run`.
    """
    plant_k = None if x0.ndim != 1 else (plant.native if module is native.kernel else plant.in_kernel(module))
    law = controller.native_law(module) if plant_k is not None and np.ndim(controller.gamma) == 1 else None
    if law is None:
        return None
    n, k, dt = plant.n, settings.samples + 1, settings.period
    if isinstance(reference, Sinusoid):
        table = _sinusoid_table(module, tuple(reference.terms()), dt, k)
    else:
        table = np.concatenate([np.concatenate(reference(i * dt)) for i in range(k)])
    x = np.array(x0, dtype=float)
    gamma = np.array(controller.gamma, dtype=float)
    record = np.empty((k, module.record_width(n, x.size)))
    bounds = [] if window is None else np.concatenate(window).astype(float)
    try:
        done = module.run(plant_k, law, split.in_kernel(limits, module), x, gamma,
                          np.asarray(table, dtype=float), dt, k, settings.substeps, np.asarray(bounds, dtype=float),
                          record.reshape(-1), sensors.encoder(np.ravel(x0[n:2 * n]), module))
    except ArithmeticError:
        return None
    controller.gamma = gamma
    return plant_k, record[:done]


@functools.lru_cache(maxsize=1)
def _sinusoid_table(module: ModuleType, terms: tuple, dt: float, count: int) -> np.ndarray:
    """Return the kernel's reference rows (q, q̇, q̈ per sample, flat) of the sinusoid ``terms`` at t = i·dt [s].

    For i < ``count``. The last table is kept: the runs of a batch share their reference, and a table
    costs a run as much as the per-sample sinusoid it replaces. The kernel only reads it.
    """
    return np.asarray(module.sinusoid_table(module.vector(list(terms)), np.arange(count) * dt))


def kernel_run(plant: Plant, controller: SlidingModeController, reference: ReferenceTrajectory, x0: np.ndarray,
               settings: SimSettings, limits: PressureLimits = PressureLimits(), split: PressureSplit = SYMMETRIC,
               window: Optional[tuple[np.ndarray, np.ndarray]] = None, module: ModuleType = native.kernel,
               sensors: Sensors = Sensors()) -> Optional[dict[str, np.ndarray]]:
    """Run the ``sampled`` scheme of one arm as one kernel call (:func:`kernel_record`).

    Returns the recordings of :func:`simulate` (``_SIGNALS``, time-major) with the controller's γ
    advanced, or None where the kernel does not apply or declines a state (the per-sample loop
    answers).

    With a ``window`` (lo, hi) [rad] the run stops before the first sample whose state is not
    finite or could leave it within two samples; ``data["samples"]`` counts the samples run.
    ``module``: the kernel build (:mod:`pam_model.native`); the law sees what ``sensors``' encoders
    report (their pressure noise is drawn by :func:`simulate`, outside the loop).
    """
    ran = kernel_record(plant, controller, reference, x0, settings, limits, split, window, module, sensors)
    if ran is None:
        return None
    r = ran[1]
    n, nx, done, dt = plant.n, x0.size, len(r), settings.period
    cols = np.cumsum([0, nx, n, n, n, n, n, n, n, n, 2 * n, 2 * n, n, n, n])
    part = [r[:, a:b] for a, b in zip(cols[:-1], cols[1:])]
    x_rec, q_ref, qd_ref, _, dp, error, surface, loop, gammas, p_cmd, clipped, saturation, q_seen, qd_seen = part
    return {"t": np.arange(done) * dt, "x": x_rec, "q_ref": q_ref, "qd_ref": qd_ref, "error": error,
            "surface": surface, "gamma": gammas, "dp": dp, "p_cmd": p_cmd.reshape(done, n, 2),
            "clipped": clipped.reshape(done, n, 2) != 0.0, "saturation": saturation, "loop_gain": loop,
            "q_measured": q_seen, "qd_measured": qd_seen, "samples": done}


def _continuous_rhs(plant: Plant, controller: SlidingModeController, reference: ReferenceTrajectory, x0: np.ndarray,
                    limits: PressureLimits, split: PressureSplit,
                    period: float) -> Callable[[float, np.ndarray], np.ndarray]:
    """Build the continuous scheme's right-hand side d[x, γ]/dt for scipy.

    The law at the state's γ, the same pressure allocation as a sampled step, the plant's derivative
    and the γ rule's γ̇ (a bounded rule projects onto the γ_max of the output ``period`` [s]); one
    arm in the per-step kernel (:func:`pam_model.kernel.flow`), a batch through numpy.
    """
    shape, nx = x0.shape, x0.size
    n = plant.n
    plant_k = plant.native if x0.ndim == 1 else None
    law = controller.native_law() if plant_k is not None else None
    kernel = native.kernel
    sinusoid = kernel.vector(reference.terms()) if law is not None and isinstance(reference, Sinusoid) else None
    split_k = split.in_kernel(limits) if law is not None else None
    scratch = [kernel.zeros(m * n) for m in (3, 4, 5)]  # the kernel's reference, law and split outputs

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        if law is not None:
            ref = (kernel.sinusoid_sample(sinusoid, t, scratch[0]) if sinusoid is not None
                   else np.concatenate(reference(t)))
            try:
                return np.asarray(kernel.flow(plant_k, law, split_k, t, y, ref, period, scratch[1], scratch[2]))
            except ArithmeticError:  # a state the kernel declines: the numpy path answers
                pass
        x = y[:nx].reshape(shape)
        gamma = y[nx:].reshape(controller.gamma.shape)
        cmd = evaluate(controller, x[..., :n], x[..., n:2 * n], reference(t), gamma, limits, split)
        rate = controller.gamma_rate(cmd.output.surface, cmd.saturation, gamma, period).ravel()
        return np.concatenate([plant.derivative(t, x, cmd.pressures).ravel(), rate])

    return rhs
