import os
import sys

from setuptools import find_packages, setup

package_name = "pam_interfaces"

# The one place for executables. `ros2 run pam_interfaces NAME` runs lib/pam_interfaces/NAME, so add
# nodes as 'NAME = pam_interfaces.MODULE:main' with an underscored NAME (e.g. 'some_node').
ENTRY_POINTS = {
    "console_scripts": [],
}

# The fast layouts of the per-period messages (pam_interfaces/wire.py, Cython pure-Python mode) are
# compiled where Cython and a C compiler are at hand; elsewhere the same file runs as plain Python
# (native_build.py, a symlink to pam_model's).
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from native_build import cython_extensions, optional_build_ext  # noqa: E402

FALLBACK = "pam_interfaces: message layouts not compiled ({}); they run as plain Python"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={"pam_interfaces.runtime": ["fastdds_profile.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    zip_safe=False,
    maintainer="pam_arm developers",
    maintainer_email="pam_arm@example.com",
    description="Topics, message layouts, QoS, units and the command guard shared by pam_arm nodes.",
    license="Apache-2.0",
    entry_points=ENTRY_POINTS,
    ext_modules=cython_extensions({"pam_interfaces.wire": "pam_interfaces/wire.py"}, FALLBACK),
    cmdclass={"build_ext": optional_build_ext(FALLBACK)},
)
