"""Control laws behind the common interface: saturation always respected, bad set-points and measurements
rejected without a trace, the deadbeat law's capture, stick-band hold and breakaway, and the baselines' own
equations. The plant here is this file's own: the continuous axis model integrated in 25 us ZOH sub-steps
(scipy's expm) with Karnopp stick-slip friction, independent of micropos_plant's integrator."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from micropos_control.discretise import discretise
from micropos_control.interface import MeasurementError, Mode, SetpointError
from micropos_control.laws import LAWS, make_controller
from micropos_control.min_time import min_time_bound
from micropos_control.pid import PidLaw
from micropos_control.ptos import PtosLaw
from micropos_plant.params import load_model

PARAMS = load_model()
T = PARAMS.sample_period_s
AXIS = PARAMS.axes["y"]
MSG = Path(__file__).resolve().parent.parent / "src" / "micropos_msgs" / "msg" / "ControllerState.msg"


class StictionPlant:
    """Test-only axis: x' = A x + B u + E f with Karnopp friction, ZOH sub-steps of T / substeps."""

    def __init__(self, axis, position_m: float, substeps: int = 40, friction: bool = True, noise_m: float = 0.0,
                 seed: int = 0):
        a, b, e, _ = axis.continuous_model()
        h = T / substeps
        aug = np.zeros((5, 5))
        aug[:3, :3], aug[:3, 3:4], aug[:3, 4:5] = a, b, e
        phi = scipy.linalg.expm(aug * h)
        self.ad, self.bd, self.ed = phi[:3, :3], phi[:3, 3], phi[:3, 4]
        self.r = axis.pinion_radius_m
        self.kt_r = axis.torque_constant_nm_per_a / self.r
        self.i_decay = math.exp(-h * axis.resistance_ohm / axis.inductance_h)
        self.i_gain = axis.amplifier_gain / axis.resistance_ohm
        self.fs = axis.static_friction_n if friction else 0.0
        self.fc = axis.coulomb_friction_n if friction else 0.0
        self.substeps = substeps
        self.x = np.array([position_m / self.r, 0.0, 0.0])
        self.stuck = friction
        self.rng = np.random.default_rng(seed)
        self.noise_m = noise_m

    @property
    def position(self) -> float:
        return self.r * self.x[0]

    def measure(self) -> float:
        y = self.position + self.noise_m * self.rng.standard_normal()
        return round(y / 1e-8) * 1e-8 if self.noise_m else y

    def step(self, u: float) -> None:
        for _ in range(self.substeps):
            if self.stuck:
                force = self.kt_r * self.x[2]
                if abs(force) <= self.fs:
                    i_inf = self.i_gain * u
                    self.x[2] = i_inf + (self.x[2] - i_inf) * self.i_decay
                    continue
                self.stuck = False
                direction = math.copysign(1.0, force)
            else:
                direction = math.copysign(1.0, self.x[1]) if self.x[1] != 0.0 else 0.0
            x_new = self.ad @ self.x + self.bd * u + self.ed * (-self.fc * direction)
            if self.fs > 0.0 and direction != 0.0 and x_new[1] * direction <= 0.0:
                x_new[1] = 0.0
                self.stuck = True
            self.x = x_new


def run_closed_loop(ctrl, plant, steps: int):
    volts, pos, modes, outs = [], [], [], []
    for _ in range(steps):
        out = ctrl.update(plant.measure())
        assert abs(out.voltage_applied) <= ctrl.saturation_v
        plant.step(out.voltage_applied)
        volts.append(out.voltage_applied)
        pos.append(plant.position)
        modes.append(int(out.mode))
        outs.append(out)
    return np.array(volts), np.array(pos), np.array(modes), outs


def test_modes_are_numbered_as_controller_state_msg():
    text = MSG.read_text()
    found = {m.group(1): int(m.group(2)) for m in re.finditer(r"uint8 MODE_(\w+) = (\d+)", text)}
    assert found == {mode.name: mode.value for mode in Mode}


