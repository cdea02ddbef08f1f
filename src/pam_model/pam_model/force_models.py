"""Elastic-force models of the bladder, selectable by name.

A force model maps (muscle parameters, deformed geometry) to two fields:

* ``elastic_force`` E_p [N]: the pressure-free part of the actuation force, F_a = E_p − Γ·P;
* ``contact_stress`` σ_el(r_o) [Pa]: the elastic part of the radial stress at the outer wall,
  so that the bladder/braid contact pressure is P − σ_el(r_o).

Register a new model with :func:`register_force_model`; callers select it by name and are
not touched.

A model may also carry a *scalar form* (``register_force_model(name, scalar=fn)``): the same
formula on plain floats with :mod:`math`, which the per-step path of one arm uses
(:mod:`pam_model.scalar_manipulator`); a model without one is evaluated through numpy there
too. The scalar form binds one muscle's constants once and returns that muscle's E_p as a
function of its deformed geometry (what the per-step path evaluates four times per plant
derivative). Tests bind the two forms to 1e-12 relative.
"""
from __future__ import annotations

import math
from typing import Callable, NamedTuple, Optional, Protocol

import numpy as np

from .geometry import FloatArray, Geometry


class MuscleParameters(Protocol):
    """What a force model reads from a muscle (SI units)."""

    shear_modulus: FloatArray
    inner_radius: FloatArray
    outer_radius: FloatArray
    log_psi: FloatArray
    """ln Ψ = 2 ln(R_o/R_i)."""
    wall_area_factor: FloatArray
    """R_o² − R_i² [m²]."""


class ElasticTerms(NamedTuple):
    """Pressure-free terms of a force model, broadcast like the stretch."""

    elastic_force: FloatArray
    contact_stress: FloatArray


ForceModel = Callable[[MuscleParameters, Geometry], ElasticTerms]
ScalarElasticForce = Callable[[float, float, float, float, float], float]
"""``f(λ, r_o² [m²], r_i² [m²], Φ [m²], Γ [m²]) -> E_p [N]`` of one muscle."""
ScalarForceModel = Callable[[float, float, float], ScalarElasticForce]
"""``fn(μ [Pa], ln Ψ, R_o² − R_i² [m²]) -> f``: the muscle's constants bound once."""

_MODELS: dict[str, ForceModel] = {}
_SCALAR: dict[str, ScalarForceModel] = {}


def register_force_model(name: str, scalar: Optional[ScalarForceModel] = None) -> Callable[[ForceModel], ForceModel]:
    """Decorator registering ``fn(muscle, geometry) -> ElasticTerms`` under ``name``, with its
    optional scalar form (see the module docstring)."""

    def add(fn: ForceModel) -> ForceModel:
        if name in _MODELS:
            raise ValueError(f"force model {name!r} is already registered")
        _MODELS[name] = fn
        if scalar is not None:
            _SCALAR[name] = scalar
        return fn

    return add


def scalar_force_model(name: str) -> Optional[ScalarForceModel]:
    """The scalar form of the force model ``name``, or None if it has none."""
    return _SCALAR.get(name)


def force_model(name: str) -> ForceModel:
    """The registered force model called ``name``; ValueError lists the known names."""
    try:
        return _MODELS[name]
    except KeyError:
        raise ValueError(
            f"unknown force model {name!r}; known models: {', '.join(sorted(_MODELS))}"
        ) from None


def force_model_names() -> list[str]:
    """Names of all registered force models, in registration order (the first is the default)."""
    return list(_MODELS)


def _neo_hookean_scalar(mu: float, log_psi: float, wall: float) -> ScalarElasticForce:
    """:func:`neo_hookean`'s E_p on floats for one muscle, term for term in the same order (the
    products of constants that the formula forms first, π μ and ½ ln Ψ, bound once)."""
    half_log_psi = 0.5 * log_psi
    pi_mu = math.pi * mu
    log = math.log

    def elastic_force(lam: float, ro_sq: float, ri_sq: float, phi: float, gain: float) -> float:
        rho = 0.5 * log(ro_sq / ri_sq)
        contact = (mu / lam) * (half_log_psi - rho + 0.5 * phi * (1.0 / ri_sq - 1.0 / ro_sq))
        return gain * contact + ((pi_mu * phi / lam) * (rho - half_log_psi) + pi_mu * (lam * lam - 1.0 / lam) * wall / lam)

    return elastic_force


@register_force_model("neo_hookean", scalar=_neo_hookean_scalar)
def neo_hookean(muscle: MuscleParameters, geo: Geometry) -> ElasticTerms:
    """Thick-walled incompressible Neo-Hookean bladder (eqs 12–18, 20–21, closed form).

    With Ψ = (R_o/R_i)² (constant under incompressibility) and ρ = ln(r_o/r_i)::

        σ_el(r_o) = μ/λ [½ ln Ψ − ρ + ½ Φ (1/r_i² − 1/r_o²)]
        E_p       = Γ σ_el(r_o) + (π μ Φ/λ)(ρ − ½ ln Ψ) + π μ (λ² − 1/λ)(R_o² − R_i²)/λ

    The first term is the braid reaction to the elastic radial stress, the others the axial
    resultant of the elastic σ_z over the wall (eq 19 re-integrated; see docs/model.md).
    """
    mu = muscle.shear_modulus
    lam = geo.stretch
    log_psi = muscle.log_psi
    rho = 0.5 * np.log(geo.outer_radius_sq / geo.inner_radius_sq)
    phi = geo.phi
    contact = (mu / lam) * (
        0.5 * log_psi - rho + 0.5 * phi * (1.0 / geo.inner_radius_sq - 1.0 / geo.outer_radius_sq)
    )
    wall = muscle.wall_area_factor
    axial = (np.pi * mu * phi / lam) * (rho - 0.5 * log_psi) + np.pi * mu * (
        lam * lam - 1.0 / lam
    ) * wall / lam
    return ElasticTerms(geo.pressure_gain * contact + axial, contact)


def _gaylord_scalar(mu: float, log_psi: float, wall: float) -> ScalarElasticForce:
    """:func:`gaylord` on floats: no elastic force."""
    return lambda lam, ro_sq, ri_sq, phi, gain: 0.0


@register_force_model("gaylord", scalar=_gaylord_scalar)
def gaylord(muscle: MuscleParameters, geo: Geometry) -> ElasticTerms:
    """Ideal braid, no rubber (Gaylord / Chou–Hannaford): F_a = −Γ·P, E_p = 0."""
    zero = np.zeros(np.broadcast_shapes(np.shape(geo.stretch), np.shape(muscle.shear_modulus)))
    return ElasticTerms(zero, zero)
