"""Identification of one table axis from its identification manoeuvre: what position data can tell.

Pure core (no rclpy). Input: the axis' DA commands ``u[k]`` (V, held over ``[t_k, t_k+1)``) and sensor readings
``y[k]`` (m, at ``t_k``) of the manoeuvre of :mod:`micropos_control.excitation` (from a bag or a simulation), and a
model axis (the machine.yaml format) whose motor and drive values are held fixed.

What position data can identify. With the current at its algebraic value (``La/Ra`` = 21 us, far below ``T``)
the slide obeys, sliding in direction ``s`` (``v`` the table speed, m/s)::

    M v' = G u - B v - fc_s s,     G = Kt Ka / (Ra r),   M = m + (J_rotor + J_pinion) / r^2,
                                   B = b + bp / r^2 + Kt Kv / (Ra r^2)

and stays stuck while ``|G u| <= fs_s``. Dividing by ``G``: the data fix ``M/G``, ``B/G``, ``fc_s/G`` and ``fs_s/G``
and nothing else; a table twice as heavy with a motor twice as strong moves the same. So the motor, amplifier and
pinion values (:data:`HELD_FIXED`) are held at the model's (datasheet) values, and the fit gives, per axis, in the
machine.yaml names: ``moving_mass_kg``, ``viscous_friction_n_s_per_m``, and the static and Coulomb friction of each
direction (``static_friction_positive_n``, ..., and their means ``static_friction_n``, ``coulomb_friction_n``). If
the held values are wrong by a factor, so is the force scale of the identified ones, and the model they make
still moves as the table does (:func:`equivalent_values` gives the values that would be exact).

The fit:

* **pushes** (each from rest, to rest): an output-error fit of ``(m, b, fc+, fc-)`` and each push's start
  position. Each push is simulated from rest with the recorded voltages by the exact stick-slip integrator
  :class:`micropos_plant.axis.Axis` (the model's motor values, the fitted slide values), and
  ``sum (y_sim[k] - y[k])^2`` over every step of every push, the 50 readings of the rest before it and the rest
  after it is minimised (``scipy.optimize.least_squares``, relative parameters, finite-difference Jacobian; the
  start positions, on which the motion does not depend, in closed form: variable projection);
* **ramps** (``u`` rising by a constant step until the slide moves): the breakaway step ``j`` is the one whose
  simulated motion fits the readings best; ``fs`` lies in ``(G u[j-1], G u[j]]``; every ``j`` that a likelihood-ratio
  test at 95 % does not reject widens that interval, whose middle is the value and half-width the ci95;
* the two alternate twice (the pushes' breakaway timing depends on ``fs`` by microseconds).

ci95 of the push parameters: ``1.96 sqrt(diag(C))``, ``C = s^2 (J^T J)^-1 c + g g^T u_tau^2``: ``s^2`` the
residual variance, ``c = 1 + 2 sum_{l<=20} rho_l`` (at least 1) the residuals' correlation, and a type-B term for the
one held value whose error does not merely rescale the forces, the electrical time constant ``La/Ra``: ``g`` the fit's
sensitivity to its logarithm, ``u_tau`` its standard uncertainty (ELECTRICAL_TAU_TOLERANCE, uniform). It counts
neither a force-scale error of the held values nor an error of ``La`` beyond that range.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import least_squares

from micropos_control.friction_comp import SlideModel
from micropos_plant.axis import Axis
from micropos_plant.params import AxisParams

#: model values that position data cannot separate from the identified ones: held at the model's
HELD_FIXED = ("resistance_ohm", "inductance_h", "torque_constant_nm_per_a", "back_emf_constant_v_s_per_rad",
              "rotor_inertia_kg_m2", "bearing_damping_n_m_s_per_rad", "pinion_radius_m", "pinion_inertia_kg_m2",
              "amplifier_gain")
#: what the fit gives per axis, in the machine.yaml names (the per-direction frictions are ours)
IDENTIFIED = ("moving_mass_kg", "viscous_friction_n_s_per_m", "static_friction_n", "coulomb_friction_n",
              "static_friction_positive_n", "static_friction_negative_n", "coulomb_friction_positive_n",
              "coulomb_friction_negative_n")

MAX_REST_AFTER = 400             # steps of the rest after a motion that its fit includes
REST_BEFORE = 50                 # readings before a motion averaged for its start position
MIN_REST_STEPS = 100             # a motion is a run of non-zero commands after at least this many zero ones
TAU_STEP = 0.01                  # relative change of La/Ra for the sensitivity of the fit to it
#: the held electrical time constant La/Ra is taken as known to +-18 %: the armature resistance's +-15 % range of
#: docs/UNCERTAINTY.md makes it 0.87-1.18 of the datasheet's (La's own tolerance is not counted)
ELECTRICAL_TAU_TOLERANCE = 0.18
LAGS = 20                        # residual autocorrelation lags counted in the ci95
BREAKAWAY_SEARCH_PAST = 10      # ramp steps walked past the best-fitting breakaway step
CHI2_1_95 = 3.841                # chi-square(1) 95 % point, for the breakaway step's likelihood-ratio test


class IdentificationError(ValueError):
    """The data hold no identification manoeuvre, or too little of it to fit."""


@dataclass(frozen=True)
class Estimate:
    """An identified value and the half-width of its 95 % confidence interval (same unit)."""

    value: float
    ci95: float


@dataclass(frozen=True)
class Motion:
    """Steps ``[start, end)`` of one motion: ``start`` its first non-zero command, ``drive_end`` the first zero one
    after it, ``end`` where the next motion's REST_BEFORE readings begin, or MAX_REST_AFTER steps into the rest
    after it; ``kind`` 'ramp' or 'push'; ``direction`` +1 / -1."""

    start: int
    drive_end: int
    end: int
    kind: str
    direction: int


@dataclass(frozen=True)
class AxisIdentification:
    """What :func:`identify_axis` found for one axis (SI units)."""

    axis: str
    values: dict[str, Estimate]
    held_fixed: dict[str, float]
    fit_rms_m: float
    samples: int
    motions: list[Motion] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {name: {"value": e.value, "ci95": e.ci95} for name, e in self.values.items()}


#: the identified values a model file takes (the per-direction frictions are reported, their means written)
MODEL_KEYS = ("moving_mass_kg", "viscous_friction_n_s_per_m", "static_friction_n", "coulomb_friction_n")


def identified_model_tree(model_tree: dict, values: dict[str, dict[str, float]]) -> dict:
    """A copy of ``model_tree`` (the machine.yaml format) with each axis' identified values of :data:`MODEL_KEYS`
    (``values``: ``{axis: {name: value}}``)."""
    tree = copy.deepcopy(model_tree)
    for a, axis_values in values.items():
        for key in MODEL_KEYS:
            tree["axes"][a][key] = float(axis_values[key])
    return tree


def equivalent_values(plant_axis: AxisParams, model_axis: AxisParams) -> dict[str, float]:
    """The slide values that give ``model_axis`` (its held values) the voltage-to-motion map of ``plant_axis``.

    Same ``M/G``, ``B/G``, ``fc/G``, ``fs/G`` (module docstring); equal to the plant's own values when the held
    values agree. Keys: ``moving_mass_kg``, ``viscous_friction_n_s_per_m``, ``static_friction_n``,
    ``coulomb_friction_n``.
    """
    plant, model = SlideModel.from_axis(plant_axis), SlideModel.from_axis(model_axis)
    scale = model.force_per_volt / plant.force_per_volt
    # M = m + (J_rotor + J_pinion) / r^2 and B = b + (the rest of the damping): m and b shift M and B one for one
    mass = model_axis.moving_mass_kg + scale * plant.mass_kg - model.mass_kg
    b = model_axis.viscous_friction_n_s_per_m + scale * plant.damping_n_s_per_m - model.damping_n_s_per_m
    return {"moving_mass_kg": mass, "viscous_friction_n_s_per_m": b,
            "static_friction_n": scale * plant_axis.static_friction_n,
            "coulomb_friction_n": scale * plant_axis.coulomb_friction_n}


def find_motions(voltages: np.ndarray) -> list[Motion]:
    """The ramps and pushes in a command sequence (module docstring): runs of non-zero commands after a rest.

    A ramp starts below 0.1 V and rises in magnitude by equal steps, one sign throughout; any other run is a push
    (its push voltage then its braking voltage), its direction that of its first command.
    """
    u = np.asarray(voltages, dtype=float)
    nonzero = u != 0.0
    starts = []
    zeros = MIN_REST_STEPS
    for k, on in enumerate(nonzero):
        if on and zeros >= MIN_REST_STEPS:
            starts.append(k)
        zeros = 0 if on else zeros + 1
    motions = []
    for n, start in enumerate(starts):
        end = starts[n + 1] if n + 1 < len(starts) else len(u)
        run_end = start
        while run_end < end and nonzero[run_end]:
            run_end += 1
        # the rest after it, up to the readings that start the next motion (they are that one's rest before)
        end = min(end - REST_BEFORE if n + 1 < len(starts) else end, run_end + MAX_REST_AFTER)
        run = u[start:run_end]
        s = 1 if run[0] > 0 else -1
        steps = np.diff(np.abs(run))
        is_ramp = (abs(run[0]) < 0.1 and np.all(np.sign(run) == s) and len(run) > 2
                   and np.allclose(steps, steps[0], rtol=1e-6, atol=1e-12) and steps[0] > 0)
        motions.append(Motion(start, run_end, end, "ramp" if is_ramp else "push", s))
    return motions


def _simulate(axis: AxisParams, sample_period_s: float, start_m: float, voltages: np.ndarray,
              current_a: float = 0.0) -> np.ndarray:
    """Positions (m) at the steps after each command of ``voltages``, from rest (stuck) at ``start_m`` with the
    armature current ``current_a`` (A)."""
    a = Axis(axis, sample_period_s, initial_position_m=start_m)
    if current_a:
        a.set_state((start_m / axis.pinion_radius_m, 0.0, current_a), 0)
    out = np.empty(len(voltages))
    for k, u in enumerate(voltages):
        a.step(float(u))
        out[k] = a.position
    return out


def _start_position(y: np.ndarray, motion: Motion) -> float:
    return float(np.mean(y[max(motion.start - REST_BEFORE + 1, 0):motion.start + 1]))


def _slide(model: AxisParams, mass: float, b: float, fs: float, fc: float) -> AxisParams:
    return replace(model, moving_mass_kg=mass, viscous_friction_n_s_per_m=b, static_friction_n=max(fs, fc),
                   coulomb_friction_n=fc)


def identify_axis(axis_name: str, voltages, measured, model_axis: AxisParams,
                  sample_period_s: float) -> AxisIdentification:
    """Fit one axis (module docstring). ``voltages``, ``measured`` (N,): step k's command and reading.

    Raises :class:`IdentificationError` if the data lack a ramp or two pushes in either direction, or are not
    finite.
    """
    u = np.asarray(voltages, dtype=float)
    y = np.asarray(measured, dtype=float)
    if u.shape != y.shape or u.ndim != 1:
        raise IdentificationError(f"axis {axis_name}: {u.shape} commands against {y.shape} readings")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise IdentificationError(f"axis {axis_name}: the commands or readings are not all finite")
    motions = find_motions(u)
    ramps = {s: [m for m in motions if m.kind == "ramp" and m.direction == s] for s in (1, -1)}
    pushes = [m for m in motions if m.kind == "push"]
    for s in (1, -1):
        side = "+" if s > 0 else "-"
        if not ramps[s]:
            raise IdentificationError(f"axis {axis_name}: no breakaway ramp towards {side}{axis_name}: not an "
                                      "identification manoeuvre (run identify), or cut short")
        if sum(m.direction == s for m in pushes) < 2:
            raise IdentificationError(f"axis {axis_name}: fewer than two pushes towards {side}{axis_name}: the "
                                      "manoeuvre was cut short")
        if ramps[s][0].start < REST_BEFORE:
            raise IdentificationError(f"axis {axis_name}: the data start too late, inside the manoeuvre")
    T = float(sample_period_s)
    g = SlideModel.from_axis(model_axis).force_per_volt
    starts = {m: _start_position(y, m) for m in motions}
    # first guesses: the model's slide; a ramp's static friction from its last command
    fs = {s: g * abs(u[ramps[s][0].drive_end - 1]) for s in (1, -1)}
    theta0 = _first_guess(u, y, pushes, model_axis, T, min(fs.values()))
    scale = theta0.copy()

    def push_residuals(x: np.ndarray, held: AxisParams) -> np.ndarray:
        """Simulated minus measured positions over every push, from its rest before to the next motion, ``x`` the
        slide values relative to their first guesses. Each push's start is also free: the motion does not depend
        on where it starts, so its best offset is the mean residual of the push, taken out here (variable
        projection: the Jacobian of these residuals gives the slide values' covariance with the offsets free)."""
        mass, b, fc_pos, fc_neg = x * scale
        out = []
        for m in pushes:
            fc = fc_pos if m.direction > 0 else fc_neg
            axis = _slide(held, mass, b, fs[m.direction], fc)
            start = starts[m]
            seg = np.concatenate([start - y[m.start - REST_BEFORE + 1:m.start + 1],
                                  _simulate(axis, T, start, u[m.start:m.end - 1]) - y[m.start + 1:m.end]])
            out.append(seg - seg.mean())
        return np.concatenate(out)

    n_slide = 4
    x0 = np.ones(n_slide)
    fs_ci = {1: math.nan, -1: math.nan}
    for _ in range(2):
        fit = least_squares(lambda x: push_residuals(x, model_axis), x0, diff_step=1e-7, xtol=1e-12, ftol=1e-12,
                            gtol=1e-12, bounds=(np.full(n_slide, 0.05), np.full(n_slide, 20.0)))
        x0 = fit.x
        mass, b, fc_pos, fc_neg = x0 * scale
        for s in (1, -1):
            fc = fc_pos if s > 0 else fc_neg
            fs[s], fs_ci[s] = _breakaway(ramps[s][0], u, y, starts[ramps[s][0]], model_axis, T, mass, b, fc, g)
    residuals = push_residuals(x0, model_axis)
    jac = fit.jac
    n, p = residuals.size, n_slide + len(pushes)       # the offsets took one degree of freedom each
    s2 = float(residuals @ residuals) / max(n - p, 1)
    jinv = np.linalg.pinv(jac)
    cov = s2 * (jinv @ jinv.T) * _correlation_factor(residuals)
    # type B: the held electrical time constant La/Ra, uncertain by +-ELECTRICAL_TAU_TOLERANCE (uniform)
    slower = replace(model_axis, inductance_h=model_axis.inductance_h * (1.0 + TAU_STEP))
    d_theta = -jinv @ ((push_residuals(x0, slower) - residuals) / TAU_STEP)
    u_tau = ELECTRICAL_TAU_TOLERANCE / math.sqrt(3.0)
    cov = cov + np.outer(d_theta, d_theta) * u_tau ** 2
    sd = np.sqrt(np.diag(cov))[:n_slide] * scale
    ci = 1.96 * sd
    mass, b, fc_pos, fc_neg = x0 * scale
    fc_mean_ci = 1.96 * 0.5 * math.sqrt(max(sd[2] ** 2 + sd[3] ** 2 + 2.0 * cov[2, 3] * scale[2] * scale[3], 0.0))
    values = {
        "moving_mass_kg": Estimate(float(mass), float(ci[0])),
        "viscous_friction_n_s_per_m": Estimate(float(b), float(ci[1])),
        # each direction's breakaway lies in an interval for certain: the mean's bound is the mean half-width
        "static_friction_n": Estimate(0.5 * (fs[1] + fs[-1]), 0.5 * (fs_ci[1] + fs_ci[-1])),
        "coulomb_friction_n": Estimate(0.5 * float(fc_pos + fc_neg), float(fc_mean_ci)),
        "static_friction_positive_n": Estimate(fs[1], fs_ci[1]),
        "static_friction_negative_n": Estimate(fs[-1], fs_ci[-1]),
        "coulomb_friction_positive_n": Estimate(float(fc_pos), float(ci[2])),
        "coulomb_friction_negative_n": Estimate(float(fc_neg), float(ci[3])),
    }
    held = {name: float(getattr(model_axis, name)) for name in HELD_FIXED}
    return AxisIdentification(axis=axis_name, values=values, held_fixed=held,
                              fit_rms_m=float(math.sqrt(np.mean(residuals ** 2))), samples=int(n),
                              motions=motions)


def _first_guess(u: np.ndarray, y: np.ndarray, pushes: list[Motion], model_axis: AxisParams, T: float,
                 fs_min: float) -> np.ndarray:
    """``(m, b, fc+, fc-)`` from a linear least-squares fit of ``M a + B v + fc_s s = G u`` to finite differences
    of the readings while sliding (away from voltage changes), mapped through the held values; the model's slide
    where the regression is unusable. Only a starting point for the output-error fit."""
    rows, rhs = [], []
    slide = SlideModel.from_axis(model_axis)
    g = slide.force_per_volt
    for m in pushes:
        for k in range(m.start + 3, m.end - 3):
            if u[k] == 0.0 or np.any(u[k - 2:k + 2] != u[k]):
                continue
            v = (y[k + 1] - y[k - 1]) / (2.0 * T)
            if abs(v) < 1e-3:
                continue
            a = (y[k + 1] - 2.0 * y[k] + y[k - 1]) / T ** 2
            s = 1.0 if v > 0 else -1.0
            rows.append([a, v, s if s > 0 else 0.0, s if s < 0 else 0.0])
            rhs.append(g * u[k])
    fallback = np.array([model_axis.moving_mass_kg, model_axis.viscous_friction_n_s_per_m,
                         model_axis.coulomb_friction_n, model_axis.coulomb_friction_n])
    fallback[2:] = np.minimum(fallback[2:], 0.95 * fs_min)
    if len(rows) < 20:
        return fallback
    (big_m, big_b, fc_pos, fc_neg), *_ = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)
    # m and b shift M and B one for one (as in equivalent_values)
    mass = model_axis.moving_mass_kg + big_m - slide.mass_kg
    b = model_axis.viscous_friction_n_s_per_m + big_b - slide.damping_n_s_per_m
    guess = np.array([mass, b, fc_pos, fc_neg])
    ok = np.isfinite(guess) & (guess > 0.1 * fallback) & (guess < 10.0 * fallback)
    return np.where(ok, guess, fallback)


