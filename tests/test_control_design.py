"""Deadbeat design core: ZOH model, Ackermann gain, deadbeat observers, zeros, design report.

Checked against independent computations: solve_ivp integration of the continuous model, scipy.signal's
discretisation and zeros, python-control's acker, simulation of the closed loop, and the figures of
/work/shared/PLANT_PARAMETERS.md (a study computed outside this code).
"""

from __future__ import annotations

import json

import control
import numpy as np
import pytest
import scipy.signal
from scipy.integrate import solve_ivp

from micropos_control.deadbeat import (
    ackermann_gain,
    controllability_matrix,
    deadbeat_design,
    nilpotency_residual,
    observability_matrix,
)
from micropos_control.design_report import design_report, format_design_report, min_time_report
from micropos_control.discretise import discretise, zoh
from micropos_plant.params import load_model

PARAMS = load_model()
T = PARAMS.sample_period_s


@pytest.fixture(params=["x", "y"])
def axis(request):
    return PARAMS.axes[request.param]


def test_zoh_matches_solve_ivp_with_held_input_and_force(axis):
    a, b, e, _ = axis.continuous_model()
    model = discretise(axis, T)
    rng = np.random.default_rng(3)
    for _ in range(2):
        x0 = rng.normal(size=3) * np.array([1.0, 20.0, 0.05])
        u, f = rng.uniform(-2.5, 2.5), rng.uniform(-1.0, 1.0)
        sol = solve_ivp(lambda _t, x, u=u, f=f: a @ x + b[:, 0] * u + e[:, 0] * f, (0.0, T), x0,
                        method="Radau", rtol=1e-11, atol=1e-14)
        ref = sol.y[:, -1]
        got = model.step(x0, u, f)
        np.testing.assert_allclose(got, ref, rtol=1e-7, atol=1e-10)
        # the loop's float form (the observer's) is the same step
        floats = model.step_floats(x0.tolist(), u, f)
        assert all(type(v) is float for v in floats)
        np.testing.assert_allclose(floats, ref, rtol=1e-7, atol=1e-10)
        assert model.velocity_next(x0.tolist(), u, f) == floats[1]


