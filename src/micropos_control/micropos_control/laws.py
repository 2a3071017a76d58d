"""Build a control law by name: the entry point the deadbeat node and the simulations share.

``make_controller(law, axis_params, sample_period_s, saturation_v, friction_compensation, model_params, **options)``
returns an :class:`~micropos_control.interface.AxisController`; ``law`` is one of :data:`LAWS`:

* ``deadbeat`` (default): :class:`~micropos_control.deadbeat_law.DeadbeatLaw`, the project's law (closed-form
  braking-surface approach, :class:`~micropos_control.approach.SurfaceApproach`; microseconds a step);
* ``deadbeat_lp``: :class:`~micropos_control.deadbeat_law.DeadbeatLpLaw`, the same law with the receding-horizon
  LP approach (:class:`~micropos_control.approach.LpApproach`; milliseconds a step): the reference;
* ``classic``: :class:`~micropos_control.classic.ClassicDeadbeat`, the paper's scheme as written;
* ``pid``: :class:`~micropos_control.pid.PidLaw`, control_toolbox form;
* ``ptos``: :class:`~micropos_control.ptos.PtosLaw`, Workman's proximate time-optimal servo;
* ``identify``: :class:`~micropos_control.excitation.ExcitationProgram`, not a servo: the identification
  manoeuvre around its set-point (ramps and pushes, open loop), then 0 V.

``options`` are passed to the law (e.g. ``sensor_noise_m``, ``sensor_resolution_m``, law tuning);
:func:`sensor_options` gives the sensor ones from a machine parameter file.
"""

from __future__ import annotations

from micropos_control.classic import ClassicDeadbeat
from micropos_control.deadbeat_law import DeadbeatLaw, DeadbeatLpLaw
from micropos_control.excitation import ExcitationProgram
from micropos_control.interface import AxisController
from micropos_control.pid import PidLaw
from micropos_control.ptos import PtosLaw
from micropos_plant.params import AxisParams, MachineParams

LAWS = ("deadbeat", "deadbeat_lp", "classic", "pid", "ptos", "identify")
_CLASSES = {"deadbeat": DeadbeatLaw, "deadbeat_lp": DeadbeatLpLaw, "classic": ClassicDeadbeat, "pid": PidLaw,
            "ptos": PtosLaw, "identify": ExcitationProgram}
SENSORS = ("lvdt", "potentiometer")


def make_controller(law: str, axis_params: AxisParams, sample_period_s: float, saturation_v: float,
                    friction_compensation: bool = True, model_params: AxisParams | None = None,
                    **options) -> AxisController:
    """The controller of one axis for ``law`` (see the module docstring).

    ``axis_params`` gives the travel and DA range; ``model_params`` (default ``axis_params``) is what the law
    designs from. Raises ValueError for an unknown law or a bad argument.
    """
    cls = _CLASSES.get(law)
    if cls is None:
        raise ValueError(f"unknown control law {law!r}; expected one of {', '.join(LAWS)}")
    if not isinstance(axis_params, AxisParams):
        raise ValueError(f"axis_params must be AxisParams, got {type(axis_params).__name__}")
    if model_params is not None and not isinstance(model_params, AxisParams):
        raise ValueError(f"model_params must be AxisParams or None, got {type(model_params).__name__}")
    return cls(axis_params, sample_period_s, saturation_v, friction_compensation, model_params, **options)


def sensor_options(params: MachineParams, kind: str | None = None) -> dict[str, float]:
    """``{'sensor_noise_m', 'sensor_resolution_m'}`` of the sensor ``kind`` (default: the file's) for a law."""
    kind = params.sensors.kind if kind is None else kind
    if kind == "lvdt":
        s = params.sensors.lvdt
        return {"sensor_noise_m": s.noise_m, "sensor_resolution_m": s.resolution_m}
    if kind in ("potentiometer", "pot"):
        s = params.sensors.potentiometer
        return {"sensor_noise_m": s.noise_m, "sensor_resolution_m": s.step_m}
    raise ValueError(f"unknown sensor kind {kind!r}; expected one of {', '.join(SENSORS)}")
