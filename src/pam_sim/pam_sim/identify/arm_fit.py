"""Fitting link masses (and centres of mass) and pre-contractions to a recorded run.

Method: **equation error** with a smoothing differentiator. The recorded joint angles and the
muscle torque of the measured pressures go through the same zero-phase low-pass filter F
(Butterworth of order :data:`FILTER_ORDER`, forwards and backwards, cutoff :data:`CUTOFF_HZ`
above the excitation band); q̇ and q̈ are central differences of F[q] (differentiation commutes
with the filter), and the residual of every sample is the filtered torque equation,

    r_k = F[τ_muscles(q, P; ΔL0)]_k − [M(q_f) q̈_f + C(q_f, q̇_f) q̇_f + G(q_f)]_k(m, L_c)     [N·m]

Both sides carry the same filter, so a fast oscillation the filter removes (a chattering
command, sensor noise) cancels instead of biasing the fit (measured on a 20 s offline excitation
run of config/rig.yaml whose commands chatter at 20 Hz: a Savitzky–Golay q̈ against the raw
torque left residuals of 10-13 % and a 14 % mass error; with the common filter the residual at
the true parameters is below 1e-4 N·m). τ_muscles comes from the measured muscle pressures
(``muscle_pressures``) and the model's muscles (a muscle cannot push: the force is floored at
the actuator mode's least force); each joint's residual is divided by the RMS of its muscle
torque at the start. Why not output error (simulate the arm under the recorded pressures and fit
the angles): without friction the arm under open-loop pressures is an undamped pendulum whose
simulated path drifts away from the record within seconds for any parameter error, so the cost
is multimodal and each evaluation a full simulation; the equation error is one vectorised model
evaluation per sample and its parameters enter smoothly (the masses linearly). The fit has no
disturbance term: make the run without deliberate disturbances (an unmodelled torque leaves
several minima, which refuse the fit).

What the data identify (the default, :data:`DEFAULT_GROUPS`): every link's mass (with its
inertia, which follows the mass: the m L²/2 default, or a given ``inertia_kgm2`` scaled with it)
and every joint's pre-contraction ΔL0, which sets where on their force curves the muscles work.
``com`` (centres of mass) can be freed too; with the masses it is only identifiable through the
inertia, so expect correlations. Joint viscous friction is not a parameter of the model (the
config has no key for it), so it is not fitted: friction on a real rig shows as a residual in
phase with q̇. Samples within :data:`STOP_GUARD_RAD` of a joint stop (contact impulses are not in
the equation) and :data:`EDGE_PERIODS` filter periods of either end are left out.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from pam_interfaces import topics
from pam_model.config import JOINT_FIELDS, LINK_FIELDS, arm_from_mapping, manipulator_from_config
from pam_model.manipulator import PamManipulator
from pam_sim.identify.estimate import Estimate, NotIdentifiable, least_squares_fit
from pam_sim.identify.muscle_fit import field_bounds

CUTOFF_HZ = 5.0
"""Cutoff of the common low-pass filter [Hz] (default; keep it well above the excitation band)."""
FILTER_ORDER = 4
EDGE_PERIODS = 3.0
"""Samples within this many cutoff periods of either end (or of a stop contact) are not used."""
STOP_GUARD_RAD = 0.02
"""Samples closer than this to a joint stop [rad] are not used."""
MAX_SAMPLES = 4000
"""Samples used at most (evenly strided) after differentiation."""
START_FACTORS = (1.0, 0.7, 1.3)
"""The fit starts from the config's pre-contractions times each factor and keeps the best of the
starts that end identifiable (the muscle torque is nonlinear in ΔL0: a start can end in a
degenerate corner, e.g. a link mass at its bound, and an unmodelled disturbance can leave a
second minimum)."""
MINIMA_REL = 1e-3
"""Relative difference of two starts' estimates that counts as another minimum ..."""
MINIMA_COST = 2.0
"""... when its cost is at most this many times the best one's (a far worse one is just left behind);
several minima refuse the fit."""
GROUPS = ("mass", "com", "pre_contraction")
DEFAULT_GROUPS = ("mass", "pre_contraction")
NEEDED_TOPICS = (topics.JOINT_STATES, topics.MUSCLE_PRESSURES)


class ArmDataError(ValueError):
    """A recording that cannot be used; the message says what is missing or wrong."""


