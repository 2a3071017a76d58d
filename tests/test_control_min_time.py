"""Minimum-time bound and horizon planner, against an independent LP, an analytic bang-bang bound and
solve_ivp integration of the continuous model, and the figures of PLANT_PARAMETERS.md."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, linprog

from micropos_control.discretise import discretise
from micropos_control.min_time import HorizonPlanner, min_time_bound
from micropos_plant.params import load_model

PARAMS = load_model()
T = PARAMS.sample_period_s
AXIS_Y = PARAMS.axes["y"]
MODEL_Y = discretise(AXIS_Y, T)
PLANNER_Y = HorizonPlanner(MODEL_Y, 400)


@pytest.mark.parametrize(("u_max", "fc", "expected_ms"), [
    (2.5, 0.0, 134), (2.5, 0.8, 149), (2.0, 0.0, 150), (2.0, 0.8, 177), (1.5, 0.0, 174), (1.5, 0.8, 236)])
def test_reproduces_the_study_bounds(u_max, fc, expected_ms):
    """PLANT_PARAMETERS.md's table for the 2 kg axis, 5 mm rest to rest."""
    res = min_time_bound(MODEL_Y, -0.005, u_max, fc, planner=PLANNER_Y)
    assert res.steps == expected_ms
    assert res.time_s == pytest.approx(expected_ms * 1e-3)


def _independent_feasible(axis, steps: int, distance: float, u_max: float, fc: float) -> bool:
    """The same question posed differently: states as LP variables with sparse dynamics rows (scipy's ZOH)."""
    a, b, e, c = axis.continuous_model()
    ad, bed, _, _, _ = scipy.signal.cont2discrete((a, np.hstack([b, e]), c, np.zeros((1, 2))), T, method="zoh")
    bd, ed = bed[:, 0], bed[:, 1]
    d = math.copysign(1.0, distance)
    f = -d * fc
    n = 3
    nx = n * (steps + 1)
    nv = nx + steps                                # [x_0 .. x_N, u_0 .. u_{N-1}]
    rows, rhs = [], []
    for k in range(steps):
        for i in range(n):
            row = np.zeros(nv)
            row[n * (k + 1) + i] = 1.0
            row[n * k:n * k + n] -= ad[i]
            row[nx + k] = -bd[i]
            rows.append(row)
            rhs.append(ed[i] * f)
    x_final = [distance / axis.pinion_radius_m, 0.0, 0.0]
    for i in range(n):
        for idx, val in ((i, 0.0), (n * steps + i, x_final[i])):
            row = np.zeros(nv)
            row[idx] = 1.0
            rows.append(row)
            rhs.append(val)
    bounds = [(None, None)] * nx + [(-u_max, u_max)] * steps
    if fc > 0:   # no reversal: d omega_k >= 0
        for k in range(1, steps + 1):
            bounds[n * k + 1] = (0.0, None) if d > 0 else (None, 0.0)
    res = linprog(np.zeros(nv), A_eq=np.array(rows), b_eq=np.array(rhs), bounds=bounds, method="highs")
    return res.status == 0


@pytest.mark.parametrize(("axis_name", "u_max"), [("y", 2.5), ("x", 1.5)])
def test_bound_is_tight_by_an_independent_lp(axis_name, u_max):
    axis = PARAMS.axes[axis_name]
    res = min_time_bound(discretise(axis, T), 0.002, u_max, axis.coulomb_friction_n)
    assert _independent_feasible(axis, res.steps, 0.002, u_max, axis.coulomb_friction_n)
    assert not _independent_feasible(axis, res.steps - 1, 0.002, u_max, axis.coulomb_friction_n)
    assert not _independent_feasible(axis, res.steps - 3, 0.002, u_max, axis.coulomb_friction_n)


def _bang_bang_time(axis, distance: float, u_max: float, fc: float) -> float:
    """Continuous minimum time of the current-algebraic model m v' = k u - c v - fc sign(v), one switch.

    Full drive for t1, full reverse drive until v = 0 after t2: v1 = v_a (1 - e^{-t1/tau}), x1 = v_a (t1 - tau (1 -
    e^{-t1/tau})); braking t2 = tau ln(1 + v1 / v_b), x2 = tau v1 - v_b t2, with v_a = (k U - fc)/c, v_b = (k U + fc)/c.
    """
    r, ra = axis.pinion_radius_m, axis.resistance_ohm
    kt, kv = axis.torque_constant_nm_per_a, axis.back_emf_constant_v_s_per_rad
    m = axis.reflected_inertia / r ** 2
    c = axis.reflected_damping / r ** 2 + kt * kv / (ra * r ** 2)
    k = kt * axis.amplifier_gain / (ra * r)
    tau = m / c
    va, vb = (k * u_max - fc) / c, (k * u_max + fc) / c

    def travel(t1: float) -> tuple[float, float]:
        v1 = va * (1.0 - math.exp(-t1 / tau))
        x1 = va * (t1 - tau * (1.0 - math.exp(-t1 / tau)))
        t2 = tau * math.log1p(v1 / vb)
        return x1 + tau * v1 - vb * t2, t2

    t1 = brentq(lambda t: travel(t)[0] - abs(distance), 1e-6, 5.0, xtol=1e-12)
    return t1 + travel(t1)[1]


