"""The generated URDF, read by an independent parser (yourdfpy), against pam_model's arm."""
from __future__ import annotations

import io
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from pam_model.config import load_valid_config
from pam_sim.description import TIP_LINK, robot_description
from pam_sim.scenario import scenario_from_config

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = ["paper.yaml", "rig.yaml", "three_link.yaml"]


def parsed(cfg):
    # imported here, not at collection: trimesh, which it imports, costs every worker that collects this module ~1 s
    yourdfpy = pytest.importorskip("yourdfpy")
    return yourdfpy.URDF.load(io.StringIO(robot_description(cfg)), load_meshes=False)


def configs():
    out = [load_valid_config(ROOT / "config" / name) for name in CONFIGS]
    upright = load_valid_config(ROOT / "config" / "paper.yaml")
    upright["arm"] = dict(upright["arm"], gravity_mps2=-9.81,
                          links=[{"length_m": 0.25, "mass_kg": 0.4, "com_m": 0.08, "inertia_kgm2": 0.002},
                                 {"length_m": 0.2, "mass_kg": 0.3}])
    return out + [upright]


def com_frames(robot, scenario, q):
    """World transforms of each link's centre of mass at q (URDF forward kinematics)."""
    robot.update_cfg(q)
    frames = []
    for i in range(scenario.dof):
        link = robot.link_map[f"link{i + 1}"]
        frames.append(robot.get_transform(f"link{i + 1}", "base_link") @ link.inertial.origin)
    return frames


@pytest.mark.parametrize("index", range(4))
def test_urdf_forward_kinematics_and_mass_matrix_match_the_model(index):
    cfg = configs()[index]
    scenario = scenario_from_config(cfg)
    arm = scenario.control.manipulator.arm
    robot = parsed(cfg)
    lo, hi = scenario.joint_limits
    assert robot.actuated_joint_names == [f"joint{i + 1}" for i in range(scenario.dof)]
    for i, name in enumerate(robot.actuated_joint_names):
        limit = robot.joint_map[name].limit
        assert (limit.lower, limit.upper) == pytest.approx((lo[i], hi[i]), abs=1e-10) and limit.effort > 0
    rng = np.random.default_rng(index)
    for q in rng.uniform(lo, hi, size=(20, scenario.dof)):
        joints, coms = arm.frame_positions(q)
        robot.update_cfg(q)
        for i in range(scenario.dof):
            origin = robot.get_transform(f"link{i + 1}", "base_link")[:3, 3]
            assert origin[[0, 2]] == pytest.approx(joints[i], abs=1e-12) and origin[1] == 0.0
        tip = robot.get_transform(TIP_LINK, "base_link")[:3, 3]
        assert tip[[0, 2]] == pytest.approx(joints[-1], abs=1e-12)
        frames = com_frames(robot, scenario, q)
        assert np.array([f[[0, 2], 3] for f in frames]) == pytest.approx(coms, abs=1e-12)
        # M(q) = Σ m Jvᵀ Jv + Jωᵀ R I Rᵀ Jω, Jacobians by central differences of the URDF's frames
        h = 1e-6
        plus = [com_frames(robot, scenario, q + h * e) for e in np.eye(scenario.dof)]
        minus = [com_frames(robot, scenario, q - h * e) for e in np.eye(scenario.dof)]
        mass = np.zeros((scenario.dof, scenario.dof))
        for i, frame in enumerate(frames):
            link = robot.link_map[f"link{i + 1}"]
            jv = np.stack([(p[i][:3, 3] - m[i][:3, 3]) / (2 * h) for p, m in zip(plus, minus)], axis=1)
            skews = [(p[i][:3, :3] - m[i][:3, :3]) / (2 * h) @ frame[:3, :3].T for p, m in zip(plus, minus)]
            jw = np.stack([[s[2, 1], s[0, 2], s[1, 0]] for s in skews], axis=1)
            rot = frame[:3, :3]
            inertia = rot @ link.inertial.inertia @ rot.T
            mass += link.inertial.mass * jv.T @ jv + jw.T @ inertia @ jw
        assert mass == pytest.approx(arm.mass_matrix(q), rel=1e-7, abs=1e-10)


def test_pam_arm_urdf_prints_it_and_refuses_a_bad_config(tmp_path):
    out = subprocess.run([sys.executable, "-m", "pam_sim.cli", "urdf", "--config", str(ROOT / "config" / "rig.yaml")],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout == robot_description(load_valid_config(ROOT / "config" / "rig.yaml"),
                                           source=str(ROOT / "config" / "rig.yaml"))
    bad = tmp_path / "bad.yaml"
    bad.write_text("arm: {links: [{length_m: -1, mass_kg: 1}]}\n")
    out = subprocess.run([sys.executable, "-m", "pam_sim.cli", "urdf", "--config", str(bad)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "invalid configuration" in out.stderr and "Traceback" not in out.stderr
