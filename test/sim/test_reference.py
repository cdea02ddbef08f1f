"""Desired trajectories (pam_sim.reference): derivative consistency, waypoints, config errors."""
import numpy as np
import pytest

from pam_model.config import ConfigError
from pam_sim.reference import Hold, QuinticWaypoints, Sinusoid, reference_from_config, reference_path

H = 1e-5  # central-difference step [s]: truncation ~H² |q'''| ≈ 1e-10, rounding ~eps/H ≈ 1e-11


def central_difference(ref, t):
    """(dq/dt, dq̇/dt) of ``ref`` at t by central differences."""
    ahead, behind = ref(t + H), ref(t - H)
    return (ahead.q - behind.q) / (2 * H), (ahead.qd - behind.qd) / (2 * H)


def assert_derivatives_consistent(ref, times):
    for t in times:
        r = ref(t)
        dq, dqd = central_difference(ref, t)
        scale = 1.0 + np.abs(r.qd).max() + np.abs(r.qdd).max()
        assert dq == pytest.approx(r.qd, abs=1e-8 * scale), f"q̇ at t = {t}"
        assert dqd == pytest.approx(r.qdd, abs=1e-8 * scale), f"q̈ at t = {t}"


def test_default_sinusoid_is_eq_59():
    ref = Sinusoid()
    for t in np.linspace(0.0, 10.0, 11):
        assert ref(t).q == pytest.approx([np.sin(t), 0.25 * np.sin(2 * t)], abs=1e-15)


@pytest.mark.parametrize("ref", [
    Sinusoid(),
    Sinusoid(amplitude=(0.5, 0.3, 0.2), frequency=(1.0, 1.5, 4.0), phase=(0.3, -1.0, 2.0), offset=(0.1, 0.0, -0.2)),
], ids=["paper", "three-joint"])
def test_sinusoid_derivatives_are_consistent(ref):
    assert_derivatives_consistent(ref, np.linspace(0.0, 10.0, 41))


def test_sinusoid_samples_are_the_array_expressions_of_its_parameters():
    ref = Sinusoid(amplitude=(0.5, 0.3, 0.2), frequency=(1.0, 1.5, 4.0), phase=(0.3, -1.0, 2.0),
                   offset=(0.1, 0.0, -0.2))
    a, w, phase, offset = ref.amplitude, ref.frequency, ref.phase, ref.offset
    for t in np.random.default_rng(3).uniform(-20.0, 20.0, 200):
        r = ref(t)
        arg = w * t + phase
        for got, want in zip(r, (offset + a * np.sin(arg), a * w * np.cos(arg), -a * w * w * np.sin(arg))):
            assert got.shape == (3,) and got.dtype == np.float64
            np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize("ref", [
    Sinusoid(),
    Sinusoid(amplitude=(0.5, 0.3, 0.2), frequency=(1.0, 1.5, 4.0), phase=(0.3, -1.0, 2.0), offset=(0.1, 0.0, -0.2)),
], ids=["paper", "three-joint"])
def test_sinusoid_path_is_its_samples_bit_for_bit(ref):
    times = np.random.default_rng(4).uniform(-20.0, 20.0, 257)
    path = reference_path(ref, times)
    for j, field in enumerate(path):
        assert field.shape == (times.size, len(ref.amplitude)) and field.flags.c_contiguous
        assert np.array_equal(field, np.array([ref(t)[j] for t in times]))


QUINTIC = QuinticWaypoints(times=[0.5, 1.5, 2.25, 4.0], points=[[0.0, 0.2, -0.1], [0.8, -0.3, 0.0], [0.8, 0.4, 0.5],
                                                                [-0.2, 0.0, 0.1]])


def test_quintic_derivatives_are_consistent_inside_segments():
    times = QUINTIC.times
    inner = np.concatenate([np.linspace(a, b, 9)[1:-1] for a, b in zip(times[:-1], times[1:])])
    assert_derivatives_consistent(QUINTIC, inner)


def test_quintic_passes_through_every_waypoint_at_rest():
    for t, point in zip(QUINTIC.times, QUINTIC.points):
        r = QUINTIC(t)
        assert r.q == pytest.approx(point, abs=1e-14)
        assert r.qd == pytest.approx(np.zeros(3), abs=1e-14)
        assert r.qdd == pytest.approx(np.zeros(3), abs=1e-14)


