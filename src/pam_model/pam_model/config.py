"""Loading and validating model parameters from YAML (see ``config/paper.yaml``).

Every key carries its unit in its name (``_m``, ``_pa``, ``_deg``, ``_kg`` ...). Errors are
:class:`ConfigError` messages naming the offending key path and the allowed range. The small
schema reader here (:class:`Field`, :func:`read_section`) is reused by the controller and
simulator sections.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import yaml

from .arm import Link, PlanarArm
from .joint import AntagonisticJoint
from .manipulator import PamManipulator
from .muscle import Muscle


class ConfigError(ValueError):
    """An invalid configuration value; the message names the key and the allowed range."""


@dataclass(frozen=True)
class Field:
    """One numeric, string or sequence key of a config section."""

    key: str
    default: Any = None
    low: Optional[float] = None
    high: Optional[float] = None
    low_open: bool = False
    high_open: bool = False
    choices: Optional[Sequence[str]] = None
    required: bool = False

    def describe(self) -> str:
        """Allowed values in words, e.g. '(0, 0.1]'."""
        if self.choices is not None:
            return "one of " + ", ".join(map(repr, self.choices))
        lo = "-inf" if self.low is None else f"{self.low:g}"
        hi = "inf" if self.high is None else f"{self.high:g}"
        return f"{'(' if self.low_open or self.low is None else '['}{lo}, {hi}{')' if self.high_open or self.high is None else ']'}"

    def check(self, value: Any, where: str) -> Any:
        """The validated value (ints become floats); ConfigError otherwise."""
        if self.choices is not None:
            if value not in self.choices:
                raise ConfigError(f"{where}: {value!r} is not allowed; expected {self.describe()}")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number in {self.describe()}, got {value!r}")
        x = float(value)
        too_low = self.low is not None and (x <= self.low if self.low_open else x < self.low)
        too_high = self.high is not None and (x >= self.high if self.high_open else x > self.high)
        if not math.isfinite(x) or too_low or too_high:
            raise ConfigError(f"{where}: {value!r} is outside the allowed range {self.describe()}")
        return x


def read_section(
    data: Any, fields: Sequence[Field], where: str, nested: Sequence[str] = ()
) -> dict[str, Any]:
    """Validate mapping ``data`` against ``fields``: unknown keys, missing required keys and
    out-of-range values raise ConfigError naming ``where.key``; absent keys take defaults.
    Keys in ``nested`` are sub-sections returned unchecked (None when absent)."""
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a mapping, got {type(data).__name__}")
    known = [f.key for f in fields] + list(nested)
    unknown = sorted(set(map(str, data)) - set(known))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(known)}")
    out: dict[str, Any] = {key: data.get(key) for key in nested}
    for f in fields:
        if f.key in data and data[f.key] is not None:
            out[f.key] = f.check(data[f.key], f"{where}.{f.key}")
        elif f.required:
            raise ConfigError(f"{where}.{f.key}: required key is missing ({f.describe()})")
        else:
            out[f.key] = f.default
    return out


def read_list(data: Any, where: str, min_items: int = 1) -> list[Any]:
    """``data`` as a non-empty list; ConfigError otherwise."""
    if not isinstance(data, list) or len(data) < min_items:
        raise ConfigError(f"{where}: expected a list of at least {min_items} item(s), got {data!r}")
    return data


def read_vector(value: Any, n: int, where: str) -> list[float]:
    """``value`` as a list of n finite numbers (a scalar is repeated n times); ConfigError otherwise."""
    items = value if isinstance(value, (list, tuple)) else [value] * n
    ok = len(items) == n and all(
        isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in items
    )
    if not ok:
        raise ConfigError(f"{where}: expected {n} finite number(s), got {value!r}")
    return [float(x) for x in items]


MUSCLE_FIELDS = (
    Field("shear_modulus_pa", 217.3e3, 0.0, 1e9),
    Field("inner_radius_m", 2.7e-3, 0.0, 0.1, low_open=True),
    Field("outer_radius_m", 4.7e-3, 0.0, 0.1, low_open=True),
    Field("braid_angle_deg", 67.0, 0.0, 90.0, low_open=True, high_open=True),
    Field("length_m", 0.185, 0.0, 10.0, low_open=True),
    Field("force_model", "neo_hookean", choices=("neo_hookean", "gaylord")),
)
LINK_FIELDS = (
    Field("length_m", required=True, low=0.0, high=10.0, low_open=True),
    Field("mass_kg", required=True, low=0.0, high=1e3, low_open=True),
    Field("inertia_kgm2", None, 0.0, 1e3),
    Field("com_m", None, 0.0, 10.0),
)
#: gravity_mps2 carries the gravity-sign convention: > 0 means q is measured from the downward
#: vertical (G = +g ξ(q), the paper's eq 56); < 0 means from the upward vertical (G = −|g| ξ(q)).
ARM_FIELDS = (Field("gravity_mps2", 9.81, -100.0, 100.0),)
JOINT_FIELDS = (
    Field("spool_radius_m", 0.015, 0.0, 1.0, low_open=True),
    Field("pre_contraction_m", None, 0.0, 10.0),
)


def muscle_from_mapping(data: Any, where: str = "muscle") -> Muscle:
    """A :class:`Muscle` from a ``muscle`` section (defaults: Table 1)."""
    v = read_section(data, MUSCLE_FIELDS, where)
    if v["inner_radius_m"] > v["outer_radius_m"]:
        raise ConfigError(f"{where}.inner_radius_m: must not exceed outer_radius_m ({v['outer_radius_m']:g} m)")
    return Muscle(
        shear_modulus=v["shear_modulus_pa"],
        inner_radius=v["inner_radius_m"],
        outer_radius=v["outer_radius_m"],
        braid_angle=math.radians(v["braid_angle_deg"]),
        length=v["length_m"],
        force_model=v["force_model"],
    )


def arm_from_mapping(data: Any, where: str = "arm") -> PlanarArm:
    """A :class:`PlanarArm` from an ``arm`` section with a ``links`` list."""
    v = read_section(data, ARM_FIELDS, where, nested=("links",))
    links = []
    for i, item in enumerate(read_list(v["links"], f"{where}.links")):
        lv = read_section(item, LINK_FIELDS, f"{where}.links[{i}]")
        if lv["com_m"] is not None and lv["com_m"] > lv["length_m"]:
            raise ConfigError(f"{where}.links[{i}].com_m: must lie in [0, length_m = {lv['length_m']:g}]")
        links.append(Link(lv["length_m"], lv["mass_kg"], lv["inertia_kgm2"], lv["com_m"]))
    return PlanarArm(tuple(links), v["gravity_mps2"])


def joints_from_list(data: Any, muscle: Muscle, where: str = "joints") -> list[AntagonisticJoint]:
    """One :class:`AntagonisticJoint` per item; per-joint ``muscle_right``/``muscle_left`` override ``muscle``."""
    joints = []
    for i, item in enumerate(read_list(data, where)):
        at = f"{where}[{i}]"
        v = read_section(item, JOINT_FIELDS, at, nested=("muscle_right", "muscle_left"))
        right = muscle_from_mapping(v["muscle_right"], f"{at}.muscle_right") if v["muscle_right"] else muscle
        left = muscle_from_mapping(v["muscle_left"], f"{at}.muscle_left") if v["muscle_left"] else muscle
        try:
            joints.append(AntagonisticJoint(right, left, v["spool_radius_m"], v["pre_contraction_m"]))
        except ValueError as exc:
            raise ConfigError(f"{at}: {exc}") from None
    return joints


def manipulator_from_config(cfg: Mapping[str, Any]) -> PamManipulator:
    """The :class:`PamManipulator` described by the ``muscle``, ``arm`` and ``joints`` sections."""
    muscle = muscle_from_mapping(cfg.get("muscle"))
    arm = arm_from_mapping(cfg.get("arm"))
    joints = joints_from_list(cfg.get("joints"), muscle)
    if len(joints) != arm.dof:
        raise ConfigError(f"joints: {len(joints)} item(s) given but arm.links has {arm.dof}")
    return PamManipulator(arm, joints)


#: Top-level sections of a pam_arm config file (model here; the others are read by
#: pam_controller.config and pam_sim.scenario).
CONFIG_SECTIONS = ("muscle", "arm", "joints", "controller", "plant", "trajectory", "simulation")


def check_sections(cfg: Mapping[str, Any]) -> None:
    """ConfigError for a top-level key that is not a known section (a typo would else be ignored)."""
    unknown = sorted(set(map(str, cfg)) - set(CONFIG_SECTIONS))
    if unknown:
        raise ConfigError(f"unknown section(s) {', '.join(unknown)}; allowed: {', '.join(CONFIG_SECTIONS)}")


def default_config_path() -> Path:
    """The paper's configuration ``paper.yaml``: ``config/`` of the source tree or of the working
    directory, else ``share/pam_model/config/`` of an installed workspace (ament index)."""
    for folder in (Path(__file__).resolve().parents[3] / "config", Path.cwd() / "config"):
        if (folder / "paper.yaml").is_file():
            return folder / "paper.yaml"
    try:
        from ament_index_python.packages import get_package_share_directory

        installed = Path(get_package_share_directory("pam_model")) / "config" / "paper.yaml"
    except (ImportError, LookupError, OSError):  # no ament index, or pam_model not in it
        installed = None
    if installed is not None and installed.is_file():
        return installed
    raise ConfigError("config/paper.yaml not found (source tree, working directory, share/pam_model); pass a config file")


def load_config(path: str | Path) -> dict[str, Any]:
    """Read a YAML config file into a mapping; ConfigError on unreadable, non-mapping files or unknown sections."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"cannot read config {path}: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"config {path}: top level must be a mapping")
    try:
        check_sections(data)
    except ConfigError as exc:
        raise ConfigError(f"config {path}: {exc}") from None
    return data
