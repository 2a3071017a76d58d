"""``micropos run separation``: the job's own data handling (pure) and one short run through real processes.

Pure: resampling a revolution onto M equal angles (against the analytic profile), dividing out the pick-up's
response (against a time-domain run of the plant's arm and the filterpy estimator), the truth profiles (against
the plant's own geometry), the re-orientation pose (against ``rotate_part``), the run's machine YAML, and the
whole chain on the plant's pure core. ROS: 3 orientations at 60 rpm through the graph.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np
import pytest
import yaml
from conftest import requires_ros

from micropos_bringup.jobs import separation as js
from micropos_pickup.estimator import PickupEstimator
from micropos_plant.geometry import MachineGeometry, Spindle
from micropos_plant.machine import Machine
from micropos_plant.params import load_model, load_params
from micropos_plant.pickup import PickupArm


def analytic(terms, theta):
    """sum a cos(n theta - p), evaluated directly."""
    theta = np.asarray(theta, dtype=float)
    return sum(a * np.cos(n * theta - p) for n, a, p in terms)


def rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


def harmonic(profile, k):
    """Complex amplitude of order k: a cos(k theta - p) gives a exp(-i p)."""
    return 2.0 * np.fft.rfft(profile)[k] / profile.size


@pytest.fixture(scope="module")
def request_defaults():
    return js.load_request()


def run_params(req, tmp_path):
    return js.write_machine_files_of_run(req, tmp_path).plant


# ------------------------------------------------------------------------------------------ the request
def test_defaults_come_from_the_config_file_and_overrides_win():
    with open(js.default_config_path(), encoding="utf-8") as f:
        tree = yaml.safe_load(f)
    req = js.load_request()
    assert req.orientations == tree["orientations"] == 12
    assert req.rpm == tree["rpm"] and req.points == tree["points"]
    assert req.spindle_error_harmonics == tuple(tuple(h) for h in tree["spindle_error_harmonics"])
    new = js.load_request(orientations=4, rpm=60.0, seed=None)
    assert (new.orientations, new.rpm, new.seed) == (4, 60.0, tree["seed"])


@pytest.mark.parametrize(("changes", "named"), [
    ({"orientations": 1}, "orientations"),
    ({"orientations": 2.5}, "orientations"),
    ({"rpm": math.nan}, "rpm"),
    ({"rpm": 120.0}, "rpm"),
    ({"points": 4000, "rpm": 30.0}, "points"),          # more bins than samples in a revolution
    ({"signal": "filtered"}, "signal"),
    ({"tolerance_m": -1e-7}, "tolerance_m"),
    ({"seed": -1}, "seed"),
    ({"placement_offset_m": [1e-5, math.inf]}, "placement_offset_m"),
    ({"spindle_error_harmonics": [[1, 1e-8, 0.0]]}, "spindle_error_harmonics[0] order"),
    ({"spindle_error_harmonics": [[200, 1e-8, 0.0]]}, "spindle_error_harmonics[0] order"),
    ({"part_form_harmonics": [[3, math.nan, 0.0]]}, "part_form_harmonics[0] amplitude"),
    ({"part_form_harmonics": [[3, 1e-8]]}, "part_form_harmonics[0]"),
])
def test_bad_requests_are_refused_naming_the_field(changes, named):
    with pytest.raises(ValueError, match=re_escape(named)):
        js.load_request(**changes)


def re_escape(text):
    import re

    return re.escape(text)


def test_config_file_with_an_unknown_or_missing_key_is_refused(tmp_path):
    with open(js.default_config_path(), encoding="utf-8") as f:
        tree = yaml.safe_load(f)
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({**tree, "orientatons": 12}))
    with pytest.raises(ValueError, match="unknown key.*orientatons"):
        js.load_request(bad)
    del tree["rpm"]
    bad.write_text(yaml.safe_dump(tree))
    with pytest.raises(ValueError, match="missing key.*rpm"):
        js.load_request(bad)


def test_run_machine_yaml_carries_the_run_harmonics_speed_and_pose(tmp_path):
    req = js.load_request(rpm=45.0, part_form_harmonics=[[4, 2e-8, 0.5]], placement_offset_m=[1e-5, 2e-5])
    params = run_params(req, tmp_path)
    again = load_params(tmp_path / "plant.yaml")              # what the plant reads
    assert again == params
    assert params.spindle.speed_rpm == 45.0
    assert params.spindle.radial_error_harmonics == req.spindle_error_harmonics
    assert params.part.form_harmonics == ((4, 2e-8, 0.5),)
    assert params.part.offset_m == (1e-5, 2e-5)
    base = load_params()
    assert params.axes == base.axes and params.pickup == base.pickup   # everything else is the machine's
    model = load_params(tmp_path / "model.yaml")              # what the other nodes read: the model, with the run's
    assert model.axes == load_model().axes and model.spindle.speed_rpm == 45.0   # speed, not the plant's axes


# ------------------------------------------------------------------------------------------ resampling
TERMS = ((2, 5e-8, 0.3), (3, 3e-8, 1.1), (7, 2e-8, 2.0), (20, 5e-9, 0.4))


def interpolation_bound(terms, points):
    """Second-order error of a bin mean placed at its mean angle (h^2/24 of the curvature) plus linear
    interpolation between bin means (h^2/8), h = 2 pi / M, summed over the harmonics' curvatures a n^2."""
    h = 2 * math.pi / points
    return sum(a * n * n for n, a, _ in terms) * h * h * (1 / 8 + 1 / 24)