@dataclass(frozen=True)
class ZeroPhaseFilter:
    """A Butterworth low-pass applied forward and backward: scipy's ``sosfiltfilt`` with its defaults.

    The signal is extended at both ends by ``pad`` samples of odd reflection and each pass starts from
    the filter's steady state scaled to its first sample; those initial conditions ``zi`` are computed
    once here, not on every call (a fit smooths its model torque at every residual evaluation).
    """

    sos: np.ndarray
    zi: np.ndarray
    pad: int

    @classmethod
    def butter(cls, order: int, cutoff_hz: float, rate_hz: float) -> "ZeroPhaseFilter":
        """Return the ``order``-th order low-pass at ``cutoff_hz`` for samples at ``rate_hz``."""
        from scipy.signal import butter, sosfilt_zi

        sos = butter(order, cutoff_hz, fs=rate_hz, output="sos")
        taps = 2 * len(sos) + 1 - min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum()))
        return cls(sos, sosfilt_zi(sos), 3 * taps)

    def __call__(self, values: np.ndarray) -> np.ndarray:
        """``values`` (K, ...) filtered along the first axis; K must exceed :attr:`pad`."""
        from scipy.signal import sosfilt

        x, pad = np.asarray(values, dtype=float), self.pad
        if x.shape[0] <= pad:
            raise ValueError(f"{x.shape[0]} samples are too few for a zero-phase filter that pads {pad}")
        ext = np.concatenate((2.0 * x[:1] - x[pad:0:-1], x, 2.0 * x[-1:] - x[-2:-pad - 2:-1]))
        zi = self.zi.reshape(self.zi.shape + (1,) * (x.ndim - 1))
        y, _ = sosfilt(self.sos, ext, axis=0, zi=zi * ext[0])
        y, _ = sosfilt(self.sos, y[::-1], axis=0, zi=zi * y[-1])
        return y[::-1][pad:-pad]


