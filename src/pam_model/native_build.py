"""Optional Cython extensions for a package's setup.py: built where a compiler is at hand, else skipped.

Shared by the packages with compiled modules (``src/pam_model``, and ``src/pam_interfaces``
through a symlink to this file). Each module is a Cython pure-Python mode ``.py`` file that also
runs as plain Python; where Cython or a C compiler is missing, the package installs without the
extensions and the build says so in one line. Not installed: only setup.py imports it.
"""
import os
import sys

from setuptools.command.build_ext import build_ext

FLAGS = ["-O3", "-ffp-contract=off", "-fno-math-errno"]
"""C flags of every module. No fused multiply-add (-ffp-contract=off), so that the compiled and the
plain build do the same floating-point operations and agree bit for bit."""


def optional_build_ext(fallback: str) -> type:
    """Return a build_ext that installs without the extensions when compiling fails, printing ``fallback``.

    ``fallback`` has one ``{}``: the error's type. The built modules are all removed (a compiled
    module may need its compiled cimports), so no partial or stale build is left in the tree.
    """

    class OptionalBuildExt(build_ext):
        def run(self):
            try:
                super().run()
            except Exception as exc:  # no compiler, no Python headers: the .py files are the fallback
                for ext in self.extensions:
                    name = os.path.basename(self.get_ext_filename(ext.name))
                    for path in (self.get_ext_fullpath(ext.name), os.path.join(os.path.dirname(ext.sources[0]), name)):
                        if os.path.exists(path):
                            os.remove(path)
                print(fallback.format(type(exc).__name__), file=sys.stderr)

    return OptionalBuildExt


def cython_extensions(modules: dict, fallback: str) -> list:
    """Return the cythonized extensions of ``modules`` (dotted name -> .py source), or none where Cython is missing.

    Memoryview slices of at most two dimensions (Cython's ``buffer_max_dims``: 64 bytes copied
    per slice instead of 208); linked with libm (``-lm``: its current pow/log/exp, not the
    compatibility symbols with their error-handling wrapper).
    """
    try:
        from Cython.Compiler import Options
        Options.buffer_max_dims = 2  # before Cython's buffer code loads
        from Cython.Build import cythonize
    except ImportError:
        print(fallback.format("Cython not installed"), file=sys.stderr)
        return []
    from setuptools import Extension
    exts = [Extension(name, [source], extra_compile_args=FLAGS, libraries=["m"]) for name, source in modules.items()]
    return cythonize(exts, quiet=True)