def test_quintic_is_twice_continuously_differentiable_across_waypoints():
    for t in QUINTIC.times[1:-1]:
        before, after = QUINTIC(t - 1e-9), QUINTIC(t + 1e-9)
        for a, b in zip(before, after):
            assert a == pytest.approx(b, abs=1e-6)


def test_quintic_segments_do_not_overshoot_their_waypoints():
    # the rest-to-rest blend 10x³ − 15x⁴ + 6x⁵ is monotone on [0, 1]
    for i, (a, b) in enumerate(zip(QUINTIC.times[:-1], QUINTIC.times[1:])):
        q = np.array([QUINTIC(t).q for t in np.linspace(a, b, 101)])
        lo = np.minimum(QUINTIC.points[i], QUINTIC.points[i + 1])
        hi = np.maximum(QUINTIC.points[i], QUINTIC.points[i + 1])
        assert np.all(q >= lo - 1e-15) and np.all(q <= hi + 1e-15)
        assert np.all(np.diff(q, axis=0) * np.sign(QUINTIC.points[i + 1] - QUINTIC.points[i]) >= -1e-15)


def test_quintic_holds_the_end_points_outside_its_times():
    for t, point in ((0.0, QUINTIC.points[0]), (-3.0, QUINTIC.points[0]), (4.5, QUINTIC.points[-1]),
                     (100.0, QUINTIC.points[-1])):
        r = QUINTIC(t)
        assert r.q == pytest.approx(point, abs=1e-14)
        assert not np.any(r.qd) and not np.any(r.qdd)


def test_hold_is_constant():
    ref = Hold((0.3, -0.1, 0.2))
    for t in (0.0, 1.0, 50.0):
        r = ref(t)
        assert np.array_equal(r.q, [0.3, -0.1, 0.2])
        assert not np.any(r.qd) and not np.any(r.qdd)


def test_references_do_not_share_mutable_state():
    ref = Hold((0.3, -0.1))
    ref(0.0).q[0] = 99.0
    assert ref(0.0).q[0] == 0.3


@pytest.mark.parametrize("make, match", [
    (lambda: QuinticWaypoints([0.0, 1.0, 1.0], [[0.0], [1.0], [2.0]]), "strictly increasing"),
    (lambda: QuinticWaypoints([0.0, 1.0], [[0.0], [1.0], [2.0]]), "one point"),
    (lambda: QuinticWaypoints([0.0], [[0.0]]), "≥ 2 times"),
    (lambda: QuinticWaypoints([0.0, np.nan], [[0.0], [1.0]]), "finite"),
    (lambda: Sinusoid(amplitude=(1.0, np.inf)), "amplitude must be finite"),
    (lambda: Hold((np.nan,)), "position must be finite"),
])
def test_invalid_trajectories_fail_clearly(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_config_builds_each_trajectory_type():
    sin = reference_from_config({"type": "sinusoid", "amplitude_rad": [0.5, 0.3, 0.2], "frequency_rad_s": 2.0}, 3)
    assert sin(0.25).q == pytest.approx(np.array([0.5, 0.3, 0.2]) * np.sin(0.5), abs=1e-15)
    hold = reference_from_config({"type": "hold", "position_rad": [0.1, 0.2]}, 2)
    assert np.array_equal(hold(3.0).q, [0.1, 0.2])
    quintic = reference_from_config({"type": "quintic", "times_s": [0.0, 1.0], "points_rad": [[0.0, 0.0], [0.5, -0.5]]},
                                    2)
    assert quintic(1.0).q == pytest.approx([0.5, -0.5], abs=1e-15)
    default = reference_from_config(None, 2)
    assert default(1.0).q == pytest.approx([np.sin(1.0), 0.25 * np.sin(2.0)], abs=1e-15)


@pytest.mark.parametrize("section, match", [
    ({"type": "spline"}, "trajectory.type"),
    ({"type": "sinusoid", "amplitude_rad": [1.0, 2.0, 3.0]}, "trajectory.amplitude_rad"),
    ({"type": "sinusoid", "amplitude_rad": [1.0, "x"]}, "trajectory.amplitude_rad"),
    ({"type": "hold", "amplitude_rad": 1.0}, "unknown key"),
    ({"type": "quintic", "times_s": [0.0, 1.0]}, "trajectory"),
    ({"type": "quintic", "times_s": [1.0, 0.0], "points_rad": [[0.0, 0.0], [1.0, 1.0]]}, "strictly increasing"),
])
def test_invalid_trajectory_config_names_the_problem(section, match):
    with pytest.raises(ConfigError, match=match):
        reference_from_config(section, 2)