@pytest.mark.parametrize("law", ["deadbeat", "classic", "pid", "ptos"])
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_output_never_exceeds_saturation(law, data):
    sat = data.draw(st.floats(0.2, 2.84))
    ctrl = make_controller(law, AXIS, T, sat)
    lo, hi = AXIS.end_stops_m
    for _ in range(data.draw(st.integers(1, 30))):
        if data.draw(st.booleans()):
            ctrl.set_reference(data.draw(st.floats(*AXIS.working_range_m)))
        out = ctrl.update(data.draw(st.floats(lo, hi)))
        assert abs(out.voltage_applied) <= sat
        assert out.mode in set(Mode)


def _never_beyond_saturation_on_wild_measurements(law, sat, positions, ref):
    ctrl = make_controller(law, AXIS, T, sat, max_plan_steps=400)
    ctrl.set_reference(ref)
    for y in positions:
        out = ctrl.update(y)
        assert abs(out.voltage_applied) <= sat
        assert math.isfinite(out.voltage_unsaturated)


WILD = {"sat": st.floats(0.3, 2.84), "positions": st.lists(st.floats(-1e-4, 5.1e-3), min_size=3, max_size=6),
        "ref": st.floats(0.0, 5e-3)}


@settings(max_examples=100, deadline=None)
@given(**WILD)
def test_deadbeat_output_never_exceeds_saturation_even_on_wild_measurements(sat, positions, ref):
    _never_beyond_saturation_on_wild_measurements("deadbeat", sat, positions, ref)


@settings(max_examples=6, deadline=None)
@given(**WILD)
def test_deadbeat_lp_output_never_exceeds_saturation_even_on_wild_measurements(sat, positions, ref):
    _never_beyond_saturation_on_wild_measurements("deadbeat_lp", sat, positions, ref)


BAD_SETPOINTS = [float("nan"), float("inf"), -float("inf"), -1e-6, 0.0051, 1.0, "0.001", None, True]


@pytest.mark.parametrize("law", LAWS)
def test_rejected_setpoints_change_nothing(law):
    a = make_controller(law, AXIS, T, 2.5)
    b = make_controller(law, AXIS, T, 2.5)
    for c in (a, b):
        c.set_reference(0.001)
    ys = 0.0012 - 1e-5 * np.arange(12)
    for k, y in enumerate(ys):
        if k in (3, 7):
            for bad in BAD_SETPOINTS:
                with pytest.raises(SetpointError):
                    a.set_reference(bad)
                assert a.reference == 0.001
        oa, ob = a.update(float(y)), b.update(float(y))
        assert oa.voltage_applied == ob.voltage_applied
        np.testing.assert_array_equal(oa.estimate, ob.estimate)


@pytest.mark.parametrize("law", LAWS)
def test_rejected_measurements_change_nothing(law):
    a = make_controller(law, AXIS, T, 2.5)
    b = make_controller(law, AXIS, T, 2.5)
    for c in (a, b):
        c.set_reference(0.002)
    for k, y in enumerate(0.0021 + 2e-6 * np.arange(10)):
        if k == 4:
            for bad in (float("nan"), float("inf"), 0.5, -0.01, "x", None):
                with pytest.raises(MeasurementError):
                    a.update(bad)
        oa, ob = a.update(float(y)), b.update(float(y))
        assert oa.voltage_applied == ob.voltage_applied


@pytest.mark.parametrize("sat", [0.0, -1.0, float("nan"), 2.9])
def test_bad_saturation_is_refused(sat):
    with pytest.raises(ValueError, match="saturation_v"):
        make_controller("deadbeat", AXIS, T, sat)


def test_unknown_law_is_refused():
    with pytest.raises(ValueError, match="unknown control law"):
        make_controller("bangbang", AXIS, T, 2.5)


