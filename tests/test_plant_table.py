"""The stacked table: agreement with the solve_ivp reference (1 nm), coupling of the stages, DA clipping."""

from __future__ import annotations

import math

import numpy as np
import pytest

from micropos_plant.params import load_model
from micropos_plant.reference import ReferenceTable
from micropos_plant.table import Table


@pytest.fixture(scope="module")
def params():
    return load_model()


def move_profile():
    """A 5 mm bang-bang-ish move of y (0 -> ~4.95 mm at 2.5 V) and x (5 mm -> down) with reversals through a
    stuck phase, then short pulses around breakaway: several stick-slip transitions on both axes."""
    uy = ([2.5] * 110 + [-2.5] * 38 + [0.0] * 20 + [1.2] * 8 + [0.0] * 10 + [-1.3] * 8 + [0.0] * 10
          + [0.9] * 10 + [1.5] * 4 + [0.0] * 15)
    ux = [-2.5] * 105 + [2.5] * 40 + [0.0] * 20 + [-1.5] * 6 + [0.0] * 12 + [1.0] * 10 + [1.8] * 6
    ux += [0.0] * (len(uy) - len(ux))
    return ux, uy


def test_fast_plant_agrees_with_the_reference_to_1_nm_at_every_sample(params):
    ux, uy = move_profile()
    table = Table(params, initial_position_m=(0.005, 0.0), record_events=True)
    fast = [table.position]
    for a, b in zip(ux, uy, strict=True):
        table.step(a, b)
        fast.append(table.position)
    fast = np.array(fast)
    ref = ReferenceTable(params, initial_position_m=(0.005, 0.0), rtol=1e-8, atol=(1e-10, 1e-8, 1e-10)).run(ux, uy)
    err = np.abs(fast - ref)
    assert err.max() < 1e-9, err.max()
    # the profile is what it claims to be: a ~5 mm move, reversals, several stick-slip transitions
    assert fast[:, 1].max() - fast[:, 1].min() > 4.5e-3
    assert fast[:, 0].max() - fast[:, 0].min() > 2.5e-3
    for axis in (table.x, table.y):
        kinds = [e[2] for e in axis.events]
        assert kinds.count("stick") >= 4
        assert any(kinds[i:i + 2] in (["stick", "breakaway-"], ["stick", "breakaway+"])
                   and axis.events[i][:2] == axis.events[i + 1][:2] for i in range(len(kinds) - 1))


def test_moving_the_upper_table_does_not_disturb_the_stuck_lower_one(params):
    """The paper's Figs. 5b/6b check: y moves 4 mm at 2.5 V; x, stuck, does not move at all, because the
    reaction along x, m_u |a_y| sin(eps), stays far below x's static friction."""
    table = Table(params, initial_position_m=(0.0025, 0.0))
    x0 = table.x.position
    max_force = a_max = v_max = 0.0
    for u in [2.5] * 100 + [-2.5] * 35 + [0.0] * 30:
        table.step(0.0, u)
        assert table.x.stuck
        assert table.x.position == x0
        max_force = max(max_force, abs(table.coupling_forces[0]))
        a_max = max(a_max, abs(table.accel[1]))
        v_max = max(v_max, abs(table.y.velocity))
    assert table.y.position > 0.004
    c = params.coupling
    # y's largest deceleration: stall force + Coulomb + viscous and back-emf damping at v_max, over its mass
    p = params.axes["y"]
    r = p.pinion_radius_m
    stall = p.torque_constant_nm_per_a * p.amplifier_gain * 2.5 / p.resistance_ohm / r
    damping = p.viscous_friction_n_s_per_m + p.torque_constant_nm_per_a * p.back_emf_constant_v_s_per_rad / (
        p.resistance_ohm * r * r)
    assert 0.5 < a_max <= (stall + p.coulomb_friction_n + damping * v_max) / p.moving_mass_kg
    assert max_force == pytest.approx(c.upper_stage_mass_kg * a_max * math.sin(c.orthogonality_error_rad), rel=1e-12)
    assert 0 < max_force < 1e-3 * params.axes["x"].static_friction_n


def test_coupling_forces_follow_the_previous_steps_mean_acceleration(params):
    table = Table(params)
    c = params.coupling
    eps = c.orthogonality_error_rad
    T = params.sample_period_s
    ry, rx = params.axes["y"].pinion_radius_m, params.axes["x"].pinion_radius_m
    for ux, uy in [(2.5, 2.5)] * 5 + [(-2.5, 2.5)] * 5:
        vx0, vy0 = table.x.velocity, table.y.velocity
        table.step(ux, uy)
        ax, ay = (table.x.velocity - vx0) / T, (table.y.velocity - vy0) / T
        table_ax, table_ay = table.accel
        assert (table_ax, table_ay) == pytest.approx((ax, ay), rel=1e-9)
    fx_next = -c.upper_stage_mass_kg * ay * math.sin(eps)
    fy_next = -params.axes["y"].moving_mass_kg * ax * math.sin(eps)
    table.step(0.0, 0.0)
    assert table.coupling_forces == pytest.approx((fx_next, fy_next), rel=1e-12)
    assert table.extra_friction[0] == pytest.approx(c.lateral_friction_factor * c.upper_stage_mass_kg * abs(ay)
                                                    * math.cos(eps), rel=1e-12)
    assert rx == ry  # both axes use the same pinion in the parameter file


def test_lateral_load_slows_a_sliding_lower_table(params):
    """With coupling, x sliding while y accelerates meets more friction than without: it lags behind."""
    runs = {}
    for coupling in (True, False):
        table = Table(params, coupling=coupling, initial_position_m=(0.0, 0.0))
        for _ in range(60):
            table.step(2.5, 2.5)
        runs[coupling] = table.x.position
    assert runs[True] < runs[False]
    # bounded by the extra friction's effect: dx <= (extra force / moving mass) t^2 / 2, extra <= k m_u a_y_max
    c = params.coupling
    p = params.axes["y"]
    stall = p.torque_constant_nm_per_a * p.amplifier_gain * 2.5 / p.resistance_ohm / p.pinion_radius_m
    a_max = stall / p.moving_mass_kg
    bound = c.lateral_friction_factor * c.upper_stage_mass_kg * a_max / params.axes["x"].moving_mass_kg * 0.06 ** 2 / 2
    assert runs[False] - runs[True] < bound


def test_da_clipping_and_non_finite_commands(params):
    table = Table(params)
    da = params.axes["x"].da_range_v
    table.step(10.0, -10.0)
    assert table.voltage == (da, -params.axes["y"].da_range_v)
    assert table.clipped_commands == 2
    table.step(math.nan, math.inf)
    assert table.voltage == (0.0, 0.0)
    assert table.nonfinite_commands == 2
    table.step("bad", 1.0)  # type: ignore[arg-type]
    assert table.voltage == (0.0, 1.0)
    assert table.nonfinite_commands == 3
    table.step(2.5, -2.5)   # inside the DA range: untouched (the saturation proper is the controller's)
    assert table.voltage == (2.5, -2.5)
    assert table.clipped_commands == 2


def test_reset_and_bad_initial_position(params):
    table = Table(params, initial_position_m=(0.001, 0.002))
    for _ in range(20):
        table.step(2.5, 2.5)
    table.reset()
    assert table.position == pytest.approx((0.001, 0.002), abs=1e-18)
    assert table.state[1] == table.state[4] == 0.0
    with pytest.raises(ValueError, match="end stops"):
        table.reset((0.001, 0.5))
    assert table.position == pytest.approx((0.001, 0.002), abs=1e-18)