@pytest.mark.parametrize(("samples", "points"), [(2000, 360), (1000, 360), (10000, 720), (777, 360)])
def test_resampled_revolution_matches_the_analytic_profile(samples, points):
    rng = np.random.default_rng(samples)
    start = rng.uniform(0, 20.0)                                  # unwrapped, anywhere
    angles = start + 2 * math.pi * (np.arange(samples) + rng.uniform(-0.3, 0.3, samples)) / samples
    values = analytic(TERMS, angles)
    out = js.resample_revolution(angles, values, points)
    theta = 2 * math.pi * np.arange(points) / points
    err = np.max(np.abs(out - analytic(TERMS, theta)))
    assert err < interpolation_bound(TERMS, points)
    # the plain bin means, taken as the values at the bin centres, are off by slope x (mean angle - centre)
    width = 2 * math.pi / points
    j = np.floor(np.mod(angles, 2 * math.pi) / width + 0.5).astype(int) % points
    plain = np.bincount(j, values, points) / np.bincount(j, minlength=points)
    assert np.max(np.abs(plain - analytic(TERMS, theta))) > 2 * interpolation_bound(TERMS, points)


def test_resampling_ignores_sample_order_and_whole_turns():
    rng = np.random.default_rng(1)
    angles = np.sort(rng.uniform(0, 2 * math.pi, 3000))
    values = analytic(TERMS, angles) + 1e-9 * rng.standard_normal(angles.size)
    a = js.resample_revolution(angles, values, 360)
    perm = rng.permutation(angles.size)
    b = js.resample_revolution(angles[perm] + 2 * math.pi * rng.integers(-3, 4, angles.size), values[perm], 360)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-18)


def test_bin_means_average_the_noise():
    rng = np.random.default_rng(2)
    angles = 2 * math.pi * np.arange(20000) / 20000
    out = js.resample_revolution(angles, 2e-9 * rng.standard_normal(angles.size), 200)   # 100 samples a bin
    assert 0.1e-9 < rms(out) < 0.3e-9                                                    # 2 nm / sqrt(100)


@pytest.mark.parametrize(("angles", "values", "points", "named"), [
    (np.linspace(0, 6.2, 500), np.zeros(400), 360, "same length"),
    (np.linspace(0, 6.2, 500), np.r_[np.zeros(499), np.nan], 360, "values_m[499]"),
    (np.r_[np.linspace(0, 6.2, 499), np.inf], np.zeros(500), 360, "angles_rad[499]"),
    (np.linspace(0, math.pi, 500), np.zeros(500), 360, "consecutive bins"),          # half a revolution
    (np.linspace(0, 6.2, 500), np.zeros(500), 4, "points"),
    (np.array([]), np.array([]), 360, "no samples"),
])
def test_resampling_refuses_malformed_or_incomplete_revolutions(angles, values, points, named):
    with pytest.raises(ValueError, match=re_escape(named)):
        js.resample_revolution(angles, values, points)


