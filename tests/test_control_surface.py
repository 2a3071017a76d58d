"""The default deadbeat law's closed-form approach (the braking surface): its equations, its results over the move
grid against the LP minimum-time bound computed here independently, its bounds whatever the estimate, and the LP
reference law still there by its name. No timing assertions: the compute time is bench/laws.py's business."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from micropos_control.approach import LpApproach, SurfaceApproach, stopping_distance, surface_constants
from micropos_control.compute_stats import ComputeHistogram
from micropos_control.deadbeat_law import DeadbeatLaw, DeadbeatLpLaw
from micropos_control.discretise import discretise
from micropos_control.friction_comp import SlideModel
from micropos_control.interface import Mode
from micropos_control.laws import LAWS, make_controller
from micropos_control.min_time import min_time_bound
from micropos_control.simulate import simulate_step
from micropos_plant.params import load_params

PARAMS = load_params()
T = PARAMS.sample_period_s

# (axis, saturation V, distance m): x moves down from 5 mm, y up from 0; the paper's 5 mm move and a spread of the
# grid of issue 12 (1 um to 5 mm at 1.5, 2.0 and 2.5 V on both axes; bench/laws.py runs all 30)
GRID = [("x", 2.5, 5e-3), ("y", 2.5, 5e-3), ("x", 1.5, 5e-3), ("y", 2.0, 5e-3), ("x", 2.0, 1e-3), ("y", 1.5, 1e-3),
        ("x", 1.5, 1e-4), ("y", 2.5, 1e-4), ("x", 2.5, 1e-5), ("y", 1.5, 1e-5), ("x", 2.0, 1e-6), ("y", 2.5, 1e-6)]


def _ends(axis: str, distance: float) -> tuple[float, float]:
    return (0.005, 0.005 - distance) if axis == "x" else (0.0, distance)


@pytest.mark.parametrize(("axis", "sat", "distance"), GRID)
def test_default_law_meets_the_goals_against_the_lp_bound(axis, sat, distance):
    fr, to = _ends(axis, distance)
    ax = PARAMS.axes[axis]
    # the bound, independently of the simulation: LP feasibility on the linear model with the Coulomb force
    bound = min_time_bound(discretise(ax, T), to - fr, sat, ax.coulomb_friction_n).time_s
    run = simulate_step(PARAMS, "deadbeat", axis, fr, to, sat, "lvdt", min_time_bound_s=bound)
    m = run.metrics
    assert run.law == "deadbeat" and isinstance(run.controller, DeadbeatLaw)
    assert isinstance(run.controller.approach, SurfaceApproach)
    assert np.all(np.abs(run.voltages) <= sat)
    assert m["settle_time_s"] is not None and m["settle_time_s"] <= 1.10 * bound, (m, bound)
    assert m["overshoot_m"] <= 1e-6
    assert m["final_error_m"] <= 1e-7
    # at rest: from the last entry into HOLD to the end (the whole second after settling) 0 V, no hunting
    not_hold = np.flatnonzero(run.modes != int(Mode.HOLD))
    rest = 0 if not_hold.size == 0 else int(not_hold[-1] + 1)
    assert rest < run.modes.size and run.times[rest] - run.times[0] <= m["settle_time_s"] + 0.1
    assert np.all(run.voltages[rest:] == 0.0)
    assert np.ptp(run.positions[-500:]) == 0.0                 # the slide holds it still: nothing creeps
    assert run.compute_ns is not None and run.compute_ns.shape == run.times.shape and np.all(run.compute_ns >= 0)


def test_stopping_distance_is_the_reduced_models_braking_integrated_numerically():
    ax = PARAMS.axes["y"]
    slide = SlideModel.from_axis(ax)
    k = surface_constants(ax, T, 2.5, 0.5, True)
    force = slide.force_per_volt * 1.25 + slide.coulomb_n
    assert k.tau == pytest.approx(slide.mass_kg / slide.damping_n_s_per_m)
    assert k.v_f == pytest.approx(force / slide.damping_n_s_per_m)
    for w0 in (1e-6, 3e-4, 1e-2, 0.1):
        # m dw/dt = -F - c w until w = 0, explicit midpoint integration with 20000 steps
        t_stop = k.tau * math.log1p(w0 / k.v_f)
        h = t_stop / 20000
        w, x = w0, 0.0
        for _ in range(20000):
            wm = w + 0.5 * h * (-force - slide.damping_n_s_per_m * w) / slide.mass_kg
            x += h * wm
            w += h * (-force - slide.damping_n_s_per_m * wm) / slide.mass_kg
        dist, slope = stopping_distance(w0, k.tau, k.v_f)
        assert abs(w) < 1e-9 * max(w0, 1e-3)
        assert dist == pytest.approx(x, rel=1e-6)
        eps = 1e-6 * w0
        num = (stopping_distance(w0 + eps, k.tau, k.v_f)[0] - stopping_distance(w0 - eps, k.tau, k.v_f)[0]) / (2 * eps)
        assert slope == pytest.approx(num, rel=1e-4)
        assert stopping_distance(-w0, k.tau, k.v_f)[0] == -dist            # odd
    # the series and the logarithm agree where one hands over to the other
    q = 1e-3 * k.v_f
    assert stopping_distance(q * (1 - 1e-9), k.tau, k.v_f)[0] == pytest.approx(
        stopping_distance(q * (1 + 1e-9), k.tau, k.v_f)[0], rel=1e-6)


def test_on_the_braking_surface_the_law_brakes_with_the_nominal_voltage():
    # brake from 50 mm/s on the nominal linear model: every step of the curve asks for -Ub, up to the current's lag
    ax = PARAMS.axes["y"]
    model = discretise(ax, T)
    k = surface_constants(ax, T, 2.5, 0.5, True)
    surface = SurfaceApproach(k)
    r = ax.pinion_radius_m
    f = -ax.coulomb_friction_n
    w = 0.05
    e = stopping_distance(w, k.tau, k.v_f)[0]
    x = np.array([-e / r, w / r, (ax.amplifier_gain * -1.25 - ax.back_emf_constant_v_s_per_rad * w / r)
                  / ax.resistance_ohm])
    x_ss = np.array([0.0, 0.0, 0.0])
    volts = []
    for _ in range(20):
        step = surface.step(x, 1.0, x_ss, f, (-2.5, 2.5), -r * x[0], True)
        volts.append(step.voltage)
        x = model.step(x, step.voltage, f)
    assert np.allclose(volts, -1.25, atol=0.02), volts


@settings(max_examples=300, deadline=None)
@given(gamma=st.floats(-2.0, 2.0), omega=st.floats(-1e4, 1e4), current=st.floats(-10.0, 10.0),
       ref=st.floats(0.0, 5e-3), sat=st.floats(0.2, 2.84), moving=st.booleans())
def test_surface_never_asks_beyond_the_saturation_whatever_the_estimate(gamma, omega, current, ref, sat, moving):
    ax = PARAMS.axes["x"]
    surface = SurfaceApproach(surface_constants(ax, T, sat, 0.5, True))
    r = ax.pinion_radius_m
    d = 1.0 if ref / r > gamma else -1.0
    x = np.array([gamma, omega, current])
    for first in ((-sat, sat), (min(0.9 * sat, 1.3), sat)):
        step = surface.step(x, d, np.array([ref / r, 0.0, 0.0]), -d * ax.coulomb_friction_n, first,
                            ref - r * gamma, moving)
        assert math.isfinite(step.voltage) and abs(step.voltage) <= sat * (1 + 1e-12)


@pytest.mark.parametrize("law", ["deadbeat", "deadbeat_lp"])
@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_deadbeat_laws_never_command_beyond_the_saturation_from_any_estimate(law, data):
    # the observer is put in an arbitrary state (position, velocity, current), then fed arbitrary measurements
    sat = data.draw(st.floats(0.2, 2.84))
    ax = PARAMS.axes[data.draw(st.sampled_from(["x", "y"]))]
    ctrl = make_controller(law, ax, T, sat, max_plan_steps=400)
    ctrl.set_reference(data.draw(st.floats(*ax.working_range_m)))
    lo, hi = ax.end_stops_m
    r = ax.pinion_radius_m
    for _ in range(data.draw(st.integers(1, 4 if law == "deadbeat_lp" else 25))):
        if data.draw(st.booleans()):
            ctrl.observer.initialise(np.array([data.draw(st.floats(lo, hi)) / r, data.draw(st.floats(-200.0, 200.0)),
                                               data.draw(st.floats(-0.5, 0.5))]))
        if data.draw(st.booleans()):
            ctrl.set_reference(data.draw(st.floats(*ax.working_range_m)))
        out = ctrl.update(data.draw(st.floats(lo, hi)))
        assert abs(out.voltage_applied) <= sat
        assert math.isfinite(out.voltage_unsaturated)
        assert out.mode in set(Mode)


def test_the_lp_law_is_still_there_by_its_name_and_meets_the_bound():
    assert "deadbeat_lp" in LAWS and LAWS[0] == "deadbeat"
    ctrl = make_controller("deadbeat_lp", PARAMS.axes["y"], T, 2.5)
    assert isinstance(ctrl, DeadbeatLpLaw) and isinstance(ctrl.approach, LpApproach) and ctrl.law == "deadbeat_lp"
    assert isinstance(make_controller("deadbeat", PARAMS.axes["y"], T, 2.5).approach, SurfaceApproach)
    ax = PARAMS.axes["y"]
    bound = min_time_bound(discretise(ax, T), 1e-4, 2.5, ax.coulomb_friction_n).time_s
    run = simulate_step(PARAMS, "deadbeat_lp", "y", 0.0, 1e-4, 2.5, "lvdt", min_time_bound_s=bound, hold_s=0.2)
    assert run.metrics["settle_time_s"] <= 1.10 * bound and run.metrics["final_error_m"] <= 1e-7
    with pytest.raises(ValueError, match="approach"):
        make_controller("deadbeat", ax, T, 2.5, approach="qp")


def test_capture_prediction_in_closed_form_equals_the_model_stepped():
    # the (6, 3) product of _deadbeat_sequence against the deadbeat law applied to the model three times
    ctrl = make_controller("deadbeat", PARAMS.axes["x"], T, 2.0)
    ctrl.set_reference(0.002)
    rng = np.random.default_rng(1)
    for d in (1.0, -1.0):
        x_ss, u_ss, f = ctrl._targets(d)
        for _ in range(5):
            x = x_ss + rng.normal(size=3) * np.array([1e-3, 0.5, 0.05])
            us, oms = ctrl._deadbeat_sequence(x, x_ss, u_ss, f)
            z = x.copy()
            for j in range(3):
                u = u_ss - float(ctrl.k @ (z - x_ss))
                z = ctrl.model.step(z, u, f)
                assert us[j] == pytest.approx(u, rel=1e-9, abs=1e-9)
                assert oms[j] == pytest.approx(z[1], rel=1e-9, abs=1e-9)
            assert np.allclose(z, x_ss, atol=1e-9)              # nilpotent: at the target after 3 steps


def test_surface_law_still_settles_on_a_plant_20_percent_off_both_ways():
    # the robustness of tests/test_control_simulate.py, the other way round as well (lighter, stronger, slicker)
    for scale in (1.2, 0.8):
        y = PARAMS.axes["y"].perturbed(moving_mass_kg=scale, static_friction_n=scale, coulomb_friction_n=scale,
                                       torque_constant_nm_per_a=2.0 - scale)
        plant = PARAMS.with_changes(axes={**PARAMS.axes, "y": y})
        run = simulate_step(PARAMS, "deadbeat", "y", 0.0, 0.004, 2.5, plant_params=plant, max_duration_s=2.0,
                            hold_s=0.3)
        assert run.metrics["settle_time_s"] is not None, scale
        assert run.metrics["final_error_m"] <= 1e-6
        assert np.all(np.abs(run.voltages) <= 2.5)


def test_linear_axis_without_friction_is_captured_from_rest():
    linear = dataclasses.replace(PARAMS.axes["y"], static_friction_n=0.0, coulomb_friction_n=0.0)
    ctrl = make_controller("deadbeat", linear, T, 2.5)
    ctrl.set_reference(0.003)
    assert ctrl.update(0.0030004).mode == Mode.CAPTURE


def test_compute_histogram_quantiles_and_maximum():
    h = ComputeHistogram(resolution_ns=1000, bins=100)
    assert h.summary() == {"p50_s": 0.0, "p99_s": 0.0, "max_s": 0.0, "steps": 0}
    for ns in [10_500] * 98 + [50_200, 250_000]:
        h.add(ns)
    s = h.summary()
    assert s["steps"] == 100
    assert s["p50_s"] == pytest.approx(11e-6)                 # the upper edge of the 10-11 us bin
    assert s["p99_s"] == pytest.approx(51e-6)
    assert s["max_s"] == pytest.approx(250e-6)                 # beyond the last bin: the exact maximum
    assert h.quantile_ns(1.0) == 250_000
    h.add(-5)
    assert h.count == 101 and h.max_ns == 250_000
    with pytest.raises(ValueError):
        h.quantile_ns(0.0)
    with pytest.raises(ValueError):
        ComputeHistogram(resolution_ns=0)


def _two_axis_coarse_step(seed: int, lag: int, dy: float, law: str = "deadbeat") -> tuple[np.ndarray, ...]:
    """The centring's coarse step on the exact plant with its stage coupling: x moves 1.2 mm, y by ``dy`` (m), the
    y set-point ``lag`` steps after the x one (before it when negative: the graph delivers them when it does).
    Returns the last 500 steps' (voltages (500, 2), true positions (500, 2)), the final modes (2,) and the final
    errors (2,) (m)."""
    from micropos_plant.machine import Machine

    start = 2.5e-3
    machine = Machine(PARAMS, seed, initial_position_m=(start, start))
    cx, cy = (make_controller(law, PARAMS.axes[a], T, 2.5) for a in ("x", "y"))
    for _ in range(300):                              # at rest, no set-point yet
        s = machine.sample()
        cx.update(s.x_measured)
        cy.update(s.y_measured)
        machine.step(0.0, 0.0)
    targets = (start - 1.2e-3, start + dy)
    volts, pos = [], []
    for k in range(min(lag, 0), 4000):
        if k == 0:
            cx.set_reference(targets[0])
        if k == lag:
            cy.set_reference(targets[1])
        s = machine.sample()
        ox, oy = cx.update(s.x_measured), cy.update(s.y_measured)
        assert abs(ox.voltage_applied) <= 2.5 and abs(oy.voltage_applied) <= 2.5
        machine.step(ox.voltage_applied, oy.voltage_applied)
        volts.append((ox.voltage_applied, oy.voltage_applied))
        pos.append((s.x_position, s.y_position))
    errors = np.array(pos[-1]) - np.array(targets)
    return np.array(volts[-500:]), np.array(pos[-500:]), np.array([int(ox.mode), int(oy.mode)]), errors


# (plant seed, steps from the x set-point to the y one, y move m): the first two are cases where the law before
# this test let y run into a +-60 nm limit cycle at +-U (an approach from rest over ~100 nm, braking back and forth
# on an estimate that the stick-slip misleads); the rest are spread around them
@pytest.mark.parametrize(("seed", "lag", "dy"), [(603, 269, 1.03e-7), (578, 132, -7.6e-8), (4, 0, 4.3e-8),
                                                 (11, -40, -1.5e-7), (29, 600, 3.0e-7), (77, 1000, -2.2e-7)])
def test_a_coarse_step_with_a_sub_micrometre_move_on_the_other_axis_ends_at_rest_on_both(seed, lag, dy):
    volts, pos, modes, errors = _two_axis_coarse_step(seed, lag, dy)
    assert np.all(modes == int(Mode.HOLD)), (modes, errors)
    assert np.all(volts == 0.0)                          # the last half second: 0 V on both, no hunting
    assert np.all(np.ptp(pos, axis=0) == 0.0)            # the slides hold the table still
    assert np.all(np.abs(errors) <= 1e-7), errors


@pytest.mark.parametrize("axis", ["x", "y"])
@pytest.mark.parametrize("distance", [6e-8, 1e-7, 2e-7, 4e-7, 1e-6, 3e-6, -1.5e-7, -8e-7])
def test_short_moves_from_rest_end_at_rest_inside_the_band(axis, distance):
    fr = 2.5e-3
    run = simulate_step(PARAMS, "deadbeat", axis, fr, fr + distance, 2.5, "lvdt", min_time_bound_s=1.0,
                        hold_s=0.6, max_duration_s=1.0)
    assert run.modes[-1] == int(Mode.HOLD)
    assert np.all(run.voltages[-300:] == 0.0) and np.ptp(run.positions[-300:]) == 0.0
    assert abs(run.positions[-1] - (fr + distance)) <= run.controller.hold_band_m
    # never more than one reversal braked in a short move: the pulses make it, not a back-and-forth approach
    assert np.count_nonzero(np.diff(np.sign(run.voltages[run.voltages != 0.0])) != 0) <= 2


def test_an_approach_that_hunts_on_a_plant_unlike_its_model_stops_and_rests_at_zero_volts():
    # a heavier, stronger x slide (mass x1.234, fs x0.988, fc x0.973, Kt x1.100): without the reversal limit the
    # law hunted around the set-point at +-U for good after this 0.73 mm move (54% of the steps at rest saturated)
    x = PARAMS.axes["x"].perturbed(moving_mass_kg=1.2338, static_friction_n=0.9883, coulomb_friction_n=0.9729,
                                   torque_constant_nm_per_a=1.1002)
    plant = PARAMS.with_changes(axes={**PARAMS.axes, "x": x})
    run = simulate_step(PARAMS, "deadbeat", "x", 0.005, 0.005 - 7.318e-4, 2.5, plant_params=plant, seed=21,
                        min_time_bound_s=1.0, max_duration_s=2.0, hold_s=0.5)
    assert run.modes[-1] == int(Mode.HOLD)
    assert np.all(run.voltages[-400:] == 0.0) and np.ptp(run.positions[-400:]) == 0.0
    assert run.metrics["final_error_m"] <= 1e-7