def test_fault_commands_zero_and_the_observer_restarts_from_the_measurement():
    ctrl = make_controller("deadbeat", AXIS, T, 2.5)
    ctrl.set_reference(0.0)
    ctrl.update(0.003)
    out = ctrl.fault("stale feedback")
    assert out.voltage_applied == 0.0 and out.mode == Mode.FAULT and "stale" in out.message
    out = ctrl.update(0.0025)
    assert out.estimated_position == pytest.approx(0.0025)
    assert abs(out.voltage_applied) <= 2.5 and out.mode != Mode.FAULT
    ctrl.reset()
    assert ctrl.reference is None and ctrl.update(0.001).mode == Mode.IDLE


def test_deadbeat_law_moves_5mm_near_the_bound_and_holds_without_chatter():
    ctrl = make_controller("deadbeat", AXIS, T, 2.5, sensor_noise_m=5e-9, sensor_resolution_m=1e-8)
    plant = StictionPlant(AXIS, 0.005, noise_m=5e-9, seed=4)
    ctrl.set_reference(0.0)
    volts, pos, modes, _ = run_closed_loop(ctrl, plant, 450)
    bound = min_time_bound(discretise(AXIS, T), -0.005, 2.5, AXIS.coulomb_friction_n).time_s
    outside = np.flatnonzero(np.abs(pos) > 1e-6)
    settle_idx = outside[-1] + 1
    assert settle_idx * T <= 1.15 * bound
    assert np.max(-pos) <= 1e-6                          # overshoot below the target (move towards -x)
    assert abs(pos[-1]) <= 1e-7
    assert np.all(np.abs(volts[settle_idx:]) < 2.5)      # no saturated sample after settling
    assert modes[-1] == Mode.HOLD and np.all(volts[-100:] == 0.0)
    assert {Mode.APPROACH, Mode.CAPTURE} <= set(modes.tolist())


def test_stuck_inside_the_band_is_left_alone():
    ctrl = make_controller("deadbeat", AXIS, T, 2.5)
    plant = StictionPlant(AXIS, 0.002 + 2e-8)
    ctrl.set_reference(0.002)
    volts, pos, modes, _ = run_closed_loop(ctrl, plant, 60)
    assert np.all(volts == 0.0) and np.all(modes == Mode.HOLD)
    assert np.all(pos == pos[0])


def test_stuck_outside_the_band_breaks_away_and_ends_inside():
    ctrl = make_controller("deadbeat", AXIS, T, 2.5)
    plant = StictionPlant(AXIS, 0.002 + 6e-7)
    ctrl.set_reference(0.002)
    volts, pos, modes, _ = run_closed_loop(ctrl, plant, 200)
    assert Mode.BREAKAWAY in set(modes.tolist())
    first = int(np.flatnonzero(modes == Mode.BREAKAWAY)[0])
    assert abs(volts[first]) >= AXIS.breakaway_voltage()       # sized from fs: it does break away
    assert abs(pos[-1] - 0.002) <= ctrl.hold_band_m
    assert modes[-1] == Mode.HOLD and np.all(volts[-20:] == 0.0)


def test_deadbeat_capture_is_exact_in_three_steps_on_the_linear_model():
    linear = dataclasses.replace(AXIS, static_friction_n=0.0, coulomb_friction_n=0.0)
    ctrl = make_controller("deadbeat", linear, T, 2.5)
    plant = StictionPlant(linear, 0.0030004, friction=False)
    ctrl.set_reference(0.003)
    _, pos, modes, outs = run_closed_loop(ctrl, plant, 8)
    err = np.abs(pos - 0.003)                            # err[k]: after k + 1 steps
    assert err[0] > 1e-8 and err[1] > 1e-11              # still on its way after 1 and 2 steps
    assert np.all(err[2:] < 1e-14)                       # there after 3 (linear model, no friction), and stays
    assert Mode.CAPTURE in set(modes[:3].tolist())
    assert all(abs(o.voltage_applied) < 2.5 for o in outs)


