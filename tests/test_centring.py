"""The centring state machine (micropos_pickup.centring) on the plant's geometry and arm with an ideal table.

The rig: micropos_plant's MachineGeometry (surface under the stylus for both machine kinds), Spindle and
PickupArm (the deflection), optionally its PickupSensor and our PickupEstimator; the table is ideal: it
moves to each set-point along a smooth profile and then reports MODE_HOLD. Truth is the plant's
``offset_table_frame`` at the table's position.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest

from micropos_pickup.centring import (
    MODE_APPROACH,
    MODE_BREAKAWAY,
    MODE_CAPTURE,
    MODE_HOLD,
    STATE_CENTRED,
    STATE_COARSE,
    STATE_FAILED,
    STATE_MEASURING,
    STATE_MOVING,
    STATE_PAUSED,
    CentringController,
    Done,
    SetPoint,
    Status,
    arm_lag_s,
    table_correction,
    table_eccentricity,
)
from micropos_pickup.estimator import PickupEstimator, frequency_response, lag_s
from micropos_plant.geometry import MachineGeometry, Spindle
from micropos_plant.params import load_model
from micropos_plant.pickup import PickupArm, PickupSensor

PARAMS = load_model()   # the rig's table is the centring's model unless a test gives it another (``model=``)
T = PARAMS.sample_period_s
MSG_DIR = Path(__file__).resolve().parent.parent / "src" / "micropos_msgs" / "msg"
# most tests turn the spindle at 60 rpm (1000 steps a revolution) to stay fast; the closed loop runs at 6 rpm
FAST = PARAMS.with_changes(spindle=dataclasses.replace(PARAMS.spindle, speed_rpm=60.0))


def params_with(kind: str = "rotating-stylus", form=None, eps=None, base=FAST):
    p = base.with_changes(machine_kind=kind)
    if form is not None:
        p = p.with_changes(part=dataclasses.replace(p.part, form_harmonics=tuple(form)))
    if eps is not None:
        p = p.with_changes(coupling=dataclasses.replace(p.coupling, orthogonality_error_rad=eps))
    return p


class Rig:
    """Geometry + arm (+ sensor and estimator) + ideal table around one CentringController."""

    def __init__(self, offset=(0.0, 0.0), kind="rotating-stylus", *, params=None, start_xy=None, preset=None,
                 seed=0, move_steps=200, orientation=0.3, state_every=1, model=None, **controller_kwargs):
        p = params or params_with(kind)
        self.state_every = state_every   # in HOLD the controllers send their state every this many steps
        self.last_mode = [None, None]
        self.params = p
        self.geometry = MachineGeometry(p)
        self.geometry.set_part_pose(orientation, *offset)
        self.spindle = Spindle(p.spindle.speed_rpm, p.spindle.radial_error_harmonics, T)
        self.arm = PickupArm(p.pickup, T)
        self.rev = int(round(60.0 / p.spindle.speed_rpm / T))   # steps per revolution
        self.estimator = PickupEstimator(self.arm, preset, p) if preset else None
        self.sensor = PickupSensor(p.pickup, np.random.default_rng(seed)) if preset else None
        if preset:
            f = p.spindle.speed_rpm / 60.0
            controller_kwargs.setdefault("estimator_lag_s", lag_s(self.estimator.tuning, f))
            controller_kwargs.setdefault("estimator_gain", abs(frequency_response(self.estimator.tuning, f)))
        self.cc = CentringController(model or p, **controller_kwargs)
        self.pos = list(start_xy or self.geometry.centring_point)
        self.ref = list(self.pos)
        self.move = None
        self.move_steps = move_steps
        self.k = 0
        theta, _ = self.spindle.angle_and_revolution(0)
        self.s = self.arm.rest_state(self._surface(theta))
        self.statuses: list[Status] = []
        self.setpoints: list[tuple[int, SetPoint]] = []
        self.done: Done | None = None
        self.handle(self.cc.start())

    def _surface(self, theta):
        return self.geometry.surface_distance(self.pos[0], self.pos[1], theta) - self.params.part.radius_m

    def handle(self, actions):
        for a in actions:
            if isinstance(a, SetPoint):
                self.setpoints.append((self.k, a))
                self.move = (self.k, list(self.pos), [a.x_m, a.y_m])
                self.ref = [a.x_m, a.y_m]
            elif isinstance(a, Status):
                self.statuses.append(a)
            elif isinstance(a, Done):
                self.done = a

    def true_eccentricity(self):
        return self.geometry.offset_table_frame(*self.pos)

    def step(self, feed=True, valid=None, over=None, mode=None, fault=False, reference=None, position=None):
        k = self.k
        theta, rev = self.spindle.angle_and_revolution(k)
        q = self._surface(theta)
        rng = self.params.pickup.range_m
        if self.estimator:
            z, flagged = self.sensor.measure(self.s[0])
            out = self.estimator.update(k, z, flagged)
            d, ok = out.deflection, out.valid
        else:
            flagged = abs(self.s[0]) > rng
            d, ok = max(-rng, min(rng, self.params.pickup.gain * self.s[0])), not flagged
        if over is not None:
            flagged = over
            ok = not over
        if valid is not None:
            ok = valid
        if feed:
            self.handle(self.cc.feed(k, theta, rev, d, ok, flagged))
        for i, a in enumerate("xy"):
            m = mode if mode is not None else (MODE_APPROACH if self.move else MODE_HOLD)
            ref = self.ref[i] if reference is None else reference[i]
            pos = self.pos[i] if position is None else position[i]
            if m == MODE_HOLD and m == self.last_mode[i] and k % self.state_every:
                continue
            self.last_mode[i] = m
            self.handle(self.cc.axis_state(a, k, ref, pos, m, fault))
        self.s = self.arm.step(self.s, q)
        if self.move is not None:
            k0, p0, p1 = self.move
            f = min(1.0, (k + 1 - k0) / self.move_steps)
            self.pos = [p0[i] + (p1[i] - p0[i]) * (0.5 - 0.5 * math.cos(math.pi * f)) for i in range(2)]
            if f >= 1.0:
                self.move = None
        self.k += 1

    def run(self, revolutions=6, hook=None):
        for _ in range(revolutions * self.rev):
            if self.done is not None:
                break
            self.step(**(hook(self) if hook else {}) or {})
        return self

    def messages(self):
        return [s.message for s in self.statuses]


# ---------------------------------------------------------------------------------------------- constants, frames
def msg_constants(name: str, prefix: str) -> dict[str, int]:
    text = (MSG_DIR / f"{name}.msg").read_text()
    return {m.group(1): int(m.group(2)) for m in re.finditer(rf"uint8\s+({prefix}_\w+)\s*=\s*(\d+)", text)}


def test_state_and_mode_codes_are_those_of_the_messages():
    import micropos_pickup.centring as c

    states = msg_constants("CentringStatus", "STATE")
    modes = msg_constants("ControllerState", "MODE")
    assert states and modes
    for name, value in {**states, **modes}.items():
        assert getattr(c, name) == value, name


def test_arm_lag_against_a_simulated_sinusoid():
    arm = PickupArm(PARAMS.pickup, T)
    for f in (0.1, 2.0):
        n = 30000
        k = np.arange(n)
        q = 1e-4 * np.cos(2 * math.pi * f * k * T)
        s, d = arm.rest_state(q[0]), np.empty(n)
        for i in range(n):
            d[i] = s[0]
            s = arm.step(s, q[i])
        sl = slice(1000, n)
        X = np.column_stack([np.cos(2 * math.pi * f * k[sl] * T), np.sin(2 * math.pi * f * k[sl] * T)])
        c, si = np.linalg.lstsq(X, d[sl], rcond=None)[0]
        assert arm_lag_s(arm, f) == pytest.approx(math.atan2(si, c) / (2 * math.pi * f), rel=1e-6)
    pk = PARAMS.pickup
    # about the continuous ramp lag Ba/ka plus the half sample of the zero-order hold, plus the one-step delay
    assert arm_lag_s(arm, 0.1) == pytest.approx(pk.arm_damping_n_m_s_per_rad / pk.arm_stiffness_n_m_per_rad
                                                + T / 2, rel=0.05)


@pytest.mark.parametrize("kind", ["rotating-stylus", "rotating-table"])
@pytest.mark.parametrize("offset", [(3e-4, -1.2e-4), (-5e-6, 2e-6)])
def test_measured_eccentricity_is_the_plant_offset_in_the_table_frame(kind, offset):
    rig = Rig(offset, kind, orientation=1.0, params=params_with(kind, form=()), max_cycles=1)
    rig.run()
    truth = rig.true_eccentricity()
    measured = rig.cc.history[0].eccentricity_table
    # the arm's lag and gain are compensated: without it the error would be |e| w tau (1.2 % at 60 rpm)
    assert math.hypot(measured[0] - truth[0], measured[1] - truth[1]) < 1e-12 + 1e-8 * math.hypot(*truth)
    # with the part's form harmonics the fit still holds to about a_n |e| / R
    rig = Rig(offset, kind, orientation=1.0, max_cycles=1)
    rig.run()
    measured = rig.cc.history[0].eccentricity_table
    assert math.hypot(measured[0] - truth[0], measured[1] - truth[1]) < 1e-11 + 3e-6 * math.hypot(*truth)


def test_table_eccentricity_maps_the_first_harmonic_per_machine_kind():
    assert table_eccentricity(1.0, 2.0, "rotating-stylus") == (1.0, 2.0)
    assert table_eccentricity(1.0, 2.0, "rotating-table") == (1.0, -2.0)
    with pytest.raises(ValueError, match="machine_kind"):
        table_eccentricity(1.0, 2.0, "rotating-part")


@pytest.mark.parametrize("eps", [1e-4, 0.03])
def test_table_correction_centres_the_part_through_the_plant_geometry(eps):
    g = MachineGeometry(params_with(eps=eps))
    g.set_part_pose(0.0, 1.1e-3, -0.7e-3)
    x, y = 2.3e-3, 2.9e-3
    e = g.offset_table_frame(x, y)
    dx, dy = table_correction(e, eps)
    assert math.hypot(*g.offset_table_frame(x - dx, y - dy)) < 1e-15


# ---------------------------------------------------------------------------------------------- the cycle
@pytest.mark.parametrize("kind", ["rotating-stylus", "rotating-table"])
def test_in_range_offset_is_centred_by_one_move_and_verified(kind):
    rig = Rig((1.5e-4, 0.8e-4), kind).run()
    assert rig.done is not None and rig.done.success
    assert rig.done.cycle == 2 and len(rig.setpoints) == 1
    assert math.hypot(*rig.true_eccentricity()) < 1e-8
    last = rig.statuses[-1]
    assert last.state == STATE_CENTRED and last.eccentricity <= last.tolerance
    assert (last.set_point_x, last.set_point_y) == (rig.setpoints[0][1].x_m, rig.setpoints[0][1].y_m)
    assert any(s.state == STATE_MOVING for s in rig.statuses)
    # the measured and the true final eccentricity agree
    final = rig.cc.history[-1].eccentricity_table
    truth = rig.true_eccentricity()
    assert math.hypot(final[0] - truth[0], final[1] - truth[1]) < 1e-9


def test_set_point_is_the_measured_position_minus_the_correction():
    eps = 0.02
    rig = Rig((1e-4, -2e-4), params=params_with(eps=eps), max_cycles=2)
    rig.run()
    (_, sp) = rig.setpoints[0]
    rec = rig.cc.history[0]
    dx, dy = table_correction(rec.eccentricity_table, eps)
    assert (sp.x_m, sp.y_m) == pytest.approx((rec.position[0] - dx, rec.position[1] - dy), abs=1e-15)
    assert math.hypot(*rig.true_eccentricity()) < 1e-8


def test_centred_at_once_when_inside_the_tolerance():
    rig = Rig((3e-8, -4e-8)).run()
    assert rig.done.success and rig.done.cycle == 1 and not rig.setpoints
    assert rig.done.eccentricity == pytest.approx(5e-8, abs=2e-10)


def test_coarse_step_when_the_pick_up_is_over_range():
    rig = Rig((1.4e-3, -0.9e-3)).run()
    coarse = [s for s in rig.statuses if s.state == STATE_COARSE]
    assert len(coarse) == 1 and "over range" in coarse[0].message
    assert rig.done.success and rig.done.cycle <= 3
    assert rig.cc.history[0].kind == "coarse"
    assert math.hypot(*rig.true_eccentricity()) <= 1e-7


def test_far_over_range_fails_without_moving():
    rig = Rig((5.0e-3, 0.0)).run()
    assert rig.done is not None and not rig.done.success and not rig.setpoints
    assert "by hand" in rig.done.message


# ---------------------------------------------------------------------------------------------- rejections
def measuring_started(rig) -> int | None:
    for s in rig.statuses:
        if s.state == STATE_MEASURING and "measuring one revolution" in s.message:
            return s.step
    return None


def hook_at(offset_steps, **overrides):
    """Overrides for the steps ``offset_steps`` after the first measurement started (before any set-point)."""
    def hook(rig):
        start = measuring_started(rig)
        if start is not None and rig.k - start in offset_steps and not rig.setpoints:
            return overrides
        return None
    return hook


def test_a_gap_discards_the_revolution_and_it_is_measured_again():
    rig = Rig((1e-4, 0.0), max_cycles=1).run(hook=hook_at(range(300, 303), feed=False))
    assert any("discarded" in m and "gap" in m for m in rig.messages())
    assert rig.cc.discarded_total == 1
    assert rig.cc.history and rig.cc.history[0].fit.n_points == rig.rev
    assert not rig.done.success and "cycle limit" in rig.done.message


def test_an_invalid_sample_discards_the_revolution():
    rig = Rig((1e-4, 0.0), max_cycles=1).run(hook=hook_at({50}, valid=False))
    assert any("discarded" in m and "invalid" in m for m in rig.messages())
    assert rig.cc.discarded_total == 1 and len(rig.cc.history) == 1


def test_too_many_discarded_revolutions_fail():
    def hook(rig):
        return {"valid": False} if rig.k % 300 == 299 else None
    rig = Rig((1e-4, 0.0), max_discarded=3).run(hook=hook)
    assert not rig.done.success and "3 revolutions in a row discarded" in rig.done.message
    assert not rig.setpoints


def test_spurious_over_range_samples_are_measured_again_not_coarse_stepped():
    rig = Rig((1e-4, 0.0), max_cycles=1).run(hook=hook_at(range(400, 405), over=True))
    assert any("does not explain" in m for m in rig.messages())
    assert not any(s.state == STATE_COARSE for s in rig.statuses)
    assert rig.cc.history[0].kind == "fine"


def test_not_round_enough_fails_without_moving():
    p = params_with(form=[(3, 4.0e-5, 0.0)])   # residual RMS 28 um > 20 um
    rig = Rig((1e-4, 0.0), params=p).run()
    assert not rig.done.success and "not round enough" in rig.done.message and not rig.setpoints
    assert rig.statuses[-1].fit_residual_rms == pytest.approx(4e-5 / math.sqrt(2), rel=0.01)


def test_set_point_outside_the_travel_is_refused():
    # table at x = 0.1 mm, part 0.2 mm off in +x: the set-point would be x = -0.1 mm
    start = (1e-4, 2.5e-3)
    offset = (2e-4 - (start[0] - 2.5e-3), 0.0)
    rig = Rig(offset, start_xy=start).run()
    assert not rig.done.success and "outside the working range" in rig.done.message and not rig.setpoints


def test_cycle_limit():
    rig = Rig((5e-5, 0.0), max_cycles=1).run()
    assert not rig.done.success and "cycle limit 1" in rig.done.message and not rig.setpoints
    assert "best" in rig.done.message


def test_pause_while_the_estimator_is_silent():
    rig = Rig((1e-4, 0.0), max_cycles=1, pause_after_s=0.5).run(hook=hook_at(range(200, 1000), feed=False))
    states = [s.state for s in rig.statuses]
    assert STATE_PAUSED in states
    assert any("estimates back" in m for m in rig.messages())
    assert rig.cc.history and rig.cc.history[0].fit.n_points == rig.rev


def test_controller_fault_fails():
    rig = Rig((1e-4, 0.0)).run(hook=hook_at({100}, fault=True))
    assert not rig.done.success and "fault" in rig.done.message


def test_table_moving_during_the_measurement_discards_it_but_breakaway_pulses_are_tolerated():
    rig = Rig((1e-4, 0.0), max_cycles=1).run(hook=hook_at({100}, mode=MODE_APPROACH))
    assert any("moving (mode APPROACH)" in m for m in rig.messages())
    assert rig.cc.discarded_total == 1 and len(rig.cc.history) == 1
    rig = Rig((1e-4, 0.0), max_cycles=1).run(hook=hook_at({100, 101, 500}, mode=MODE_BREAKAWAY))
    assert rig.cc.discarded_total == 0 and "4 breakaway pulse(s)" in rig.done.message   # 2 on each axis


def test_a_revolution_within_the_tolerance_with_breakaway_pulses_is_measured_again_before_the_verdict():
    # 50 nm off: the first revolution is within the tolerance, but a controller pulsed during it
    rig = Rig((5e-8, 0.0), max_cycles=3).run(hook=hook_at({100}, mode=MODE_BREAKAWAY))
    assert rig.done.success and not rig.setpoints, rig.done.message
    assert any("moved during the revolution: measuring again" in m for m in rig.messages())
    assert [r.cycle for r in rig.cc.history] == [1, 2] and "pulse" not in rig.done.message
    # at the cycle limit the verdict stands, and says the table moved
    rig = Rig((5e-8, 0.0), max_cycles=1).run(hook=hook_at({100}, mode=MODE_BREAKAWAY))
    assert rig.done.success and "(the table moved during the revolution)" in rig.done.message
    assert len(rig.cc.history) == 1


def test_hold_far_from_the_reference_is_not_settled():
    # the deadbeat law reports HOLD while it waits for a sliding table to stop: 2 um off is not settled
    def hook(rig):
        if rig.setpoints:
            return {"mode": MODE_HOLD, "position": (rig.ref[0] - 2e-6, rig.ref[1])}
        return None

    rig = Rig((1e-4, 0.0), settle_timeout_s=1.5, max_cycles=2).run(hook=hook)
    sent = rig.setpoints[0][0]
    second = [s.step for s in rig.statuses if s.state == STATE_MEASURING and "cycle 2" in s.message]
    assert second and second[0] >= sent + 1500
    assert any("not settled within 1.5 s" in m for m in rig.messages())


def test_measurement_waits_for_the_acknowledged_set_point_settle_and_dwell():
    ack_after = 700

    def hook(rig):
        if rig.setpoints and rig.k - rig.setpoints[0][0] < ack_after:
            return {"reference": tuple(rig.geometry.centring_point), "mode": MODE_HOLD}
        return None

    rig = Rig((1e-4, 0.0), settle_samples=20, dwell_s=0.2).run(hook=hook)
    sent = rig.setpoints[0][0]
    second = [s.step for s in rig.statuses if s.state == STATE_MEASURING and "cycle 2" in s.message]
    assert second and second[0] >= sent + ack_after + 20 + 200 - 1
    assert rig.done.success


def test_settling_counts_steps_not_states_when_the_controllers_send_their_state_less_often():
    # The controllers send their state every 10th step while they hold. Settled means settle_samples consecutive
    # *steps* in the band (20 ms), not settle_samples states (which would take 200 ms here).
    ack_after = 700

    def hook(rig):
        if rig.setpoints and rig.k - rig.setpoints[0][0] < ack_after:
            return {"reference": tuple(rig.geometry.centring_point), "mode": MODE_HOLD}
        return None

    rig = Rig((1e-4, 0.0), settle_samples=20, dwell_s=0.2, state_every=10).run(hook=hook)
    sent = rig.setpoints[0][0]
    second = [s.step for s in rig.statuses if s.state == STATE_MEASURING and "cycle 2" in s.message]
    assert second, [s.message for s in rig.statuses]
    # the first state carrying the new set-point comes within 10 steps of the acknowledgement; 20 steps of them
    # settle, the next state after that ends the settling, then the 200-step dwell
    assert sent + ack_after + 20 + 200 - 1 <= second[0] <= sent + ack_after + 10 + 20 + 10 + 200 + 1
    assert rig.done.success


def test_settle_timeout_measures_where_the_table_stands():
    def hook(rig):
        if rig.setpoints:   # stuck 1 um short of the set-point, never in HOLD
            return {"mode": MODE_CAPTURE, "position": (rig.ref[0] - 1e-6, rig.ref[1])}
        return None

    rig = Rig((1e-4, 0.0), settle_timeout_s=1.0, max_cycles=2).run(hook=hook)
    assert any("not settled within 1 s" in m for m in rig.messages())
    assert len(rig.cc.history) == 2
    # the reported positions were used: the second set-point would correct the 1 um
    assert rig.cc.history[1].position[0] == pytest.approx(rig.ref[0] - 1e-6, abs=1e-12)


def test_no_controller_state_fails_after_the_settle_timeout():
    p = params_with()
    cc = CentringController(p, settle_timeout_s=0.5)
    cc.start()
    out = []
    for k in range(10_000, 10_600):   # started long after step 0: the timeout counts from the first input
        out += cc.feed(k, (k % 1000) * 2 * math.pi / 1000, k // 1000, 0.0, True, False)
        if out:
            break
    assert k == 10_501 and isinstance(out[-1], Done) and not out[-1].success
    assert "no controller state from axis x, y" in out[-1].message


def test_start_while_running_and_stop():
    rig = Rig((1e-4, 0.0))
    out = rig.cc.start()
    assert len(out) == 1 and "already" in out[0].message and rig.cc.running
    out = rig.cc.stop()
    assert isinstance(out[-1], Done) and not out[-1].success and not rig.cc.running
    assert rig.cc.state == STATE_FAILED
    assert rig.cc.stop() == []
    assert rig.cc.start()[0].state == STATE_MEASURING


def test_malformed_inputs_raise_and_change_nothing():
    clean = Rig((1e-4, 0.0), max_cycles=2).run()

    def hook(rig):
        if rig.k in (30, 400, 1200, 1500):
            cc = rig.cc
            bad_calls = [
                lambda: cc.feed(rig.k, math.nan, 0, 0.0, True, False),
                lambda: cc.feed(rig.k, 0.1, 0, math.nan, True, False),
                lambda: cc.feed(rig.k, 0.1, 0, "0.0", True, False),
                lambda: cc.feed(rig.k, 0.1, -1, 0.0, True, False),
                lambda: cc.feed(rig.k, 0.1, 0, 0.0, 1, False),
                lambda: cc.feed(-3, 0.1, 0, 0.0, True, False),
                lambda: cc.axis_state("z", rig.k, 0.0, 0.0, MODE_HOLD),
                lambda: cc.axis_state("x", rig.k, math.inf, 0.0, MODE_HOLD),
                lambda: cc.axis_state("x", rig.k, 0.0, 0.0, 9),
                lambda: cc.axis_state("x", rig.k, 0.0, 0.0, MODE_HOLD, "no"),
            ]
            if rig.k > 0:
                bad_calls.append(lambda: cc.feed(rig.k - 1, 0.1, 0, 0.0, True, False))   # not after the last
            for call in bad_calls:
                with pytest.raises(ValueError):
                    call()

    dirty = Rig((1e-4, 0.0), max_cycles=2).run(hook=hook)
    assert dirty.messages() == clean.messages()
    assert [s for _, s in dirty.setpoints] == [s for _, s in clean.setpoints]


def test_bad_settings_are_refused():
    for kwargs, match in [({"tolerance_m": 0.0}, "tolerance_m"), ({"max_cycles": 0}, "max_cycles"),
                          ({"coarse_gain": 1.5}, "coarse_gain"), ({"fit_method": "mzci"}, "fit_method"),
                          ({"machine_kind": "lathe"}, "machine_kind"), ({"dwell_s": math.nan}, "dwell_s")]:
        with pytest.raises(ValueError, match=match):
            CentringController(PARAMS, **kwargs)


# ---------------------------------------------------------------------------------------------- closed loop
@pytest.mark.parametrize("kind, offset", [("rotating-stylus", (2e-3, -2e-3)), ("rotating-table", (-2e-3, 1.3e-3))])
def test_from_2_mm_with_pickup_noise_and_the_estimator(kind, offset):
    rig = Rig(offset, kind, params=params_with(kind, base=PARAMS), preset="realistic", seed=4).run()
    assert rig.done is not None and rig.done.success, rig.messages()
    assert rig.done.cycle <= 3
    truth = rig.true_eccentricity()
    assert math.hypot(*truth) <= 1e-7
    measured = rig.cc.history[-1].eccentricity_table
    assert math.hypot(measured[0] - truth[0], measured[1] - truth[1]) <= 2e-8


def test_a_long_gap_in_an_axis_states_restarts_its_settling():
    # x's controller goes silent for 300 steps after one in-band state (restarted, states lost): the single state
    # after the gap must not count as 300 settled steps; settling needs settle_samples steps of states again.
    ack_after = 700
    gap = (ack_after + 5, ack_after + 305)

    def hook(rig):
        if rig.setpoints and rig.k - rig.setpoints[0][0] < ack_after:
            return {"reference": tuple(rig.geometry.centring_point), "mode": MODE_HOLD}
        return None

    rig = Rig((1e-4, 0.0), settle_samples=50, dwell_s=0.2)
    original = rig.cc.axis_state

    def silent_x(axis, step, *args, **kwargs):
        if rig.setpoints and axis == "x" and gap[0] <= step - rig.setpoints[0][0] < gap[1]:
            return []
        return original(axis, step, *args, **kwargs)

    rig.cc.axis_state = silent_x
    rig.run(hook=hook)
    sent = rig.setpoints[0][0]
    second = [s.step for s in rig.statuses if s.state == STATE_MEASURING and "cycle 2" in s.message]
    assert second, [s.message for s in rig.statuses]
    assert second[0] >= sent + gap[1] + 50 - 1 + 200 - 1    # 50 steps of states after the gap, then the dwell
    assert rig.done.success


def test_the_largest_estimator_lag_of_the_run_is_reported():
    """Estimates missing for steps 200..299 while the controllers report every step: the run saw a gap of 100.

    The rig feeds one estimate per step, so the gap is (controller-state step) - (newest estimate step): 0 while
    both arrive, growing by one a step while estimates are missing, at most 299 - 199 = 100.
    """
    rig = Rig((1e-4, 0.0), max_cycles=1).run(revolutions=1, hook=hook_at(range(200, 300), feed=False))
    assert rig.cc.max_estimator_lag_steps == 100
    assert rig.statuses[-1].max_estimator_lag_steps == 100
    quiet = Rig((1e-4, 0.0), max_cycles=1).run(revolutions=1)
    assert quiet.cc.max_estimator_lag_steps == 0


# ------------------------------------------------------------------------------------------ a table unlike its model
def _true_map(params, x=2.5e-3, y=2.5e-3, h=1e-5):
    """d e / d p of the plant's geometry by central differences, times the pick-up's gain: independent of MoveMap."""
    g = MachineGeometry(params)
    g.set_part_pose(0.3, 1e-4, -2e-4)
    cols = []
    for dx, dy in ((h, 0.0), (0.0, h)):
        hi, lo = g.offset_table_frame(x + dx, y + dy), g.offset_table_frame(x - dx, y - dy)
        cols.append([(hi[i] - lo[i]) / (2 * h) for i in range(2)])
    return params.pickup.gain * np.array(cols).T


def test_move_map_learns_a_gain_error_from_one_move_and_squareness_along_the_moves():
    from micropos_pickup.move_map import MoveMap

    plant = params_with(eps=4e-4).with_changes(pickup=dataclasses.replace(PARAMS.pickup, gain=1.02))
    m_true = _true_map(plant)
    mm = MoveMap(1e-4)
    e0 = np.array([3e-4, -2e-4])
    d0 = np.array(mm.correction(e0))
    dp = -d0
    e1 = e0 + m_true @ dp                       # what the table's move really did
    assert np.hypot(*e1) > 5e-6                  # the model's correction leaves 2 %
    assert mm.learn(tuple(dp), tuple(e1 - e0)) is not None
    np.testing.assert_allclose(mm.matrix @ dp, m_true @ dp, rtol=1e-12, atol=1e-18)
    e2 = e1 + m_true @ (-np.array(mm.correction(e1)))
    assert np.hypot(*e2) < 2e-3 * np.hypot(*e1)  # the learned map corrects what is left
    # an orthogonal second move teaches the rest: the whole map is then the plant's
    dp2 = np.array([-dp[1], dp[0]])
    assert mm.learn(tuple(dp2), tuple(m_true @ dp2)) is not None
    np.testing.assert_allclose(mm.matrix, m_true, rtol=1e-9, atol=1e-12)
    # refused: a short move (noise), a move that did what no table does (the part slipped), non-finite input
    before = mm.matrix.copy()
    assert mm.learn((3e-6, 0.0), (3.1e-6, 0.0)) is None
    assert mm.learn((1e-4, 0.0), (-1e-4, 0.0)) is None
    assert mm.learn((math.nan, 1e-4), (1e-4, 1e-4)) is None
    np.testing.assert_array_equal(mm.matrix, before)


def test_centring_a_table_whose_gain_and_squareness_differ_from_the_model_in_three_cycles():
    # the plant: pick-up gain 2 % high and slides 5e-4 rad out of square; the centring's model: gain 1, 1e-4 rad.
    # With the model's map alone each correction leaves 2 % (1.7 mm -> 33 um -> 0.7 um): 4 cycles. Learning the map
    # from the first move, the second correction is exact to the first (coarse, 54-sample) measurement's accuracy.
    model = params_with("rotating-table", eps=1e-4)
    plant = params_with("rotating-table", eps=5e-4).with_changes(
        pickup=dataclasses.replace(PARAMS.pickup, gain=1.02))
    rig = Rig((1.4e-3, -0.9e-3), "rotating-table", params=plant, model=model).run(revolutions=8)
    assert rig.done is not None and rig.done.success, rig.messages()
    assert rig.done.cycle == 3 and len(rig.setpoints) == 2
    assert math.hypot(*rig.true_eccentricity()) <= 1e-7
    assert any("move map learned" in m for m in rig.messages())


class _RecordedInputs:
    """Stands in for the controller in a Rig: records its input calls, to give them to controllers in other orders."""

    def __init__(self):
        self.calls: list[tuple[str, tuple]] = []

    def feed(self, *args):
        self.calls.append(("feed", args))
        return []

    def axis_state(self, *args):
        self.calls.append(("axis_state", args))
        return []


def _first_decision(calls, start_after: int, params):
    """The first revolution's decision of a controller given ``calls`` in that order and started after the call at
    index ``start_after``: (steps_taken at the start, the revolution's steps, the decision's eccentricity, the
    set-point sent)."""
    cc = CentringController(params, settle_samples=20, dwell_s=0.2)
    started = None
    for i, (name, args) in enumerate(calls):
        actions = getattr(cc, name)(*args)
        decided = [a for a in actions if isinstance(a, Status) and a.state != STATE_MEASURING]
        if decided:
            sent = [(a.x_m, a.y_m, a.apply_at_step) for a in actions if isinstance(a, SetPoint)]
            return started, cc.last_revolution["steps"], decided[0].eccentricity, sent
        if i == start_after:
            started = cc.start()[0].steps_taken
    raise AssertionError("no decision")


def test_the_first_revolution_depends_on_the_steps_taken_at_the_start_not_on_how_the_inputs_interleaved():
    # The same input streams (estimates and both axes' states, the states every 10th step as the controllers send
    # them while they hold, their positions dithered by a few nm so that the mean over the revolution depends on
    # which states it takes in) in five orders, the centring started each time with the inputs of step 0 taken:
    # in the first only the estimate of step 0 had come, in the second both states of step 0 too, in the third the
    # y states come 5 steps late throughout, in the fourth every state comes 30 steps after the estimates, in the
    # fifth 25 to 30 steps before them (the start comes after the first x state). The
    # same revolution must be measured, to the same figure, and the same set-point sent for the same step: a
    # lock-step run on a loaded machine, and a replay of a recorded run, rely on it.
    rig = Rig((3e-5, -2e-5), state_every=10)
    rig.cc = recorder = _RecordedInputs()
    for _ in range(rig.rev + 400):
        rig.step()
    calls = [(name, args if name == "feed" else (*args[:3], args[3] + 1e-9 * (args[1] % 7), *args[4:]))
             for name, args in recorder.calls]
    assert [c[0] for c in calls[:3]] == ["feed", "axis_state", "axis_state"]

    def step_of(call):
        name, args = call
        return args[1] if name == "axis_state" else args[0]

    def delayed(x_steps, y_steps):
        return sorted(calls, key=lambda c: step_of(c) + (0 if c[0] == "feed" else x_steps if c[1][0] == "x"
                                                          else y_steps))

    runs = [_first_decision(calls, 0, rig.params), _first_decision(calls, 2, rig.params),
            _first_decision(delayed(0, 5), 0, rig.params), _first_decision(delayed(30, 30), 0, rig.params),
            _first_decision(delayed(-30, -25), 0, rig.params)]
    for started, steps, eccentricity, sent in runs:
        assert started == 1
        assert steps[0] == runs[0][1][0] and len(steps) == len(runs[0][1])
        assert eccentricity == runs[0][2]
        assert sent == runs[0][3]
    # settled from the first state after the start (step 10) over 20 steps (the state of step 30), then the dwell;
    # the set-point from 0.1 s after the revolution's last step
    assert runs[0][1][0] == 30 + 200
    assert len(runs[0][3]) == 1 and runs[0][3][0][2] == runs[0][1][-1] + 1 + 100


def test_settling_ends_at_the_same_step_whichever_axis_state_comes_first():
    # x settled from its first state; y only from step 45, so both are settled (20 steps each) at step 65; x's
    # state of step 70 is a blip out of the hold band. In step order the settling ends at 65. With y's states 10
    # steps late, x's blip comes before y's state of 65: judged as states arrive, x would be unsettled when y
    # completes, and the settling would end 30 steps later. Judged step by step it ends at 65 either way, and the
    # revolution starts at the first estimate after the dwell.
    rig = Rig((3e-5, -2e-5))
    centre = rig.geometry.centring_point
    calls = []
    for k in range(0, 500):
        theta, rev = rig.spindle.angle_and_revolution(k)
        calls.append((k, ("feed", (k, theta, rev, 1e-6 * math.cos(theta), True, False))))
        if k % 5 == 0:
            for i, a in enumerate("xy"):
                ref = centre[i]
                off = 1e-6 if (a == "y" and k < 45) or (a == "x" and k == 70) else 0.0
                calls.append((k + (10 if a == "y" else 0), ("axis_state", (a, k, ref, ref + off, MODE_HOLD))))

    def revolution_start(order) -> int:
        cc = CentringController(rig.params, settle_samples=20, dwell_s=0.2)
        started = False
        for _, (name, args) in order:
            actions = getattr(cc, name)(*args)
            if name == "feed" and not started:
                cc.start()
                started = True
            if any(isinstance(a, Status) and "measuring one revolution" in a.message for a in actions):
                assert name == "feed"
                return args[0]
        raise AssertionError("no revolution started")

    in_step_order = sorted(calls, key=lambda c: (c[1][1][0] if c[1][0] == "feed" else c[1][1][1]))
    y_late = sorted(calls, key=lambda c: c[0])
    assert revolution_start(in_step_order) == revolution_start(y_late) == 65 + 200


def test_a_revolution_discarded_by_a_move_is_measured_again_at_the_same_step_whatever_the_order():
    # The same streams as above, with x reporting MODE_APPROACH at step 800 of the first revolution: it is
    # discarded and the table waited for again from step 800. With the states ahead of the estimates, the move is
    # found when the revolution's samples reach step 800, after the states of the next steps came: the settling
    # must judge those too, or it ends later than with the states behind.
    rig = Rig((3e-5, -2e-5), state_every=10)
    rig.cc = recorder = _RecordedInputs()
    for _ in range(2 * rig.rev + 600):
        rig.step()
    calls = [(name, (*args[:4], MODE_APPROACH, *args[5:]) if name == "axis_state" and args[:2] == ("x", 800)
              else args) for name, args in recorder.calls]

    def step_of(call):
        name, args = call
        return args[1] if name == "axis_state" else args[0]

    def delayed(by):
        return sorted(calls, key=lambda c: step_of(c) + (by if c[0] == "axis_state" else 0))

    runs = [_first_decision(order, 0, rig.params) for order in (calls, delayed(30), delayed(-30))]
    for started, steps, eccentricity, sent in runs:
        assert started == 1
        assert steps[0] == runs[0][1][0] and eccentricity == runs[0][2] and sent == runs[0][3]
    # settled again from the state of step 800 over 20 steps (the states of 820), then the dwell
    assert runs[0][1][0] == 820 + 200
