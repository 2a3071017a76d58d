"""micropos_pickup.pickup_response: the arm's and the Kalman filter's response on each harmonic, divided out.

Checked against a time-domain run of the plant's arm and the filterpy estimator, against the arm's and the
filter's transfer functions evaluated one frequency at a time, and against profiles synthesised with a known
gain and lag per harmonic.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from helpers.separation_machine import separation_machine
from test_revolution_sampling import analytic, interpolation_bound, rms

from micropos_pickup.centring import arm_response
from micropos_pickup.estimator import PickupEstimator, frequency_response, tuning
from micropos_pickup.pickup_response import divide_response, pickup_response
from micropos_pickup.revolution_sampling import resample_revolution
from micropos_plant.geometry import Spindle
from micropos_plant.pickup import PickupArm


@pytest.mark.parametrize("signal", ["estimate", "raw"])
def test_dividing_the_pickup_response_recovers_the_surface(signal):
    """Time domain: the plant's arm (s_{k+1} = F s_k + G q_k) and the filterpy estimator, noise-free, read a
    surface of several harmonics at 60 rpm; the frequency-domain H(k f) must undo their lag and gain."""
    params = separation_machine(rpm=60.0)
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
    read = resample_revolution(angles, values, points)
    theta = 2 * math.pi * np.arange(points) / points
    truth = analytic(surface, theta)
    fixed = divide_response(read, pickup_response(params, 60.0, points, signal, "realistic"))
    limit = interpolation_bound(surface, points)            # what the resampling alone may leave (~4e-11 m)
    assert rms(fixed - truth) < limit
    assert rms(read - truth) > 20 * limit                   # the lag matters: ~ 1 nm without the correction


def test_pickup_response_agrees_with_the_arm_and_filter_responses():
    params = separation_machine()
    arm = PickupArm(params.pickup, params.sample_period_s)
    filt = tuning(arm, "realistic", params)
    rpm, points = 30.0, 360
    both = pickup_response(params, rpm, points, "estimate")
    raw = pickup_response(params, rpm, points, "raw")
    assert both.shape == raw.shape == (181,) and both[0] == raw[0] == 1.0
    for k in (1, 2, 7, 60, 180):
        f = k * rpm / 60.0
        assert raw[k] == pytest.approx(arm_response(arm, f), rel=1e-12)
        assert both[k] == pytest.approx(arm_response(arm, f) * frequency_response(filt, f), rel=1e-9)


def test_pickup_response_refuses_an_unknown_signal_or_speed():
    params = separation_machine()
    with pytest.raises(ValueError, match="signal"):
        pickup_response(params, 30.0, 360, "filtered")
    for rpm in (0.0, -3.0, math.nan):
        with pytest.raises(ValueError, match="rpm"):
            pickup_response(params, rpm, 360)


def test_divide_response_undoes_a_known_gain_and_lag_on_every_harmonic():
    """A profile whose harmonic k was read with gain |H_k| and phase lead arg H_k, synthesised as cosines:
    a cos(k theta - p) read through H_k is a |H_k| cos(k theta - p + arg H_k)."""
    rng = np.random.default_rng(8)
    points = 256
    theta = 2 * math.pi * np.arange(points) / points
    response = rng.uniform(0.3, 1.5, points // 2 + 1) * np.exp(1j * rng.uniform(-2.0, 2.0, points // 2 + 1))
    response[0] = response[-1] = 1.0                        # the mean and the Nyquist order stay real
    terms = [(k, rng.uniform(1e-9, 5e-8), rng.uniform(0, 2 * math.pi)) for k in (1, 2, 3, 9, 40, 127)]
    read = sum(a * abs(response[k]) * np.cos(k * theta - p + np.angle(response[k])) for k, a, p in terms)
    np.testing.assert_allclose(divide_response(read, response), analytic(terms, theta), rtol=0, atol=1e-20)


def test_divide_response_refuses_mismatched_or_zero_response():
    with pytest.raises(ValueError, match="do not match"):
        divide_response(np.zeros(360), np.ones(100))
    with pytest.raises(ValueError, match="non-zero"):
        divide_response(np.zeros(360), np.zeros(181))
