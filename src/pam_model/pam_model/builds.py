"""Which build of a compiled module runs: the installed extension, or its source as plain Python.

The suite's compiled modules (:mod:`pam_model.kernel`, :mod:`pam_interfaces.wire`) are Cython
pure-Python mode files, built at install where Cython and a C compiler are at hand. The
environment variable ``PAM_ARM_PURE_PYTHON=1`` runs their sources as plain Python even where they
are compiled. No numpy.
"""
from __future__ import annotations

import importlib
import importlib.machinery
import importlib.util
import os
from pathlib import Path
import sys
from types import ModuleType
from typing import Final, Optional

PURE_ENV: Final[str] = "PAM_ARM_PURE_PYTHON"
"""Set to 1 to run the compiled modules' sources as plain Python even where they are compiled."""


def exec_source(name: str, path: Path, search: Optional[list] = None, run: bool = True) -> ModuleType:
    """Load the module ``name`` from the source file ``path`` into sys.modules (executed if ``run``)."""
    loader = importlib.machinery.SourceFileLoader(name, str(path))
    spec = importlib.util.spec_from_file_location(name, path, loader=loader, submodule_search_locations=search)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    if run:
        loader.exec_module(module)
    return module


def pure_python() -> bool:
    """Whether :data:`PURE_ENV` asks for the plain-Python builds."""
    return os.environ.get(PURE_ENV, "").strip() not in ("", "0")


def module_source(name: str, as_name: str) -> ModuleType:
    """Load the ``.py`` source of the module ``name`` (compiled or not) as the plain-Python module ``as_name``."""
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None:
        raise ImportError(f"no module {name}")
    return exec_source(as_name, Path(spec.origin).with_name(name.rpartition(".")[2] + ".py"))


def installed_or_source(name: str) -> ModuleType:
    """Return the module ``name`` as installed (compiled where it was built), or its source if :func:`pure_python`."""
    if pure_python():
        return sys.modules.get(name + "_source") or module_source(name, name + "_source")
    return importlib.import_module(name)


def build(module: ModuleType) -> str:
    """``compiled (.<suffix>)`` or ``plain Python (why)``: the build of a module with a ``COMPILED`` flag."""
    if module.COMPILED:
        return f"compiled (.{Path(module.__file__).name.split('.', 1)[1]})"
    return f"plain Python ({PURE_ENV + ' set' if pure_python() else 'no compiled extension'})"