def test_classic_scheme_chatters_at_rest_as_the_paper_taken_literally():
    ctrl = make_controller("classic", AXIS, T, 2.5)
    plant = StictionPlant(AXIS, 0.0045, noise_m=5e-9)
    ctrl.set_reference(0.0005)
    volts, pos, _, _ = run_closed_loop(ctrl, plant, 700)
    tail = volts[-200:]
    assert np.mean(np.abs(tail) > AXIS.breakaway_voltage()) > 0.9     # at rest it keeps breaking the table away
    assert np.mean(np.sign(tail[1:]) != np.sign(tail[:-1])) > 0.8     # ... alternately in both directions
    assert np.max(0.0005 - pos) > 5e-4                   # and a 4 mm move overshoots by about a millimetre


def test_pid_follows_the_control_toolbox_equations():
    pid = PidLaw(AXIS, T, 2.0, kp=3000.0, ki=2e5, kd=20.0, i_clamp=0.7)
    pid.set_reference(0.001)
    ys = [0.0, 0.0002, 0.0006, 0.0009, 0.00105, 0.00101, 0.001, 0.00099]
    i_term, last = 0.0, None
    for y in ys:
        e = 0.001 - y
        i_term = min(max(i_term + 2e5 * e * T, -0.7), 0.7)
        d = 0.0 if last is None else 20.0 * (e - last) / T
        last = e
        expected = min(max(3000.0 * e + i_term + d, -2.0), 2.0)
        assert pid.update(y).voltage_applied == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_ptos_curve_is_continuous_and_its_linear_zone_has_the_designed_damping():
    ptos = PtosLaw(AXIS, T, 2.5, alpha=0.8)
    yl, h = ptos.y_l, 1e-9 * ptos.y_l
    assert ptos.velocity_reference(yl - h) == pytest.approx(ptos.velocity_reference(yl + h), rel=1e-6)
    slope_in = (ptos.velocity_reference(yl) - ptos.velocity_reference(yl - 1e-3 * yl)) / (1e-3 * yl)
    slope_out = (ptos.velocity_reference(yl + 1e-3 * yl) - ptos.velocity_reference(yl)) / (1e-3 * yl)
    assert slope_in == pytest.approx(slope_out, rel=2e-3)
    assert ptos.velocity_reference(-2e-3) == -ptos.velocity_reference(2e-3)
    # linear zone: x'' = b (k1 e - k2 v) with b = k Ka / (Ra r m): damping 1 / sqrt(2 alpha)
    r = AXIS.pinion_radius_m
    b = AXIS.torque_constant_nm_per_a * AXIS.amplifier_gain / (AXIS.resistance_ohm * r) / (
        AXIS.reflected_inertia / r ** 2)
    poles = np.linalg.eigvals(np.array([[0.0, 1.0], [-b * ptos.k1, -b * ptos.k2]]))
    zeta = -poles[0].real / abs(poles[0])
    assert zeta == pytest.approx(1.0 / math.sqrt(2 * 0.8), rel=1e-9)


def test_a_new_setpoint_during_a_move_is_followed():
    ctrl = make_controller("deadbeat", AXIS, T, 2.5)
    plant = StictionPlant(AXIS, 0.001)
    ctrl.set_reference(0.003)
    run_closed_loop(ctrl, plant, 40)                      # on its way up, moving fast
    assert plant.x[1] > 0.0 and plant.position > 0.0011
    ctrl.set_reference(0.0015)                            # now back down
    volts, pos, modes, _ = run_closed_loop(ctrl, plant, 400)
    assert abs(pos[-1] - 0.0015) <= ctrl.hold_band_m
    assert modes[-1] == Mode.HOLD and np.all(volts[-20:] == 0.0)


def test_sensor_noise_selects_the_observer():
    from micropos_control.laws import sensor_options
    from micropos_control.observer import DeadbeatObserver, KalmanObserver

    lvdt = make_controller("deadbeat", AXIS, T, 2.5, **sensor_options(PARAMS, "lvdt"))
    pot = make_controller("deadbeat", AXIS, T, 2.5, **sensor_options(PARAMS, "potentiometer"))
    assert isinstance(lvdt.observer, DeadbeatObserver) and not isinstance(lvdt.observer, KalmanObserver)
    assert isinstance(pot.observer, KalmanObserver)
    step = PARAMS.sensors.potentiometer.step_m
    assert sensor_options(PARAMS, "potentiometer")["sensor_resolution_m"] == step
    # the hold band follows the sensor: a 12-bit pot cannot resolve 50 nm in one sample, the averaging does
    assert pot.hold_band_m > lvdt.hold_band_m and pot.settle_samples > lvdt.settle_samples
    with pytest.raises(ValueError, match="sensor kind"):
        sensor_options(PARAMS, "laser")
    with pytest.raises(ValueError, match="observer"):
        make_controller("deadbeat", AXIS, T, 2.5, observer="luenberger")


