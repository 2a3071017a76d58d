"""The project's deadbeat law: a saturation-respecting minimum-time approach that ends in a deadbeat capture.

Two laws share this module: ``deadbeat`` (:class:`DeadbeatLaw`, the braking-surface approach, the default) and
``deadbeat_lp`` (:class:`DeadbeatLpLaw`, the LP approach, the reference); they differ in 2. only.

Per step, from the observer's estimate ``x^ = [gamma^, omega^, i^]`` (rad, rad/s, A) and the set-point
``gamma* = x_ref / r``, with the motion direction ``d = sign(gamma* - gamma^)``, the Coulomb force ``f = -fc d``
and the equilibrium it implies, ``x_ss = [gamma*, 0, d fc r / Kt]``, ``u_ss = Ra i_ss / Ka`` (Coulomb
feed-forward; without friction compensation ``f = 0``, ``x_ss = [gamma*, 0, 0]``, ``u_ss = 0``):

1. **CAPTURE** (deadbeat state feedback, the paper's law with friction feed-forward)::

       u = u_ss - K (x^ - x_ss),      K by Ackermann, (Ad - Bd K)^3 = 0

   takes the linear model with the force ``f`` to ``x_ss`` in 3 steps. Its 3-step input sequence is predicted from
   the observer's ``x^`` every step; when every input is within 90 % of the saturation (the capture runs on the
   model for 3 steps: the rest is for a table unlike it) and the velocity does not reverse, the law is in its
   linear region and is applied for 3 steps.
2. **APPROACH** (otherwise): a strategy of :mod:`micropos_control.approach` gives the voltage of the step; the law
   around it is the same for both. ``approach='surface'`` (law ``deadbeat``, the default): the time-optimal
   bang-bang of the reduced slide model on a braking surface evaluated in closed form (full drive while the table
   can still stop in time braking at ``(1 - brake_margin) U``, then the input that keeps the next state on that
   braking curve; a few microseconds a step, no solver in the loop). ``approach='lp'`` (law ``deadbeat_lp``, the
   reference): the receding-horizon minimum-time LP of :class:`~micropos_control.min_time.HorizonPlanner` (least N
   with ``|u[0]| <= U``, ``|u[j]| <= (1 - plan_margin) U``, braking inputs ``-d u[j] <= (1 - brake_margin) U``, no
   velocity reversal; milliseconds a step). The brake margin (default 50%) makes either start braking early
   enough for a plant 20% heavier and weaker than the model, at a cost of about 5% in time. Both end where the
   deadbeat sequence fits the saturation, and 1. takes over. From rest the first input must break the slide
   away: ``d u[0] >= (1 + breakaway margin) fs / (N/V)``; a move a pulse reaches (2 periods at U, at most 5 um: 2.1
   um on x and 4.4 um on y at 2.5 V for the default model; further, the closed loop of the approach misses by less
   than an open-loop pulse on a slide unlike its model) is made by a breakaway pulse (4.), at once when the error is
   clearly outside the hold band (more than twice the band plus 6 sensor sigmas), else after measuring the rest
   position. With a precise sensor (LVDT) the approach brakes on the measured velocity, the backward difference
   ``(3 y[k] - 4 y[k-1] + y[k-2]) / (2 T)`` (exact under a constant acceleration, noise about 2.5 sigma / T): the
   observer's velocity comes from the model's forces and lags a table heavier, weaker or freer than its model by up
   to 1 mm/s, which the braking surface would carry past the set-point. On that velocity the surface also measures
   the share of the model's braking the table shows, and brakes on it
   (:class:`~micropos_control.approach.BrakingAuthority`): such a table decelerates less than the model for the same
   voltage, and the margin alone ran out before it stopped (overshoots of 1.0-1.5 um on 100 um - 5 mm moves of the
   drawn plants). (An approach from rest over a few hundred nanometres, braking at ``Ub`` above the breakaway
   voltage, ends with the table breaking away backwards, and the observer, which sees the slide stick and break every
   step, follows it only loosely: a 60 nm limit cycle at +-U.) The approach plans from rest with zero velocity when
   the observer says the table is at rest: its sub-threshold velocity is sensor noise. A slide without static
   friction to break is captured from rest directly. A table moving away from the set-point is first stopped; an
   approach that has to do so a third time is hunting (the model is too far from the slide) and, like one found stuck
   (8 measurements within 6 sensor sigmas), goes to 3.
3. **HOLD** (settle, then hold): 0 V while the table comes to rest, then the mean of ``M`` measurements (``M``
   from the sensor noise) is its rest position. Inside the hold band (default 50 nm for an LVDT-class sensor) the
   law holds 0 V: the slide's static friction holds the table, no hunting. A drift beyond twice the band in HOLD
   re-engages.
4. **BREAKAWAY** (stuck outside the band, within reach of a pulse: up to 2 periods at U and at most 5 um): a pulse
   of 1..2 periods sized by the reduced slide model (:class:`~micropos_control.friction_comp.SlideModel`: travel =
   pulse + coast under Coulomb friction) with the slide's *learned* friction, then 0 V and 3. again. The pulses
   measure it. A pulse that moved the table by ``s`` gives the Coulomb friction ``fc`` whose model travel of that
   pulse is ``s`` (``SlideModel.coulomb_of_travel``; the static friction enters the travel only through the
   breakaway, and the travel falls as ``fc`` grows, so the root is unique), and bounds ``fs`` from above (its
   force ``k |u|`` broke the slide away); a pulse that did not move it bounds ``fs`` from below and sets the
   estimate 15% above that bound. ``fs`` is the fitted ``fc`` times the model's ``fs / fc``, inside the bracket,
   whose lower end loses a tenth with each pulse that moved the table (a slide may loosen).
   The breakaway voltage follows, ``(1 + margin) fs / (N/V)``. Until a pulse has moved the slide, a pulse is sized
   for a slide with half the model's Coulomb friction: on a stickier one it falls short and the
   next, sized on what it measured, finishes the move. With a precise sensor, such a first pulse is closed after its
   first period instead, where that can be done: its first period is high enough to break away a slide twice as
   sticky as the model (``_FIRST_PERIOD_STATIC_SCALE``; the bench's plants reach 1.9 times the model's breakaway
   voltage, and a cautious pulse that does not break away costs 10-30 ms on a 1 um move whose bound is 3-5 ms), yet
   low enough that on a slide with half the model's Coulomb friction the second period, braking as hard as it may
   (below), still stops the table on the set-point. The travel ``x1`` the first period measured gives ``fc`` in
   closed form (``SlideModel.coulomb_of_first_period``, allowing for the start's delay: the current's lag ``La / Ra``
   and the force's rise to ``fs``, ``SlideModel.breakaway_delay``), and the second period's voltage is the one whose
   travel, on the slide with that ``fc``, ends on the set-point (bisection on ``SlideModel.profile_travel``). It
   brakes at most as hard as stops the table at the period's end (or as the Coulomb force): harder, a table that
   stopped within the period would break away backwards. A first period that did not move the table raises ``fs`` as
   any pulse does. Where the breakaway voltage lies near the saturation, the
   amplitude has no room and one more period multiplies the travel: the periods after the first are then lowered
   to reach the distance (``design_pulse_profile``). Where even the least pulse (one period at the breakaway
   voltage) would go past the band on the far side, the pulse aims that least move beyond the set-point, and the
   next, least pulse comes back onto it. After every 4 pulses that did not end inside the band it is widened by
   half (up to 0.5 um): a slide whose least move is larger than the band is held where it can be, instead of
   hunting. What the pulses learned persists across set-points.

With a noisy sensor (1-sigma above 0.1 um, e.g. the 12-bit potentiometer: 1.27 um steps, 0.5 um noise) the
observer is the steady-state Kalman one (:class:`~micropos_control.observer.KalmanObserver`) instead of the deadbeat
one, whose velocity estimate would carry about 1000 / s times the measurement noise: one quantisation step through
the deadbeat gains already saturates the drive. The hold band and the averaging follow the sensor: band = max(50 nm,
sigma / 4), M = (3 sigma / band)^2 (0.16 um and 144 samples for the potentiometer). With ``final_approach='open'``
(automatic for a noisy sensor with the deadbeat observer) the last ``open_loop_steps`` of a plan run open loop (the
LP's plan; for the surface, its own inputs and the capture's predicted on the model).

The observer is fed the applied (saturated) voltage and the stop-aware Karnopp friction of the model, so it never
winds up. Units SI; voltages in V, positions in m, model states in rad, rad/s, A.
"""

