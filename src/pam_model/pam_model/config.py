"""Loading a pam_arm YAML config file (see ``config/paper.yaml``) and the model's sections.

Every key carries its unit in its name (``_m``, ``_pa``, ``_deg``, ``_kg`` ...). Errors are
:class:`~pam_model.schema.ConfigError` messages naming the offending key path and the
allowed range. This module owns the ``muscle``, ``arm`` and ``joints`` sections; the other
sections belong to the packages that use them, each registered as a
:class:`~pam_model.schema.Section` entry point (group ``pam_arm.config_sections``), so
:func:`load_config` validates a whole file, section by section, by its owners, without
knowing them.
"""
from __future__ import annotations

from functools import lru_cache
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any, Mapping

import yaml

from .arm import Link, PlanarArm
from .joint import AntagonisticJoint
from .manipulator import PamManipulator
from .muscle import MUSCLE_FIELDS, Muscle, muscle_from_mapping
from .schema import SECTION_GROUP, ConfigError, Field, Section, read_list, read_section, read_vector, shorten

__all__ = [
    "ARM_FIELDS", "JOINT_FIELDS", "LINK_FIELDS", "MUSCLE_FIELDS", "SECTIONS", "ConfigError", "Field",
    "EXTENDS_KEY", "arm_from_mapping", "check_sections", "config_sections", "joints_from_list", "load_config",
    "load_valid_config", "manipulator_from_config", "merged",
    "muscle_from_mapping", "read_list", "read_section", "read_vector", "validate_config",
]


LINK_FIELDS = (
    Field("length_m", required=True, low=0.0, high=10.0, low_open=True, unit="m", description="Link length"),
    Field("mass_kg", required=True, low=0.0, high=1e3, low_open=True, unit="kg", description="Link mass"),
    Field("inertia_kgm2", None, 0.0, 1e3, unit="kg·m²",
          description="Inertia about the centre of mass (null: m L²/2, the paper's value)"),
    Field("com_m", None, 0.0, 10.0, unit="m", description="Centre of mass from the joint (null: l/2)"),
)
#: gravity_mps2 carries the gravity-sign convention: > 0 means q is measured from the downward
#: vertical (G = +g ξ(q), the paper's eq 56); < 0 means from the upward vertical (G = −|g| ξ(q)).
ARM_FIELDS = (Field("gravity_mps2", 9.81, -100.0, 100.0, unit="m/s²", description="Gravity (sign: convention of q)"),)
JOINT_FIELDS = (
    Field("spool_radius_m", 0.015, 0.0, 1.0, low_open=True, unit="m", description="Spool (pulley) radius"),
    Field("pre_contraction_m", None, 0.0, 10.0, unit="m",
          description="Pre-contraction of each muscle at q = 0 (null: the joint's default)"),
)


def arm_from_mapping(data: Any, where: str = "arm") -> PlanarArm:
    """Return a :class:`PlanarArm` from an ``arm`` section with a ``links`` list."""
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
    """Return the :class:`PamManipulator` described by the ``muscle``, ``arm`` and ``joints`` sections."""
    muscle = muscle_from_mapping(cfg.get("muscle"))
    arm = arm_from_mapping(cfg.get("arm"))
    joints = joints_from_list(cfg.get("joints"), muscle)
    if len(joints) != arm.dof:
        raise ConfigError(f"joints: {len(joints)} item(s) given but arm.links has {arm.dof}")
    return PamManipulator(arm, joints)




def _check_model(cfg: Mapping[str, Any]) -> None:
    manipulator_from_config(cfg)


SECTIONS = tuple(Section(name, _check_model) for name in ("muscle", "arm", "joints"))
"""The sections owned here (registered in pam_model's setup.py; validated together, since the
joints are checked against the arm's links)."""


@lru_cache(maxsize=1)
def config_sections() -> dict[str, Section]:
    """Every registered section, ``{name: Section}``.

    The tuples of :class:`Section` that the installed pam_arm packages register under the
    entry-point group ``pam_arm.config_sections`` (model first, then in the order of the
    registering modules).
    """
    found: dict[str, Section] = {}
    points = sorted(entry_points(group=SECTION_GROUP), key=lambda p: (p.value != f"{__name__}:SECTIONS", p.value))
    for point in points:
        for section in point.load():
            if section.name in found:
                raise ConfigError(f"config section {section.name!r} is registered twice (again by {point.value})")
            found[section.name] = section
    return found