# ------------------------------------------------------------------------------------------ pick-up response
@pytest.mark.parametrize("signal", ["estimate", "raw"])
def test_dividing_the_pickup_response_recovers_the_surface(signal, tmp_path, request_defaults):
    """Time domain: the plant's arm (s_{k+1} = F s_k + G q_k) and the filterpy estimator, noise-free, read a
    surface of several harmonics at 60 rpm; the frequency-domain H(k f) must undo their lag and gain."""
    req = replace(request_defaults, rpm=60.0)
    params = run_params(req, tmp_path)
    params = replace(params, pickup=replace(params.pickup, noise_m=0.0, resolution_m=1e-15))
    arm = PickupArm(params.pickup, params.sample_period_s)
    est = PickupEstimator(arm, "realistic", params)
    surface = ((2, 5e-8, 0.3), (5, 2e-8, 1.0), (15, 1e-8, 2.0))
    spindle = Spindle(60.0, (), params.sample_period_s)
    s = arm.rest_state(0.0)
    angles, values = [], []
    for k in range(3000):                                  # 2 revolutions settle the arm and the filter
        theta, _ = spindle.angle_and_revolution(k)
        y = s[0]
        out = est.update(k, y, False)
        if k >= 2000:
            angles.append(theta)
            values.append(out.deflection if signal == "estimate" else y)
        s = arm.step(s, float(analytic(surface, theta)))
    points = 720
    read = js.resample_revolution(angles, values, points)
    theta = 2 * math.pi * np.arange(points) / points
    truth = analytic(surface, theta)
    fixed = js.divide_response(read, js.pickup_response(params, 60.0, points, signal, "realistic"))
    limit = interpolation_bound(surface, points)            # what the resampling alone may leave (~4e-11 m)
    assert rms(fixed - truth) < limit
    assert rms(read - truth) > 20 * limit                   # the lag matters: ~ 1 nm without the correction


def test_pickup_response_agrees_with_the_arm_and_filter_responses(tmp_path, request_defaults):
    from micropos_pickup.centring import arm_response
    from micropos_pickup.estimator import frequency_response, tuning

    params = run_params(request_defaults, tmp_path)
    arm = PickupArm(params.pickup, params.sample_period_s)
    filt = tuning(arm, "realistic", params)
    rpm, points = 30.0, 360
    both = js.pickup_response(params, rpm, points, "estimate")
    raw = js.pickup_response(params, rpm, points, "raw")
    assert both.shape == raw.shape == (181,) and both[0] == raw[0] == 1.0
    for k in (1, 2, 7, 60, 180):
        f = k * rpm / 60.0
        assert raw[k] == pytest.approx(arm_response(arm, f), rel=1e-12)
        assert both[k] == pytest.approx(arm_response(arm, f) * frequency_response(filt, f), rel=1e-9)


def test_divide_response_refuses_mismatched_or_zero_response():
    with pytest.raises(ValueError, match="do not match"):
        js.divide_response(np.zeros(360), np.ones(100))
    with pytest.raises(ValueError, match="non-zero"):
        js.divide_response(np.zeros(360), np.zeros(181))


# ------------------------------------------------------------------------------------------ truth and pose
@pytest.mark.parametrize("kind", ["rotating-stylus", "rotating-table"])
def test_true_profiles_match_the_plant_geometry(kind, tmp_path, request_defaults):
    """The plant's own surface distance of the centred part at orientation psi, plus the spindle error, must be
    f(theta - phi) + s(theta) with (f, s) from true_profiles and phi from separation_orientations."""
    params = run_params(replace(request_defaults, machine_kind=kind), tmp_path)
    points = 240
    f, s = js.true_profiles(params, points)
    geometry = MachineGeometry(params)
    spindle = Spindle(params.spindle.speed_rpm, params.spindle.radial_error_harmonics, params.sample_period_s)
    theta = 2 * math.pi * np.arange(points) / points
    for psi in js.table_orientations(6):
        geometry.set_part_pose(float(psi), 0.0, 0.0)
        measured = np.array([geometry.surface_distance(*geometry.centring_point, t) + spindle.error(t)
                             for t in theta]) - params.part.radius_m
        phi = float(js.separation_orientations([psi], kind)[0])
        shift = int(round(phi / (2 * math.pi) * points))          # psi is a multiple of the angle step here
        np.testing.assert_allclose(measured, np.roll(f, shift) + s, rtol=0, atol=1e-15)


