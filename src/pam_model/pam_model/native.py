"""Which build of the per-step kernel (:mod:`pam_model.kernel`) runs, and its arm from a manipulator.

The kernel is compiled at install where Cython and a C compiler are at hand; otherwise, or with
the environment variable ``PAM_ARM_PURE_PYTHON=1``, its source runs as plain Python (the same
files, so the same formulas). :func:`describe` says which; ``pam-arm --version`` prints it.
:mod:`pam_model.builds` does the same for the suite's other compiled modules.
"""
from __future__ import annotations

from pathlib import Path
from types import ModuleType
from typing import Final, Optional

import numpy as np

from .builds import PURE_ENV as PURE_ENV  # the setting's name, for the kernel's callers
from .builds import build, exec_source, pure_python
from .manipulator import KERNEL_FORM_KEY, PamManipulator

KERNEL_MODULES: Final[tuple[str, ...]] = ("scalar", "arm", "plant", "law", "loop", "summary")
"""The modules of :mod:`pam_model.kernel`, each after those it imports."""


def load_source(name: str = "pam_model.kernel_source") -> ModuleType:
    """Load the kernel's source (the package pam_model/kernel) as a plain-Python package ``name``.

    Each module comes from its .py file, so that their imports of each other stay uncompiled.
    """
    folder = Path(__file__).with_name("kernel")
    package = exec_source(name, folder / "__init__.py", [], run=False)
    for sub in KERNEL_MODULES:
        setattr(package, sub, exec_source(f"{name}.{sub}", folder / f"{sub}.py"))
    package.__spec__.loader.exec_module(package)
    return package


def _load() -> ModuleType:
    if pure_python():
        return load_source()
    from . import kernel as built
    return built


kernel: Final[ModuleType] = _load()
"""The kernel module in use (compiled, or its plain-Python source)."""


def describe(module: ModuleType = kernel) -> str:
    """One line naming the kernel build that runs."""
    if module.COMPILED:
        built = [Path(getattr(module, sub).__file__) for sub in KERNEL_MODULES]
        names = ", ".join(path.name.split(".", 1)[0] for path in built if path.suffix != ".py")
        return f"compiled ({names}: .{built[-1].name.split('.', 1)[1]})"
    return build(module)


def muscles(manipulator: PamManipulator, module: ModuleType = kernel) -> Optional[object]:
    """Return the kernel's :class:`~pam_model.kernel.Muscles` of ``manipulator``, or None where it does not apply.

    It does not apply to a batched pre-contraction or a force model without a float form.

    One per manipulator and module (kept on it), shared by its controller and plant.
    """
    bank = manipulator.muscles
    model = module.FORCE_MODELS.get(bank.force_model)
    if manipulator.pre_contractions.ndim != 1 or model is None:
        return None
    kept = manipulator.__dict__.setdefault(KERNEL_FORM_KEY, {})
    if module.__name__ not in kept:
        n = manipulator.dof
        arm = manipulator.arm
        pre = np.repeat(manipulator.pre_contractions, 2).reshape(n, 2)
        columns = (bank.stretch_min, bank.stretch_max, bank.length, np.square(bank.outer_radius),
                   2.0 * np.pi * np.asarray(bank.turns), pre, bank.shear_modulus, bank.log_psi, bank.wall_area_factor)
        rows = list(zip(*(np.broadcast_to(c, (n, 2)).ravel().tolist() for c in columns)))
        kept[module.__name__] = module.Muscles(n, model, manipulator.spool_radii.tolist(), rows,
                                               arm._w.ravel().tolist(), arm._j.tolist(),
                                               (arm.gravity * arm._wg).tolist())
    return kept[module.__name__]