def check_sections(cfg: Mapping[str, Any]) -> None:
    """ConfigError for a top-level key that no installed package registers (a typo would else be ignored)."""
    sections = config_sections()
    if not sections:
        raise ConfigError("no config sections are registered: install the pam_arm packages (pip install -e, "
                          "or colcon build)")
    unknown = sorted(set(map(str, cfg)) - set(sections))
    if unknown:
        raise ConfigError(f"unknown section(s) {shorten(', '.join(unknown))}; allowed: {', '.join(sections)}")


def validate_config(cfg: Mapping[str, Any]) -> None:
    """Validate a whole loaded config.

    Every top-level key must be a registered section and each section is checked by its owner
    (the first error is raised as one ConfigError line).
    """
    check_sections(cfg)
    checked = []
    for section in config_sections().values():
        if section.validate not in checked:
            checked.append(section.validate)
            section.validate(cfg)


EXTENDS_KEY = "extends"
"""Top-level key of an overlay: the config file it modifies (a path relative to the overlay's folder)."""
MAX_EXTENDS = 16
"""Longest chain of overlays :func:`load_config` follows."""


def merged(base: Mapping[str, Any], overlay: Mapping[str, Any]) -> dict[str, Any]:
    """Return ``base`` with ``overlay`` laid over it.

    Mappings merge key by key (recursively), except that a mapping that names another ``type`` than the
    base's replaces it (its keys belong to its type, e.g. a ``multisine`` trajectory over a ``sinusoid``);
    any other value of the overlay (a number, a string, a list such as ``arm.links``) replaces the base's.
    """
    out = dict(base)
    for key, value in overlay.items():
        below = out.get(key)
        mergeable = isinstance(value, Mapping) and isinstance(below, Mapping) \
            and value.get("type", below.get("type")) == below.get("type")
        out[key] = merged(below, value) if mergeable else value
    return out


_FAST_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
"""libyaml's safe loader where PyYAML has it (about 14x faster on config/*.yaml, the same data)."""


def _read_yaml(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text(encoding="utf-8")
        try:
            data = yaml.load(text, Loader=_FAST_LOADER)
        except yaml.YAMLError:  # the pure-Python parser's message shows the offending line and character
            data = yaml.safe_load(text)
    except UnicodeDecodeError:
        raise ConfigError(f"cannot read config {path}: not a UTF-8 text (YAML) file") from None
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"cannot read config {path}: {shorten(' '.join(str(exc).split()), 200)}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"config {path}: top level must be a mapping")
    return data


def load_config(path: str | Path) -> dict[str, Any]:
    """Read a YAML config file into a mapping.

    ConfigError on unreadable, binary or non-mapping files and unknown sections. The sections
    themselves are checked by their readers (a file may hold only some sections);
    :func:`load_valid_config` checks them all.

    An **overlay** names the file it modifies under :data:`EXTENDS_KEY` (relative to the
    overlay's own folder, or absolute) and holds only what differs; it is :func:`merged` over
    that file, which may itself be an overlay (a chain of at most :data:`MAX_EXTENDS`).
    """
    chain: list[Path] = []
    layers = []
    current: Any = Path(path)
    while current is not None:
        data = _read_yaml(current)
        resolved = current.resolve()
        if resolved in chain or len(chain) >= MAX_EXTENDS:
            raise ConfigError(f"config {path}: {EXTENDS_KEY} chain {' -> '.join(map(str, chain + [resolved]))} "
                              f"loops or is longer than {MAX_EXTENDS} files")
        chain.append(resolved)
        base = data.pop(EXTENDS_KEY, None)
        if base is not None and not isinstance(base, str):
            raise ConfigError(f"config {current}: {EXTENDS_KEY} must be a file path, got {shorten(repr(base))}")
        try:
            check_sections(data)
        except ConfigError as exc:
            raise ConfigError(f"config {current}: {exc}") from None
        layers.append(data)
        current = None if base is None else current.parent / base
    cfg: dict[str, Any] = {}
    for layer in reversed(layers):
        cfg = merged(cfg, layer)
    return cfg


def load_valid_config(path: str | Path) -> dict[str, Any]:
    """:func:`load_config` then :func:`validate_config`: the one check on load of every node and CLI.

    The ConfigError names the file and the first invalid key.
    """
    cfg = load_config(path)
    try:
        validate_config(cfg)
    except ConfigError as exc:
        raise ConfigError(f"config {path}: {exc}") from None
    return cfg
