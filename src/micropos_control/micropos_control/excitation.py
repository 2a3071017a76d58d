"""The identification manoeuvre of one axis: voltage ramps and pushes that show what the slide does.

Pure core (no rclpy). An :class:`~micropos_control.interface.AxisController` (law ``identify``) that, once it has a
set-point ``c`` (the centre of the manoeuvre, m), drives its axis open-loop through a fixed programme, switching
phases on its own measurements ``y[k]`` (m). What position data can tell apart (:mod:`micropos_control.
identification`): the breakaway force of each direction from a slow ramp, and the voltage-to-motion dynamics and
the Coulomb force of each direction from pushes at several voltages. The programme, every voltage clipped to
``+-U`` (the saturation)::

    rest        0 V, REST_STEPS steps, then until still (y within a band over STILL_WINDOW steps)
    ramp +      u[k] = RAMP_RATE_V_S * T * (k - k0)          until y moves DETECT from where it rested -> 0 V, rest
    ramp -      the same towards -x                          u_b+, u_b-: the ramp's voltage at the detection
    for f in PUSH_FRACTIONS, for s in (+1, -1):
      push      u = s (u_b + f (U - u_b))                    until |y - y0| >= push distance (or the guard)
      brake     u = -s U                                     until s v[k] <= BRAKE_END * peak speed
      coast     0 V, rest until still
    done        0 V, HOLD

with ``v[k] = (y[k] - y[k-1]) / T``. Each push starts from rest, so the fit simulates each one from a known state.
Braking takes less travel than pushing (the drive and the friction both decelerate), so a push of length ``D``
from ``y0`` ends at rest within ``2 D`` of ``y0``: each push's ``D`` is at most PUSH_DISTANCE_M and at most half the
room left between ``y0`` and ``c + s guard`` (the guard keeps ``PUSH_MARGIN_M`` inside the working range), so the
table never leaves ``c +- guard``, wherever it starts. A push with less than MIN_PUSH_M of room, a slide that does
not break away at ``U`` or does not come to rest in ``STILL_TIMEOUT_STEPS`` ends the programme in FAULT, 0 V, with
the reason; so does a fault of the controller (stale feedback, a bad reading, an end stop): the programme does not
go on after one, a new set-point starts it again. Modes: APPROACH while the programme drives, HOLD when it is done; the
message names the phase (``"identify: push +0.60 (3 of 6)"``), which the fit does not need: it reads the voltages.

Its length: about 1 s of ramps and 2-4 s of pushes per axis at 2.5 V (at most ``MAX_STEPS``: 10 s).
"""

from __future__ import annotations

import math

import numpy as np

from micropos_control.interface import AxisController, LawCommand, Mode, SetpointError
from micropos_plant.params import AxisParams

RAMP_RATE_V_S = 2.5                 # V/s: 2.5 mV a step, 0.2 % of the nominal breakaway voltage
REST_STEPS = 150                    # the least rest between motions (steps)
STILL_WINDOW = 50                   # steps over which a still slide's readings stay in the band
STILL_TIMEOUT_STEPS = 2000          # a slide not still after this many steps of 0 V: FAULT
PUSH_FRACTIONS = (1.0, 0.6, 0.3)    # push voltages, as fractions of the way from breakaway to saturation
PUSH_DISTANCE_M = 1.0e-3            # each push's travel before braking (m)
PUSH_MARGIN_M = 0.3e-3              # the guard keeps this far inside the working range (m)
MIN_PUSH_M = 0.2e-3                 # a push shorter than this tells too little: FAULT instead
PUSH_TIMEOUT_STEPS = 1500           # a push longer than this brakes anyway
BRAKE_END = 0.25                    # braking ends at this fraction of the push's peak speed
MAX_STEPS = 10000                   # the whole programme, at most (steps)


