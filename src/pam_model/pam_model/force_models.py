"""Elastic-force models of the bladder, selectable by name.

A force model maps (muscle parameters, deformed geometry) to two fields:

* ``elastic_force`` E_p [N]: the pressure-free part of the actuation force, F_a = E_p − Γ·P;
* ``contact_stress`` σ_el(r_o) [Pa]: the elastic part of the radial stress at the outer wall,
  so that the bladder/braid contact pressure is P − σ_el(r_o).

Register a new model with :func:`register_force_model`; callers select it by name and are
not touched.

The per-step kernel (:mod:`pam_model.kernel`) carries the float form of the models it names in
``FORCE_MODELS``; a manipulator with another model is evaluated through numpy there too. Tests
bind the two forms to 1e-12 relative.
"""
from __future__ import annotations

from typing import Callable, NamedTuple, Protocol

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
_MODELS: dict[str, ForceModel] = {}


def register_force_model(name: str) -> Callable[[ForceModel], ForceModel]:
    """Return a decorator registering ``fn(muscle, geometry) -> ElasticTerms`` under ``name``."""

    def add(fn: ForceModel) -> ForceModel:
        if name in _MODELS:
            raise ValueError(f"force model {name!r} is already registered")
        _MODELS[name] = fn
        return fn

    return add


def force_model(name: str) -> ForceModel:
    """Return the registered force model called ``name``; ValueError lists the known names."""
    try:
        return _MODELS[name]
    except KeyError:
        raise ValueError(
            f"unknown force model {name!r}; known models: {', '.join(sorted(_MODELS))}"
        ) from None


def force_model_names() -> list[str]:
    """Names of all registered force models, in registration order (the first is the default)."""
    return list(_MODELS)


@register_force_model("neo_hookean")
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
    # divisions as products with reciprocals, operation for operation as pam_model.kernel.arm (the same bits);
    # not in ρ, so that a zero wall (R_o = R_i) gives ln 1 = 0 exactly: then E_p = 0, the Gaylord limit
    per_lam, per_ro_sq, per_ri_sq = 1.0 / lam, 1.0 / geo.outer_radius_sq, 1.0 / geo.inner_radius_sq
    rho = 0.5 * np.log(geo.outer_radius_sq / geo.inner_radius_sq)
    phi = geo.phi
    contact = (mu * per_lam) * (0.5 * log_psi - rho + 0.5 * phi * (per_ri_sq - per_ro_sq))
    wall = muscle.wall_area_factor
    axial = (np.pi * mu * phi * per_lam) * (rho - 0.5 * log_psi) + np.pi * mu * (lam * lam - per_lam) * wall * per_lam
    return ElasticTerms(geo.pressure_gain * contact + axial, contact)


@register_force_model("gaylord")
def gaylord(muscle: MuscleParameters, geo: Geometry) -> ElasticTerms:
    """Ideal braid, no rubber (Gaylord / Chou–Hannaford): F_a = −Γ·P, E_p = 0."""
    zero = np.zeros(np.broadcast_shapes(np.shape(geo.stretch), np.shape(muscle.shear_modulus)))
    return ElasticTerms(zero, zero)
