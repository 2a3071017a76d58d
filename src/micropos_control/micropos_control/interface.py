"""The interface every axis control law implements, and what it returns once per feedback sample.

A controller is called once per sample period ``T`` with the measured table position ``y[k]`` (m) and returns
the DA voltage ``u[k]`` (V) to hold over ``[kT, (k+1)T)``. Every law shares the deadbeat observer of
:mod:`micropos_control.observer` (fed with the *applied*, saturated voltage) and the guarantees of this base
class:

* ``|voltage_applied| <= saturation`` always: the law's request is clipped last and asserted;
* a NaN, infinite or out-of-working-range set-point raises :class:`SetpointError` (a ValueError) and changes
  nothing; so does a non-finite or physically impossible measurement (:class:`MeasurementError`);
* :meth:`AxisController.fault` commands 0 V (FAULT) and makes the observer restart from the next measurement.

Modes are the integers of ``micropos_msgs/ControllerState``: IDLE=0, APPROACH=1, CAPTURE=2, HOLD=3,
BREAKAWAY=4, FAULT=5. Units: SI; observer states ``[gamma (rad), omega (rad/s), i (A)]``, position = r gamma.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from micropos_control.deadbeat import deadbeat_design
from micropos_control.discretise import discretise
from micropos_control.friction_comp import FrictionModel
from micropos_control.observer import DeadbeatObserver, KalmanObserver, estimate_noise_std
from micropos_plant.params import AxisParams

# how far beyond the end stops a measurement may read before it is taken as malformed (m)
MEASUREMENT_MARGIN_M = 1e-3
OBSERVER_KINDS = ("auto", "deadbeat", "kalman")
# sensor 1-sigma (m) above which 'auto' chooses the Kalman gain (the potentiometer; not the LVDT)
NOISY_SENSOR_SIGMA_M = 1e-7


class Mode(IntEnum):
    """Controller modes, numbered as ``micropos_msgs/ControllerState.MODE_*``."""

    IDLE = 0
    APPROACH = 1
    CAPTURE = 2
    HOLD = 3
    BREAKAWAY = 4
    FAULT = 5


class SetpointError(ValueError):
    """A set-point is not a finite number inside the axis' working range."""


class MeasurementError(ValueError):
    """A measured position is not a finite number within the axis' physical travel."""


@dataclass(frozen=True)
class ControlOutput:
    """What a controller did at one step (SI units).

    ``voltage_applied`` (V, |.| <= ``saturation``), ``voltage_unsaturated`` (V, the law's request),
    ``estimate`` (3,) observer state used for this step, ``estimated_position`` = r gamma^ (m),
    ``error`` = reference - estimated_position (m, 0 without a reference), ``mode`` (:class:`Mode`),
    ``message`` (reason for the mode, '' when none), ``reference`` (m, NaN without one),
    ``measured_position`` (m), ``saturation`` (V).
    """

    voltage_applied: float
    voltage_unsaturated: float
    estimate: np.ndarray
    estimated_position: float
    error: float
    mode: Mode
    message: str
    reference: float
    measured_position: float
    saturation: float


@dataclass(frozen=True)
class LawCommand:
    """A law's request for one step: voltage (V, before saturation), mode and message."""

    voltage: float
    mode: Mode
    message: str = ""