def test_part_pose_turns_the_part_about_the_centring_point(tmp_path, request_defaults):
    params = run_params(request_defaults, tmp_path)
    offset = (3e-5, -2e-5)
    for psi in (0.4, 2.0, -1.3):
        g = MachineGeometry(params)
        g.set_part_pose(0.0, *offset)
        g.rotate_part(psi)
        assert js.part_pose(offset, psi) == pytest.approx((g.orientation, *g.offset), abs=1e-18)


# ------------------------------------------------------------------------------------------ the chain on the core
def test_whole_chain_on_the_plant_core_separates_and_loses_multiples_of_n(tmp_path, request_defaults):
    """The plant's Machine (default noise) read through the estimator at 4 orientations, 60 rpm, without ROS."""
    n_orient, rpm, points = 4, 60.0, 360
    req = replace(request_defaults, orientations=n_orient, rpm=rpm, points=points)
    params = run_params(req, tmp_path)
    response = js.pickup_response(params, rpm, points, "estimate", "realistic")
    machine = Machine(params, seed=5)
    est = PickupEstimator(PickupArm(params.pickup, params.sample_period_s), "realistic", params)
    psi = js.table_orientations(n_orient)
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
        profiles.append(js.divide_response(js.resample_revolution(angles, values, points), response))
    report, result, (true_part, true_spindle) = js.evaluate(np.array(profiles), psi, params)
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


def test_evaluate_refuses_profiles_of_the_wrong_shape(tmp_path, request_defaults):
    params = run_params(request_defaults, tmp_path)
    with pytest.raises(ValueError, match="shape"):
        js.evaluate(np.zeros(360), js.table_orientations(4), params)
    with pytest.raises(ValueError, match="orientations_rad"):
        js.evaluate(np.zeros((4, 360)), js.table_orientations(3), params)


def test_lost_harmonics_text_is_short():
    assert js.lost_harmonics_text([12, 24, 36]) == "12, 24, 36"
    assert js.lost_harmonics_text(list(range(4, 181, 4))) == "4, 8, 12, 16, ..., 180 (45 orders)"


def test_cli_refuses_bad_arguments_before_starting_anything(capsys, tmp_path):
    pytest.importorskip("rclpy")
    from micropos_bringup.cli.main import main

    out = tmp_path / "never"
    for args in (["--orientations", "1"], ["--rpm", "nan"], ["--tolerance-um", "-1"], ["--points", "5000"]):
        assert main(["run", "separation", *args, "--json", "--out", str(out)]) == 2
        captured = capsys.readouterr()
        assert captured.out == "" and "micropos run separation:" in captured.err
    assert not out.exists()


# ------------------------------------------------------------------------------------------ through the graph
@requires_ros
def test_separation_through_the_running_graph(tmp_path):
    """3 orientations at 60 rpm, 180 points, tolerance 2 um. The part lies 4 um off at orientation 0; once it is
    centred, each turn by 120 deg about the table's centring point moves it 2 x 4 sin(60 deg) = 6.9 um off
    again, so every orientation is re-centred (a table move) before its revolution is measured."""
    req = js.load_request(orientations=3, rpm=60.0, points=180, tolerance_m=2e-6, dwell_s=0.05,
                          placement_offset_m=[4e-6, 0.0], seed=3)
    t0 = time.monotonic()
    summary = js.run_separation(req, tmp_path / "run")
    wall = time.monotonic() - t0
    assert summary["orientations"] == 3
    assert summary["lost_harmonics"][:4] == [3, 6, 9, 12]             # the part's and the spindle's order 3 too
    assert summary["part_form_residual_m"] <= summary["part_goal_m"]
    assert summary["spindle_error_residual_m"] <= summary["spindle_goal_m"]
    assert summary["goal_met"]
    for rec, psi in zip(summary["per_orientation"], js.table_orientations(3), strict=True):
        assert rec["orientation_rad"] == pytest.approx(psi)
        assert rec["cycles"] >= 2                                      # off-centre: the table moved
        assert rec["true_eccentricity_m"] < 2e-6                       # centred while it was measured
        assert rec["table_motion_m"] < 1e-8                            # and the table stood still
        assert rec["samples"] >= 990
    for key in ("part_ront_m", "spindle_error_ront_m"):
        assert summary[key] > 0
    for path in summary["plots"] + summary["files"]:
        assert (tmp_path / "run" / path.split("/")[-1]).exists()
    print(f"separation through the graph: {summary['sim_time_s']:.1f} s simulated in {wall:.1f} s wall")