class ExcitationProgram(AxisController):
    """Law ``identify``: the identification manoeuvre of the module docstring, from the set-point ``c`` on.

    After the programme, :attr:`breakaway_voltages` holds the detected ``(u_b+, u_b-)`` (V) and :attr:`done` is
    True (:attr:`failed` the reason if it ended in FAULT). A new set-point starts it again from the beginning.
    """

    law = "identify"

    def __init__(self, axis: AxisParams, sample_period_s: float, saturation_v: float,
                 friction_compensation: bool = True, model_params: AxisParams | None = None, *,
                 observer_form: str = "current", sensor_noise_m: float = 5e-9, sensor_resolution_m: float = 1e-8,
                 observer: str = "auto"):
        super().__init__(axis, sample_period_s, saturation_v, friction_compensation, model_params,
                         observer_form, sensor_noise_m, sensor_resolution_m, observer)
        # motion detection and stillness: far above the sensor's noise and quantisation
        self.detect_m = max(0.5e-6, 10.0 * self.sensor_sigma_m)
        self.still_band_m = max(50e-9, 8.0 * self.sensor_sigma_m)
        self._reset_law()

    # ------------------------------------------------------------------------------------------------ state
    def _on_fault(self) -> None:
        """A controller fault (stale feedback, a bad reading, an end stop) ends the programme: FAULT, 0 V."""
        if self._phase not in ("wait", "done", "fault"):
            self._fail("interrupted by a controller fault (stale feedback, a bad reading or an end stop); "
                       "a new set-point starts the manoeuvre again")

    def _reset_law(self) -> None:
        self._phase = "wait"
        self._k = 0                     # steps since the programme started
        self._phase_k = 0               # steps in the current phase
        self._history: list[float] = []
        self._y0 = math.nan             # where the current motion started
        self._prev = math.nan
        self._peak = 0.0
        self._push = 0                  # index into the push list
        self._after_rest = ""
        self._last_u = 0.0
        self.breakaway_voltages = [math.nan, math.nan]
        self.failed = ""

    def _on_new_reference(self) -> None:
        c = self._reference
        lo, hi = self.axis.working_range_m
        room = min(c - lo, hi - c) - PUSH_MARGIN_M
        if room < 2.0 * self.detect_m + 0.2e-3:
            raise SetpointError(f"identify: the centre {c} m leaves no room for the manoeuvre inside the working "
                                f"range [{lo}, {hi}] m of axis {self.axis.name}")
        self._reset_law()
        self._guard = room
        self._phase = "rest"
        self._after_rest = "ramp+"

    @property
    def done(self) -> bool:
        """The programme has run to its end (HOLD, 0 V)."""
        return self._phase == "done"

    @property
    def pushes(self) -> list[tuple[float, int]]:
        """``(fraction, direction)`` of each push, in order."""
        return [(f, s) for f in PUSH_FRACTIONS for s in (1, -1)]

    # ------------------------------------------------------------------------------------------------ law
    def _compute(self, x_hat: np.ndarray, y: float) -> LawCommand:
        if self._phase == "wait":
            return LawCommand(0.0, Mode.IDLE, "identify: waiting for the centre set-point")
        if self._phase == "done":
            return LawCommand(0.0, Mode.HOLD, "identify: done")
        if self._phase == "fault":
            return LawCommand(0.0, Mode.FAULT, f"identify: {self.failed}")
        self._k += 1
        if self._k > MAX_STEPS:
            return self._fail(f"the manoeuvre took more than {MAX_STEPS} steps")
        speed = (y - self._prev) / self.sample_period_s if math.isfinite(self._prev) else 0.0
        self._prev = y
        u_sat = self.saturation_v
        self._phase_k += 1
        if self._phase == "rest":
            self._history.append(y)
            window = self._history[-STILL_WINDOW:]
            if not (self._phase_k >= REST_STEPS and len(window) == STILL_WINDOW
                    and max(window) - min(window) <= self.still_band_m):
                if self._phase_k > STILL_TIMEOUT_STEPS:
                    return self._fail(f"the slide did not come to rest within {STILL_TIMEOUT_STEPS} steps at 0 V")
                return LawCommand(0.0, Mode.APPROACH, f"identify: rest before {self._after_rest}")
            # still: the next phase starts at this very step, from where the slide rests
            self._y0 = float(np.mean(window))
            self._phase, self._phase_k, self._peak = self._after_rest, 1, 0.0
            if self._phase == "done":
                return LawCommand(0.0, Mode.HOLD, "identify: done")
            if self._phase == "push":
                s = self.pushes[self._push][1]
                room = self._guard - s * (self._y0 - self._reference)    # to c + s guard
                self._push_distance = min(PUSH_DISTANCE_M, 0.5 * room)
                if self._push_distance < MIN_PUSH_M:
                    return self._fail(f"the slide rests at {self._y0:.6f} m, too near the end of the manoeuvre's "
                                      f"range (centre {self._reference} m +- {self._guard:.4f} m) for a push "
                                      f"towards {'+' if s > 0 else '-'}{self.axis.name}")
        if self._phase in ("ramp+", "ramp-"):
            s = 1 if self._phase == "ramp+" else -1
            if abs(y - self._y0) >= self.detect_m:
                self.breakaway_voltages[0 if s > 0 else 1] = abs(self._last_u)
                return self._rest_then("ramp-" if s > 0 else "push")
            u = s * RAMP_RATE_V_S * self.sample_period_s * self._phase_k
            if abs(u) > u_sat:
                side = f"{'+' if s > 0 else '-'}{self.axis.name}"
                return self._fail(f"the slide did not break away towards {side} at the saturation {u_sat} V")
            return self._command(u, f"identify: ramp {'+' if s > 0 else '-'}")
        fraction, s = self.pushes[self._push]
        label = f"push {s * fraction:+.2f} ({self._push + 1} of {len(self.pushes)})"
        if self._phase == "push":
            self._peak = max(self._peak, s * speed)
            travelled = s * (y - self._y0)
            if not (travelled >= self._push_distance or self._phase_k > PUSH_TIMEOUT_STEPS):
                u_b = self.breakaway_voltages[0 if s > 0 else 1]
                return self._command(s * (u_b + fraction * (u_sat - u_b)), f"identify: {label}")
            self._phase, self._phase_k = "brake", 1
        # brake: full reverse voltage until the speed has fallen to BRAKE_END of its peak, then coast at rest
        if s * speed <= BRAKE_END * self._peak:
            self._push += 1
            return self._rest_then("push" if self._push < len(self.pushes) else "done")
        return self._command(-s * u_sat, f"identify: brake after {label}")

    def _command(self, u: float, message: str) -> LawCommand:
        self._last_u = u
        return LawCommand(u, Mode.APPROACH, message)

    def _rest_then(self, phase: str) -> LawCommand:
        self._phase, self._phase_k, self._after_rest = "rest", 0, phase
        self._history = []
        self._last_u = 0.0
        return LawCommand(0.0, Mode.APPROACH, f"identify: rest before {phase}")

    def _fail(self, reason: str) -> LawCommand:
        self._phase, self.failed = "fault", reason
        return LawCommand(0.0, Mode.FAULT, f"identify: {reason}")