# a slide that breaks away at 95 % of the saturation (a drawn plant like seed 1's y axis): fs 2.22 N, fc/fs 0.73
NEAR_SATURATION = dataclasses.replace(AXIS, static_friction_n=2.22, coulomb_friction_n=1.62, moving_mass_kg=2.5)


def test_a_pulse_profile_travels_as_its_constant_pulse_and_grows_with_its_later_periods():
    from micropos_control.friction_comp import SlideModel

    slide = SlideModel.from_axis(NEAR_SATURATION)
    for u, n in ((2.5, 1), (2.5, 3), (-2.45, 2), (2.4, 4)):
        assert slide.profile_travel([u] * n, T) == pytest.approx(slide.pulse_travel(u, n * T), rel=1e-12)
    travels = [slide.profile_travel([2.45, s, s], T) for s in np.linspace(0.0, 2.45, 12)]
    assert np.all(np.diff(travels) >= 0.0) and travels[0] == pytest.approx(slide.pulse_travel(2.45, T))
    # one period already moves it more than the 0.1 um goal; two periods four times as far
    assert slide.pulse_travel(2.45, T) > 1.3e-7 and slide.pulse_travel(2.45, 2 * T) > 4e-7


@pytest.mark.parametrize("move_m", [3e-7, 1e-6, 1e-5])
def test_a_slide_breaking_away_near_the_saturation_is_held_within_the_goal(move_m):
    """The least pulse goes past the band: the law lowers the periods after the first, or goes the least pulse
    beyond the set-point and comes back with it, instead of hunting between pulses that all go too far."""
    ctrl = make_controller("deadbeat", NEAR_SATURATION, T, 2.5)
    plant = StictionPlant(NEAR_SATURATION, 0.002)
    ctrl.set_reference(0.002 + move_m)
    volts, pos, modes, _ = run_closed_loop(ctrl, plant, 1500)
    assert abs(pos[-1] - (0.002 + move_m)) <= 1e-7
    assert np.all(volts[-300:] == 0.0) and np.ptp(pos[-300:]) == 0.0          # at rest, no hunting


def _scaled_friction(axis, scale: float, coulomb_ratio: float | None = None, **changes):
    """``axis`` with its static friction times ``scale`` (and fc = ratio x fs, the model's ratio by default)."""
    fs = scale * axis.static_friction_n
    ratio = axis.coulomb_friction_n / axis.static_friction_n if coulomb_ratio is None else coulomb_ratio
    return dataclasses.replace(axis, static_friction_n=fs, coulomb_friction_n=ratio * fs, **changes)


@pytest.mark.parametrize(("scale", "ratio", "volts", "periods"),
                         [(0.55, 0.7, 1.4, 1), (0.55, 0.8, 0.9, 2), (1.6, 0.65, 2.3, 1), (1.0, 0.9, 1.5, 1)])
def test_the_coulomb_friction_a_pulse_measures_is_the_slides(scale, ratio, volts, periods):
    """A pulse on this file's fine-step slide (the current's lag included), then 0 V until it sticks: the Coulomb
    friction the reduced model infers from the travel is the slide's, to 5 % (the reduced model leaves out the
    current's 21 us lag: 3.5 % on the stickiest case), whatever its static friction."""
    from micropos_control.friction_comp import SlideModel

    plant_axis = _scaled_friction(AXIS, scale, ratio)
    plant = StictionPlant(plant_axis, 0.002)
    for _ in range(periods):
        plant.step(volts)
    for _ in range(60):
        plant.step(0.0)
    travel = plant.position - 0.002
    assert plant.stuck and travel > 1e-8
    fc0 = AXIS.coulomb_friction_n
    fc = SlideModel.from_axis(AXIS).coulomb_of_travel([volts] * periods, T, travel, 0.2 * fc0, 5.0 * fc0)
    assert fc == pytest.approx(plant_axis.coulomb_friction_n, rel=0.05)