def test_zoh_matches_scipy_cont2discrete(axis):
    a, b, e, c = axis.continuous_model()
    ad, bed, _, _, _ = scipy.signal.cont2discrete((a, np.hstack([b, e]), c, np.zeros((1, 2))), T, method="zoh")
    model = discretise(axis, T)
    np.testing.assert_allclose(model.ad, ad, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(model.bd, bed[:, :1], rtol=1e-9, atol=1e-16)
    np.testing.assert_allclose(model.ed, bed[:, 1:], rtol=1e-9, atol=1e-16)


def test_zoh_rejects_bad_input():
    with pytest.raises(ValueError, match="square"):
        zoh(np.ones((2, 3)), np.ones((2, 1)), T)
    with pytest.raises(ValueError, match="sample_period_s"):
        zoh(np.eye(2), np.ones((2, 1)), float("nan"))
    with pytest.raises(ValueError, match="finite"):
        zoh(np.array([[np.nan, 0.0], [0.0, 1.0]]), np.ones((2, 1)), T)


def test_deadbeat_gain_matches_python_control_acker(axis):
    model = discretise(axis, T)
    k = ackermann_gain(model.ad, model.bd)
    k_ref = np.reshape(control.acker(model.ad, model.bd, [0.0, 0.0, 0.0]), (1, 3))
    np.testing.assert_allclose(k, k_ref, rtol=1e-6)


def test_ackermann_with_other_poles_matches_acker_and_places_them(axis):
    model = discretise(axis, T)
    poles = [0.5, 0.6 + 0.1j, 0.6 - 0.1j]
    k = ackermann_gain(model.ad, model.bd, poles)
    np.testing.assert_allclose(k, np.reshape(control.acker(model.ad, model.bd, poles), (1, 3)), rtol=1e-6)
    eig = np.sort_complex(np.linalg.eigvals(model.ad - model.bd @ k))
    np.testing.assert_allclose(eig, np.sort_complex(np.array(poles)), atol=1e-6)


def test_closed_loop_is_nilpotent_and_a_perturbed_gain_is_not(axis):
    model = discretise(axis, T)
    d = deadbeat_design(model)
    acl = model.ad - model.bd @ d.k
    assert nilpotency_residual(acl) < 1e-15
    assert np.linalg.norm(np.linalg.matrix_power(acl, 3), 2) < 1e-9
    # the same test fails for a gain 0.1 % off: it is a real check, not a tolerance that passes anything
    assert nilpotency_residual(model.ad - model.bd @ (d.k * 1.001)) > 1e-12


def test_deadbeat_feedback_reaches_zero_in_three_steps(axis):
    model = discretise(axis, T)
    k = deadbeat_design(model).k[0]
    x = np.array([1e-3, -0.5, 0.01])
    norms = []
    for _ in range(4):
        x = model.step(x, -float(k @ x))
        norms.append(np.linalg.norm(x))
    assert norms[1] > 1e-6                     # not done after 2 steps
    assert norms[2] < 1e-12 and norms[3] < 1e-12


def test_prediction_observer_gain_matches_acker_dual(axis):
    model = discretise(axis, T)
    d = deadbeat_design(model)
    l_ref = np.reshape(control.acker(model.ad.T, model.c.T, [0.0, 0.0, 0.0]), (3, 1))
    np.testing.assert_allclose(d.l_prediction, l_ref, rtol=1e-6)
    assert nilpotency_residual(model.ad - d.l_prediction @ model.c) < 1e-14
    # current form: A Lc = L, and its error matrix (I - Lc C) A is nilpotent
    np.testing.assert_allclose(model.ad @ d.l_current, d.l_prediction, rtol=1e-9)
    assert nilpotency_residual((np.eye(3) - d.l_current @ model.c) @ model.ad) < 1e-14


def test_zeros_match_python_control_and_one_is_outside_the_unit_circle(axis):
    model = discretise(axis, T)
    z_ref = np.asarray(control.ss(model.ad, model.bd, model.c, np.zeros((1, 1)), T).zeros())
    got = np.sort_complex(model.transfer_zeros())
    np.testing.assert_allclose(got, np.sort_complex(z_ref.astype(complex)), rtol=1e-6, atol=1e-9)
    assert np.min(got.real) < -1.0            # the non-minimum-phase zero near -1.08


def test_reproduces_plant_parameters_study_for_the_2kg_axis():
    """PLANT_PARAMETERS.md: K = [6475.78, 9.8115, 0.2606], L = [1.99465, 991.99, -0.28900], cond 7.5e6."""
    model = discretise(PARAMS.axes["y"], T)
    d = deadbeat_design(model)
    np.testing.assert_allclose(d.k[0], [6475.78, 9.8115, 0.2606], rtol=2e-4)
    np.testing.assert_allclose(d.l_prediction[:, 0], [1.99465, 991.99, -0.28900], rtol=2e-4)
    assert d.observability_condition == pytest.approx(7.5e6, rel=0.02)
    eig = np.sort(np.abs(np.linalg.eigvals(model.ad)))
    np.testing.assert_allclose(eig[1:], [0.99465, 1.0], atol=5e-5)
    assert eig[0] < 1e-15


def test_controllability_and_observability_matrices_are_independent_of_the_design():
    a = np.array([[1.0, 2.0], [0.0, 3.0]])
    np.testing.assert_allclose(controllability_matrix(a, np.array([[0.0], [1.0]])), [[0.0, 2.0], [1.0, 3.0]])
    np.testing.assert_allclose(observability_matrix(a, np.array([[1.0, 0.0]])), [[1.0, 0.0], [1.0, 2.0]])
    with pytest.raises(ValueError, match="not controllable"):
        ackermann_gain(np.eye(2), np.array([[1.0], [1.0]]))


def test_design_report_is_json_and_agrees_with_acker():
    d = design_report(PARAMS, "y")
    text = json.dumps(d)
    back = json.loads(text)
    for key in ("Ad", "Bd", "C", "K", "L", "sample_period_s"):
        assert key in back
    model = discretise(PARAMS.axes["y"], T)
    np.testing.assert_allclose(back["K"], np.ravel(control.acker(model.ad, model.bd, [0, 0, 0])), rtol=1e-6)
    np.testing.assert_allclose(np.array(back["Bd"]).shape, (3, 1))
    assert "observability" in format_design_report(d)
    with pytest.raises(ValueError, match="unknown axis"):
        design_report(PARAMS, "z")


def test_min_time_report_gives_the_study_bound():
    d = min_time_report(PARAMS, "y", 0.005, 2.5)
    assert d["min_time_bound_s"] == pytest.approx(0.149, abs=1e-9)
    assert d["min_time_linear_s"] == pytest.approx(0.134, abs=1e-9)
    assert "149.0 ms" in format_design_report(d)
    with pytest.raises(ValueError, match="saturation_v"):
        min_time_report(PARAMS, "y", 0.005, 3.5)
    with pytest.raises(ValueError, match="distance_m"):
        min_time_report(PARAMS, "y", float("nan"), 2.5)
