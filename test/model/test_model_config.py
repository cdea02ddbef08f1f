"""config/paper.yaml and the validation of the model sections (muscle, arm, joints)."""
import copy
import math

import numpy as np
import pytest
import yaml

from pam_model import AntagonisticJoint, ConfigError, Muscle, PamManipulator, load_config, manipulator_from_config
from pam_model.config import muscle_from_mapping


@pytest.fixture(scope="module")
def paper_cfg(config_dir):
    return load_config(config_dir / "paper.yaml")


def model_sections(cfg):
    return {k: copy.deepcopy(cfg[k]) for k in ("muscle", "arm", "joints")}


def test_paper_yaml_muscle_is_table_1(paper_cfg):
    m = Muscle.from_config(paper_cfg["muscle"])
    assert m.shear_modulus == 217.3e3
    assert (m.inner_radius, m.outer_radius, m.length) == (2.7e-3, 4.7e-3, 0.185)
    assert m.braid_angle == pytest.approx(math.radians(67.0), rel=1e-15)
    assert m.force_model == "neo_hookean"
    assert m == Muscle.paper()


def test_paper_yaml_builds_the_paper_manipulator(paper_cfg):
    man = manipulator_from_config(paper_cfg)
    ref = PamManipulator.paper()
    assert man.dof == 2
    for link in man.arm.links:  # Table 2, "200 g" read as 0.2 m
        assert (link.length, link.mass, link.com) == (0.2, 0.3, 0.1)
        assert link.inertia == pytest.approx(0.5 * 0.3 * 0.2**2, rel=1e-15)
    assert man.arm.gravity == 9.81
    assert np.array_equal(man.spool_radii, [0.015, 0.015])
    for joint in man.joints:
        assert joint.pre_contraction == pytest.approx(np.pi * 0.015, rel=1e-15)
        assert joint.right == joint.left == Muscle.paper()
    q, p0 = np.array([0.4, -0.2]), np.full((2, 2), 3.5e5)
    assert np.array_equal(man.h_and_nu(q, p0)[0], ref.h_and_nu(q, p0)[0])
    assert np.array_equal(man.arm.mass_matrix(q), ref.arm.mass_matrix(q))


def test_defaults_are_the_paper_values():
    assert muscle_from_mapping({}) == Muscle.paper()
    assert muscle_from_mapping(None) == Muscle.paper()


def test_optional_link_and_joint_keys(paper_cfg):
    cfg = model_sections(paper_cfg)
    cfg["arm"]["links"][1].update(inertia_kgm2=0.004, com_m=0.15)
    cfg["joints"][0].update(pre_contraction_m=0.03)
    cfg["joints"][1]["muscle_right"] = {"shear_modulus_pa": 3e5}
    man = manipulator_from_config(cfg)
    assert (man.arm.links[1].inertia, man.arm.links[1].com) == (0.004, 0.15)
    assert man.joints[0].pre_contraction == 0.03
    assert man.joints[1].right.shear_modulus == 3e5
    assert man.joints[1].right.length == 0.185  # a per-joint override starts from Table 1
    assert man.joints[1].left == Muscle.paper()


def test_yaml_number_forms(tmp_path):
    # PyYAML (YAML 1.1) reads 2.173e+5 as a float but 217.3e3 as a string: the latter is refused
    good = tmp_path / "good.yaml"
    good.write_text("muscle: {shear_modulus_pa: 2.173e+5, length_m: 1}\n")
    m = muscle_from_mapping(load_config(good)["muscle"])
    assert m.shear_modulus == 217300.0 and m.length == 1.0
    bad = tmp_path / "bad.yaml"
    bad.write_text("muscle: {shear_modulus_pa: 217.3e3}\n")
    with pytest.raises(ConfigError, match=r"muscle\.shear_modulus_pa: expected a number .*'217\.3e3'"):
        muscle_from_mapping(load_config(bad)["muscle"])


def _set(path, value):
    def edit(cfg):
        node = cfg
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value
    return edit


def _delete(path):
    def edit(cfg):
        node = cfg
        for key in path[:-1]:
            node = node[key]
        del node[path[-1]]
    return edit