@pytest.mark.parametrize("move_m", [3e-7, 1e-6, 2e-6, -1.5e-6])
@pytest.mark.parametrize(("scale", "coulomb_ratio"), [(0.55, 0.7), (1.8, 0.65)])
def test_short_moves_on_a_slide_unlike_its_model_end_inside_the_goal(scale, coulomb_ratio, move_m):
    """A slide with half or twice the model's friction (another Coulomb ratio too), moves a pulse reaches: the
    pulses learn the slide's friction and end within 0.1 um, at rest, without overshooting by 1 um, where a pulse
    sized on the model goes 2 to 5 times too far on the freer slide (and the old travel-factor correction hunted
    between +-360 nm on such a slide, then widened its band past 0.1 um)."""
    plant_axis = _scaled_friction(AXIS, scale, coulomb_ratio)
    ctrl = make_controller("deadbeat", AXIS, T, 2.5)
    plant = StictionPlant(plant_axis, 0.002)
    target = 0.002 + move_m
    ctrl.set_reference(target)
    volts, pos, modes, _ = run_closed_loop(ctrl, plant, 600)
    assert abs(pos[-1] - target) <= 1e-7
    assert np.max(math.copysign(1.0, move_m) * (pos - target)) <= 1e-6
    assert np.all(volts[-100:] == 0.0) and np.ptp(pos[-100:]) == 0.0          # at rest, no hunting
    lo, hi = ctrl.static_friction_bracket_n                  # forces that did not / did break it away
    assert lo <= plant_axis.static_friction_n <= hi


def _overshoot_and_final(plant_axis, move_m: float, measured_velocity: bool) -> tuple[float, float]:
    ctrl = make_controller("deadbeat", AXIS, T, 2.5)
    ctrl.measured_velocity = measured_velocity
    plant = StictionPlant(plant_axis, 0.001)
    target = 0.001 + move_m
    ctrl.set_reference(target)
    _, pos, _, _ = run_closed_loop(ctrl, plant, 1500)
    return float(np.max(pos - target)), abs(float(pos[-1]) - target)


@pytest.mark.parametrize("move_m", [1e-4, 1e-3])
@pytest.mark.parametrize(("mass", "gain", "friction"), [(1.15, 0.95, 0.55), (1.2, 0.9, 0.55), (1.1, 0.9, 0.55),
                                                        (1.2, 0.95, 0.5)])
def test_braking_on_the_measured_velocity_overshoots_less_than_on_the_observers(mass, gain, friction, move_m):
    """Tables heavier, with a weaker drive and about half the model's friction: the observer's model-based velocity
    lags the table's while it brakes. Braking on the measured velocity, on a surface scaled to the braking the
    table shows, overshoots at most 0.6 times as much as on the observer's (0.2-0.5 here; 0.6-0.9 without the
    scaling; one case, 1.11 um, still passes the 1 um goal: README, known limits) and ends within 0.1 um."""
    plant_axis = _scaled_friction(AXIS, friction, moving_mass_kg=mass * AXIS.moving_mass_kg,
                                  amplifier_gain=gain * AXIS.amplifier_gain)
    measured, final = _overshoot_and_final(plant_axis, move_m, True)
    observed, _ = _overshoot_and_final(plant_axis, move_m, False)
    assert measured < 0.6 * observed and final <= 1e-7
    if (mass, gain, friction, move_m) == (1.15, 0.95, 0.55, 1e-3):
        assert measured <= 1e-6 < observed             # the goal met only on the measured velocity