def _breakaway(ramp: Motion, u: np.ndarray, y: np.ndarray, start_m: float, model_axis: AxisParams, T: float,
               mass: float, b: float, fc: float, g: float) -> tuple[float, float]:
    """Static friction (N) and its ci95 from one ramp: the breakaway step by best fit (module docstring).

    For a breakaway in step ``j`` the slide rests at ``start_m`` up to step ``j`` and is simulated from there (stuck,
    with the current that ``u[j-1]`` holds: the electrical transient of the last 2.5 mV step has died out). The
    candidates are walked back from the ramp's last step until BREAKAWAY_SEARCH_PAST of them fit worse than the
    best one.
    """
    top = ramp.drive_end
    rest_sq = np.concatenate([[0.0], np.cumsum((start_m - y[ramp.start + 1:ramp.end]) ** 2)])
    sse: dict[int, float] = {}
    best = None
    for j in range(top - 1, ramp.start, -1):
        fs = g * 0.5 * (abs(u[j - 1]) + abs(u[j]))
        sim = _simulate(_slide(model_axis, mass, b, fs, min(fc, 0.999 * fs)), T, start_m, u[j:ramp.end - 1],
                        model_axis.amplifier_gain * u[j - 1] / model_axis.resistance_ohm)
        sse[j] = float(rest_sq[j - ramp.start] + np.sum((sim - y[j + 1:ramp.end]) ** 2))
        if best is None or sse[j] < sse[best]:
            best = j
        elif j < best - BREAKAWAY_SEARCH_PAST:
            break
    sigma2 = max(sse[best] / max(ramp.end - ramp.start - 2, 1), 1e-30)
    admitted = [j for j, v in sse.items() if v - sse[best] <= CHI2_1_95 * sigma2]
    lo = g * abs(u[min(admitted) - 1])
    hi = g * abs(u[max(admitted)])
    return 0.5 * (lo + hi), 0.5 * (hi - lo)


def _correlation_factor(residuals: np.ndarray) -> float:
    """``1 + 2 sum rho_l`` over lags 1..LAGS of the residuals (at least 1): correlated noise carries less."""
    r = residuals - residuals.mean()
    denom = float(r @ r)
    if denom <= 0.0:
        return 1.0
    rho = [float(r[:-lag] @ r[lag:]) / denom for lag in range(1, LAGS + 1)]
    return max(1.0, 1.0 + 2.0 * sum(rho))