@dataclass(frozen=True)
class ArmData:
    """Samples for the torque equation on a uniform grid, time-major: t (K,) [s].

    q, qd, qdd (K, n) [rad, /s, /s²] (filtered and differentiated); pressures (K, n, 2) [Pa gauge] as
    measured; ``use`` (K,) the samples the fit uses; ``smooth`` the filter q went through.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    pressures: np.ndarray
    use: np.ndarray
    smooth: ZeroPhaseFilter
    source: str


def differentiate(t: np.ndarray, q: np.ndarray, pressures: np.ndarray, source: str,
                  stops: Optional[tuple[np.ndarray, np.ndarray]] = None, cutoff_hz: float = CUTOFF_HZ) -> ArmData:
    """:class:`ArmData` from angles q (K, n) and pressures (K, n, 2) at times t (K,).

    Resampled on a uniform grid at the median period, filtered and differentiated; the ends and the
    samples near ``stops`` are marked unused, and at most :data:`MAX_SAMPLES` evenly strided ones
    used.

    Raises
    ------
    ArmDataError
        With too few samples, or a cutoff at or above the Nyquist frequency.
    """
    ok = np.isfinite(q).all(axis=1) & np.isfinite(pressures).all(axis=(1, 2))
    t, q, pressures = t[ok], q[ok], pressures[ok]
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    edge = int(np.ceil(EDGE_PERIODS / cutoff_hz / dt)) if dt > 0 else 0
    if dt <= 0 or t.size < 4 * edge + 10:
        raise ArmDataError(f"{source}: {t.size} usable samples (joint_states with muscle_pressures); the filter "
                           f"at {cutoff_hz:g} Hz needs at least {4 * edge + 10}")
    if cutoff_hz >= 0.5 / dt:
        raise ArmDataError(f"{source}: cutoff {cutoff_hz:g} Hz is not below the Nyquist frequency {0.5 / dt:g} Hz")
    grid = t[0] + dt * np.arange(int(np.floor((t[-1] - t[0]) / dt + 1e-9)) + 1)
    q = np.column_stack([np.interp(grid, t, q[:, j]) for j in range(q.shape[1])])
    flat = pressures.reshape(len(t), -1)
    p = np.column_stack([np.interp(grid, t, flat[:, j]) for j in range(flat.shape[1])])
    p = p.reshape((-1,) + pressures.shape[1:])
    smooth = ZeroPhaseFilter.butter(FILTER_ORDER, cutoff_hz, 1.0 / dt)
    qf = smooth(q)
    qd = np.gradient(qf, dt, axis=0)
    qdd = np.gradient(qd, dt, axis=0)
    keep = np.zeros(grid.size, dtype=bool)
    keep[edge:-edge] = True
    if stops is not None:
        near = ((q - stops[0] < STOP_GUARD_RAD) | (stops[1] - q < STOP_GUARD_RAD)).any(axis=1)
        keep &= ~np.convolve(near, np.ones(2 * edge + 1), mode="same").astype(bool)
    idx = np.flatnonzero(keep)
    use = np.zeros(grid.size, dtype=bool)
    use[idx[::max(1, int(np.ceil(idx.size / MAX_SAMPLES)))]] = True
    return ArmData(grid, qf, qd, qdd, p, use, smooth, source)


def bag_data(path: Path, scenario: Any, namespace: Optional[str] = None, cutoff_hz: float = CUTOFF_HZ) -> ArmData:
    """:class:`ArmData` of a bag's ``joint_states`` and ``muscle_pressures``.

    Raises
    ------
    ArmDataError
        If a needed topic is missing or the bag cannot be read.
    """
    from pam_sim.bags.run_signals import ReportError, read_bag, signals_from_bag

    try:
        bag = read_bag(path, namespace)
        missing = [name for name in NEEDED_TOPICS if not bag.messages.get(name)]
        if missing:
            have = ", ".join(sorted(bag.topics.values())) or "no suite topic"
            raise ArmDataError(f"{path}: the bag has no {' and no '.join(missing)} messages (it has: {have}); "
                               "record joint_states and muscle_pressures")
        run = signals_from_bag(bag, scenario)
    except ReportError as exc:
        raise ArmDataError(str(exc)) from None
    return differentiate(run.t, run.q, run.p_applied, str(path), scenario.build_plant().stops, cutoff_hz)


@dataclass(frozen=True)
class Parameter:
    """One free quantity: its config path name, group, index (link or joint) and bounds."""

    name: str
    group: str
    index: int
    low: float
    high: float


def parameters(cfg: Mapping[str, Any], groups: Sequence[str]) -> tuple[list[Parameter], np.ndarray]:
    """Return the free parameters of ``groups`` and their start values from ``cfg``."""
    man = manipulator_from_config(cfg)
    link_fields = {f.key: f for f in LINK_FIELDS}
    joint_fields = {f.key: f for f in JOINT_FIELDS}
    out, start = [], []
    for group in groups:
        for i in range(man.dof):
            if group == "mass":
                lo, hi = field_bounds(link_fields["mass_kg"])
                out.append(Parameter(f"arm.links[{i}].mass_kg", group, i, lo, hi))
                start.append(man.arm.links[i].mass)
            elif group == "com":
                out.append(Parameter(f"arm.links[{i}].com_m", group, i, 0.0, man.arm.links[i].length))
                start.append(man.arm.links[i].com)
            else:
                lo, hi = field_bounds(joint_fields["pre_contraction_m"])
                out.append(Parameter(f"joints[{i}].pre_contraction_m", group, i, lo, hi))
                start.append(man.joints[i].pre_contraction)
    return out, np.array(start, dtype=float)


def with_values(cfg: Mapping[str, Any], params: Sequence[Parameter], values: Sequence[float]) -> dict[str, Any]:
    """Return a copy of ``cfg`` with the parameters set (a given link inertia scaled with its mass)."""
    out = copy.deepcopy(dict(cfg))
    links = out["arm"]["links"]
    for p, v in zip(params, values):
        v = float(v)
        if p.group == "mass":
            if links[p.index].get("inertia_kgm2") is not None:
                links[p.index]["inertia_kgm2"] *= v / links[p.index]["mass_kg"]
            links[p.index]["mass_kg"] = v
        elif p.group == "com":
            links[p.index]["com_m"] = v
        else:
            out["joints"][p.index]["pre_contraction_m"] = v
    return out


def torque_sides(man: PamManipulator, data: ArmData, least_force: float) -> tuple[np.ndarray, np.ndarray]:
    """(smoothed muscle torque, M q̈ + C q̇ + G) (k, n) [N·m] of the model ``man`` at the used samples."""
    forces = np.maximum(man.muscle_forces(data.q, data.pressures), least_force)
    tau = data.smooth(man.torque_from_forces(forces))[data.use]
    q, qd, qdd = data.q[data.use], data.qd[data.use], data.qdd[data.use]
    mass, bias = man.arm.dynamics(q, qd)
    return tau, np.einsum("kij,kj->ki", mass, qdd) + bias


@dataclass(frozen=True)
class ArmFit:
    """The estimate, the fitted config and both sides of the torque equation with it."""

    estimate: Estimate
    config: dict[str, Any]
    data: ArmData
    muscle_torque: np.ndarray
    rigid_torque: np.ndarray

    def rms_per_joint(self) -> list[tuple[float, float]]:
        """(residual RMS [N·m], RMS of the muscle torque [N·m]) of each joint."""
        res = self.muscle_torque - self.rigid_torque
        return [(float(np.sqrt(np.mean(res[:, j] ** 2))), float(np.sqrt(np.mean(self.muscle_torque[:, j] ** 2))))
                for j in range(res.shape[1])]


def fit_arm(cfg: Mapping[str, Any], data: ArmData, groups: Sequence[str] = DEFAULT_GROUPS,
            least_force: float = 0.0) -> ArmFit:
    """Fit the ``groups`` of ``cfg`` (a validated config) to ``data`` (module docstring).

    A muscle force below ``least_force`` [N] is applied as ``least_force`` (0: a muscle cannot push;
    −inf: the ``ideal`` actuators of the simulator).

    Raises
    ------
    NotIdentifiable
        Also when starts end at different minima of nearly the same cost (:data:`MINIMA_COST`).
    """
    params, start = parameters(cfg, groups)
    base = manipulator_from_config(cfg)
    freed = {"arm": cfg["arm"], "joints": cfg["joints"]}

    def model(theta: np.ndarray) -> PamManipulator:
        """``cfg``'s manipulator with the parameters θ: its muscles (the costly part to build) are reused."""
        pre = base.pre_contractions.copy()
        for p, value in zip(params, theta):
            if p.group == "pre_contraction":
                pre[p.index] = value
        return base.with_arm(arm_from_mapping(with_values(freed, params, theta)["arm"])).with_pre_contraction(pre)

    weight = np.sqrt(np.mean(torque_sides(base, data, least_force)[0] ** 2, axis=0))
    weight = np.where(weight > 0.0, weight, 1.0)
    fallback = np.full(int(data.use.sum()) * data.q.shape[1], 1e3)

    def residuals(theta: np.ndarray) -> np.ndarray:
        try:
            tau, rigid = torque_sides(model(theta), data, least_force)
        except ValueError:  # a pre-contraction that takes a muscle out of its range: far from a fit
            return fallback
        return ((tau - rigid) / weight).ravel()

    what = f"{data.source} ({int(data.use.sum())} samples, q spanning {np.ptp(data.q, axis=0).round(3).tolist()} rad)"
    nonlinear = np.array([p.group == "pre_contraction" for p in params])
    fits, refusals = [], []
    for factor in START_FACTORS if nonlinear.any() else (1.0,):
        first = np.where(nonlinear, start * factor, start)
        try:
            fits.append(least_squares_fit(residuals, [p.name for p in params], first, [p.low for p in params],
                                          [p.high for p in params], what))
        except NotIdentifiable as exc:  # this start ended somewhere degenerate; the others may not
            refusals.append(exc)
    if not fits:
        raise refusals[0]
    best = min(fits, key=lambda e: float(np.sum(e.residuals ** 2)))
    cost = float(np.sum(best.residuals ** 2))
    others = [e.value for e in fits if np.any(np.abs(e.value - best.value) > MINIMA_REL * np.abs(best.value))
              and float(np.sum(e.residuals ** 2)) <= MINIMA_COST * cost]
    if others:
        values = "; ".join(", ".join(f"{p.name} {v:.4g}" for p, v in zip(params, e)) for e in [best.value, *others])
        raise NotIdentifiable(f"{what}: the fit ends at several minima of nearly the same cost ({values}): "
                              "an unmodelled torque (a disturbance, friction) or too little excitation; "
                              "not identifiable")
    fitted = with_values(cfg, params, best.value)
    tau, rigid = torque_sides(model(best.value), data, least_force)
    return ArmFit(replace(best, start=start), fitted, data, tau, rigid)