def test_what_the_pulses_learned_follows_a_slide_that_loosens():
    """Learned on a slide with 1.8 x the model's friction, then the slide loosens to 0.55 x (a warmed-up oil film,
    a gib backed off): every move still ends within 0.1 um, and after the first one (whose pulse is sized for the
    old slide) none overshoots by 1 um; the estimate of fs comes down (the stale lower end of its bracket ages).
    Before the lower end aged, fs could only rise: 2-5 um overshoots on every move after the change."""
    ctrl = make_controller("deadbeat", AXIS, T, 2.5)
    sticky = StictionPlant(_scaled_friction(AXIS, 1.8, 0.65), 0.002)
    for move in (1e-6, -2e-6, 5e-7):
        ctrl.set_reference(sticky.position + move)
        run_closed_loop(ctrl, sticky, 600)
    loose_axis = _scaled_friction(AXIS, 0.55, 0.7)
    loose = StictionPlant(loose_axis, sticky.position)
    for i, move in enumerate((3e-7, -6e-7, 1e-6, 2e-6)):
        target = loose.position + move
        ctrl.set_reference(target)
        volts, pos, _, _ = run_closed_loop(ctrl, loose, 600)
        assert abs(pos[-1] - target) <= 1e-7 and np.all(volts[-100:] == 0.0)
        if i > 0:
            assert np.max(math.copysign(1.0, move) * (pos - target)) <= 1e-6
    assert ctrl.static_friction_n < 0.5 * 1.8 * AXIS.static_friction_n     # on its way down from the sticky slide's


@pytest.mark.parametrize("mass", [1.25, 1.1, 0.8])
def test_the_braking_the_law_measures_is_the_tables(mass):
    """A table whose moving mass is ``mass`` times the model's, all its forces as modelled: every acceleration is
    the model's times the ratio of the reflected inertias, so that is the share of the model's braking it shows.
    Over a 1 mm move the law's measure of it (from the backward-difference velocity of measurements with 5 nm of
    noise in 10 nm steps) settles within 8 % of that ratio after three braking steps, its median within 2 %; a
    lighter table, which brakes better than its model, leaves the surface on the model's braking (1)."""
    plant_axis = dataclasses.replace(AXIS, moving_mass_kg=mass * AXIS.moving_mass_kg)
    ratio = AXIS.reflected_inertia / plant_axis.reflected_inertia
    ctrl = make_controller("deadbeat", AXIS, T, 2.5)
    plant = StictionPlant(plant_axis, 0.001, noise_m=5e-9)
    ctrl.set_reference(0.002)
    seen = []
    for _ in range(400):
        out = ctrl.update(plant.measure())
        plant.step(out.voltage_applied)
        if out.mode == Mode.APPROACH:
            seen.append(ctrl.braking.value)
    measured = [v for v in seen if v < 1.0]
    if ratio >= 1.0:
        assert not measured and seen
        return
    assert len(measured) >= 10
    assert np.all(np.abs(np.array(measured[3:]) / ratio - 1.0) <= 0.08)
    assert float(np.median(measured)) == pytest.approx(ratio, rel=0.02)


@pytest.mark.parametrize(("scale", "ratio", "volts"),
                         [(0.55, 0.7, 1.4), (0.55, 0.8, 2.5), (1.0, 0.9, 1.5), (1.6, 0.65, 2.3), (1.8, 0.65, 2.5)])
def test_the_coulomb_friction_a_first_period_measures_is_the_slides(scale, ratio, volts):
    """One period on this file's fine-step slide (the current's lag and the breakaway included): the Coulomb
    friction the reduced model reads from the travel at the period's end, allowing for the start's delay (the
    current's lag and the rise to the model's static friction), is the slide's to 10 %, and closer than read without
    the delay (which reads it 6-28 % high)."""
    from micropos_control.friction_comp import SlideModel

    plant_axis = _scaled_friction(AXIS, scale, ratio)
    plant = StictionPlant(plant_axis, 0.002)
    plant.step(volts)
    travel = plant.position - 0.002
    slide = SlideModel.from_axis(AXIS)
    delay = slide.breakaway_delay(volts, AXIS.inductance_h / AXIS.resistance_ohm, T)
    fc_true = plant_axis.coulomb_friction_n
    fc = slide.coulomb_of_first_period(volts, T, travel, delay)
    fc_no_delay = slide.coulomb_of_first_period(volts, T, travel)
    assert fc == pytest.approx(fc_true, rel=0.10)
    assert abs(fc - fc_true) < abs(fc_no_delay - fc_true)


