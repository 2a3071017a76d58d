"""The pick-up Kalman estimator (micropos_pickup.estimator) against filterpy, the Riccati optimum, the
plant's arm model and a hand-written filter."""

from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter
from scipy.linalg import expm

from micropos_pickup.estimator import (
    PickupEstimator,
    frequency_response,
    lag_s,
    steady_state,
    surface_following_gain,
    tuning,
)
from micropos_plant.machine import Machine
from micropos_plant.params import load_model
from micropos_plant.pickup import PickupArm

PARAMS = load_model()
T = PARAMS.sample_period_s
ARM = PickupArm(PARAMS.pickup, T)
SPINDLE_HZ = PARAMS.spindle.speed_rpm / 60.0


def plain_filterpy(t):
    kf = KalmanFilter(dim_x=2, dim_z=1)
    kf.F, kf.H, kf.Q, kf.R = t.F.copy(), t.H.copy(), t.Q.copy(), t.R.copy()
    kf.x, kf.P = t.x0.reshape(2, 1).copy(), t.P0.copy()
    return kf


def signal(n: int, seed: int = 0, amp: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
    """A slow eccentric-part deflection and its noisy, quantised reading."""
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    w = 2 * math.pi * SPINDLE_HZ
    truth = amp * np.cos(w * k * T - 0.4) + 5e-8 * np.cos(2 * w * k * T + 0.3)
    raw = np.round((truth + PARAMS.pickup.noise_m * rng.standard_normal(n)) / 1e-9) * 1e-9
    return truth, raw


def test_the_filter_is_built_on_the_plant_arm_model():
    t = tuning(ARM, "realistic", PARAMS)
    ks = surface_following_gain(ARM.F, ARM.G)
    assert np.array_equal(t.F, ARM.F + ARM.G @ ks)
    assert np.array_equal(t.H, ARM.H)
    # without the gain the filter propagates the bare arm
    assert np.array_equal(tuning(ARM, "paper", PARAMS, surface_following=False).F, ARM.F)


def test_the_surface_following_transition_propagates_the_arm_on_a_surface_ramp_exactly():
    ks = surface_following_gain(ARM.F, ARM.G)
    phi = ARM.F + ARM.G @ ks
    rate = 1.7e-3  # m/s, a 2.7 mm eccentricity at 6 rpm
    s = ARM.rest_state(1e-4)
    states, surfaces = [], []
    for k in range(400):
        q = 1e-4 + rate * k * T
        states.append(s)
        surfaces.append(q)
        s = ARM.step(s, q)
    for k in range(300, 399):   # the arm's transient is over after a few tens of ms
        predicted = phi @ np.array(states[k])
        assert predicted == pytest.approx(np.array(states[k + 1]), rel=1e-9, abs=1e-15)
        assert (ks @ np.array(states[k])).item() == pytest.approx(surfaces[k], rel=1e-9, abs=1e-15)
    # K_s = [1, lag]: the lag sits between the continuous ramp lag Ba/ka and that plus one sample
    lag = ks[0, 1]
    pk = PARAMS.pickup
    assert ks[0, 0] == pytest.approx(1.0, abs=1e-12)
    assert pk.arm_damping_n_m_s_per_rad / pk.arm_stiffness_n_m_per_rad < lag
    assert lag < pk.arm_damping_n_m_s_per_rad / pk.arm_stiffness_n_m_per_rad + T


def test_surface_following_gain_of_a_continuous_second_order_arm_built_independently():
    # a different arm (zeta 0.7, 40 Hz), discretised here with its own ZOH
    wn, zeta, dt = 2 * math.pi * 40.0, 0.7, 2e-3
    aug = np.zeros((3, 3))
    aug[:2, :2] = [[0.0, 1.0], [-wn * wn, -2 * zeta * wn]]
    aug[:2, 2] = [0.0, wn * wn]
    phi = expm(aug * dt)
    F, G = phi[:2, :2], phi[:2, 2:]
    ks = surface_following_gain(F, G)
    closed = F + G @ ks
    # a constant-rate model: position advances by (rate * step) and rate is held
    assert closed[1, 0] == pytest.approx(0.0, abs=1e-9)
    assert closed[0, 0] == pytest.approx(1.0, abs=1e-12)
    assert closed[1, 1] == pytest.approx(1.0, abs=1e-12)


def test_presets():
    paper = tuning(ARM, "paper", PARAMS)
    assert np.array_equal(paper.Q, 5e-9 * np.eye(2))
    assert paper.R[0, 0] == pytest.approx(3e-9, rel=1e-15)
    real = tuning(ARM, "realistic", PARAMS)
    pk = PARAMS.pickup
    assert real.R[0, 0] == pytest.approx(pk.noise_m ** 2 + pk.resolution_m ** 2 / 12, rel=1e-15)
    w = PARAMS.spindle.angular_speed
    var = 0.5 * (pk.range_m * w * w) ** 2 + sum(0.5 * (n * n * w * w * a) ** 2
                                                 for n, a, _ in PARAMS.part.form_harmonics)
    gamma = np.array([[T * T / 2], [T]])
    np.testing.assert_allclose(real.Q, var * gamma @ gamma.T, rtol=1e-12)
    for t in (paper, real):
        assert t.P0[0, 0] == pytest.approx(pk.range_m ** 2)
    with pytest.raises(ValueError, match="preset"):
        tuning(ARM, "optimal", PARAMS)
    with pytest.raises(ValueError, match="discretised at"):
        tuning(PickupArm(PARAMS.pickup, 2e-3), "paper", PARAMS)


@pytest.mark.parametrize("preset", ["realistic", "paper"])
def test_identical_to_filterpy_run_directly_and_to_the_papers_equations_by_hand(preset):
    truth, raw = signal(3000, seed=1)
    est = PickupEstimator(ARM, preset, PARAMS)
    kf = plain_filterpy(est.tuning)
    t = est.tuning
    x, P = t.x0.copy(), t.P0.copy()
    for k, z in enumerate(raw):
        out = est.update(k, float(z), False)
        kf.predict()
        kf.update(z)
        # (10)-(13), plain (non-Joseph) covariance update
        x = t.F @ x
        P = t.F @ P @ t.F.T + t.Q
        S = (t.H @ P @ t.H.T + t.R).item()
        K = (P @ t.H.T / S)[:, 0]
        innovation = z - (t.H @ x).item()
        x = x + K * innovation
        P = P - np.outer(K, t.H @ P)
        assert out.valid and out.skipped_reason == ""
        assert abs(out.deflection - kf.x[0, 0]) <= 1e-12 * PARAMS.pickup.range_m
        assert abs(out.rate - kf.x[1, 0]) <= 1e-12 * max(1e-3, abs(kf.x[1, 0]))
        assert np.allclose(np.array(out.covariance).reshape(2, 2), kf.P, rtol=1e-12, atol=0.0)
        assert out.innovation == pytest.approx(innovation, rel=1e-6, abs=1e-15)
        assert out.innovation_variance == pytest.approx(S, rel=1e-9)
        assert out.deflection == pytest.approx(x[0], rel=1e-9, abs=1e-15)
    np.testing.assert_allclose(np.array(out.covariance).reshape(2, 2), P, rtol=1e-6)


@pytest.mark.parametrize("preset", ["realistic", "paper"])
def test_converges_to_the_discrete_riccati_solution(preset):
    t = tuning(ARM, preset, PARAMS)
    ss = steady_state(t)
    # the Riccati recursion iterated here (independent of solve_discrete_are)
    P = t.P0.copy()
    for _ in range(20000):
        S = t.H @ P @ t.H.T + t.R
        P = t.F @ (P - P @ t.H.T @ np.linalg.inv(S) @ t.H @ P) @ t.F.T + t.Q
    np.testing.assert_allclose(ss.P_prior, P, rtol=1e-6)
    _, raw = signal(6000)
    est = PickupEstimator(ARM, preset, PARAMS)
    for k, z in enumerate(raw):
        out = est.update(k, float(z), False)
    # (the paper preset's rate gain is small: its covariance settles over seconds)
    np.testing.assert_allclose(np.array(out.covariance).reshape(2, 2), ss.P_post, rtol=1e-4)
    np.testing.assert_allclose(est.kf.K, ss.gain, rtol=1e-4)


def test_error_variance_matches_the_covariance_on_data_drawn_from_the_model():
    t = tuning(ARM, "realistic", PARAMS)
    rng = np.random.default_rng(7)
    vals, vecs = np.linalg.eigh(t.Q)   # Q = sigma_a^2 G G^T has rank 1
    L = vecs @ np.diag(np.sqrt(np.clip(vals, 0.0, None)))
    est = PickupEstimator(ARM, "realistic", PARAMS)
    errors = []
    for _ in range(30):   # short runs, so that the model's random walk stays inside the pick-up's range
        est.reset()
        s = np.zeros(2)
        for k in range(700):
            s = t.F @ s + L @ rng.standard_normal(2)
            z = s[0] + math.sqrt(t.R[0, 0]) * rng.standard_normal()
            out = est.update(k, float(z), False)
            assert out.valid
            if k >= 200:
                errors.append(out.deflection - s[0])
    assert np.var(errors) == pytest.approx(steady_state(t).P_post[0, 0], rel=0.08)


@pytest.mark.parametrize("preset, freq", [("paper", SPINDLE_HZ), ("paper", 3.0), ("realistic", 20.0)])
def test_frequency_response_and_lag_against_a_simulated_sinusoid(preset, freq):
    est = PickupEstimator(ARM, preset, PARAMS)
    n_warm, n = (8000, 13000) if preset == "paper" else (2000, 5000)   # the paper's rate settles over seconds
    k = np.arange(n)
    z = 1e-4 * np.cos(2 * math.pi * freq * k * T)
    out = np.array([est.update(i, float(z[i]), False).deflection for i in range(n)])
    # least-squares amplitude and phase of the output over whole periods after the transient
    sl = slice(n_warm, n)
    X = np.column_stack([np.cos(2 * math.pi * freq * k[sl] * T), np.sin(2 * math.pi * freq * k[sl] * T)])
    c, s = np.linalg.lstsq(X, out[sl], rcond=None)[0]
    measured = (c - 1j * s) / 1e-4
    expected = frequency_response(est.tuning, freq)
    assert abs(measured - expected) < 1e-6
    assert lag_s(est.tuning, freq) == pytest.approx(-np.angle(measured) / (2 * math.pi * freq), rel=1e-3, abs=1e-9)


def test_realistic_preset_adds_no_lag_at_the_spindle_frequency_and_filters_a_plant_revolution():
    t = tuning(ARM, "realistic", PARAMS)
    assert abs(lag_s(t, SPINDLE_HZ)) < 1e-6   # type-2 tracking: a micro-second or less
    machine = Machine(PARAMS, seed=3)
    machine.set_part_pose(0.0, 1.2e-4, -0.5e-4)
    est = PickupEstimator(ARM, "realistic", PARAMS)
    err_est, err_raw = [], []
    for k in range(10500):   # the transient, then exactly one revolution
        s = machine.sample()
        out = est.update(k, s.pickup_measured, s.over_range)
        if k >= 500:
            err_est.append(out.deflection - s.pickup_deflection)
            err_raw.append(s.pickup_measured - s.pickup_deflection)
        machine.step(0.0, 0.0)
    ratio = math.sqrt(np.mean(np.square(err_est)) / np.mean(np.square(err_raw)))
    predicted = math.sqrt(steady_state(t).P_post[0, 0] / t.R[0, 0])
    assert ratio < 0.7
    assert ratio == pytest.approx(predicted, rel=0.1)
    assert abs(np.mean(err_est)) < 0.1 * PARAMS.pickup.noise_m


def test_skipped_samples_are_predicted_through_and_reported():
    _, raw = signal(400, seed=5)
    est = PickupEstimator(ARM, "realistic", PARAMS)
    kf = plain_filterpy(est.tuning)
    for k in range(200):
        est.update(k, float(raw[k]), False)
        kf.predict()
        kf.update(raw[k])
    cases = [(200, float(raw[200]), True, "over range"), (201, math.nan, False, "not a finite number"),
             (202, math.inf, False, "not a finite number"), (203, 1.0, False, "beyond the range")]
    for step, z, over, reason in cases:
        out = est.update(step, z, over)
        kf.predict()
        assert not out.valid and reason in out.skipped_reason
        assert out.innovation == 0.0 and out.predicted_steps == 1
        assert out.deflection == kf.x[0, 0] and np.array_equal(np.array(out.covariance).reshape(2, 2), kf.P)
        assert out.innovation_variance == pytest.approx((kf.H @ kf.P @ kf.H.T + kf.R).item(), rel=1e-12)
    # out of order: nothing changes
    before = (est.kf.x.copy(), est.kf.P.copy())
    for step in (203, 150):
        out = est.update(step, float(raw[204]), False)
        assert not out.valid and "out of order" in out.skipped_reason and out.predicted_steps == 0
        assert np.array_equal(est.kf.x, before[0]) and np.array_equal(est.kf.P, before[1])
    # a gap of 3 missing steps: predicted through, then updated
    out = est.update(207, float(raw[207]), False)
    for _ in range(4):
        kf.predict()
    kf.update(raw[207])
    assert out.valid and out.predicted_steps == 4
    assert out.deflection == pytest.approx(kf.x[0, 0], rel=1e-12)
    assert est.counts["out of order"] == 2 and est.counts["gap_steps"] == 3
    assert est.counts["over range"] == 2 and est.counts["not a finite number"] == 2


@pytest.mark.parametrize("preset", ["realistic", "paper"])
def test_long_predict_only_stretches_keep_the_covariance_bounded_and_recover(preset):
    truth, raw = signal(3000, seed=9, amp=3e-4)
    est = PickupEstimator(ARM, preset, PARAMS)
    t = est.tuning
    for k in range(1000):
        est.update(k, float(raw[k]), False)
    resets = 0
    for k in range(1000, 1800):   # 0.8 s over range
        out = est.update(k, PARAMS.pickup.range_m, True)
        P = np.array(out.covariance).reshape(2, 2)
        assert np.all(np.isfinite(P)) and P[0, 0] <= t.P0[0, 0] * (1 + 1e-9) and P[1, 1] <= t.P0[1, 1] * 1.01
        resets += out.covariance_reset
    assert resets > 0
    # a gap of a million steps: bounded too, and quick; the filter restarts from P0 with the rate at 0
    held = est.kf.x[0, 0]
    out = est.update(1_001_800, float(raw[1800]), False)
    assert out.valid and out.covariance_reset and out.predicted_steps == 1_000_001
    P_prior = t.F @ t.P0 @ t.F.T + t.Q
    gain = P_prior[0, 0] / (P_prior[0, 0] + t.R[0, 0])
    assert out.deflection == pytest.approx(held + gain * (raw[1800] - held), rel=1e-9)
    for k in range(1801, 3000):
        out = est.update(1_000_000 + k, float(raw[k]), False)
    assert abs(out.deflection - truth[2999]) < 30 * PARAMS.pickup.noise_m


def test_bad_input_raises_and_changes_nothing():
    est = PickupEstimator(ARM, "realistic", PARAMS)
    est.update(0, 1e-6, False)
    before = (est.kf.x.copy(), est.kf.P.copy(), est.last_step, dict(est.counts))
    for args, match in [((-1, 0.0, False), "step"), ((1.5, 0.0, False), "step"), ((True, 0.0, False), "step"),
                        ((1, "0.1", False), "deflection"), ((1, None, False), "deflection"),
                        ((1, 0.0, 1), "over_range"), ((1, 0.0, "yes"), "over_range")]:
        with pytest.raises(ValueError, match=match):
            est.update(*args)
    assert np.array_equal(est.kf.x, before[0]) and np.array_equal(est.kf.P, before[1])
    assert est.last_step == before[2] and est.counts == before[3]
    with pytest.raises(TypeError):
        PickupEstimator(ARM, "realistic")
    with pytest.raises(TypeError):
        PickupEstimator("arm", "realistic", PARAMS)
