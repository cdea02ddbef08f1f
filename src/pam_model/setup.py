from glob import glob
import os
import sys

from setuptools import find_packages, setup

package_name = "pam_model"

# config -> ../../config: the suite's YAML files, installed to share/pam_model/config (found there
# through the ament index). A copy of src/ that did not follow the symlink has none: refuse to
# build rather than install a package whose nodes cannot find their configuration.
CONFIG_FILES = sorted(glob("config/*.yaml"))
if "config/paper.yaml" not in CONFIG_FILES:
    sys.exit("pam_model/setup.py: config/paper.yaml not found: src/pam_model/config must be the "
             "symlink to the repository's config/ directory (copy src/ with symlinks followed, "
             "e.g. cp -rL, or build from a clone)")

# The one place for executables. `ros2 run pam_model NAME` runs lib/pam_model/NAME, so add
# nodes as 'NAME = pam_model.MODULE:main' with an underscored NAME (e.g. 'some_node').
ENTRY_POINTS = {
    "console_scripts": [],
    # the config sections this package owns (pam_model.schema.Section), validated on load
    "pam_arm.config_sections": ["pam_model = pam_model.config:SECTIONS"],
}

# The per-step kernel (the package pam_model/kernel, Cython pure-Python mode) is compiled where
# Cython and a C compiler are at hand (pyproject.toml asks for Cython; colcon uses the one in the
# environment): every module with a .pxd, which gives the others C-level access to it. The modules
# cimport each other, so they are built all together or not at all: elsewhere the package installs
# without them and the same files run as plain Python (native_build.py).
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from native_build import cython_extensions, optional_build_ext  # noqa: E402

FALLBACK = "pam_model: kernel not compiled ({}); the per-step numerics run as plain Python"
KERNEL = {"pam_model.kernel." + os.path.basename(pxd)[:-4]: pxd[:-4] + ".py"
          for pxd in sorted(glob("pam_model/kernel/*.pxd"))}

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", CONFIG_FILES),
    ],
    zip_safe=False,
    maintainer="pam_arm developers",
    maintainer_email="pam_arm@example.com",
    description="Physics of pneumatic artificial muscles and planar arms (no rclpy).",
    license="Apache-2.0",
    entry_points=ENTRY_POINTS,
    ext_modules=cython_extensions(KERNEL, FALLBACK),
    cmdclass={"build_ext": optional_build_ext(FALLBACK)},
)
