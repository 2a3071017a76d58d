"""The pick-up arm model (eqs. (8)-(9)) and its electronics, against scipy's ZOH and closed-form responses."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.signal import cont2discrete

from micropos_plant.params import load_model
from micropos_plant.pickup import PickupArm, PickupSensor

T = 1e-3


@pytest.fixture(scope="module")
def pp():
    return load_model().pickup


def _raw(pp):
    return pp.arm_inertia_kg_m2, pp.arm_damping_n_m_s_per_rad, pp.arm_stiffness_n_m_per_rad


def test_discrete_model_is_the_zoh_of_the_arm_equation(pp):
    ja, ba, ka = _raw(pp)
    # d'' + (Ba/Ja) d' + (ka/Ja) d = (ka/Ja) q, written from eq. (8) with Fa L = ka q / L
    A = np.array([[0.0, 1.0], [-ka / ja, -ba / ja]])
    B = np.array([[0.0], [ka / ja]])
    Ad, Bd, *_ = cont2discrete((A, B, np.eye(2), np.zeros((2, 1))), T, method="zoh")
    arm = PickupArm(pp, T)
    np.testing.assert_allclose(arm.F, Ad, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(arm.G, Bd, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(arm.H, [[1.0, 0.0]])
    assert arm.F.shape == (2, 2) and arm.G.shape == (2, 1) and arm.H.shape == (1, 2)
    s = (1e-6, -2e-4)
    np.testing.assert_allclose(arm.step(s, 3e-6), (Ad @ np.array(s) + Bd[:, 0] * 3e-6), rtol=1e-12)


def test_natural_frequency_damping_and_gain(pp):
    ja, ba, ka = _raw(pp)
    arm = PickupArm(pp, T)
    lam = np.linalg.eigvals(np.array([[0.0, 1.0], [-ka / ja, -ba / ja]]))
    wn = abs(lam[0])
    assert arm.natural_frequency_hz == pytest.approx(wn / (2 * math.pi), rel=1e-12)
    assert arm.damping_ratio == pytest.approx(-lam[0].real / wn, rel=1e-12)
    assert arm.steady_state_gain == pytest.approx(1.0, abs=1e-12)
    # discrete poles are exp(lambda T)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(arm.F)), np.sort_complex(np.exp(lam * T)), rtol=1e-12)


def test_step_response_matches_the_underdamped_closed_form(pp):
    arm = PickupArm(pp, 1e-4)
    wn = 2 * math.pi * arm.natural_frequency_hz
    z = arm.damping_ratio
    wd = wn * math.sqrt(1 - z * z)
    q = 1e-6
    s = (0.0, 0.0)
    for k in range(1, 200):
        s = arm.step(s, q)
        t = k * 1e-4
        expected = q * (1 - math.exp(-z * wn * t) * (math.cos(wd * t) + z / math.sqrt(1 - z * z) * math.sin(wd * t)))
        assert arm.output(s) == pytest.approx(expected, abs=1e-18)


def test_contact_figures(pp):
    arm = PickupArm(pp, T)
    assert arm.rest_angle_rad == pytest.approx(pp.contact_force_n * pp.arm_length_m / pp.arm_stiffness_n_m_per_rad)
    assert arm.lift_off_acceleration == pytest.approx(pp.contact_force_n * pp.arm_length_m ** 2 / pp.arm_inertia_kg_m2)
    assert arm.rest_state(2e-6) == (2e-6, 0.0)


def test_sensor_range_resolution_and_noise(pp):
    quiet = PickupSensor(dataclasses.replace(pp, noise_m=0.0), np.random.default_rng(0))
    r, res = pp.range_m, pp.resolution_m
    assert quiet.measure(r * 1.01) == (pytest.approx(r), True)
    assert quiet.measure(-r * 1.5) == (pytest.approx(-r), True)
    y, over = quiet.measure(r * 0.99)
    assert not over and y == pytest.approx(r * 0.99, abs=res / 2)
    xs = np.linspace(1e-6, 1e-6 + 20e-9, 401)
    ys = np.array([quiet.measure(float(x))[0] for x in xs])
    np.testing.assert_allclose(np.diff(np.unique(ys)), res, rtol=1e-6)
    assert np.max(np.abs(ys - xs)) <= res / 2 * (1 + 1e-6)
    noisy = PickupSensor(dataclasses.replace(pp, noise_m=5e-9), np.random.default_rng(1))
    err = np.array([noisy.measure(1e-6)[0] for _ in range(20000)]) - 1e-6
    assert np.std(err) == pytest.approx(math.sqrt(25e-18 + res ** 2 / 12), rel=0.03)
    with pytest.raises(ValueError, match="finite"):
        quiet.measure(math.nan)


def test_bad_construction(pp):
    with pytest.raises(ValueError):
        PickupArm(pp, -1.0)
    with pytest.raises(TypeError):
        PickupArm(object(), T)  # type: ignore[arg-type]