def _finite_number(value, what: str, error: type[ValueError]) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise error(f"{what} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise error(f"{what} must be finite, got {value}")
    return value


def effective_sensor_sigma(noise_m: float, resolution_m: float) -> float:
    """1-sigma measurement error (m) of a sensor with white noise and a uniform quantiser: sqrt(s^2 + q^2/12)."""
    return math.sqrt(noise_m ** 2 + resolution_m ** 2 / 12.0)


class AxisController(ABC):
    """Base of the control laws: validation, observer, saturation, modes (see the module docstring).

    ``axis`` gives the working range and DA range; ``model_params`` (default ``axis``) is what the law designs
    from and may differ from the plant (robustness). ``saturation_v`` in (0, da_range_v]. ``sensor_noise_m`` and
    ``sensor_resolution_m`` describe the position sensor (defaults: the LVDT class, 5 nm, 10 nm). ``observer``:
    ``'deadbeat'`` (gain of the deadbeat design, in ``observer_form``), ``'kalman'`` (steady-state Kalman gain for
    the sensor's noise, current form) or ``'auto'`` (Kalman when the sensor's 1-sigma exceeds 0.1 um).
    """

    law: str = ""
    uses_friction_in_observer: bool = True

    def __init__(self, axis: AxisParams, sample_period_s: float, saturation_v: float,
                 friction_compensation: bool = True, model_params: AxisParams | None = None,
                 observer_form: str = "current", sensor_noise_m: float = 5e-9, sensor_resolution_m: float = 1e-8,
                 observer: str = "auto"):
        sample_period_s = _finite_number(sample_period_s, "sample_period_s", ValueError)
        if sample_period_s <= 0.0:
            raise ValueError(f"sample_period_s must be positive, got {sample_period_s}")
        saturation_v = _finite_number(saturation_v, "saturation_v", ValueError)
        if not 0.0 < saturation_v <= axis.da_range_v:
            raise ValueError(f"saturation_v = {saturation_v} V must be in (0, {axis.da_range_v}] (the DA range)")
        for name, raw in (("sensor_noise_m", sensor_noise_m), ("sensor_resolution_m", sensor_resolution_m)):
            if _finite_number(raw, name, ValueError) < 0.0:
                raise ValueError(f"{name} must be >= 0, got {raw}")
        self.axis = axis
        self.model_params = model_params if model_params is not None else axis
        self.sample_period_s = sample_period_s
        self.saturation_v = saturation_v
        self.friction_compensation = bool(friction_compensation)
        self.model = discretise(self.model_params, sample_period_s)
        self.design = deadbeat_design(self.model)
        self.friction = FrictionModel.from_axis(self.model_params)
        self.sensor_sigma_m = effective_sensor_sigma(float(sensor_noise_m), float(sensor_resolution_m))
        if observer not in OBSERVER_KINDS:
            raise ValueError(f"observer must be one of {OBSERVER_KINDS}, got {observer!r}")
        if observer == "auto":
            observer = "kalman" if self.sensor_sigma_m > NOISY_SENSOR_SIGMA_M else "deadbeat"
        self.observer_kind = observer
        if observer == "kalman":
            self.observer = KalmanObserver(self.model, max(self.sensor_sigma_m, 1e-12))
        else:
            self.observer = DeadbeatObserver(self.model, observer_form)
        # velocity below which the estimate counts as "at rest": 4 sigma of the observer's velocity noise
        sigma = max(self.sensor_sigma_m, 1e-12)
        sigma_v = float(estimate_noise_std(self.observer, sigma)[1]) * self.model.pinion_radius_m
        self.velocity_threshold_m_s = max(2e-5, 4.0 * sigma_v)
        self._reference: float | None = None

    # ----------------------------------------------------------------------------------------------- public
    @property
    def reference(self) -> float | None:
        """Set-point in force (m), or None before the first one."""
        return self._reference

    def check_reference(self, position_m: float) -> float:
        """The set-point (m) as a float if it is a finite number inside the working range; else
        :class:`SetpointError`. Changes nothing (a set-point for a later step is checked when it comes)."""
        value = _finite_number(position_m, "set-point", SetpointError)
        lo, hi = self.axis.working_range_m
        if not lo <= value <= hi:
            raise SetpointError(f"set-point {value} m is outside the working range [{lo}, {hi}] m of axis "
                                f"{self.axis.name}")
        return value

    def set_reference(self, position_m: float) -> None:
        """Accept a new set-point (m) at any time; raises :class:`SetpointError` and keeps the old one if bad."""
        value = self.check_reference(position_m)
        old = self._reference
        self._reference = value
        try:
            self._on_new_reference()
        except SetpointError:
            self._reference = old      # a law that refuses the set-point (its hook raises) keeps the old one too
            raise

    def update(self, measured_position_m: float) -> ControlOutput:
        """One control step for the measurement of this period; returns the voltage to apply and the state."""
        meas = _finite_number(measured_position_m, "measured position", MeasurementError)
        lo, hi = self.axis.end_stops_m
        if not lo - MEASUREMENT_MARGIN_M <= meas <= hi + MEASUREMENT_MARGIN_M:
            raise MeasurementError(f"measured position {meas} m is outside the physical travel [{lo}, {hi}] m "
                                   f"(+-{MEASUREMENT_MARGIN_M} m) of axis {self.axis.name}")
        r = self.model.pinion_radius_m
        x_hat = self.observer.correct(meas / r)
        if self._reference is None:
            cmd = LawCommand(0.0, Mode.IDLE, "no set-point yet")
        else:
            try:
                cmd = self._compute(x_hat, meas)
            except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
                # the step must still end with a safe, observer-consistent command
                self._on_fault()
                cmd = LawCommand(0.0, Mode.FAULT, f"law {self.law} failed: {exc}; 0 V")
        u_req = float(cmd.voltage)
        mode, message = cmd.mode, cmd.message
        if not math.isfinite(u_req):
            u_req, mode, message = 0.0, Mode.FAULT, f"law {self.law} produced a non-finite voltage; 0 V"
        u_app = min(max(u_req, -self.saturation_v), self.saturation_v)
        assert abs(u_app) <= self.saturation_v
        u_obs = self._observer_input(u_req, u_app)
        self.observer.predict(u_obs, self._observer_force(x_hat, u_obs))
        pos_hat = r * float(x_hat[0])
        ref = math.nan if self._reference is None else self._reference
        return ControlOutput(voltage_applied=u_app, voltage_unsaturated=u_req, estimate=x_hat,
                             estimated_position=pos_hat, error=0.0 if self._reference is None else ref - pos_hat,
                             mode=mode, message=message, reference=ref, measured_position=meas,
                             saturation=self.saturation_v)

    def fault(self, message: str = "fault") -> ControlOutput:
        """Command 0 V in FAULT (e.g. stale feedback); the observer restarts from the next measurement."""
        self.observer.reset()
        self._on_fault()
        ref = math.nan if self._reference is None else self._reference
        return ControlOutput(voltage_applied=0.0, voltage_unsaturated=0.0, estimate=np.full(3, math.nan),
                             estimated_position=math.nan, error=math.nan, mode=Mode.FAULT, message=message,
                             reference=ref, measured_position=math.nan, saturation=self.saturation_v)

    def reset(self) -> None:
        """Back to the state after construction: no set-point, observer empty, law state cleared."""
        self._reference = None
        self.observer.reset()
        self._reset_law()

    # ----------------------------------------------------------------------------------------------- hooks
    @abstractmethod
    def _compute(self, x_hat: np.ndarray, measured_position_m: float) -> LawCommand:
        """The law: the voltage request for this step from the estimate (3,) and the measurement (m)."""

    def _on_new_reference(self) -> None:
        """Called after a set-point passed the range check (default: nothing to do); a law may still refuse it by
        raising :class:`SetpointError` before changing its state, and the old set-point is kept."""
        return None

    def _on_fault(self) -> None:
        """Called when the controller is forced to 0 V by a fault."""
        self._reset_law()

    def _reset_law(self) -> None:
        """Clear the law's internal state (default: it has none)."""
        return None

    def _observer_input(self, u_requested: float, u_applied: float) -> float:
        """Voltage the observer is told was applied: the applied one (no windup); a law may override."""
        return u_applied

    def _observer_force(self, x_hat: np.ndarray, u_applied: float) -> float:
        """Known rack force (N) fed to the observer over the next period (stop-aware Karnopp friction)."""
        if not self.uses_friction_in_observer:
            return 0.0
        m = self.model
        omega = float(x_hat[1])
        omega_free = m.velocity_next(x_hat.tolist(), u_applied)
        drive = self.friction.drive_force(u_applied, omega)
        return self.friction.step_force(omega, omega_free, float(m.ed[1, 0]), drive,
                                        self.velocity_threshold_m_s / m.pinion_radius_m)
