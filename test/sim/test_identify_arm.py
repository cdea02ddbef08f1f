"""``pam-arm identify arm`` and ``pam-arm excite`` offline.

The "real rig" is the offline sampled loop of a config with masses +15 % and pre-contractions −20 %,
its run written into a bag with rosbags.
"""
import numpy as np
import pytest
from rosbags.rosbag2 import Writer
from rosbags.typesys import Stores, get_typestore

from pam_model.config import load_valid_config, merged
from pam_sim.cli import main
from pam_sim.identify.arm_fit import ZeroPhaseFilter, differentiate, fit_arm
from pam_sim.identify.estimate import NotIdentifiable
from pam_sim.reference import reference_from_config
from pam_sim.scenario import load_scenario, scenario_from_config

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
TRUE_MASS = 1.15
TRUE_PRE_CONTRACTION = 0.8
NO_DISTURBANCE = {"plant": {"disturbance": {"amplitude_nm": [0.0, 0.0]}}}


def rig_config(nominal_cfg, extra=None):
    """Return the "real rig": the nominal config with masses +15 % (plant.mass_factor) and ΔL0 −20 %."""
    joints = [{**j, "pre_contraction_m": TRUE_PRE_CONTRACTION * j["pre_contraction_m"]} for j in nominal_cfg["joints"]]
    return merged(merged(nominal_cfg, {"plant": {"mass_factor": TRUE_MASS}, "joints": joints}), extra or {})


def write_run_bag(path, result, names=("joint1", "joint2"), topics=("/joint_states", "/muscle_pressures"), every=1):
    """One joint_states and one muscle_pressures message per step of an offline run, as the lockstep graph.

    ``every``: record every that many steps only (a recorder at a lower rate than the control loop).
    """
    dim = T["std_msgs/msg/MultiArrayDimension"]
    n = len(names)
    layout = T["std_msgs/msg/MultiArrayLayout"](dim=[dim(label="joint", size=n, stride=2 * n),
                                                     dim(label="muscle", size=2, stride=2)], data_offset=0)
    with Writer(path, version=9) as w:
        types = {"/joint_states": "sensor_msgs/msg/JointState", "/muscle_pressures": "std_msgs/msg/Float64MultiArray"}
        conns = {name: w.add_connection(name, types[name], typestore=TS) for name in topics}
        for k in range(0, len(result.t), every):
            t = result.t[k]
            sec, nsec = divmod(round(t * 1e9), 10**9)
            header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=int(sec), nanosec=int(nsec)),
                                              frame_id="")
            msgs = {"/joint_states": T["sensor_msgs/msg/JointState"](
                        header=header, name=list(names), position=result.q[k], velocity=result.qd[k],
                        effort=np.zeros(0)),
                    "/muscle_pressures": T["std_msgs/msg/Float64MultiArray"](
                        layout=layout, data=np.ascontiguousarray(result.p_applied[k]).ravel())}
            for i, name in enumerate(topics):
                w.write(conns[name], 10**9 + k * 10**6 + i, TS.serialize_cdr(msgs[name], types[name]))


@pytest.fixture(scope="module")
def excitation(tmp_path_factory, config_dir):
    """``pam-arm excite`` for the nominal rig config, then the "real rig" running it offline, as a bag."""
    tmp = tmp_path_factory.mktemp("excite")
    nominal = config_dir / "rig.yaml"
    excite = tmp / "excite.yaml"
    assert main(["excite", "--config", str(nominal), "--duration", "10", "--components", "3", "-o", str(excite)]) == 0
    scenario = scenario_from_config(rig_config(load_valid_config(excite), NO_DISTURBANCE))
    result = scenario.run()
    write_run_bag(tmp / "bag", result)
    return nominal, excite, tmp / "bag", scenario, result


