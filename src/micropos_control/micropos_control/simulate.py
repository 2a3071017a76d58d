"""Closed-loop pure simulation of the paper's manoeuvre: one axis controller against the plant core's Machine.

Lock-step, as the ROS graph runs it: at ``t_k`` the machine is sampled, the controller turns the axis' sensor
reading into a voltage, the machine steps one period with that voltage on the axis and 0 V on the other one::

    s_k = machine.sample();  out = controller.update(s_k.<axis>_measured);  machine.step(u_x, u_y)

The controller designs from ``params`` (its model); the machine may run other parameters (``plant_params``, the
robustness study). The run stops once the true position has stayed within the settling band for ``hold_s``
(then ``final_error_m`` is the error 1 s after settling) or at ``max_duration_s``. Figures: :func:`~micropos_control.
metrics.step_metrics`, with the LP minimum-time bound of the move (linear model, the model's Coulomb friction).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from micropos_control.discretise import discretise
from micropos_control.excitation import MAX_STEPS
from micropos_control.interface import AxisController
from micropos_control.laws import make_controller, sensor_options
from micropos_control.metrics import step_metrics
from micropos_control.min_time import min_time_bound
from micropos_plant.machine import Machine
from micropos_plant.params import MachineParams


@dataclass(frozen=True)
class StepRun:
    """Record of one simulated step (arrays (N,), SI units) and its figures.

    ``times`` t_k (s); ``positions`` true position of the driven axis (m); ``measured`` its sensor reading (m);
    ``voltages`` applied (V); ``requested`` the law's unsaturated request (V); ``modes`` controller modes (int);
    ``other_positions`` the other axis' true position (m); ``metrics`` the dict of :func:`step_metrics`;
    ``compute_ns`` (N,) int64: the wall time of each ``controller.update`` (ns, ``time.perf_counter_ns``: the
    observer's and the law's work of that step).
    """

    axis: str
    law: str
    sensor: str
    saturation_v: float
    target_m: float
    times: np.ndarray
    positions: np.ndarray
    measured: np.ndarray
    voltages: np.ndarray
    requested: np.ndarray
    modes: np.ndarray
    other_positions: np.ndarray
    metrics: dict
    controller: AxisController
    compute_ns: np.ndarray | None = None


def with_sensor(params: MachineParams, sensor: str) -> MachineParams:
    """``params`` with the table sensors of kind ``sensor`` ('lvdt' or 'potentiometer')."""
    kind = "potentiometer" if sensor in ("pot", "potentiometer") else sensor
    if kind not in ("lvdt", "potentiometer"):
        raise ValueError(f"unknown sensor {sensor!r}; expected 'lvdt' or 'potentiometer'")
    return params.with_changes(sensors=replace(params.sensors, kind=kind))


def simulate_step(params: MachineParams, law: str = "deadbeat", axis: str = "x", from_m: float = 0.005,
                  to_m: float = 0.0, saturation_v: float = 2.5, sensor: str = "lvdt", *,
                  plant_params: MachineParams | None = None, friction_compensation: bool = True, seed: int = 0,
                  band_m: float = 1e-6, hold_s: float = 1.0, max_duration_s: float = 3.0,
                  min_time_bound_s: float | None = None, **law_options) -> StepRun:
    """Simulate the step ``from_m -> to_m`` of ``axis`` under ``law`` (see the module docstring).

    ``min_time_bound_s``: the bound to report (computed from ``params`` when None). Raises ValueError for an unknown
    axis, law or sensor or positions outside the working range.
    """
    if axis not in ("x", "y"):
        raise ValueError(f"axis must be 'x' or 'y', got {axis!r}")
    other = "y" if axis == "x" else "x"
    model_axis = params.axes[axis]
    lo, hi = model_axis.working_range_m
    for name, v in (("from_m", from_m), ("to_m", to_m)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
            raise ValueError(f"{name} = {v!r} must be inside the working range [{lo}, {hi}] m")
    plant = with_sensor(plant_params if plant_params is not None else params, sensor)
    other_axis = plant.axes[other]
    start = {axis: float(from_m), other: 0.5 * sum(other_axis.working_range_m)}
    machine = Machine(plant, seed, initial_position_m=(start["x"], start["y"]))
    options = {**sensor_options(plant, plant.sensors.kind), **law_options}
    ctrl = make_controller(law, model_axis, params.sample_period_s, saturation_v, friction_compensation,
                           **options)
    ctrl.set_reference(float(to_m))
    if min_time_bound_s is None and to_m != from_m:
        min_time_bound_s = min_time_bound(discretise(model_axis, params.sample_period_s), to_m - from_m,
                                          saturation_v, model_axis.coulomb_friction_n).time_s
    n_max = int(round(max_duration_s / params.sample_period_s)) + 1
    hold_steps = int(math.ceil(hold_s / params.sample_period_s))
    times, pos, meas, volts, req, modes, oth = ([] for _ in range(7))
    compute = np.zeros(n_max, dtype=np.int64)
    clock = time.perf_counter_ns
    inside = 0
    for k in range(n_max):
        s = machine.sample()
        x_true = s.x_position if axis == "x" else s.y_position
        y_meas = s.x_measured if axis == "x" else s.y_measured
        t0 = clock()
        out = ctrl.update(y_meas)
        compute[k] = clock() - t0
        u = out.voltage_applied
        times.append(s.time)
        pos.append(x_true)
        meas.append(y_meas)
        volts.append(u)
        req.append(out.voltage_unsaturated)
        modes.append(int(out.mode))
        oth.append(s.y_position if axis == "x" else s.x_position)
        inside = inside + 1 if abs(x_true - to_m) <= band_m else 0
        if inside > hold_steps:
            break
        if axis == "x":
            machine.step(u, 0.0)
        else:
            machine.step(0.0, u)
    arr = {k: np.asarray(v, dtype=float) for k, v in
           (("t", times), ("x", pos), ("m", meas), ("u", volts), ("r", req), ("o", oth))}
    metrics = step_metrics(arr["t"], arr["x"], arr["u"], float(to_m), saturation_v, arr["o"],
                           min_time_bound_s=min_time_bound_s, band_m=band_m, hold_s=hold_s)
    return StepRun(axis=axis, law=law, sensor=plant.sensors.kind, saturation_v=float(saturation_v),
                   target_m=float(to_m), times=arr["t"], positions=arr["x"], measured=arr["m"], voltages=arr["u"],
                   requested=arr["r"], modes=np.asarray(modes, dtype=int), other_positions=arr["o"],
                   metrics=metrics, controller=ctrl, compute_ns=compute[:len(times)].copy())


@dataclass(frozen=True)
class ExcitationRun:
    """One axis' identification manoeuvre (:mod:`micropos_control.excitation`), simulated: what a bag holds of it.

    ``voltages`` (N,) the command of step k (V, held over ``[t_k, t_k+1)``); ``measured`` (N,) the sensor reading
    at ``t_k`` (m); ``positions`` (N,) the true position (m); ``modes`` (N,) the controller's mode (int);
    ``messages`` (N,) its message per step; ``controller`` the programme (its breakaway voltages, ``done``,
    ``failed``).
    """

    axis: str
    voltages: np.ndarray
    measured: np.ndarray
    positions: np.ndarray
    modes: np.ndarray
    messages: list[str]
    controller: AxisController


def simulate_excitation(params: MachineParams, axis: str = "x", *, plant_params: MachineParams | None = None,
                        saturation_v: float = 2.5, sensor: str = "lvdt", seed: int = 0,
                        start_m: float | None = None) -> ExcitationRun:
    """Run law ``identify`` on ``axis`` around mid-travel, the other axis at 0 V, until it is done or has failed.

    ``params`` is the model the programme knows (its sensor, its travel); ``plant_params`` the simulated table
    (default ``params``); ``start_m`` where the axis starts (default mid-travel, the manoeuvre's centre).
    """
    if axis not in ("x", "y"):
        raise ValueError(f"axis must be 'x' or 'y', got {axis!r}")
    plant = with_sensor(plant_params if plant_params is not None else params, sensor)
    model_axis = params.axes[axis]
    centre = 0.5 * sum(model_axis.working_range_m)
    start = {"x": 0.5 * sum(plant.axes["x"].working_range_m), "y": 0.5 * sum(plant.axes["y"].working_range_m)}
    if start_m is not None:
        start[axis] = float(start_m)
    machine = Machine(plant, seed, initial_position_m=(start["x"], start["y"]))
    ctrl = make_controller("identify", model_axis, params.sample_period_s, saturation_v,
                           **sensor_options(plant, plant.sensors.kind))
    ctrl.set_reference(centre)
    volts, meas, pos, modes, messages = [], [], [], [], []
    for _ in range(MAX_STEPS + 10):
        s = machine.sample()
        y_meas = s.x_measured if axis == "x" else s.y_measured
        out = ctrl.update(y_meas)
        modes.append(int(out.mode))
        messages.append(out.message)
        volts.append(out.voltage_applied)
        meas.append(y_meas)
        pos.append(s.x_position if axis == "x" else s.y_position)
        if ctrl.done or ctrl.failed:
            break
        if axis == "x":
            machine.step(out.voltage_applied, 0.0)
        else:
            machine.step(0.0, out.voltage_applied)
    return ExcitationRun(axis=axis, voltages=np.asarray(volts), measured=np.asarray(meas),
                         positions=np.asarray(pos), modes=np.asarray(modes, dtype=int), messages=messages,
                         controller=ctrl)
