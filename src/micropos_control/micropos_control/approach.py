"""Approach strategies of the deadbeat law: how the table is driven towards the set-point before the capture.

:class:`~micropos_control.deadbeat_law.DeadbeatLaw` hands each step of its APPROACH phase to a strategy (after its
own checks: stuck, at rest near the set-point, moving away, inside the deadbeat capture's linear region). A
strategy sees the observer's estimate ``x = [gamma, omega, i]`` (rad, rad/s, A), the direction of the move
``d = sign(gamma* - gamma) = +-1``, the capture's target ``x_ss`` (3,), the known force ``f = -d fc`` (N) and the
bounds of the first input (a breakaway from rest), and returns one voltage (:class:`ApproachStep`). Two strategies:

**SurfaceApproach** (law ``deadbeat``, the default): a braking surface in closed form, no solver in the loop.
With the current at its algebraic value (La/Ra = 21 us << T = 1 ms) the axis is first order in the table
velocity (:class:`~micropos_control.friction_comp.SlideModel`; m kg, c N s/m, k N/V)::

    m dv/dt = k u - c v - fc sign(v)

Braking with the constant voltage ``-d Ub`` (``Ub = (1 - brake_margin) U``) and the Coulomb force, both against
the motion, a table moving towards the set-point at ``w = d v > 0`` (m/s) decelerates as ``m dw/dt = -F - c w``
with ``F = k Ub + fc`` (N), stops after ``t_s = tau ln(1 + w / v_F)`` and covers the stopping distance::

    D(w) = tau (w - v_F ln(1 + w / v_F)),      tau = m / c (s),   v_F = F / c (m/s)
    D'(w) = tau w / (v_F + w)                  (s; D convex, increasing, D(0) = D'(0) = 0; odd for w < 0)

The surface ``D(w) = e`` in the plane of the error ``e = d (x* - x)`` (m) and ``w`` is the set of states from
which that braking ends at rest on the set-point. One step ahead the model is affine in the input ``s = d u``
(V)::

    x[k+1] = Ad x + Ed f + Bd u:     e1(s) = e1_0 - b_e s,    w1(s) = w1_0 + b_w s
    b_e = r Bd[0] (m/V),   b_w = r Bd[1] (m/s/V),   e1_0, w1_0 from the rows Ad[0], Ad[1] (3,) and Ed

and ``g(s) = D(w1(s)) - e1(s)`` is increasing in ``s`` (``g' = D'(w1) b_w + b_e > 0``; convex where ``w1 >= 0``).
The law is the time-optimal bang-bang of this reduced model, switched on the sample grid:

* ``g(U) <= 0``: full drive ``s = U`` (the table can still stop in time after this step);
* ``g(-U) >= 0``: full braking ``s = -U`` (the table cannot keep to the surface: it overshoots);
* otherwise the ``s`` in ``(-U, U)`` with ``g(s) = 0``: the next state lies on the surface. Newton's step from the
  bracket's upper end, safeguarded by bisection, at most 8 evaluations of ``g`` (each a ``log1p`` and a few
  products); Newton converges monotonically on the convex part.

On the surface the answer is ``s = -Ub`` (to the current's 21 us lag: a ZOH-held constant input is exact for the
reduced model), so the first switching step carries the intermediate input of the discrete optimum and the
later ones track the braking curve, correcting what the model got wrong with the headroom ``U - Ub`` (the brake
margin, 50% by default: a plant 20% heavier and weaker than its model still stops in time). The error falls
with the velocity; the law hands over to the deadbeat capture as soon as its 3-step sequence fits the
saturation. With a precise sensor the law gives the surface the measured speed, and the surface brakes on the
share of the model's braking force the table has shown in this approach (:class:`BrakingAuthority`): a table
heavier, weaker or freer than its model, which decelerates less for the same voltage, is braked earlier and harder
before the margin runs out. Every quantity the loop needs (the rows above, ``tau``, ``v_F``) is computed at
construction from the model, the saturation and the margin (cached per parameter set); a step costs a few
microseconds of Python. Cost against optimality: braking at ``Ub`` instead of ``U`` (the LP bound brakes at
``U``), about 5% of a 5 mm move at 2.5 V.

**LpApproach** (law ``deadbeat_lp``, the reference): the receding-horizon minimum-time plan of
:class:`~micropos_control.min_time.HorizonPlanner`, a linear program (HiGHS) on every step: the least N for which
inputs exist that take the model from ``x`` to ``x_ss`` in N steps with ``|u[0]| <= U``,
``|u[j]| <= (1 - plan_margin) U``, braking inputs ``-d u[j] <= (1 - brake_margin) U`` (j >= 1) and no velocity
reversal; among those the one with the most headroom. The next step plans again with N - 1 steps (N - 2 when
the plan has headroom; the least feasible N if N - 1 fails). 2 to 10 ms of compute a step: a reference, not a
loop for a 1 ms period.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from micropos_control.discretise import DiscreteAxisModel, discretise
from micropos_control.friction_comp import SlideModel
from micropos_control.min_time import HorizonPlanner
from micropos_plant.params import AxisParams

APPROACHES = ("surface", "lp")
#: evaluations of g in the surface's safeguarded Newton iteration
_SURFACE_ITERATIONS = 8
_MESSAGES = {why: f"braking surface: {why}" for why in
             ("full drive", "full braking: beyond the braking surface", "on the braking surface")}


@dataclass(frozen=True)
class ApproachStep:
    """One approach step: ``voltage`` (V, within the first-input bounds), ``steps`` (the plan's or the estimate's
    steps to the set-point, None when unknown), ``message``, ``tail`` (the plan's later inputs (V), when known)."""

    voltage: float
    steps: int | None
    message: str
    tail: np.ndarray | None = None


class ApproachStrategy(ABC):
    """How the deadbeat law drives the table towards the set-point outside the capture's linear region."""

    name: str = ""

    def reset(self) -> None:
        """Forget what the strategy remembers of the current move (a new set-point, a settle, a fault)."""
        return None

    @abstractmethod
    def step(self, x: np.ndarray, d: float, x_ss: np.ndarray, f: float, first: tuple[float, float],
             error_m: float, moving: bool, authority: float = 1.0) -> ApproachStep | None:
        """The voltage of this step from the estimate ``x`` (3,), or None when the strategy finds no move.

        ``d`` +1/-1 the direction of the move, ``x_ss`` (3,) the capture's target, ``f`` (N) the known force,
        ``first`` (lo, hi) the bounds of this input (V), ``error_m`` = x* - r gamma (m), ``moving`` the observer's
        verdict, ``authority`` the share of the model's braking the table has shown (1: as the model; the surface
        uses it, the LP plans on the model).
        """


# ------------------------------------------------------------------------------------------------ surface
@dataclass(frozen=True)
class SurfaceConstants:
    """What :class:`SurfaceApproach` evaluates, precomputed (SI units; see the module docstring).

    ``row_e`` (3,) m per state unit and ``row_w`` (3,) m/s per state unit: ``r Ad[0]``, ``r Ad[1]``;
    ``b_e`` (m/V), ``b_w`` (m/s/V): ``r Bd[0]``, ``r Bd[1]``; ``f_e`` (m/N), ``f_w`` (m/s/N): ``r Ed[0]``,
    ``r Ed[1]``; ``tau`` (s), ``v_f`` (m/s) of ``D``; ``u_max`` = U and ``u_brake`` = Ub (V); ``r`` (m);
    ``sample_period_s`` T (s).
    """

    row_e: tuple[float, float, float]
    row_w: tuple[float, float, float]
    b_e: float
    b_w: float
    f_e: float
    f_w: float
    tau: float
    v_f: float
    u_max: float
    u_brake: float
    r: float
    sample_period_s: float


def surface_constants_for(model: DiscreteAxisModel, slide: SlideModel, saturation_v: float, brake_margin: float,
                          friction_compensation: bool) -> SurfaceConstants:
    """The :class:`SurfaceConstants` of a discrete model, its slide model, the saturation U (V) and the margin."""
    if not 0.0 <= brake_margin < 1.0:
        raise ValueError(f"brake_margin must be in [0, 1), got {brake_margin}")
    if not (math.isfinite(saturation_v) and saturation_v > 0.0):
        raise ValueError(f"saturation_v must be positive, got {saturation_v}")
    r = model.pinion_radius_m
    u_brake = (1.0 - brake_margin) * saturation_v
    force = slide.force_per_volt * u_brake + (slide.coulomb_n if friction_compensation else 0.0)
    c = slide.damping_n_s_per_m
    if not (force > 0.0 and c > 0.0 and slide.mass_kg > 0.0):
        raise ValueError(f"braking surface: need a positive braking force and damping, got F = {force} N, "
                         f"c = {c} N s/m")
    return SurfaceConstants(
        row_e=tuple(float(v) for v in r * model.ad[0]), row_w=tuple(float(v) for v in r * model.ad[1]),
        b_e=float(r * model.bd[0, 0]), b_w=float(r * model.bd[1, 0]),
        f_e=float(r * model.ed[0, 0]), f_w=float(r * model.ed[1, 0]),
        tau=slide.mass_kg / c, v_f=force / c, u_max=float(saturation_v), u_brake=u_brake, r=r,
        sample_period_s=model.sample_period_s)


@lru_cache(maxsize=64)
def surface_constants(axis: AxisParams, sample_period_s: float, saturation_v: float, brake_margin: float,
                      friction_compensation: bool) -> SurfaceConstants:
    """:func:`surface_constants_for` of one axis' parameters, cached per parameter set, period, U and margin."""
    return surface_constants_for(discretise(axis, sample_period_s), SlideModel.from_axis(axis), saturation_v,
                                 brake_margin, friction_compensation)


def stopping_distance(w: float, tau: float, v_f: float) -> tuple[float, float]:
    """``(D(w), D'(w))`` of the module docstring: braking distance (m) from the speed ``w`` (m/s) and its slope (s).

    Odd in ``w`` (a table moving away is as far "behind" as it would run on); a series for ``|w| << v_F``, where
    ``q - ln(1 + q)`` loses its digits.
    """
    a = abs(w)
    q = a / v_f
    if q < 1e-3:
        dist = tau * v_f * q * q * (0.5 - q * (1.0 / 3.0 - 0.25 * q))
    else:
        dist = tau * (a - v_f * math.log1p(q))
    slope = tau * a / (v_f + a)
    return (dist if w >= 0.0 else -dist), slope


class SurfaceApproach(ApproachStrategy):
    """Bang-bang on the braking surface ``D(w) = e`` (module docstring); evaluated in closed form every step."""

    name = "surface"

    def __init__(self, constants: SurfaceConstants):
        self.k = constants

    def g(self, s: float, e0: float, w0: float, v_f: float | None = None) -> tuple[float, float]:
        """``(g(s), g'(s))`` for the one-step prediction ``e1 = e0 - b_e s``, ``w1 = w0 + b_w s`` (m, m/s, V), on
        the braking curve of ``v_f`` (m/s; default the model's ``v_F``)."""
        k = self.k
        dist, slope = stopping_distance(w0 + k.b_w * s, k.tau, k.v_f if v_f is None else v_f)
        return dist - (e0 - k.b_e * s), slope * k.b_w + k.b_e

    def predicted(self, x: np.ndarray, d: float, gamma_ref: float, f: float) -> tuple[float, float]:
        """``(e1_0, w1_0)``: error (m) and speed towards the set-point (m/s) after one step at 0 V."""
        k = self.k
        x0, x1, x2 = float(x[0]), float(x[1]), float(x[2])
        pos = k.row_e[0] * x0 + k.row_e[1] * x1 + k.row_e[2] * x2 + k.f_e * f
        vel = k.row_w[0] * x0 + k.row_w[1] * x1 + k.row_w[2] * x2 + k.f_w * f
        return d * (k.r * gamma_ref - pos), d * vel

    def solve(self, e0: float, w0: float, lo: float, hi: float, authority: float = 1.0) -> tuple[float, str]:
        """The input ``s = d u`` in ``[lo, hi]`` (V) of the surface law for the prediction ``(e0, w0)``; and why.
        ``authority`` scales the braking force ``F`` of the surface (``v_F``): the share of the model's braking the
        table showed (:class:`BrakingAuthority`)."""
        v_f = self.k.v_f * authority
        g_hi, dg_hi = self.g(hi, e0, w0, v_f)
        if g_hi <= 0.0:
            return hi, "full drive"
        g_lo, _ = self.g(lo, e0, w0, v_f)
        if g_lo >= 0.0:
            return lo, "full braking: beyond the braking surface"
        # safeguarded Newton from the upper end of the bracket [lo, hi], g(lo) < 0 < g(hi)
        s, g_s, dg_s = hi, g_hi, dg_hi
        for _ in range(_SURFACE_ITERATIONS):
            nxt = s - g_s / dg_s if dg_s > 0.0 else 0.5 * (lo + hi)
            if not lo < nxt < hi:
                nxt = 0.5 * (lo + hi)
            if abs(nxt - s) <= 1e-9 * self.k.u_max:
                s = nxt
                break
            s = nxt
            g_s, dg_s = self.g(s, e0, w0, v_f)
            if g_s > 0.0:
                hi = s
            else:
                lo = s
        return s, "on the braking surface"

    def steps_to_go(self, e0: float, w0: float, authority: float = 1.0) -> int | None:
        """Steps to the set-point from the state after this step, ``(e0, w0)`` (m, m/s), braking on the surface:
        the braking time in periods, this step and the 3-step capture (None when ``w0 <= 0``: not on its way)."""
        k = self.k
        if w0 <= 0.0:
            return None
        t_stop = k.tau * math.log1p(w0 / (k.v_f * authority))
        return int(math.ceil(t_stop / k.sample_period_s)) + 4

    def step(self, x, d, x_ss, f, first, error_m, moving, authority=1.0):
        e0, w0 = self.predicted(x, d, float(x_ss[0]), f)
        lo, hi = (first[0], first[1]) if d > 0 else (-first[1], -first[0])
        s, why = self.solve(e0, w0, lo, hi, authority)
        steps = self.steps_to_go(e0 - self.k.b_e * s, w0 + self.k.b_w * s, authority) if s < hi else None
        return ApproachStep(d * s, steps, _MESSAGES[why])


class BrakingAuthority:
    """The share of the model's braking the table shows, measured over an approach's braking steps.

    The surface brakes on the model's force ``F = k Ub + fc``; a table heavier, weaker or freer than its model
    decelerates less for the same voltage, and the closed loop notices only once the margin ``U - Ub`` is spent.
    Each step the law gives the measured speed towards the set-point ``w[k]`` (m/s: the backward difference of the
    measurements, :class:`~micropos_control.deadbeat_law.DeadbeatLaw`) and the state and input it applied; the
    model's one-step prediction of that speed is ``w^[k] = d (r Ad[1] x[k-1] + r Ed[1] f + r Bd[1] u[k-1])``. Over
    the steps whose last two inputs both braked (the backward difference, exact under a constant deceleration, then
    spans braking but for the first of its three samples) and where the model predicted a deceleration, with the
    older steps weighted down by ``lambda = FORGET`` a step::

        M <- lambda M + (w[k] - w[k-1]),   P <- lambda P + (w^[k] - w[k-1]),   rho = M / P in [RHO_MIN, 1]

    once ``P`` reaches ``-MIN_PREDICTED_M_S`` (1 until then). The surface then brakes on ``rho F``
    (:meth:`SurfaceApproach.solve`): earlier and harder, never later than on the model's. The share is not one
    number over a braking: friction is a larger part of the braking at a lower voltage, so on a table freer than its
    model it falls as the braking voltage does, and the forgetting follows it (with lambda = 1, the share measured
    at full braking, the test table of 15 % more mass, 5 % less drive and 0.55 x friction overshot its 1 mm move by
    1.02 um; with 0.8, by 0.60 um). A table that brakes better than its model keeps 1 (that costs time, never an
    overshoot). Where only the inertia differs, every acceleration is the model's times the ratio of the inertias,
    and so is rho (tests/test_control_laws.py).
    """

    RHO_MIN = 0.3
    FORGET = 0.8
    MIN_PREDICTED_M_S = 1e-3

    def __init__(self, constants: SurfaceConstants):
        self.k = constants
        self.reset()

    def reset(self) -> None:
        """A new approach: nothing measured."""
        self._measured = 0.0
        self._predicted = 0.0
        self._last: tuple[float, float] | None = None
        self._braking = 0

    @property
    def value(self) -> float:
        """rho (dimensionless, in [RHO_MIN, 1])."""
        if self._predicted > -self.MIN_PREDICTED_M_S:
            return 1.0
        return min(1.0, max(self.RHO_MIN, self._measured / self._predicted))

    def observe(self, w: float) -> None:
        """The measured speed towards the set-point now (m/s), against the prediction of the last step."""
        if self._last is not None and self._braking >= 2:
            w_prev, w_hat = self._last
            predicted = w_hat - w_prev
            if predicted < 0.0:
                self._predicted = self.FORGET * self._predicted + predicted
                self._measured = self.FORGET * self._measured + w - w_prev

    def applied(self, x: np.ndarray, d: float, f: float, u: float, w: float) -> None:
        """This step's state (3,; its speed the measured ``w`` m/s), direction, known force (N) and input (V)."""
        k = self.k
        x0, x1, x2 = float(x[0]), float(x[1]), float(x[2])
        w_hat = d * (k.row_w[0] * x0 + k.row_w[1] * x1 + k.row_w[2] * x2 + k.f_w * f + k.b_w * u)
        self._last = (w, w_hat)
        self._braking = self._braking + 1 if d * u < 0.0 else 0


# ------------------------------------------------------------------------------------------------ LP
class LpApproach(ApproachStrategy):
    """Receding-horizon LP minimum-time plan (module docstring): HiGHS on every step, the reference strategy."""

    name = "lp"

    def __init__(self, model: DiscreteAxisModel, slide: SlideModel, saturation_v: float, sample_period_s: float,
                 plan_margin: float, brake_margin: float, friction_compensation: bool, max_plan_steps: int):
        self.model = model
        self.slide = slide
        self.saturation_v = saturation_v
        self.sample_period_s = sample_period_s
        self.plan_margin = plan_margin
        self.brake_margin = brake_margin
        self.friction_compensation = friction_compensation
        self.planner = HorizonPlanner(model, max_plan_steps)
        self._horizon: int | None = None

    def reset(self) -> None:
        self._horizon = None

    def _horizon_cap(self, x: np.ndarray, error_m: float) -> int:
        """Generous upper bound on the plan length from a bang-bang estimate of the reduced model (steps)."""
        s = self.slide
        u_plan = (1.0 - self.plan_margin) * self.saturation_v
        acc = (s.force_per_volt * u_plan - s.coulomb_n) / s.mass_kg
        if acc <= 0.0:
            return self.planner.max_steps
        v = abs(float(x[1])) * self.model.pinion_radius_m
        t = 2.0 * math.sqrt(abs(error_m) / acc) + v / acc
        return int(2 * math.ceil(t / self.sample_period_s) + 40)

    def _plan_move(self, x: np.ndarray, d: float, x_ss: np.ndarray, f: float, first: tuple[float, float],
                   cap: int) -> tuple[int, np.ndarray] | None:
        """Receding-horizon plan: N-1 steps after a plan of N (N-2 when that one has headroom), else the least N."""
        u_plan = (1.0 - self.plan_margin) * self.saturation_v
        brake = (1.0 - self.brake_margin) * self.saturation_v
        direction = int(d) if self.friction_compensation else 0
        lower = 1
        if self._horizon is not None and self._horizon > 1:
            n = self._horizon - 1
            sol = self.planner.feasible_inputs(x, x_ss, n, u_plan, f, direction, first, min_peak=True,
                                               brake_max=brake)
            if sol is not None:
                if n > 1 and np.max(np.abs(sol[1:])) < 0.97 * min(u_plan, brake):
                    shorter = self.planner.feasible_inputs(x, x_ss, n - 1, u_plan, f, direction, first,
                                                           min_peak=True, brake_max=brake)
                    if shorter is not None:
                        return n - 1, shorter
                return n, sol
            lower = self._horizon
        found = self.planner.min_steps(x, x_ss, u_plan, f, direction, first, lower=lower, upper=max(cap, lower),
                                       brake_max=brake)
        if found is None and lower > 1:
            found = self.planner.min_steps(x, x_ss, u_plan, f, direction, first, lower=1, upper=cap,
                                           brake_max=brake)
        if found is None and direction != 0:
            # no plan without a reversal (too fast to stop in time): allow one, friction model approximate
            found = self.planner.min_steps(x, x_ss, u_plan, f, 0, first, lower=1, upper=cap)
        return found

    def step(self, x, d, x_ss, f, first, error_m, moving, authority=1.0):
        found = self._plan_move(x, d, x_ss, f, first, self._horizon_cap(x, error_m))
        if found is None:
            self._horizon = None
            return None
        steps, inputs = found
        self._horizon = steps
        return ApproachStep(float(inputs[0]), steps, f"plan: {steps} steps to the set-point",
                            np.asarray(inputs[1:], dtype=float))