def test_excite_writes_a_multisine_inside_the_stops_and_the_envelope(excitation, config_dir):
    from pam_sim.studies.feasibility import feasibility

    nominal, excite, _, _, result = excitation
    cfg = load_valid_config(excite)
    assert cfg["trajectory"]["type"] == "multisine" and cfg["simulation"]["duration_s"] == 10.0
    assert cfg["controller"] == load_valid_config(nominal)["controller"]
    scenario = load_scenario(excite)
    assert feasibility(scenario).feasible
    lo, hi = scenario.build_plant().stops
    assert np.all((result.q > lo) & (result.q < hi))
    # the joints move at frequencies of their own (interleaved components)
    amplitude = np.array(cfg["trajectory"]["amplitude_rad"])
    assert not np.any((amplitude[0] != 0) & (amplitude[1] != 0))


def test_identify_arm_recovers_masses_and_pre_contractions_within_5_percent(excitation, tmp_path, capsys):
    nominal, _, bag, _, _ = excitation
    out = tmp_path / "arm.yaml"
    assert main(["identify", "arm", str(bag), "--config", str(nominal), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "arm.links[0].mass_kg" in text and "residual RMS per joint" in text and "warning" not in text
    got, nominal_cfg = load_valid_config(out), load_valid_config(nominal)
    for i, link in enumerate(got["arm"]["links"]):
        assert link["mass_kg"] == pytest.approx(TRUE_MASS * nominal_cfg["arm"]["links"][i]["mass_kg"], rel=0.05)
    for i, joint in enumerate(got["joints"]):
        truth = TRUE_PRE_CONTRACTION * nominal_cfg["joints"][i]["pre_contraction_m"]
        assert joint["pre_contraction_m"] == pytest.approx(truth, rel=0.05)
    assert (tmp_path / "arm.png").stat().st_size > 0


def test_a_constant_trajectory_is_refused_naming_the_parameters(config_dir, tmp_path, capsys):
    # 2.5 s: about the shortest hold whose filter edges (EDGE_PERIODS at CUTOFF_HZ) leave samples to fit; the
    # search on it runs to its evaluation budget, so its cost grows with the samples: recorded at 100 Hz
    # (131 samples; every 1 kHz step gives 1,301 and the same refusal, 2.5x the time)
    nominal = config_dir / "rig.yaml"
    cfg = rig_config(load_valid_config(nominal), {"trajectory": {"type": "hold", "position_rad": [0.2, 0.2]},
                                                   "simulation": {"duration_s": 2.5}, **NO_DISTURBANCE})
    result = scenario_from_config(cfg).run()
    write_run_bag(tmp_path / "hold", result, every=10)
    code = main(["identify", "arm", str(tmp_path / "hold"), "--config", str(nominal), "-o", str(tmp_path / "a.yaml")])
    err = capsys.readouterr().err
    assert code == 1 and "not identifiable" in err and "mass_kg" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "a.yaml").exists()


def test_an_unmodelled_disturbance_is_refused_as_several_minima(excitation, tmp_path, capsys):
    """The simulator's test disturbance (0.08 cos 2t N·m on joint 1) left on during the excitation run."""
    nominal, excite, _, _, _ = excitation
    result = scenario_from_config(rig_config(load_valid_config(excite))).run()
    write_run_bag(tmp_path / "disturbed", result)
    code = main(["identify", "arm", str(tmp_path / "disturbed"), "--config", str(nominal),
                 "-o", str(tmp_path / "a.yaml")])
    err = capsys.readouterr().err
    assert code == 1 and "several minima" in err and "not identifiable" in err, err
    assert not (tmp_path / "a.yaml").exists()


def test_a_bag_without_the_needed_topics_names_them(excitation, tmp_path, capsys):
    nominal, _, _, _, result = excitation
    write_run_bag(tmp_path / "states", result, topics=("/joint_states",))
    code = main(["identify", "arm", str(tmp_path / "states"), "--config", str(nominal), "-o", str(tmp_path / "a.yaml")])
    err = capsys.readouterr().err
    assert code == 1 and "no muscle_pressures messages" in err and "/joint_states" in err


def test_fitting_fewer_samples_than_parameters_is_refused(config_dir):
    cfg = load_valid_config(config_dir / "rig.yaml")
    t = np.arange(100) * 1e-3
    with pytest.raises(Exception, match="samples"):
        differentiate(t, np.zeros((100, 2)), np.full((100, 2, 2), 3e5), "short")
    data = differentiate(np.arange(3000) * 1e-3, np.full((3000, 2), 0.2), np.full((3000, 2, 2), 3e5), "still")
    with pytest.raises(NotIdentifiable, match=r"cannot determine joints\[0\].pre_contraction_m"):
        fit_arm(cfg, data, least_force=0.0)


@pytest.mark.parametrize("shape", [(200,), (200, 2), (40, 2, 2)])
@pytest.mark.parametrize("order, cutoff_hz", [(4, 5.0), (3, 20.0)])
def test_the_zero_phase_filter_is_scipys_sosfiltfilt(shape, order, cutoff_hz):
    from scipy.signal import butter, sosfiltfilt

    x = np.random.default_rng(len(shape) + order).normal(size=shape).cumsum(axis=0)
    smooth = ZeroPhaseFilter.butter(order, cutoff_hz, 100.0)
    expected = sosfiltfilt(butter(order, cutoff_hz, fs=100.0, output="sos"), x, axis=0)
    np.testing.assert_allclose(smooth(x), expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())


def test_the_zero_phase_filter_refuses_too_few_samples():
    smooth = ZeroPhaseFilter.butter(4, 5.0, 100.0)
    with pytest.raises(ValueError, match="too few for a zero-phase filter"):
        smooth(np.zeros(smooth.pad))


def test_multisine_reference_derivatives_and_fade_in():
    ref = reference_from_config({"type": "multisine", "frequency_hz": [0.3, 0.7],
                                 "amplitude_rad": [[0.4, 0.0], [0.0, 0.2]],
                                 "phase_rad": [[0.1, 0.0], [0.0, -0.5]], "offset_rad": [0.1, -0.1], "fade_s": 1.0}, 2)
    start = ref(0.0)
    assert np.allclose(start.q, [0.1, -0.1]) and np.allclose(start.qd, 0.0) and np.allclose(start.qdd, 0.0)
    h = 1e-5
    for t in (0.3, 0.999, 2.5):
        assert np.allclose((ref(t + h).q - ref(t - h).q) / (2 * h), ref(t).qd, atol=1e-6)
        assert np.allclose((ref(t + h).qd - ref(t - h).qd) / (2 * h), ref(t).qdd, atol=1e-5)


@pytest.mark.parametrize("section, expected", [
    ({"frequency_hz": [0.5]}, "amplitude_rad: required"),
    ({"frequency_hz": [0.5], "amplitude_rad": [[0.1, 0.2], [0.1]]}, "amplitude_rad[0]: expected 1 finite"),
    ({"frequency_hz": [-0.5], "amplitude_rad": [[0.1], [0.1]]}, "frequencies must be finite and > 0"),
    ({"amplitude_rad": [[0.1], [0.1]]}, "frequency_hz: expected a list"),
    ({"frequency_hz": [0.5], "amplitude_rad": [[0.1], [0.1]], "colour": 1}, "unknown key(s) colour"),
])
def test_bad_multisine_sections_name_the_key(section, expected):
    from pam_model.schema import ConfigError

    with pytest.raises(ConfigError, match=expected.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")
                       .replace("]", r"\]")):
        reference_from_config({"type": "multisine", **section}, 2)


def test_excite_refuses_bad_arguments(config_dir, tmp_path, capsys):
    assert main(["excite", "--config", str(config_dir / "rig.yaml"), "--band", "1.0", "0.5"]) == 2
    assert "--band needs LOW ≤ HIGH" in capsys.readouterr().err
    assert main(["excite", "--config", str(config_dir / "rig.yaml"), "--amplitude", "1", "2", "3"]) == 2
    assert "--amplitude needs 1 or 2" in capsys.readouterr().err
    assert main(["excite", "--config", str(config_dir / "rig.yaml"), "--offset", "3.4", "--duration", "5"]) == 1
    assert "fits the joint stops and the torque envelope" in capsys.readouterr().err