def _short_move_from_rest(plant_axis, move_m: float) -> tuple[np.ndarray, np.ndarray, float]:
    """A move of ``move_m`` from rest at 2 mm on this file's fine-step slide under the default law on the model:
    the voltages (V) and positions (m) of 200 steps, and the time (s) after which the table stays within 0.1 um."""
    ctrl = make_controller("deadbeat", AXIS, T, 2.5)
    plant = StictionPlant(plant_axis, 0.002)
    target = 0.002 + move_m
    ctrl.set_reference(target)
    volts, pos, _, _ = run_closed_loop(ctrl, plant, 200)
    outside = np.nonzero(np.abs(pos - target) > 1e-7)[0]
    return volts, pos, (outside[-1] + 1) * T if len(outside) else 0.0


@pytest.mark.parametrize("move_m", [1e-6, -1e-6])
@pytest.mark.parametrize(("scale", "ratio"), [(1.8, 0.65), (1.5, 0.8), (1.0, 0.8), (0.55, 0.7), (0.5, 0.9)])
def test_a_one_um_move_settles_within_the_goal_on_a_slide_unlike_its_model(scale, ratio, move_m):
    """1 um from rest on slides with half to 1.8 times the model's friction: the first period breaks away a slide
    twice as sticky as the model, the second is sized on what the first moved, and the move settles within 0.1 um
    in at most 1.3 times the slide's own LP minimum-time bound (min_time, on that slide), without a 1 um overshoot
    and at rest. The law before (one pulse sized on the model's static friction) fails 8 of these 10: on the
    stickier slides its pulse did not break away (24-32 ms against a 3 ms bound), and on the freest it fell short."""
    plant_axis = _scaled_friction(AXIS, scale, ratio)
    bound = min_time_bound(discretise(plant_axis, T), move_m, 2.5, plant_axis.coulomb_friction_n).time_s
    volts, pos, settle_s = _short_move_from_rest(plant_axis, move_m)
    assert settle_s <= 1.3 * bound
    assert np.max(math.copysign(1.0, move_m) * (pos - 0.002 - move_m)) <= 1e-6
    assert np.all(volts[-100:] == 0.0) and np.ptp(pos[-100:]) == 0.0


@pytest.mark.parametrize("move_m", [5e-7, -7e-7])
@pytest.mark.parametrize(("scale", "ratio"), [(0.5, 0.9), (0.75, 0.6), (1.0, 0.4), (1.0, 0.6), (1.25, 0.8)])
def test_a_sub_um_move_on_a_freer_slide_is_not_thrown_past_its_set_point(scale, ratio, move_m):
    """0.5-0.7 um from rest on slides with down to half the model's Coulomb friction: the closed first pulse's first
    period is capped where its second, braking no harder than it may without breaking the table away backwards,
    still stops the table on the set-point. The move settles within 0.1 um within 1.3 times that slide's LP
    minimum-time bound of a 1 um move (a shorter move needs no longer), and ends at rest. With the first period
    sized on braking at U (a review finding), 5 of these 10 fail: the table sticks past the set-point."""
    plant_axis = _scaled_friction(AXIS, scale, ratio)
    bound = min_time_bound(discretise(plant_axis, T), math.copysign(1e-6, move_m), 2.5,
                           plant_axis.coulomb_friction_n).time_s
    volts, pos, settle_s = _short_move_from_rest(plant_axis, move_m)
    assert settle_s <= 1.3 * bound
    assert np.all(volts[-100:] == 0.0) and np.ptp(pos[-100:]) == 0.0
