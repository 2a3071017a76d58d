"""micropos_pickup.separation_truth: the simulation's true profiles and a separation's residuals against them.

The true profiles against the plant's own geometry; the goal against profiles synthesised from the truth; the
whole chain (the plant's Machine read through the estimator, resampled, the pick-up's response divided out,
separated, compared) on the pure cores, without ROS.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.separation_machine import separation_machine
from test_revolution_sampling import analytic

from micropos_pickup.estimator import PickupEstimator
from micropos_pickup.orientations import separation_orientations, table_orientations
from micropos_pickup.pickup_response import divide_response, pickup_response
from micropos_pickup.revolution_sampling import resample_revolution, spindle_angles
from micropos_pickup.separation_truth import GOAL_FLOOR_M, evaluate, true_profiles
from micropos_plant.geometry import MachineGeometry, Spindle
from micropos_plant.machine import Machine
from micropos_plant.pickup import PickupArm


def harmonic(profile, k):
    """Complex amplitude of order k: a cos(k theta - p) gives a exp(-i p)."""
    return 2.0 * np.fft.rfft(profile)[k] / profile.size


@pytest.mark.parametrize("kind", ["rotating-stylus", "rotating-table"])
def test_true_profiles_match_the_plant_geometry(kind):
    """The plant's own surface distance of the centred part at orientation psi, plus the spindle error, must be
    f(theta - phi) + s(theta) with (f, s) from true_profiles and phi from separation_orientations."""
    params = separation_machine(machine_kind=kind)
    points = 240
    f, s = true_profiles(params, points)
    geometry = MachineGeometry(params)
    spindle = Spindle(params.spindle.speed_rpm, params.spindle.radial_error_harmonics, params.sample_period_s)
    theta = 2 * math.pi * np.arange(points) / points
    for psi in table_orientations(6):
        geometry.set_part_pose(float(psi), 0.0, 0.0)
        measured = np.array([geometry.surface_distance(*geometry.centring_point, t) + spindle.error(t)
                             for t in theta]) - params.part.radius_m
        phi = float(separation_orientations([psi], kind)[0])
        shift = int(round(phi / (2 * math.pi) * points))          # psi is a multiple of the angle step here
        np.testing.assert_allclose(measured, np.roll(f, shift) + s, rtol=0, atol=1e-15)


def test_a_measurement_of_the_truth_meets_the_goal_and_one_off_by_a_tenth_does_not():
    """Profiles m_n = f(theta - psi_n) + s(theta) written out from the machine's harmonics (rotating stylus), plus a
    set-up's radius and eccentricity: residuals at rounding level. The spindle's order 2 off by 10 % of its RMS
    in every profile: the spindle's goal (5 %) is missed, the part's still met."""
    params = separation_machine()
    points, n = 360, 12
    psi = table_orientations(n)
    theta = spindle_angles(points)
    form, spindle = params.part.form_harmonics, params.spindle.radial_error_harmonics
    exact = np.array([analytic(form, theta - p) + analytic(spindle, theta) + 1e-6 * (1 + i)
                      + 2e-7 * np.cos(theta - 0.3 * i) for i, p in enumerate(psi)])
    report, _, _ = evaluate(exact, psi, params)
    assert report["part_form_residual_m"] < 1e-15 and report["spindle_error_residual_m"] < 1e-15
    assert report["goal_met"]
    assert report["part_goal_m"] == max(GOAL_FLOOR_M, 0.05 * report["true_part_rms_m"])
    off = exact + 0.1 * report["true_spindle_rms_m"] * math.sqrt(2) * np.cos(2 * theta)
    worse, _, _ = evaluate(off, psi, params)
    assert worse["spindle_error_residual_m"] == pytest.approx(0.1 * report["true_spindle_rms_m"], rel=1e-6)
    assert worse["part_form_residual_m"] < 1e-15
    assert not worse["goal_met"]


def test_whole_chain_on_the_plant_core_separates_and_loses_multiples_of_n():
    """The plant's Machine (default noise) read through the estimator at 4 orientations, 60 rpm, without ROS."""
    n_orient, rpm, points = 4, 60.0, 360
    params = separation_machine(rpm=rpm)
    response = pickup_response(params, rpm, points, "estimate", "realistic")
    machine = Machine(params, seed=5)
    est = PickupEstimator(PickupArm(params.pickup, params.sample_period_s), "realistic", params)
    psi = table_orientations(n_orient)
    profiles = []
    for p in psi:
        machine.set_part_pose(float(p), 0.0, 0.0)           # centred, the table at rest at the centring point
        angles, values = [], []
        for k in range(1300):
            smp = machine.sample()
            out = est.update(smp.step, smp.pickup_measured, smp.over_range)
            if k >= 300:
                angles.append(smp.spindle_angle)
                values.append(out.deflection)
            machine.step(0.0, 0.0)
        profiles.append(divide_response(resample_revolution(angles, values, points), response))
    report, result, (true_part, true_spindle) = evaluate(np.array(profiles), psi, params)
    assert report["goal_met"]
    assert report["part_form_residual_m"] < 1e-9 and report["spindle_error_residual_m"] < 1e-9
    assert report["lost_harmonics"][:3] == [4, 8, 12] and 180 in report["lost_harmonics"]
    for k in (4, 12):                                       # lost: in neither output, only in the combined content
        assert abs(harmonic(result.part_form, k)) < 1e-15 and abs(harmonic(result.spindle_error, k)) < 1e-15
        combined = harmonic(true_part, k) + harmonic(true_spindle, k)
        assert abs(harmonic(result.unseparated, k) - combined) < 1e-9
    assert abs(harmonic(true_spindle, 4)) == pytest.approx(1e-8, rel=1e-9)    # the spindle's 10 nm order 4
    # the shared order 2 is told apart: part 50 nm at 0.3 rad, spindle 20 nm at 0.7 rad (exp(-i p) convention)
    assert abs(harmonic(result.part_form, 2) - 5e-8 * np.exp(-0.3j)) < 1e-9
    assert abs(harmonic(result.spindle_error, 2) - 2e-8 * np.exp(-0.7j)) < 1e-9
    assert "multiples of N = 4" in report["lost_harmonics_note"]


def test_evaluate_refuses_profiles_of_the_wrong_shape():
    params = separation_machine()
    with pytest.raises(ValueError, match="shape"):
        evaluate(np.zeros(360), table_orientations(4), params)
    with pytest.raises(ValueError, match="orientations_rad"):
        evaluate(np.zeros((4, 360)), table_orientations(3), params)


def test_true_profiles_refuse_an_unknown_machine_kind():
    with pytest.raises(ValueError, match="machine_kind"):
        true_profiles(separation_machine(), 360, "rotating-part")