from __future__ import annotations

import math
from collections import deque
from operator import mul

import numpy as np

from micropos_control.approach import (
    APPROACHES,
    ApproachStrategy,
    BrakingAuthority,
    LpApproach,
    SurfaceApproach,
    surface_constants,
)
from micropos_control.friction_comp import SlideModel, bisect
from micropos_control.interface import NOISY_SENSOR_SIGMA_M, AxisController, LawCommand, Mode
from micropos_plant.params import AxisParams

_APPROACH = "approach"
_CAPTURE = "capture"
_SETTLE = "settle"
_HOLD = "hold"
_PULSE = "pulse"
_SECOND_PERIOD = "second_period"
_OPEN_LOOP = "open_loop"

#: periods to wait for a sliding table to stick before planning again from where it is
_MAX_SETTLE_WAIT = 50
#: longest breakaway pulse (periods); further moves from rest are the approach's (closed loop: on a slide unlike its
#: model a longer open-loop pulse misses by more than the approach does)
_MAX_PULSE_STEPS = 2
#: the range of the slide's Coulomb friction (over the model's) the pulses may learn
_COULOMB_SCALE_RANGE = (0.2, 5.0)
#: the longest move a pulse makes (m): further, the closed loop of the approach misses by less
_MAX_PULSE_MOVE_M = 5e-6
#: the Coulomb friction (over the model's) the first pulse is sized for: a slide with half the model's friction
_FIRST_PULSE_COULOMB_SCALE = 0.5
#: what remains of the lower end of the static friction's bracket after each pulse that moved the table
_BRACKET_AGEING = 0.9
#: unsuccessful pulses after which the hold band is widened by 1.5, up to _MAX_BAND_M (m)
_PULSES_PER_WIDENING = 4
_MAX_BAND_M = 5e-7
#: measurements whose spread within 6 sensor sigmas shows a stuck table, whatever the observer says
_STATIONARY_SAMPLES = 8
#: reversals (moving away from the set-point) one approach may brake before it is taken for hunting
_MAX_REVERSALS = 2
#: the share of U the capture's predicted inputs may use: it runs open to the model's error for 3 steps
_CAPTURE_FIT = 0.9
#: the static friction (over the model's) a first pulse's first period breaks away, where its second can stop it
_FIRST_PERIOD_STATIC_SCALE = 2.0


