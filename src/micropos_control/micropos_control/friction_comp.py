"""Slide friction as the controller models it: breakaway and Coulomb feed-forward, and the known force.

The rack force of the motor at a DA voltage ``u`` (V) and pinion speed ``omega`` (rad/s), with the current at its
algebraic value ``i = (Ka u - Kv omega) / Ra`` (La/Ra = 21 us << T), is::

    F_drive = (Kt / r) (Ka u - Kv omega) / Ra                         (N)

The slide sticks while ``|F_drive| <= fs`` at rest and slides with the Coulomb force ``-fc sign(v)`` otherwise
(Karnopp's model). The voltages that balance them at rest are the breakaway voltage ``fs r Ra / (Kt Ka)`` and the
Coulomb voltage ``fc r Ra / (Kt Ka)`` (V); the armature current that holds the Coulomb force is ``fc r / Kt`` (A).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

from scipy.optimize import brentq

from micropos_plant.params import AxisParams


def bisect(below: Callable[[float], bool], lo: float, hi: float, iterations: int) -> tuple[float, float]:
    """The bracket ``(lo, hi)`` left after ``iterations`` halvings of ``[lo, hi]`` on a monotone predicate:
    ``below(u)`` holds for every ``u`` under the crossing and fails above it (the pulse designs' voltages, V)."""
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if below(mid):
            lo = mid
        else:
            hi = mid
    return lo, hi


@dataclass(frozen=True)
class FrictionModel:
    """Friction of one slide and the motor constants needed to express it in volts and amperes (SI)."""

    static_n: float
    coulomb_n: float
    pinion_radius_m: float
    torque_constant_nm_per_a: float
    back_emf_constant_v_s_per_rad: float
    resistance_ohm: float
    amplifier_gain: float

    @classmethod
    def from_axis(cls, axis: AxisParams) -> FrictionModel:
        return cls(static_n=axis.static_friction_n, coulomb_n=axis.coulomb_friction_n,
                   pinion_radius_m=axis.pinion_radius_m, torque_constant_nm_per_a=axis.torque_constant_nm_per_a,
                   back_emf_constant_v_s_per_rad=axis.back_emf_constant_v_s_per_rad,
                   resistance_ohm=axis.resistance_ohm, amplifier_gain=axis.amplifier_gain)

    @property
    def force_per_volt(self) -> float:
        """Stall rack force per DA volt, ``Kt Ka / (Ra r)`` (N/V)."""
        return (self.torque_constant_nm_per_a * self.amplifier_gain
                / (self.resistance_ohm * self.pinion_radius_m))

    @property
    def breakaway_voltage(self) -> float:
        """DA voltage whose stall force equals static friction, ``fs / (N/V)`` (V)."""
        return self.static_n / self.force_per_volt

    @property
    def coulomb_voltage(self) -> float:
        """DA voltage whose stall force equals Coulomb friction, ``fc / (N/V)`` (V)."""
        return self.coulomb_n / self.force_per_volt

    def holding_current(self, direction: float) -> float:
        """Armature current (A) whose torque balances the Coulomb force of a motion in ``direction`` (+1/-1)."""
        return math.copysign(1.0, direction) * self.coulomb_n * self.pinion_radius_m / self.torque_constant_nm_per_a

    def holding_voltage(self, direction: float) -> float:
        """DA voltage (V) of :meth:`holding_current` at rest: ``Ra i / Ka``."""
        return self.holding_current(direction) * self.resistance_ohm / self.amplifier_gain

    def drive_force(self, voltage: float, omega: float = 0.0) -> float:
        """Rack force (N) of the motor at ``voltage`` (V) and pinion speed ``omega`` (rad/s), algebraic current."""
        current = (self.amplifier_gain * voltage - self.back_emf_constant_v_s_per_rad * omega) / self.resistance_ohm
        return self.torque_constant_nm_per_a * current / self.pinion_radius_m

    def step_force(self, omega: float, omega_free: float, omega_per_newton: float, drive_force_n: float,
                   omega_threshold: float) -> float:
        """Mean friction force (N) over the next period for a discrete model (Karnopp, stop-aware).

        ``omega`` (rad/s) the velocity now, ``omega_free`` the velocity the model predicts at the end of the period
        without friction, ``omega_per_newton`` the model's velocity gain of a force held over the period (> 0),
        ``drive_force_n`` the motor's rack force. Sliding (``|omega| > omega_threshold``): ``-fc sign(omega)``,
        unless that reverses the velocity within the period while ``|F_drive| <= fs``: then the table stops and
        sticks and the force is the one that ends the period at rest. At rest: stuck (the force that keeps it at
        rest, at most fs) while ``|F_drive| <= fs``, else breakaway with ``-fc sign(F_drive)``.
        """
        stop_force = -omega_free / omega_per_newton
        if abs(omega) > omega_threshold:
            f = -math.copysign(self.coulomb_n, omega)
            reverses = (omega_free + omega_per_newton * f) * omega < 0.0
            if reverses and abs(drive_force_n) <= self.static_n:
                return stop_force
            return f
        if abs(drive_force_n) > self.static_n:
            return -math.copysign(self.coulomb_n, drive_force_n)
        return min(max(stop_force, -self.static_n), self.static_n)


@dataclass(frozen=True)
class SlideModel:
    """Reduced (current-algebraic) model of one axis for small moves from rest, in table coordinates (SI).

    With ``i = (Ka u - Kv omega) / Ra`` the axis is first order in the table velocity ``v = r omega``::

        m dv/dt = k u - c v - fc sign(v),    m = Am / r^2,   c = BM / r^2 + Kt Kv / (Ra r^2),   k = Kt Ka / (Ra r)

    ``mass_kg`` m, ``damping_n_s_per_m`` c, ``force_per_volt`` k (N/V), ``coulomb_n`` fc, ``static_n`` fs.
    """

    mass_kg: float
    damping_n_s_per_m: float
    force_per_volt: float
    coulomb_n: float
    static_n: float

    @classmethod
    def from_axis(cls, axis: AxisParams) -> SlideModel:
        r = axis.pinion_radius_m
        ra = axis.resistance_ohm
        kt, kv = axis.torque_constant_nm_per_a, axis.back_emf_constant_v_s_per_rad
        return cls(mass_kg=axis.reflected_inertia / r ** 2,
                   damping_n_s_per_m=axis.reflected_damping / r ** 2 + kt * kv / (ra * r ** 2),
                   force_per_volt=kt * axis.amplifier_gain / (ra * r),
                   coulomb_n=axis.coulomb_friction_n, static_n=axis.static_friction_n)

    def with_friction(self, static_n: float, coulomb_n: float) -> SlideModel:
        """This slide with the static friction ``static_n`` and the Coulomb friction ``coulomb_n`` (N)."""
        return replace(self, static_n=static_n, coulomb_n=coulomb_n)

    def coulomb_of_travel(self, voltages, period_s: float, travel_m: float, lo_n: float, hi_n: float) -> float:
        """The Coulomb friction ``fc`` (N) in ``[lo_n, hi_n]`` for which :meth:`profile_travel` of ``voltages``, on
        a slide that broke away (static friction just below the first period's force ``k |u[0]|``), equals the
        measured ``|travel_m|`` (m): the slide's Coulomb friction as a pulse saw it.

        The static friction enters the travel only through the breakaway (and a re-stick), so what a pulse that
        moved the table tells is ``fc``. The travel falls as ``fc`` grows (less net force ``k u - fc`` to
        accelerate the table, more to stop it), so the root is unique; a travel beyond what ``lo_n`` gives returns
        ``lo_n``, one below what ``hi_n`` (at most ``k |u[0]|``) gives returns that, and so does an empty range.
        Brent's method (scipy), to 1e-3 relative (the reduced model's own error is a few per cent).
        """
        if not 0.0 < lo_n <= hi_n:
            raise ValueError(f"coulomb_of_travel: need 0 < lo_n <= hi_n, got {lo_n}, {hi_n}")
        target = abs(travel_m)
        breaking = self.force_per_volt * abs(voltages[0]) * (1.0 - 1e-9)
        hi_n = min(hi_n, breaking)
        if hi_n <= lo_n:
            return hi_n
        def excess(fc: float) -> float:
            return abs(self.with_friction(breaking, fc).profile_travel(voltages, period_s)) - target
        if excess(lo_n) <= 0.0:
            return lo_n
        if excess(hi_n) >= 0.0:
            return hi_n
        return float(brentq(excess, lo_n, hi_n, xtol=1e-3 * lo_n, rtol=1e-3, disp=False))

    def pulse_travel(self, voltage: float, duration_s: float) -> float:
        """Distance (m, signed like ``voltage``) a table at rest travels for a pulse, then 0 V until it sticks.

        Zero if the pulse cannot break the slide away (``k |u| <= fs``). During the pulse (:meth:`from_rest`)
        ``v(t) = v_inf (1 - e^{-t/tau})``, ``v_inf = (k |u| - fc) / c``, ``tau = m / c``; after it the table coasts
        under ``-fc - c v`` and stops after ``t_s = tau ln(1 + c v1 / fc)``, having covered ``tau v1 - fc t_s / c``.
        """
        x1, v1 = self.from_rest(voltage, duration_s)
        if x1 == 0.0 and v1 == 0.0:                           # no breakaway (or no pulse)
            return 0.0
        c, tau = self.damping_n_s_per_m, self.mass_kg / self.damping_n_s_per_m
        if self.coulomb_n > 0.0:
            t_s = tau * math.log1p(c * v1 / self.coulomb_n)
            x2 = tau * v1 - self.coulomb_n * t_s / c
        else:
            x2 = tau * v1
        return math.copysign(x1 + x2, voltage)

    def from_rest(self, voltage: float, duration_s: float) -> tuple[float, float]:
        """``(x1, v1)``: distance (m) and speed (m/s), both in the direction of ``voltage``, of a table at rest after
        ``duration_s`` (s) of ``voltage`` (V): ``v1 = v_inf (1 - e^{-t/tau})``, ``x1 = v_inf (t - tau (1 -
        e^{-t/tau}))``, ``v_inf = (k |u| - fc) / c`` (zero if it cannot break the slide away). Both are proportional
        to the net force ``k |u| - fc``, so ``v1 / x1`` is the model's whatever its friction."""
        drive = self.force_per_volt * abs(voltage)
        if drive <= self.static_n or duration_s <= 0.0:
            return 0.0, 0.0
        c, tau = self.damping_n_s_per_m, self.mass_kg / self.damping_n_s_per_m
        decay = -math.expm1(-duration_s / tau)            # 1 - e^{-t/tau}
        v_inf = (drive - self.coulomb_n) / c
        return v_inf * (duration_s - tau * decay), v_inf * decay

    def coulomb_of_first_period(self, voltage: float, period_s: float, travel_m: float,
                                delay_s: float = 0.0) -> float:
        """The Coulomb friction (N) for which :meth:`from_rest` of ``voltage`` travels ``|travel_m|`` (m) in
        ``T' = T - delay_s``, on a slide that broke away: ``fc = k |u| - c |x1| / (T' - tau (1 - e^{-T'/tau}))``
        (may be negative or above the drive for a measurement the model cannot explain; the caller bounds it).

        ``delay_s`` (s) is what this current-algebraic model leaves out of a start from rest: the current's lag
        ``tau_e = La / Ra`` (the force follows the voltage step about ``tau_e`` late) and the time the rising force
        takes to reach the static friction, ``tau_e ln(F / (F - fs))`` (:meth:`breakaway_delay`). Left out, they
        read a first period's travel, 5-7 % short, as a Coulomb friction 6-28 % high (the test's slides; 7 % on
        the default plant's y at 2 V)."""
        c, tau = self.damping_n_s_per_m, self.mass_kg / self.damping_n_s_per_m
        t = period_s - delay_s
        decay = -math.expm1(-t / tau)
        return self.force_per_volt * abs(voltage) - c * abs(travel_m) / (t - tau * decay)

    def breakaway_delay(self, voltage: float, current_lag_s: float, period_s: float) -> float:
        """Time (s) by which a table at rest starts late under a voltage step ``voltage`` (V), against this
        current-algebraic model: ``tau_e (1 + ln(F / (F - fs)))``, ``F = k |u|``, with the current's lag
        ``tau_e = current_lag_s`` (La / Ra); at most a quarter period (near the breakaway the log grows without
        bound: the slide barely breaks away and the travel says little)."""
        drive = self.force_per_volt * abs(voltage)
        if drive <= self.static_n:
            return 0.25 * period_s
        return min(0.25 * period_s, current_lag_s * (1.0 + math.log(drive / (drive - self.static_n))))

    def profile_travel(self, voltages, period_s: float) -> float:
        """Distance (m, signed like ``voltages[0]``) a table at rest travels under ``voltages`` (V, one per period;
        the later ones drive in the first one's direction or brake against it), then 0 V until it sticks.

        Zero if the first cannot break the slide away. Per period of drive ``F = k u sign(u[0])`` the sliding table
        follows ``v(t) = v_inf + (v0 - v_inf) e^{-t/tau}``, ``v_inf = (F - fc) / c``; where ``F < fc`` it may stop
        within the period and then stays stuck (a braking drive that would break it away backwards is taken to hold
        it: the designs here brake a table to rest, not beyond); the coast after the last period is
        :meth:`pulse_travel`'s. A constant profile travels as far as :meth:`pulse_travel` of the same length.
        """
        if not len(voltages) or self.force_per_volt * abs(voltages[0]) <= self.static_n or period_s <= 0.0:
            return 0.0
        c, tau = self.damping_n_s_per_m, self.mass_kg / self.damping_n_s_per_m
        decay = -math.expm1(-period_s / tau)
        sign = 1.0 if voltages[0] > 0 else -1.0
        v = x = 0.0
        for u in voltages:
            drive = self.force_per_volt * u * sign
            v_inf = (drive - self.coulomb_n) / c
            if v <= 0.0 and drive <= self.static_n and x > 0.0:
                continue                                        # stuck again, and this drive cannot break it away
            v_end = v_inf + (v - v_inf) * (1.0 - decay)
            if v_end < 0.0:                                     # it stops within the period
                t_s = tau * math.log((v - v_inf) / -v_inf)
                x += v_inf * t_s + (v - v_inf) * tau * -math.expm1(-t_s / tau)
                v = 0.0
                continue
            x += v_inf * period_s + (v - v_inf) * tau * decay
            v = v_end
        if v > 0.0:
            if self.coulomb_n > 0.0:
                x += tau * v - self.coulomb_n * tau * math.log1p(c * v / self.coulomb_n) / c
            else:
                x += tau * v
        return math.copysign(x, voltages[0])

    def design_pulse_profile(self, distance_m: float, u_min: float, u_max: float, sample_period_s: float,
                             max_steps: int = 4) -> list[float] | None:
        """The voltages (V, one per period) of a breakaway pulse that moves a table at rest by ``distance_m`` (m).

        :meth:`design_pulse`'s pulse; where its amplitude is held at ``u_min`` and still goes too far (a breakaway
        voltage near the saturation leaves no amplitude to spare, and one more period doubles the travel), the
        periods after the first are lowered to the voltage, found by bisection on ``[0, u_min]``, that reaches the
        distance. None if ``max_steps`` periods at ``u_max`` fall short.
        """
        pulse = self.design_pulse(distance_m, u_min, u_max, sample_period_s, max_steps)
        if pulse is None:
            return None
        steps, u = pulse
        target = abs(distance_m)
        if steps == 1 or abs(self.pulse_travel(u, steps * sample_period_s)) <= target * (1.0 + 1e-9):
            return [u] * steps
        lo, hi = bisect(lambda mid: abs(self.profile_travel([u] + [math.copysign(mid, u)] * (steps - 1),
                                                            sample_period_s)) < target, 0.0, abs(u), 50)
        return [u] + [math.copysign(0.5 * (lo + hi), u)] * (steps - 1)

    def design_pulse(self, distance_m: float, u_min: float, u_max: float, sample_period_s: float,
                     max_steps: int = 4) -> tuple[int, float] | None:
        """Breakaway pulse (steps, signed voltage) that moves a table at rest by ``distance_m`` (m), then 0 V.

        The least number of periods whose pulse at ``u_max`` reaches the distance, its amplitude found by bisection
        on ``[u_min, u_max]`` (travel grows with the amplitude). If even one period at ``u_min`` goes further, that
        pulse is returned (the smallest possible move); None if ``max_steps`` periods at ``u_max`` fall short.
        """
        target = abs(distance_m)
        d = 1.0 if distance_m >= 0 else -1.0
        if not 0.0 < u_min <= u_max:
            raise ValueError(f"design_pulse: need 0 < u_min <= u_max, got {u_min}, {u_max}")
        for steps in range(1, max_steps + 1):
            dur = steps * sample_period_s
            if self.pulse_travel(u_max, dur) < target:
                continue
            if self.pulse_travel(u_min, dur) >= target:
                return steps, d * u_min
            lo, hi = bisect(lambda mid, dur=dur: self.pulse_travel(mid, dur) < target, u_min, u_max, 50)
            return steps, d * 0.5 * (lo + hi)
        return None
