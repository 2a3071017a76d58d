"""One axis against closed-form results: breakaway, steady velocity, La/Ra, reversal, end stops, bad input.

Every expected value is computed here from the raw parameters (the motor and slide equations), not taken
from the code under test.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from micropos_plant.axis import Axis
from micropos_plant.params import load_model
from micropos_plant.reference import ReferenceAxis

T = 1e-3


@pytest.fixture(scope="module")
def y():
    return load_model().axes["y"]


def _breakaway_v(p):
    return p.static_friction_n * p.pinion_radius_m * p.resistance_ohm / (p.torque_constant_nm_per_a * p.amplifier_gain)


def _steady_omega(p, u, direction):
    """0 = -BM w + Kt i - r fc s, 0 = -Kv w - Ra i + Ka u  =>  w."""
    bm = p.bearing_damping_n_m_s_per_rad + p.viscous_friction_n_s_per_m * p.pinion_radius_m ** 2
    kt, kv, ra = p.torque_constant_nm_per_a, p.back_emf_constant_v_s_per_rad, p.resistance_ohm
    return (kt * p.amplifier_gain * u / ra - p.pinion_radius_m * p.coulomb_friction_n * direction) / (bm + kt * kv / ra)


@pytest.mark.parametrize("axis_name", ["x", "y"])
def test_below_breakaway_the_table_does_not_move_at_all(axis_name):
    p = load_model().axes[axis_name]
    vb = _breakaway_v(p)
    for u in (0.995 * vb, -0.995 * vb):
        a = Axis(p, T)
        x0 = a.position
        for _ in range(500):
            a.step(u)
            assert a.stuck
            assert a.position == x0
            assert a.velocity == 0.0
        # the current settled at the stall value Ka u / Ra
        assert a.current == pytest.approx(p.amplifier_gain * u / p.resistance_ohm, rel=1e-12)


@pytest.mark.parametrize("axis_name", ["x", "y"])
def test_above_breakaway_it_moves_and_breaks_away_when_the_motor_force_reaches_fs(axis_name):
    p = load_model().axes[axis_name]
    vb = _breakaway_v(p)
    u = 1.005 * vb
    a = Axis(p, T, record_events=True)
    x0 = a.position
    for _ in range(50):
        a.step(u)
    assert a.position > x0 + 1e-7
    assert not a.stuck and a.velocity > 0
    # breakaway when Kt i(t)/r = fs with i(t) = (Ka u/Ra)(1 - exp(-t Ra/La)), from i(0) = 0
    i_inf = p.amplifier_gain * u / p.resistance_ohm
    i_thr = p.static_friction_n * p.pinion_radius_m / p.torque_constant_nm_per_a
    t_b = -p.inductance_h / p.resistance_ohm * math.log(1 - i_thr / i_inf)
    assert a.events[0][0] == 0 and a.events[0][2] == "breakaway+"
    assert a.events[0][1] == pytest.approx(t_b, rel=1e-9)
    # and in the negative direction
    b = Axis(p, T)
    for _ in range(50):
        b.step(-u)
    assert b.position < x0 - 1e-7


@pytest.mark.parametrize(("u", "direction"), [(2.5, 1), (1.6, 1), (-2.0, -1)])
def test_constant_voltage_steady_velocity_equals_the_closed_form(y, u, direction):
    wide = dataclasses.replace(y, end_stops_m=(-10.0, 10.0))
    a = Axis(wide, T)
    for _ in range(5000):        # 5 s = 27 mechanical time constants
        a.step(u)
    v_expected = y.pinion_radius_m * _steady_omega(y, u, direction)
    assert a.velocity == pytest.approx(v_expected, rel=1e-9)
    # the current too: i = (Ka u - Kv w) / Ra
    w = _steady_omega(y, u, direction)
    assert a.current == pytest.approx((y.amplifier_gain * u - y.back_emf_constant_v_s_per_rad * w) / y.resistance_ohm,
                                      rel=1e-9)


def test_current_settles_with_la_over_ra_while_stuck(y):
    dt = 2e-6
    a = Axis(y, dt)
    u = 0.5
    i_inf = y.amplifier_gain * u / y.resistance_ohm
    t, i = [], []
    for k in range(1, 60):
        a.step(u)
        t.append(k * dt)
        i.append(a.current)
    t, i = np.array(t), np.array(i)
    tau = -1.0 / np.polyfit(t, np.log(1.0 - i / i_inf), 1)[0]
    assert tau == pytest.approx(y.inductance_h / y.resistance_ohm, rel=1e-9)


def test_current_settles_with_la_over_ra_while_sliding(y):
    """A voltage step on a sliding axis: the current's fast transient decays at about Ra/La
    (the electrical eigenvalue differs from Ra/La by Kt Kv/(Am Ra) relative, ~1e-5)."""
    wide = dataclasses.replace(y, end_stops_m=(-10.0, 10.0))
    a = Axis(wide, T)
    for _ in range(100):
        a.step(2.0)
    dt = 5e-6
    i = []
    for _ in range(30):
        a.advance(1.0, dt)
        i.append(a.current)
    i = np.array(i)
    # remove the slow mode by differencing: i_k - i_{k+1} ~ exp(-k dt / tau) for the fast part
    d = -np.diff(i)
    rate = -np.polyfit(np.arange(len(d))[2:20] * dt, np.log(np.abs(d[2:20])), 1)[0]
    assert rate == pytest.approx(y.resistance_ohm / y.inductance_h, rel=1e-3)


def test_reversal_through_a_stuck_phase_of_zero_length(y):
    """Sliding +, then -2.5 V: the velocity falls to zero, the axis sticks (acceleration forced to 0) and at
    once breaks away in the opposite direction, because |Kt i/r| > fs at that instant."""
    a = Axis(y, T, record_events=True, initial_position_m=0.0)
    ref = ReferenceAxis.at_rest(y, T, 0.0)
    seq = [2.5] * 40 + [-2.5] * 50
    for u in seq:
        a.step(u)
        ref.step(u)
    kinds = [e[2] for e in a.events]
    assert kinds[:3] == ["breakaway+", "stick", "breakaway-"]
    assert a.events[1][:2] == a.events[2][:2]          # same instant
    assert a.velocity < 0
    # the reversal instant agrees with the solve_ivp reference
    assert ref.events[1][2] == "stick"
    t_fast = a.events[1][0] * T + a.events[1][1]
    t_ref = ref.events[1][0] * T + ref.events[1][1]
    assert t_fast == pytest.approx(t_ref, abs=1e-9)
    assert abs(a.position - ref.position) < 1e-9


def test_reversal_through_a_finite_stuck_phase(y):
    """Sliding +, then a reverse voltage below breakaway: the axis stops and stays stuck (not moving at all)
    until a larger reverse voltage breaks it away negative."""
    vb = _breakaway_v(y)
    a = Axis(y, T, record_events=True, initial_position_m=0.0)
    for _ in range(30):
        a.step(2.5)
    for _ in range(200):
        a.step(-0.9 * vb)
    assert a.stuck
    x_stuck = a.position
    for _ in range(100):
        a.step(-0.9 * vb)
        assert a.position == x_stuck and a.stuck
    for _ in range(20):
        a.step(-1.1 * vb)
    assert a.position < x_stuck and a.velocity < 0
    assert [e[2] for e in a.events] == ["breakaway+", "stick", "breakaway-"]


def test_upper_end_stop_clamps_flags_holds_and_releases(y):
    lo, hi = y.end_stops_m
    a = Axis(y, T, record_events=True, initial_position_m=hi - 1e-4)
    ref = ReferenceAxis.at_rest(y, T, hi - 1e-4)
    hit = None
    for k in range(100):
        a.step(2.5)
        ref.step(2.5)
        assert a.position <= hi
        if a.at_upper_stop and hit is None:
            hit = k
    assert hit is not None
    assert a.position == hi and a.stuck and a.velocity == 0.0 and not a.at_lower_stop
    stop_events = [e for e in a.events if e[2] == "upper stop"]
    assert len(stop_events) == 1
    ref_stop = [e for e in ref.events if e[2] == "upper stop"][0]
    assert stop_events[0][0] == ref_stop[0]
    assert stop_events[0][1] == pytest.approx(ref_stop[1], abs=1e-9)
    # pulling away with less than fs: stays on the stop
    for _ in range(50):
        a.step(-0.9 * _breakaway_v(y))
        assert a.at_upper_stop and a.position == hi
    # pulling harder: leaves it, the flag clears
    for _ in range(10):
        a.step(-2.5)
    assert not a.at_upper_stop and a.position < hi and a.velocity < 0


def test_lower_end_stop(y):
    lo, _ = y.end_stops_m
    a = Axis(y, T, initial_position_m=lo + 2e-4)
    for _ in range(200):
        a.step(-2.5)
        assert a.position >= lo
    assert a.at_lower_stop and a.position == lo and not a.at_upper_stop
    a.step(2.5)
    a.step(2.5)
    assert not a.at_lower_stop and a.position > lo


def test_a_stop_inside_a_step_with_immediate_release(y):
    """Reaching the stop while the voltage already pulls back: the axis stops there and leaves in the same step."""
    _, hi = y.end_stops_m
    a = Axis(y, T, record_events=True, initial_position_m=0.0)
    ref = ReferenceAxis.at_rest(y, T, 0.0)
    for u in [2.5] * 112 + [-2.5] * 40:
        a.step(u)
        ref.step(u)
        assert abs(a.position - ref.position) < 1e-9
    kinds = [e[2] for e in a.events]
    assert "upper stop" in kinds
    i = kinds.index("upper stop")
    assert kinds[i + 1] == "breakaway-" and a.events[i][:2] == a.events[i + 1][:2]


def test_bad_input_raises_and_changes_nothing(y):
    a = Axis(y, T)
    for _ in range(5):
        a.step(2.0)
    before = (a.state, a.regime, a.step_index)
    for bad in (math.nan, math.inf):
        with pytest.raises(ValueError, match="finite"):
            a.step(bad)
        with pytest.raises(ValueError, match="finite"):
            a.step(1.0, f_ext=bad)
    with pytest.raises(ValueError, match="extra_friction"):
        a.step(1.0, extra_friction=-1.0)
    with pytest.raises(ValueError):
        a.advance(1.0, -1e-3)
    with pytest.raises(ValueError, match="outside the end stops"):
        a.reset(1.0)
    with pytest.raises(ValueError, match="regime"):
        a.set_state((0.0, 1.0, 0.0), regime=0)
    assert (a.state, a.regime, a.step_index) == before
    with pytest.raises(ValueError):
        Axis(y, 0.0)


def test_several_events_inside_one_step(y):
    """Sliding slowly forward with a large reverse current, then +2.84 V: within one step the axis sticks,
    breaks away backwards, sticks again as the current turns, and breaks away forwards; the event times
    and the end state agree with the solve_ivp reference."""
    a = Axis(y, T, record_events=True)
    a.set_state((0.8, 1e-3, -0.35))
    ref = ReferenceAxis(y, T, gamma=0.8, omega=1e-3, current=-0.35, regime=1, rtol=1e-10,
                        atol=(1e-12, 1e-10, 1e-12))
    a.step(2.84)
    ref.step(2.84)
    assert [e[2] for e in a.events] == ["stick", "breakaway-", "stick", "breakaway+"]
    assert [e[2] for e in ref.events] == [e[2] for e in a.events]
    for fast, slow in zip(a.events, ref.events, strict=True):
        assert fast[1] == pytest.approx(slow[1], abs=1e-12)
    assert a.position == pytest.approx(ref.position, abs=1e-12)
    assert a.velocity == pytest.approx(y.pinion_radius_m * ref.omega, rel=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_command_sequences_agree_with_the_reference(seed):
    """Random holds of random, near-breakaway and extreme voltages, with an external force and extra friction:
    the fast axis and the solve_ivp reference agree to well below 1 nm at every sample."""
    rng = np.random.default_rng(seed)
    p = load_model().axes["xy"[seed % 2]]
    x0 = float(rng.uniform(*p.end_stops_m))
    vb = _breakaway_v(p)
    us = []
    while len(us) < 60:
        v = [rng.uniform(-2.84, 2.84), vb * rng.choice([-1, 1]) * rng.uniform(0.9, 1.1), 0.0,
             rng.choice([-2.84, 2.84])][rng.integers(4)]
        us += [float(v)] * int(rng.integers(1, 9))
    f_ext, extra = float(rng.uniform(-0.3, 0.3)), float(rng.uniform(0, 0.1))
    a = Axis(p, T, initial_position_m=x0)
    ref = ReferenceAxis.at_rest(p, T, x0, rtol=1e-7, atol=(1e-9, 1e-7, 1e-9))
    for u in us[:60]:
        a.step(u, f_ext, extra)
        ref.step(u, f_ext, extra)
        assert abs(a.position - ref.position) < 1e-10
    assert ref.n_events >= 2


@pytest.mark.parametrize(("force", "stop", "expected"), [
    (0.99, 0, 0), (-0.99, 0, 0), (1.0, 0, 0), (1.01, 0, 1), (-1.01, 0, -1),
    (5.0, 1, 0), (-1.01, 1, -1), (-0.5, 1, 0), (-5.0, -1, 0), (1.01, -1, 1),
])
def test_switching_rule(force, stop, expected):
    """Stuck while |F| <= fs (here 1 N); beyond, slide along F; a stop holds any force into it."""
    from micropos_plant.friction import breakaway_direction

    assert breakaway_direction(force, 1.0, stop) == expected