@pytest.mark.parametrize(("u_max", "with_friction"), [(2.5, False), (2.5, True), (1.5, True)])
def test_bound_agrees_with_the_continuous_bang_bang_limit(u_max, with_friction):
    fc = AXIS_Y.coulomb_friction_n if with_friction else 0.0
    t_cont = _bang_bang_time(AXIS_Y, 0.005, u_max, fc)
    res = min_time_bound(MODEL_Y, 0.005, u_max, fc, planner=PLANNER_Y)
    # ZOH inputs can only be slower than the continuous optimum, by less than about two periods
    assert t_cont - 1e-4 <= res.time_s <= t_cont + 2.5 * T


def test_bound_inputs_move_the_continuous_plant_from_rest_to_rest():
    fc = AXIS_Y.coulomb_friction_n
    res = min_time_bound(MODEL_Y, -0.003, 2.0, fc, planner=PLANNER_Y)
    assert np.all(np.abs(res.inputs) <= 2.0 + 1e-12)
    a, b, e, _ = AXIS_Y.continuous_model()
    x = np.zeros(3)
    for u in res.inputs:   # the model's own assumption: friction +fc against the -x motion
        x = solve_ivp(lambda _t, s, u=u: a @ s + b[:, 0] * u + e[:, 0] * fc, (0.0, T), x, method="Radau",
                      rtol=1e-10, atol=1e-13).y[:, -1]
    r = AXIS_Y.pinion_radius_m
    assert r * x[0] == pytest.approx(-0.003, abs=1e-8)
    assert abs(r * x[1]) < 1e-6 and abs(x[2]) < 1e-5


def test_planner_from_a_moving_state_respects_bounds_and_direction():
    r = MODEL_Y.pinion_radius_m
    x0 = np.array([0.001 / r, 0.02 / r, 0.0])            # 1 mm, moving at 20 mm/s towards +x
    x_final = np.array([0.002 / r, 0.0, 0.01])
    found = PLANNER_Y.min_steps(x0, x_final, 2.0, -0.8, direction=1, first_bounds=(-2.5, 2.5))
    assert found is not None
    steps, u = found
    assert np.all(np.abs(u[1:]) <= 2.0 + 1e-9) and abs(u[0]) <= 2.5 + 1e-9
    states = PLANNER_Y.simulate(x0, u, -0.8)
    np.testing.assert_allclose(states[-1], x_final, rtol=1e-6, atol=1e-9)
    assert np.all(states[1:, 1] >= -1e-6)
    # one step less is infeasible, and the min-peak plan at the same horizon needs no more than any other
    assert PLANNER_Y.feasible_inputs(x0, x_final, steps - 1, 2.0, -0.8, 1, (-2.5, 2.5)) is None
    peak = PLANNER_Y.feasible_inputs(x0, x_final, steps + 20, 2.0, -0.8, 1, (-2.5, 2.5), min_peak=True)
    assert np.max(np.abs(peak[1:])) < 2.0


def test_brake_limit_lengthens_the_plan():
    r = MODEL_Y.pinion_radius_m
    x_final = np.array([-0.002 / r, 0.0, 0.0])
    free = PLANNER_Y.min_steps(np.zeros(3), x_final, 2.5, 0.8, direction=-1)
    limited = PLANNER_Y.min_steps(np.zeros(3), x_final, 2.5, 0.8, direction=-1, brake_max=1.25)
    assert limited[0] > free[0]
    assert np.all(limited[1][1:] >= -2.5 - 1e-9) and np.all(limited[1][1:] <= 1.25 + 1e-9)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"distance_m": 0.0}, "non-zero"), ({"distance_m": float("nan")}, "finite"),
    ({"saturation_v": -1.0}, "positive"), ({"coulomb_friction_n": -0.1}, ">= 0"),
    ({"saturation_v": 0.05, "coulomb_friction_n": 0.8}, "no move")])
def test_bad_arguments_raise(kwargs, match):
    args = {"distance_m": 0.005, "saturation_v": 2.5, "coulomb_friction_n": 0.0, **kwargs}
    with pytest.raises(ValueError, match=match):
        min_time_bound(MODEL_Y, planner=PLANNER_Y, **args)