BAD = {
    "unknown muscle key": (_set(("muscle", "wall_mm"), 2.0),
                           r"^muscle: unknown key\(s\) wall_mm; allowed: shear_modulus_pa"),
    "unknown link key": (_set(("arm", "links", 0, "mass"), 0.3), r"^arm\.links\[0\]: unknown key\(s\) mass;"),
    "negative radius": (_set(("muscle", "inner_radius_m"), -0.001),
                        r"^muscle\.inner_radius_m: -0\.001 is outside the allowed range \(0, 0\.1\]"),
    "zero outer radius": (_set(("muscle", "outer_radius_m"), 0),
                          r"^muscle\.outer_radius_m: 0 is outside the allowed range \(0, 0\.1\]"),
    "inner > outer": (_set(("muscle", "inner_radius_m"), 0.005),
                      r"^muscle\.inner_radius_m: must not exceed outer_radius_m \(0\.0047 m\)"),
    "braid angle 90": (_set(("muscle", "braid_angle_deg"), 90.0),
                       r"^muscle\.braid_angle_deg: 90\.0 is outside the allowed range \(0, 90\)"),
    "unknown force model": (_set(("muscle", "force_model"), "mooney"),
                            r"^muscle\.force_model: 'mooney' is not allowed; expected one of 'neo_hookean', 'gaylord'"),
    "missing link mass": (_delete(("arm", "links", 1, "mass_kg")),
                          r"^arm\.links\[1\]\.mass_kg: required key is missing \(\(0, 1000\]\)"),
    "missing link length": (_delete(("arm", "links", 0, "length_m")),
                            r"^arm\.links\[0\]\.length_m: required key is missing"),
    "no links": (_set(("arm", "links"), []), r"^arm\.links: expected a list of at least 1 item"),
    "com beyond link": (_set(("arm", "links", 0, "com_m"), 0.3),
                        r"^arm\.links\[0\]\.com_m: must lie in \[0, length_m = 0\.2\]"),
    "too few joints": (lambda cfg: cfg["joints"].pop(), r"^joints: 1 item\(s\) given but arm\.links has 2"),
    "too many joints": (lambda cfg: cfg["joints"].append({"spool_radius_m": 0.015}),
                        r"^joints: 3 item\(s\) given but arm\.links has 2"),
    "string for number": (_set(("muscle", "shear_modulus_pa"), "217kPa"),
                          r"^muscle\.shear_modulus_pa: expected a number in \[0, 1e\+09\], got '217kPa'"),
    "string for link mass": (_set(("arm", "links", 0, "mass_kg"), "0.3"),
                             r"^arm\.links\[0\]\.mass_kg: expected a number in \(0, 1000\], got '0\.3'"),
    "bool for number": (_set(("joints", 0, "spool_radius_m"), True),
                        r"^joints\[0\]\.spool_radius_m: expected a number"),
    "nan": (_set(("arm", "gravity_mps2"), float("nan")),
            r"^arm\.gravity_mps2: nan is outside the allowed range \[-100, 100\]"),
    "pre-contraction too long": (_set(("joints", 0, "pre_contraction_m"), 0.2),
                                 r"^joints\[0\]: joint parameter pre_contraction must lie in \[0, muscle length\) m"),
    "bad per-joint muscle": (_set(("joints", 1, "muscle_left"), {"length_m": -1}),
                             r"^joints\[1\]\.muscle_left\.length_m: -1 is outside the allowed range \(0, 10\]"),
    "section not a mapping": (_set(("muscle",), [1, 2]), r"^muscle: expected a mapping, got list"),
}


@pytest.mark.parametrize("case", BAD)
def test_bad_values_name_the_key_and_the_range(paper_cfg, case):
    edit, pattern = BAD[case]
    cfg = model_sections(paper_cfg)
    edit(cfg)
    with pytest.raises(ConfigError, match=pattern):
        manipulator_from_config(cfg)
    assert issubclass(ConfigError, ValueError)


def test_unreadable_and_non_mapping_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read config"):
        load_config(tmp_path / "missing.yaml")
    broken = tmp_path / "broken.yaml"
    broken.write_text("muscle: [unclosed\n")
    with pytest.raises(ConfigError, match="cannot read config"):
        load_config(broken)
    scalar = tmp_path / "scalar.yaml"
    scalar.write_text("42\n")
    with pytest.raises(ConfigError, match="top level must be a mapping"):
        load_config(scalar)


def test_a_file_that_does_not_parse_is_named_with_its_line_and_character(tmp_path):
    # libyaml reads the files; its messages name neither the text nor a tab, the pure-Python parser's do
    for text, shown in (("arm:\n  gravity_mps2: 9.81: 1\n", "line 2, column 21: gravity_mps2: 9.81: 1 ^"),
                        ("arm:\n\tlinks: []\n", "found character '\\t' that cannot start any token")):
        path = tmp_path / "broken.yaml"
        path.write_text(text)
        with pytest.raises(ConfigError) as info:
            load_config(path)
        message = str(info.value)
        assert message.startswith(f"cannot read config {path}: ") and shown in message and "\n" not in message


def test_config_round_trips_through_yaml(paper_cfg, tmp_path):
    path = tmp_path / "copy.yaml"
    path.write_text(yaml.safe_dump(model_sections(paper_cfg)))
    man = manipulator_from_config(load_config(path))
    assert all(isinstance(j, AntagonisticJoint) for j in man.joints)
    assert man.joints[0].right == Muscle.paper()


def test_misspelled_section_is_rejected_not_ignored(paper_cfg, tmp_path):
    cfg = copy.deepcopy(paper_cfg)
    cfg["simulaton"] = cfg.pop("simulation")
    path = tmp_path / "typo.yaml"
    path.write_text(yaml.safe_dump(cfg))
    with pytest.raises(ConfigError, match="unknown section.*simulaton"):
        load_config(path)