class DeadbeatLaw(AxisController):
    """Constrained minimum-time approach, deadbeat capture, stick-band hold, sized breakaway (module docstring).

    Options: ``plan_margin`` (fraction of U kept free in the plan's later inputs), ``brake_margin`` (fraction of U
    kept free in its braking inputs), ``hold_band_m`` (|error| at
    which a stuck table is left alone; default max(50 nm, sensor sigma / 4)), ``settle_samples`` (measurements
    averaged at rest; default from the sensor noise), ``breakaway_margin`` (pulse above the breakaway voltage),
    ``max_plan_steps`` (longest plan), ``final_approach`` ('auto', 'closed' or 'open'), ``open_loop_steps``,
    ``approach`` ('surface' or 'lp'; default the class's: 'surface' here, 'lp' for :class:`DeadbeatLpLaw`).
    ``plan_margin`` and ``max_plan_steps`` concern the LP approach only.
    """

    law = "deadbeat"
    default_approach = "surface"

    def __init__(self, axis: AxisParams, sample_period_s: float, saturation_v: float,
                 friction_compensation: bool = True, model_params: AxisParams | None = None, *,
                 plan_margin: float = 0.05, brake_margin: float = 0.5, hold_band_m: float | None = None,
                 settle_samples: int | None = None,
                 breakaway_margin: float = 0.05, max_plan_steps: int = 3000, final_approach: str = "auto",
                 open_loop_steps: int = 12,
                 observer_form: str = "current", sensor_noise_m: float = 5e-9, sensor_resolution_m: float = 1e-8,
                 observer: str = "auto", approach: str | None = None):
        super().__init__(axis, sample_period_s, saturation_v, friction_compensation, model_params,
                         observer_form, sensor_noise_m, sensor_resolution_m, observer)
        approach = self.default_approach if approach is None else approach
        if isinstance(max_plan_steps, bool) or not isinstance(max_plan_steps, int) or max_plan_steps < 1:
            raise ValueError(f"max_plan_steps must be a positive integer, got {max_plan_steps!r}")
        if not 0.0 <= plan_margin < 0.5:
            raise ValueError(f"plan_margin must be in [0, 0.5), got {plan_margin}")
        if not 0.0 <= brake_margin < 0.9:
            raise ValueError(f"brake_margin must be in [0, 0.9), got {brake_margin}")
        if not 0.0 <= breakaway_margin <= 1.0:
            raise ValueError(f"breakaway_margin must be in [0, 1], got {breakaway_margin}")
        if final_approach not in ("auto", "closed", "open"):
            raise ValueError(f"final_approach must be 'auto', 'closed' or 'open', got {final_approach!r}")
        sigma = self.sensor_sigma_m
        self.hold_band_m = float(hold_band_m) if hold_band_m is not None else max(5e-8, 0.25 * sigma)
        if not (math.isfinite(self.hold_band_m) and self.hold_band_m > 0.0):
            raise ValueError(f"hold_band_m must be a positive number, got {hold_band_m}")
        if settle_samples is None:
            # mean of M samples: 3 sigma / sqrt(M) <= band
            settle_samples = max(4, math.ceil((3.0 * sigma / self.hold_band_m) ** 2))
        if isinstance(settle_samples, bool) or not isinstance(settle_samples, int) or settle_samples < 1:
            raise ValueError(f"settle_samples must be a positive integer, got {settle_samples!r}")
        self.settle_samples = settle_samples
        self.plan_margin = float(plan_margin)
        self.brake_margin = float(brake_margin)
        self.breakaway_margin = float(breakaway_margin)
        if isinstance(open_loop_steps, bool) or not isinstance(open_loop_steps, int) or open_loop_steps < 1:
            raise ValueError(f"open_loop_steps must be a positive integer, got {open_loop_steps!r}")
        self.open_loop_steps = open_loop_steps
        # the deadbeat observer on a noisy sensor gives a velocity too noisy for a closed-loop capture
        self.open_loop_final = final_approach == "open" or (
            final_approach == "auto" and sigma > NOISY_SENSOR_SIGMA_M and self.observer_kind == "deadbeat")
        self.slide = SlideModel.from_axis(self.model_params)
        # a precise sensor: the approach brakes on the measured velocity (its noise ~ 2.5 sigma / T)
        self.measured_velocity = sigma <= NOISY_SENSOR_SIGMA_M and self.observer_kind == "deadbeat"
        if approach not in APPROACHES:
            raise ValueError(f"approach must be one of {', '.join(APPROACHES)}, got {approach!r}")
        self.approach: ApproachStrategy
        if approach == "lp":
            self.approach = LpApproach(self.model, self.slide, self.saturation_v, self.sample_period_s,
                                       self.plan_margin, self.brake_margin, self.friction_compensation,
                                       max_plan_steps)
        else:
            self.approach = SurfaceApproach(surface_constants(self.model_params, self.sample_period_s,
                                                              self.saturation_v, self.brake_margin,
                                                              self.friction_compensation))
        # braking on the measured velocity, the surface also measures how well the table brakes
        self.braking: BrakingAuthority | None = None
        if self.measured_velocity and isinstance(self.approach, SurfaceApproach):
            self.braking = BrakingAuthority(self.approach.k)
        self.k = self.design.k[0].copy()
        # the capture's 3-step prediction in closed form (see _deadbeat_sequence): rows K Acl^j and (Acl^(j+1))_1
        a_cl = self.model.ad - self.model.bd @ self.k[None, :]
        self._capture_powers = [np.linalg.matrix_power(a_cl, j) for j in range(self.model.order)]
        self._capture_gain = np.vstack([self.k @ p for p in self._capture_powers]
                                       + [(a_cl @ p)[1] for p in self._capture_powers])     # (6, 3)
        self._capture_rows = tuple(tuple(row) for row in self._capture_gain.tolist())   # the loop's floats
        self._capture_offsets: dict[tuple[float, float, float], tuple[float, ...]] = {}
        for d in (1.0, -1.0):
            # filled now, not in the first step of a move (the same values _targets gives, gamma* aside)
            if self.friction_compensation:
                target = np.array([0.0, 0.0, self.friction.holding_current(d)])
                self._capture_offset(target, self.friction.holding_voltage(d), -d * self.friction.coulomb_n)
            else:
                self._capture_offset(np.zeros(3), 0.0, 0.0)
        # learned across moves (module docstring, 4.): the slide with the pulses' friction, and the bracket they put
        # its static friction in (N; a force that did not break it away: below it; one that did: above)
        self.pulse_slide = self.slide
        self.static_friction_bracket_n = (0.0, math.inf)
        self._reset_law()

    # ------------------------------------------------------------------------------------------- state
    def _reset_law(self) -> None:
        self._phase = _APPROACH
        self._reset_approach()
        self._capture_left = 0
        self._capture_target: tuple[np.ndarray, float, float] | None = None
        self._samples: deque[float] = deque(maxlen=self.settle_samples)
        self._settle_wait = 0
        self._queue: list[tuple[float, Mode, str]] = []
        self._pulse_from: float | None = None
        self._pulse_profile: list[float] = []
        self._pulse_error: float | None = None
        self._recent: deque[float] = deque(maxlen=_STATIONARY_SAMPLES)
        self._band = self.hold_band_m
        self._pulses = 0
        self._approach_steps = 0
        self._approach_from: float | None = None
        self._forget_reversals()

    def _reset_approach(self) -> None:
        """The approach starts again: its strategy and the braking it measured forget this one."""
        self.approach.reset()
        if self.braking is not None:
            self.braking.reset()

    def _forget_reversals(self) -> None:
        """A new approach: no reversal braked yet, and this step is not one."""
        self._reversals = 0
        self._braking_back = False

    def _on_new_reference(self) -> None:
        self._band = self.hold_band_m
        self._pulses = 0
        self._phase = _APPROACH
        self._approach_steps = 0
        self._forget_reversals()
        self._reset_approach()
        self._queue = []
        self._samples.clear()
        self._pulse_from = None
        self._pulse_error = None

    # ------------------------------------------------------------------------------------------- helpers
    def _targets(self, d: float) -> tuple[np.ndarray, float, float]:
        """(x_ss (3,), u_ss (V), f (N)) for a motion in direction d, with or without friction feed-forward."""
        g_ref = self._reference / self.model.pinion_radius_m
        if self.friction_compensation:
            return (np.array([g_ref, 0.0, self.friction.holding_current(d)]), self.friction.holding_voltage(d),
                    -d * self.friction.coulomb_n)
        return np.array([g_ref, 0.0, 0.0]), 0.0, 0.0

    def _deadbeat_sequence(self, x: np.ndarray, x_ss: np.ndarray, u_ss: float,
                           f: float) -> tuple[list[float], list[float]]:
        """Predicted inputs (3 floats) and velocities (3 floats) of the deadbeat law from x under the force f.

        Closed form with the closed-loop matrix ``Acl = Ad - Bd K`` (its powers precomputed at construction):
        with ``z = x - x_ss`` and the model's residual at the target ``r0 = Ad x_ss + Bd u_ss + Ed f - x_ss`` (zero
        up to rounding: ``x_ss`` is the equilibrium of ``u_ss`` and ``f``; it does not depend on gamma* since
        ``Ad e1 = e1``), ``u[j] = u_ss - K Acl^j z - K sum_{m<j} Acl^m r0`` and
        ``omega[j+1] = (Acl^(j+1) z)_1 + (sum_{m<=j} Acl^m r0)_1``: one (6, 3) product a step, taken on Python
        floats (18 products: a numpy call would cost more than the arithmetic).
        """
        z = [a - b for a, b in zip(x.tolist(), x_ss.tolist(), strict=True)]
        offset = self._capture_offset(x_ss, u_ss, f)
        v = [sum(map(mul, row, z)) + o for row, o in zip(self._capture_rows, offset, strict=True)]
        return [u_ss - w for w in v[:3]], v[3:]

    def _capture_offset(self, x_ss: np.ndarray, u_ss: float, f: float) -> tuple[float, ...]:
        """The affine part (6 floats) of :meth:`_deadbeat_sequence` for this (u_ss, f, i_ss) (cached: two
        directions)."""
        key = (u_ss, f, float(x_ss[2]))
        off = self._capture_offsets.get(key)
        if off is None:
            target = np.array([0.0, float(x_ss[1]), float(x_ss[2])])
            r0 = self.model.step(target, u_ss, f) - target
            acc, rows_u, rows_w = np.zeros(3), [], []
            for j in range(self.model.order):
                rows_u.append(float(self.k @ acc))
                acc = self._capture_powers[j] @ r0 + acc
                rows_w.append(float(acc[1]))
            off = tuple(rows_u + rows_w)
            if len(self._capture_offsets) < 16:
                self._capture_offsets[key] = off
        return off

    def _capture_fits(self, x: np.ndarray, x_ss: np.ndarray, u_ss: float, f: float, d: float,
                      om_eps: float) -> tuple[bool, float]:
        """Whether the deadbeat sequence from x keeps every input within 0.9 U (the rest for the model's error) and
        never reverses the velocity (the linear region); and its first input (V)."""
        inputs, oms = self._deadbeat_sequence(x, x_ss, u_ss, f)
        u_sat = self.saturation_v
        u_fit = _CAPTURE_FIT * u_sat
        fits = all(-u_fit <= u <= u_fit for u in inputs) and all(d * om >= -om_eps for om in oms)
        return fits, inputs[0]

    @property
    def static_friction_n(self) -> float:
        """The slide's static friction as the pulses learned it (N; the model's until they do)."""
        return self.pulse_slide.static_n

    @property
    def coulomb_friction_n(self) -> float:
        """The slide's Coulomb friction as the pulses learned it (N; the model's until they do)."""
        return self.pulse_slide.coulomb_n

    @property
    def friction_seen(self) -> bool:
        """A pulse has moved the slide (which bounded its static friction from above)."""
        return self.static_friction_bracket_n[1] < math.inf

    @property
    def breakaway_voltage(self) -> float:
        """Least |u| (V) of a breakaway: (1 + margin) x the learned static friction's voltage ``fs / (N/V)``; where
        that passes the saturation U, halfway from ``fs / (N/V)`` to U (the pulses keep a range of amplitudes; one
        that does not break away raises ``fs``), and at most U."""
        base = self.static_friction_n / self.slide.force_per_volt
        wanted = (1.0 + self.breakaway_margin) * base
        if wanted > self.saturation_v > base:
            return 0.5 * (base + self.saturation_v)
        return min(self.saturation_v, wanted)

    # ------------------------------------------------------------------------------------------- the law
    def _stationary(self) -> bool:
        """The last measurements stay within 6 sensor sigmas (+ one resolution step): the table is not moving."""
        if len(self._recent) < _STATIONARY_SAMPLES:
            return False
        return max(self._recent) - min(self._recent) <= 6.0 * self.sensor_sigma_m + 1e-12

    def _compute(self, x_hat: np.ndarray, measured_position_m: float) -> LawCommand:
        self._recent.append(measured_position_m)
        if self._phase != _APPROACH:
            self._approach_steps = 0
        if self._phase == _CAPTURE:
            return self._capture(x_hat)
        if self._phase in (_PULSE, _OPEN_LOOP):
            return self._from_queue()
        if self._phase == _SECOND_PERIOD:
            return self._second_period(measured_position_m)
        if self._phase in (_SETTLE, _HOLD):
            return self._settle_or_hold(x_hat, measured_position_m)
        return self._approach(x_hat)

    def _approach(self, x: np.ndarray) -> LawCommand:
        r = self.model.pinion_radius_m
        u_sat = self.saturation_v
        om_eps = self.velocity_threshold_m_s / r
        error_m = self._reference - r * float(x[0])
        moving = abs(float(x[1])) > om_eps
        x_capture = x          # the capture runs on the observer's estimate: it is judged on it
        if moving and self.measured_velocity and len(self._recent) >= 3:
            # the velocity of the last three measurements, exact under a constant acceleration; the observer's
            # comes from the model's forces, and lags a table heavier or freer than the model by up to 1 mm/s
            v = (3.0 * self._recent[-1] - 4.0 * self._recent[-2] + self._recent[-3]) / (2.0 * self.sample_period_s)
            x = np.array([float(x[0]), v / r, float(x[2])])
        if not moving:
            # at rest by the observer's verdict: plan from rest, not from the estimate's sub-threshold velocity
            # (sensor noise through the observer; a surface fed it may take a 100 nm move for a long one)
            x = x_capture = np.array([float(x[0]), 0.0, float(x[2])])
        if self._approach_steps == 0:
            self._approach_from = self._recent[-1] if self._recent else None
        self._approach_steps += 1
        if self._approach_steps > _STATIONARY_SAMPLES and self._stationary():
            # the drive does not move the table (the model's friction or drive is off): stop and measure
            if (self._approach_from is not None
                    and abs(self._recent[-1] - self._approach_from) < 6.0 * self.sensor_sigma_m + 1e-12):
                self._raise_breakaway()
            return self._enter_settle("stuck during the approach")
        if not moving and abs(error_m) <= self._band:
            return self._enter_settle("at rest near the set-point")
        d = 1.0 if error_m > 0 else -1.0
        x_ss, u_ss, f = self._targets(d)
        was_braking_back, self._braking_back = self._braking_back, False
        if self.friction_compensation and not moving:
            first = (self.breakaway_voltage, u_sat) if d > 0 else (-u_sat, -self.breakaway_voltage)
        else:
            first = (-u_sat, u_sat)
        if moving and d * x[1] < 0:
            # moving away from the set-point: stop first (the plans assume no reversal)
            if not was_braking_back:
                self._reversals += 1
                if self._reversals > _MAX_REVERSALS:
                    return self._enter_settle(f"hunting: {self._reversals} reversals in one approach")
            self._braking_back = True
            self._reset_approach()
            u_stop = -float(self.model.ad[1] @ x + self.model.ed[1, 0] * f) / float(self.model.bd[1, 0])
            return LawCommand(u_stop, Mode.APPROACH, "braking: moving away from the set-point")
        authority = 1.0
        braking = self.braking if self.measured_velocity else None
        if braking is not None and moving:
            braking.observe(d * r * float(x[1]))
            authority = braking.value
        if not self.open_loop_final:
            fits, u0 = self._capture_fits(x_capture, x_ss, u_ss, f, d, om_eps)
            # from rest only where no pulse reaches (no static friction, say) and if its first input breaks away
            if fits and (moving or (not self._pulse_reaches(error_m)
                                    and d * u0 >= (first[0] if d > 0 else -first[1]))):
                self._phase = _CAPTURE
                self._capture_target = (x_ss, u_ss, f)
                self._capture_left = self.model.order
                return self._capture(x_capture)
        if not moving and self._pulse_reaches(error_m):
            # too short a move for the approach: a breakaway pulse, at once when the error is clearly outside the
            # band (the table is at rest: the observer says so), else after measuring the rest position
            if abs(error_m) > 2.0 * self._band + 6.0 * self.sensor_sigma_m:
                cmd = self._start_pulse(r * float(x[0]), error_m)
                if cmd is not None:
                    return cmd
            return self._enter_settle("at rest near the set-point")
        plan = self.approach.step(x, d, x_ss, f, first, error_m, moving, authority)
        if plan is None:
            return LawCommand(d * u_sat, Mode.APPROACH, "no feasible plan: full drive towards the set-point")
        if braking is not None:
            if moving:
                braking.applied(x, d, f, plan.voltage, d * r * float(x[1]))
            else:
                braking.reset()
        mode = Mode.APPROACH if moving else Mode.BREAKAWAY
        if self.open_loop_final and plan.steps is not None and plan.steps <= self.open_loop_steps:
            # noisy sensor, close to the target: finish this short plan open loop, then measure at rest
            tail = plan.tail if plan.tail is not None else self._rollout(x, d, x_ss, u_ss, f, plan.voltage)
            if tail is not None:
                self._queue = [(float(u), Mode.CAPTURE, "final move (open loop)") for u in tail]
                self._phase = _OPEN_LOOP
                if not self._queue:
                    self._enter_settle(None)
        return LawCommand(plan.voltage, mode, plan.message)

    def _rollout(self, x: np.ndarray, d: float, x_ss: np.ndarray, u_ss: float, f: float,
                 u0: float) -> np.ndarray | None:
        """The inputs after ``u0`` that the approach and the capture would apply to the model (None: too long)."""
        u_sat = self.saturation_v
        om_eps = self.velocity_threshold_m_s / self.model.pinion_radius_m
        x = self.model.step(x, u0, f)
        tail: list[float] = []
        while len(tail) < self.open_loop_steps:
            if self._capture_fits(x, x_ss, u_ss, f, d, om_eps)[0]:
                us, _ = self._deadbeat_sequence(x, x_ss, u_ss, f)
                return np.array(tail + us)
            plan = self.approach.step(x, d, x_ss, f, (-u_sat, u_sat), 0.0, True)
            if plan is None:
                return None
            tail.append(plan.voltage)
            x = self.model.step(x, plan.voltage, f)
        return None

    def _capture(self, x: np.ndarray) -> LawCommand:
        x_ss, u_ss, _ = self._capture_target
        u = u_ss - float(self.k @ (x - x_ss))
        self._capture_left -= 1
        if self._capture_left <= 0:
            self._enter_settle(None)
        return LawCommand(u, Mode.CAPTURE, "deadbeat capture")

    def _from_queue(self) -> LawCommand:
        u, mode, message = self._queue.pop(0)
        if not self._queue:
            if self._phase == _PULSE and self._pulse_error is not None:
                self._phase = _SECOND_PERIOD
            else:
                self._enter_settle(None)
        return LawCommand(u, mode, message)

    def _second_period(self, meas: float) -> LawCommand:
        """The second period of a first pulse (module docstring, 4.), from what its first moved the table."""
        error, self._pulse_error = self._pulse_error, None
        first = self._pulse_profile[0]
        d = 1.0 if first > 0 else -1.0
        moved = d * (meas - self._pulse_from)
        if moved < 6.0 * self.sensor_sigma_m:
            return self._enter_settle("the first period moved the table less than 6 sensor sigmas")
        fc0 = self.slide.coulomb_n
        lag = self.model_params.inductance_h / self.model_params.resistance_ohm
        delay = self.pulse_slide.breakaway_delay(first, lag, self.sample_period_s)
        fc = self.slide.coulomb_of_first_period(first, self.sample_period_s, moved, delay)
        fc = min(max(fc, _COULOMB_SCALE_RANGE[0] * fc0), _COULOMB_SCALE_RANGE[1] * fc0,
                 self.slide.force_per_volt * abs(first))
        slide = self.slide.with_friction(self.slide.force_per_volt * abs(first) * (1.0 - 1e-9), fc)
        target = abs(error)
        u_sat = self.saturation_v
        u_brake = self._second_period_braking(slide, first)
        def travel(u2: float) -> float:
            return abs(slide.profile_travel([first, d * u2], self.sample_period_s))
        if travel(u_sat) <= target:
            u2 = u_sat
        elif travel(-u_brake) >= target:
            u2 = -u_brake
        else:
            lo, hi = bisect(lambda mid: travel(mid) < target, -u_brake, u_sat, 40)
            u2 = 0.5 * (lo + hi)
        self._pulse_profile.append(d * u2)
        self._enter_settle(None)
        return LawCommand(d * u2, Mode.BREAKAWAY, f"breakaway pulse: second period {d * u2:+.3f} V after "
                                                   f"{moved * 1e9:.0f} nm")

    def _enter_settle(self, why: str | None) -> LawCommand:
        self._phase = _SETTLE
        self._forget_reversals()
        self._samples.clear()
        self._settle_wait = 0
        self._reset_approach()
        return LawCommand(0.0, Mode.HOLD, f"settling: {why}" if why else "settling")

    def _pulse_reaches(self, error_m: float) -> bool:
        """A breakaway pulse can correct this error: friction compensation on, a slide that sticks, in reach."""
        if not self.friction_compensation or self.friction.static_n <= 0.0 or self.friction.coulomb_n <= 0.0:
            return False
        return abs(error_m) <= min(_MAX_PULSE_MOVE_M, self.pulse_slide.pulse_travel(
            self.saturation_v, _MAX_PULSE_STEPS * self.sample_period_s))

    def _set_friction(self, static_n: float, coulomb_n: float) -> None:
        lo, hi = self.static_friction_bracket_n
        static_n = min(max(static_n, lo), hi)
        self.pulse_slide = self.slide.with_friction(static_n, min(coulomb_n, static_n))

    def _raise_breakaway(self, voltage: float | None = None) -> None:
        """A drive of ``voltage`` (V; None: the breakaway voltage) did not break the slide away: its static friction
        is at least that drive's force ``k |u|`` (the bracket's lower end); the next try goes 15% above the larger of
        that and the estimate now (up to the saturation)."""
        k = self.slide.force_per_volt
        u = self.breakaway_voltage if voltage is None else abs(voltage)
        lo, hi = self.static_friction_bracket_n
        floor = k * u
        self.static_friction_bracket_n = (max(lo, floor), max(hi, floor))
        limit = self.saturation_v * k / (1.0 + self.breakaway_margin)
        self._set_friction(min(1.15 * max(self.static_friction_n, floor), max(limit, floor)), self.coulomb_friction_n)

    def _learn_from_pulse(self, rest: float) -> None:
        """What the last pulse moved (module docstring, 4.): the static friction's bracket, the Coulomb friction."""
        if self._pulse_from is None:
            return
        moved = rest - self._pulse_from
        profile, self._pulse_profile = self._pulse_profile, []
        self._pulse_from = None
        if abs(moved) < 0.5 * self.hold_band_m:
            # it did not break away: the slide's static friction is above the pulse's force
            self._raise_breakaway(profile[0])
            return
        if moved * profile[0] <= 0.0 or self.slide.coulomb_n <= 0.0:
            return
        # it broke away: fs below the pulse's force; its travel gives fc. The lower end of fs's bracket ages (a
        # slide may loosen, and a breakaway too short to see counted as none): it loses a tenth with each pulse
        # that moved the table, so the estimate (the model's fs / fc on the fitted fc, inside the bracket) can
        # come down again
        k = self.slide.force_per_volt
        lo, hi = self.static_friction_bracket_n
        lo *= _BRACKET_AGEING
        hi = max(lo, min(hi, k * abs(profile[0])))
        self.static_friction_bracket_n = (lo, hi)
        fc0 = self.slide.coulomb_n
        fc = self.slide.coulomb_of_travel(profile, self.sample_period_s, moved, _COULOMB_SCALE_RANGE[0] * fc0,
                                          _COULOMB_SCALE_RANGE[1] * fc0)
        self._set_friction(fc * self.slide.static_n / fc0, fc)

    def _second_period_braking(self, slide: SlideModel, first: float) -> float:
        """The hardest braking (V, > 0) the second period of a first pulse may apply on ``slide`` after a first period
        of ``first`` (V): a table that stopped within the period under a braking above its static friction would
        break away backwards, so at most the braking that stops it at the period's end,
        ``(fc - c v1 e^{-T/tau} / (1 - e^{-T/tau})) / k`` (``v1`` the speed after the first period), or, if more, the
        Coulomb force's voltage ``fc / k`` (below fs: it cannot break the table away); at most U."""
        k, c, m = slide.force_per_volt, slide.damping_n_s_per_m, slide.mass_kg
        lost = -math.expm1(-self.sample_period_s * c / m)              # 1 - e^{-T/tau}
        v1 = slide.from_rest(first, self.sample_period_s)[1]
        stop_at_end = (slide.coulomb_n - c * v1 * (1.0 - lost) / lost) / k   # V, in the direction of the move
        return min(self.saturation_v, max(slide.coulomb_n / k, -stop_at_end))

    def _robust_first_period(self, error: float, free: SlideModel, designed: float) -> float | None:
        """The first period (V, signed) of a first pulse that breaks away a slide _FIRST_PERIOD_STATIC_SCALE times
        as sticky as the model, as long as on the ``free`` slide the second period, braking as hard as it may
        (:meth:`_second_period_braking`), still stops the table within ``error`` (m); None where that leaves no more
        than the ``designed`` amplitude (V)."""
        k = self.slide.force_per_volt
        u_sat = self.saturation_v
        wanted = min(u_sat, (1.0 + self.breakaway_margin) * _FIRST_PERIOD_STATIC_SCALE * self.static_friction_n / k)
        if wanted <= designed:
            return None
        d = 1.0 if error > 0 else -1.0
        target = abs(error)
        def travel(u1: float) -> float:
            braking = self._second_period_braking(free, u1)
            return abs(free.profile_travel([d * u1, -d * braking], self.sample_period_s))
        if travel(designed) > target:
            return None
        if travel(wanted) <= target:
            return d * wanted
        lo, _ = bisect(lambda mid: travel(mid) <= target, designed, wanted, 30)
        return d * lo if lo > designed * 1.02 else None

    def _start_pulse(self, rest: float, error: float) -> LawCommand | None:
        """A breakaway pulse from the rest position ``rest`` (m) for the ``error`` (m); None if none reaches it.

        Where even the smallest move (one period at the breakaway voltage) would go past the band on the far side,
        the pulse aims that smallest move beyond the set-point instead, and the next pulse, the smallest, comes back
        onto it: two moves of at least the smallest make any correction.
        """
        if self.friction_seen:
            slide = self.pulse_slide
            smallest = abs(slide.pulse_travel(self.breakaway_voltage, self.sample_period_s))
            aim = error + math.copysign(smallest, error) if abs(error) < smallest - self._band else error
        else:
            # no pulse has moved this slide yet: size the first one for a slide with half the model's fc
            slide = self.pulse_slide.with_friction(self.pulse_slide.static_n,
                                                   _FIRST_PULSE_COULOMB_SCALE * self.pulse_slide.coulomb_n)
            aim = error
        pulse = slide.design_pulse_profile(aim, self.breakaway_voltage, self.saturation_v, self.sample_period_s,
                                           _MAX_PULSE_STEPS)
        if pulse is None:
            return None
        self._pulse_error = None
        if not self.friction_seen and self.measured_velocity:
            first = self._robust_first_period(error, slide, abs(pulse[0]))
            if first is not None:
                pulse = [first]
                self._pulse_error = error
        self._pulses += 1
        if self._pulses % _PULSES_PER_WIDENING == 0:
            # the slide does not allow this band (friction unlike the model's): accept a wider one
            self._band = min(1.5 * self._band, max(_MAX_BAND_M, self.hold_band_m))
        u, steps = pulse[0], len(pulse)
        self._pulse_from = rest
        self._pulse_profile = list(pulse)
        then = f", then {pulse[-1]:+.3f} V" if steps > 1 and pulse[-1] != u else ""
        msg = f"breakaway pulse {u:+.3f} V x {steps}{then} for {error * 1e9:+.0f} nm"
        self._queue = [(v, Mode.BREAKAWAY, msg) for v in pulse]
        self._phase = _PULSE
        return self._from_queue()

    def _settle_or_hold(self, x: np.ndarray, meas: float) -> LawCommand:
        r = self.model.pinion_radius_m
        if abs(float(x[1])) * r > self.velocity_threshold_m_s and not self._stationary():
            # still sliding: wait for the table to stick (bounded), then plan again from where it is
            self._samples.clear()
            self._settle_wait += 1
            if self._settle_wait > _MAX_SETTLE_WAIT:
                self._phase = _APPROACH
                self._reset_approach()
                self._pulse_from = None          # a travel that did not end is no measurement of the pulse
                return self._approach(x)
            return LawCommand(0.0, Mode.HOLD, "waiting for the table to stop")
        self._settle_wait = 0
        if not self._stationary():
            # the observer says rest but the measurements still move (model mismatch): keep waiting
            self._samples.clear()
            return LawCommand(0.0, Mode.HOLD, "waiting for the table to stop")
        self._samples.append(meas)
        if len(self._samples) < self.settle_samples:
            return LawCommand(0.0, Mode.HOLD, "settling" if self._phase == _SETTLE else "holding")
        rest = math.fsum(self._samples) / len(self._samples)
        if self._phase == _SETTLE:
            self._learn_from_pulse(rest)
        error = self._reference - rest
        band = self._band if self._phase == _SETTLE else 2.0 * self._band
        if abs(error) <= band:
            self._pulses = 0
            self._phase = _HOLD
            return LawCommand(0.0, Mode.HOLD, "holding inside the stick band")
        self._samples.clear()
        if self._pulse_reaches(error):
            cmd = self._start_pulse(rest, error)
            if cmd is not None:
                return cmd
        # too far for a pulse (or no friction model): plan from rest
        self._phase = _APPROACH
        self._reset_approach()
        return self._approach(np.array([rest / r, 0.0, float(x[2])]))


class DeadbeatLpLaw(DeadbeatLaw):
    """The deadbeat law with the LP approach (:class:`~micropos_control.approach.LpApproach`): the reference.

    Same capture, hold and breakaway as :class:`DeadbeatLaw`; its approach solves a linear program on every step
    (2 to 10 ms of compute a step in Python), too slow for the 1 ms loop: kept to measure the default against.
    """

    law = "deadbeat_lp"
    default_approach = "lp"
