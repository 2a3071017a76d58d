"""Machine parameters: load, validate and derive the model of one table axis.

Pure core (no rclpy). Two files of this package share the format: ``config/machine.yaml``, the table the plant
simulates (:func:`load_params`), and ``config/model.yaml``, what the controllers, the estimator and the centring
believe about it (:func:`load_model`: the datasheet and the paper's values). They differ as a real table differs
from its datasheet (docs/UNCERTAINTY.md). Every value is in SI units and documented with its source.

Axis model (the paper's equations (1)-(3), states ``[gamma, omega, i]``: pinion angle (rad),
angular velocity (rad/s), armature current (A)), with the table's mass and viscous friction
reflected to the pinion (``x = r gamma``, ``p = 2 pi r``)::

    Am domega/dt = -BM omega + Kt i - r F_friction
    La di/dt     = -Ra i - Kv omega + Ka u
    Am = J_rotor + J_pinion + m p^2 / (4 pi^2),   BM = bp + b p^2 / (4 pi^2)

so that ``dx/dt = A x + B u + E f`` with ``u`` the DA voltage (V) and ``f`` an external force on the
rack (N, positive along +x), see :meth:`AxisParams.continuous_model`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

DEFAULT_PARAMS_PATH = Path(__file__).resolve().parent.parent / "config" / "machine.yaml"
DEFAULT_MODEL_PATH = DEFAULT_PARAMS_PATH.with_name("model.yaml")


class ParameterError(ValueError):
    """A machine parameter is missing, not a number, or outside its physical range."""


def _num(tree: dict, key: str, where: str, lo: float = -math.inf, hi: float = math.inf,
         lo_open: bool = False) -> float:
    if key not in tree:
        raise ParameterError(f"{where}.{key} is missing")
    value = tree[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{where}.{key} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{where}.{key} must be finite, got {value}")
    if value < lo or value > hi or (lo_open and value == lo):
        bracket = "(" if lo_open else "["
        raise ParameterError(f"{where}.{key} = {value} is outside its range {bracket}{lo}, {hi}]")
    return value


def _pair(tree: dict, key: str, where: str) -> tuple[float, float]:
    value = tree.get(key)
    if (not isinstance(value, (list, tuple)) or len(value) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
        raise ParameterError(f"{where}.{key} must be a pair [low, high] of numbers, got {value!r}")
    lo, hi = float(value[0]), float(value[1])
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ParameterError(f"{where}.{key} must satisfy low < high, got {value!r}")
    return lo, hi


def _harmonics(value: Any, where: str) -> tuple[tuple[int, float, float], ...]:
    if value is None:
        return ()
    if not isinstance(value, (list, tuple)):
        raise ParameterError(f"{where} must be a list of [order, amplitude_m, phase_rad]")
    out = []
    for i, h in enumerate(value):
        if not isinstance(h, (list, tuple)) or len(h) != 3:
            raise ParameterError(f"{where}[{i}] must be [order, amplitude_m, phase_rad], got {h!r}")
        order, amp, phase = h
        if isinstance(order, bool) or not isinstance(order, int) or order < 1:
            raise ParameterError(f"{where}[{i}] order must be an integer >= 1, got {order!r}")
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in (amp, phase)):
            raise ParameterError(f"{where}[{i}] amplitude and phase must be finite numbers")
        out.append((int(order), float(amp), float(phase)))
    return tuple(out)


@dataclass(frozen=True)
class AxisParams:
    """One table axis: DC motor, pinion and rack, slide friction, DA and travel (SI units)."""

    name: str
    resistance_ohm: float
    inductance_h: float
    torque_constant_nm_per_a: float
    back_emf_constant_v_s_per_rad: float
    rotor_inertia_kg_m2: float
    bearing_damping_n_m_s_per_rad: float
    pinion_radius_m: float
    pinion_inertia_kg_m2: float
    moving_mass_kg: float
    static_friction_n: float
    coulomb_friction_n: float
    viscous_friction_n_s_per_m: float
    amplifier_gain: float
    saturation_v: float
    da_range_v: float
    working_range_m: tuple[float, float]
    end_stops_m: tuple[float, float]

    @property
    def pitch_m(self) -> float:
        """Rack travel per pinion turn, p = 2 pi r (m)."""
        return 2.0 * math.pi * self.pinion_radius_m

    @property
    def reflected_inertia(self) -> float:
        """Am = J_rotor + J_pinion + m p^2/(4 pi^2) (kg m^2)."""
        return (self.rotor_inertia_kg_m2 + self.pinion_inertia_kg_m2
                + self.moving_mass_kg * self.pinion_radius_m ** 2)

    @property
    def reflected_damping(self) -> float:
        """BM = bp + b p^2/(4 pi^2) (N m s/rad)."""
        return self.bearing_damping_n_m_s_per_rad + self.viscous_friction_n_s_per_m * self.pinion_radius_m ** 2

    def continuous_model(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Continuous-time model ``dx/dt = A x + B u + E f``, ``y = C x``.

        States ``x = [gamma (rad), omega (rad/s), i (A)]``; input ``u`` the DA voltage (V);
        ``f`` a force on the rack (N, positive along +x, e.g. ``-fc sign(v)`` for Coulomb friction);
        output the pinion angle (rad); table position is ``r * gamma``.

        Returns ``A`` (3, 3), ``B`` (3, 1), ``E`` (3, 1), ``C`` (1, 3).
        """
        am, bm = self.reflected_inertia, self.reflected_damping
        kt, kv = self.torque_constant_nm_per_a, self.back_emf_constant_v_s_per_rad
        ra, la = self.resistance_ohm, self.inductance_h
        a = np.array([[0.0, 1.0, 0.0],
                      [0.0, -bm / am, kt / am],
                      [0.0, -kv / la, -ra / la]])
        b = np.array([[0.0], [0.0], [self.amplifier_gain / la]])
        e = np.array([[0.0], [self.pinion_radius_m / am], [0.0]])
        c = np.array([[1.0, 0.0, 0.0]])
        return a, b, e, c

    def breakaway_voltage(self) -> float:
        """Steady DA voltage whose stall torque just equals static friction: fs r Ra / (Kt Ka) (V)."""
        return (self.static_friction_n * self.pinion_radius_m * self.resistance_ohm
                / (self.torque_constant_nm_per_a * self.amplifier_gain))

    def perturbed(self, **scale: float) -> AxisParams:
        """A copy with fields multiplied by the given factors, e.g. ``perturbed(moving_mass_kg=1.2)``."""
        return replace(self, **{k: getattr(self, k) * v for k, v in scale.items()})


@dataclass(frozen=True)
class CouplingParams:
    """Coupling of the stacked stages (the lower x table carries the upper y stage)."""

    upper_stage_mass_kg: float
    orthogonality_error_rad: float
    lateral_friction_factor: float


@dataclass(frozen=True)
class PotentiometerParams:
    span_m: tuple[float, float]
    adc_bits: int
    noise_m: float
    nonlinearity_m: float

    @property
    def step_m(self) -> float:
        """ADC quantisation step over the span (m)."""
        return (self.span_m[1] - self.span_m[0]) / (2 ** self.adc_bits)


@dataclass(frozen=True)
class LvdtParams:
    resolution_m: float
    noise_m: float


@dataclass(frozen=True)
class SensorParams:
    kind: str
    potentiometer: PotentiometerParams
    lvdt: LvdtParams


@dataclass(frozen=True)
class SpindleParams:
    speed_rpm: float
    radial_error_harmonics: tuple[tuple[int, float, float], ...]

    @property
    def angular_speed(self) -> float:
        """Spindle angular speed (rad/s)."""
        return self.speed_rpm * 2.0 * math.pi / 60.0


@dataclass(frozen=True)
class PartParams:
    radius_m: float
    form_harmonics: tuple[tuple[int, float, float], ...]
    offset_m: tuple[float, float]
    orientation_rad: float


@dataclass(frozen=True)
class PickupParams:
    """Pick-up arm of the paper's eqs. (8)-(9): Ja theta'' + Ba theta' + ka theta = Fa L."""

    arm_inertia_kg_m2: float
    arm_damping_n_m_s_per_rad: float
    arm_stiffness_n_m_per_rad: float
    arm_length_m: float
    contact_force_n: float
    range_m: float
    resolution_m: float
    noise_m: float
    gain: float = 1.0      # electronics: measured deflection per true deflection (optional key, default 1)


MACHINE_KINDS = ("rotating-stylus", "rotating-table")
SENSOR_KINDS = ("lvdt", "potentiometer")


@dataclass(frozen=True)
class MachineParams:
    sample_period_s: float
    axes: dict[str, AxisParams]
    coupling: CouplingParams
    sensors: SensorParams
    spindle: SpindleParams
    machine_kind: str
    part: PartParams
    pickup: PickupParams
    source: str = field(default="", compare=False)

    def with_changes(self, **changes: Any) -> MachineParams:
        return replace(self, **changes)


def _axis(name: str, tree: dict) -> AxisParams:
    where = f"axes.{name}"
    if not isinstance(tree, dict):
        raise ParameterError(f"{where} must be a mapping")
    motor = tree.get("motor")
    if not isinstance(motor, dict):
        raise ParameterError(f"{where}.motor must be a mapping")
    mw = f"{where}.motor"
    axis = AxisParams(
        name=name,
        resistance_ohm=_num(motor, "resistance_ohm", mw, 0.0, 1e6, lo_open=True),
        inductance_h=_num(motor, "inductance_h", mw, 0.0, 10.0, lo_open=True),
        torque_constant_nm_per_a=_num(motor, "torque_constant_nm_per_a", mw, 0.0, 100.0, lo_open=True),
        back_emf_constant_v_s_per_rad=_num(motor, "back_emf_constant_v_s_per_rad", mw, 0.0, 100.0, lo_open=True),
        rotor_inertia_kg_m2=_num(motor, "rotor_inertia_kg_m2", mw, 0.0, 1.0),
        bearing_damping_n_m_s_per_rad=_num(motor, "bearing_damping_n_m_s_per_rad", mw, 0.0, 1.0),
        pinion_radius_m=_num(tree, "pinion_radius_m", where, 0.0, 0.1, lo_open=True),
        pinion_inertia_kg_m2=_num(tree, "pinion_inertia_kg_m2", where, 0.0, 1.0),
        moving_mass_kg=_num(tree, "moving_mass_kg", where, 0.0, 1000.0, lo_open=True),
        static_friction_n=_num(tree, "static_friction_n", where, 0.0, 1000.0),
        coulomb_friction_n=_num(tree, "coulomb_friction_n", where, 0.0, 1000.0),
        viscous_friction_n_s_per_m=_num(tree, "viscous_friction_n_s_per_m", where, 0.0, 1e6),
        amplifier_gain=_num(tree, "amplifier_gain", where, 0.0, 1000.0, lo_open=True),
        saturation_v=_num(tree, "saturation_v", where, 0.0, 100.0, lo_open=True),
        da_range_v=_num(tree, "da_range_v", where, 0.0, 100.0, lo_open=True),
        working_range_m=_pair(tree, "working_range_m", where),
        end_stops_m=_pair(tree, "end_stops_m", where),
    )
    if axis.coulomb_friction_n > axis.static_friction_n:
        raise ParameterError(f"{where}: coulomb_friction_n ({axis.coulomb_friction_n}) must not exceed "
                             f"static_friction_n ({axis.static_friction_n})")
    if axis.saturation_v > axis.da_range_v:
        raise ParameterError(f"{where}: saturation_v ({axis.saturation_v}) exceeds the DA range ({axis.da_range_v})")
    lo, hi = axis.working_range_m
    if not (axis.end_stops_m[0] <= lo and hi <= axis.end_stops_m[1]):
        raise ParameterError(f"{where}: working_range_m {axis.working_range_m} must lie inside end_stops_m "
                             f"{axis.end_stops_m}")
    return axis


def parse_params(tree: Any, source: str = "<dict>") -> MachineParams:
    """Validate a parameter tree (as read from the YAML file) and build :class:`MachineParams`."""
    if not isinstance(tree, dict):
        raise ParameterError(f"{source}: the parameter file must hold a mapping at the top")
    axes_tree = tree.get("axes")
    if not isinstance(axes_tree, dict) or set(axes_tree) != {"x", "y"}:
        raise ParameterError(f"{source}: axes must hold exactly the axes x and y")
    coupling = tree.get("coupling") or {}
    sensors = tree.get("sensors") or {}
    pot = sensors.get("potentiometer") or {}
    lvdt = sensors.get("lvdt") or {}
    spindle = tree.get("spindle") or {}
    part = tree.get("part") or {}
    pickup = tree.get("pickup") or {}
    kind = sensors.get("kind")
    if kind not in SENSOR_KINDS:
        raise ParameterError(f"sensors.kind must be one of {SENSOR_KINDS}, got {kind!r}")
    machine_kind = tree.get("machine_kind")
    if machine_kind not in MACHINE_KINDS:
        raise ParameterError(f"machine_kind must be one of {MACHINE_KINDS}, got {machine_kind!r}")
    bits = pot.get("adc_bits")
    if isinstance(bits, bool) or not isinstance(bits, int) or not 1 <= bits <= 32:
        raise ParameterError(f"sensors.potentiometer.adc_bits must be an integer in [1, 32], got {bits!r}")
    offset = part.get("offset_m")
    if (not isinstance(offset, (list, tuple)) or len(offset) != 2
            or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in offset)):
        raise ParameterError(f"part.offset_m must be a pair [x, y] of finite numbers, got {offset!r}")
    return MachineParams(
        sample_period_s=_num(tree, "sample_period_s", "", 1e-5, 1.0),
        axes={name: _axis(name, axes_tree[name]) for name in ("x", "y")},
        coupling=CouplingParams(
            upper_stage_mass_kg=_num(coupling, "upper_stage_mass_kg", "coupling", 0.0, 1000.0),
            orthogonality_error_rad=_num(coupling, "orthogonality_error_rad", "coupling", -0.1, 0.1),
            lateral_friction_factor=_num(coupling, "lateral_friction_factor", "coupling", 0.0, 1.0),
        ),
        sensors=SensorParams(
            kind=kind,
            potentiometer=PotentiometerParams(
                span_m=_pair(pot, "span_m", "sensors.potentiometer"),
                adc_bits=int(bits),
                noise_m=_num(pot, "noise_m", "sensors.potentiometer", 0.0, 1e-3),
                nonlinearity_m=_num(pot, "nonlinearity_m", "sensors.potentiometer", 0.0, 1e-3),
            ),
            lvdt=LvdtParams(
                resolution_m=_num(lvdt, "resolution_m", "sensors.lvdt", 0.0, 1e-3, lo_open=True),
                noise_m=_num(lvdt, "noise_m", "sensors.lvdt", 0.0, 1e-3),
            ),
        ),
        spindle=SpindleParams(
            speed_rpm=_num(spindle, "speed_rpm", "spindle", 0.0, 600.0, lo_open=True),
            radial_error_harmonics=_harmonics(spindle.get("radial_error_harmonics"), "spindle.radial_error_harmonics"),
        ),
        machine_kind=machine_kind,
        part=PartParams(
            radius_m=_num(part, "radius_m", "part", 0.0, 1.0, lo_open=True),
            form_harmonics=_harmonics(part.get("form_harmonics"), "part.form_harmonics"),
            offset_m=(float(offset[0]), float(offset[1])),
            orientation_rad=_num(part, "orientation_rad", "part", -10.0, 10.0),
        ),
        pickup=PickupParams(
            arm_inertia_kg_m2=_num(pickup, "arm_inertia_kg_m2", "pickup", 0.0, 1.0, lo_open=True),
            arm_damping_n_m_s_per_rad=_num(pickup, "arm_damping_n_m_s_per_rad", "pickup", 0.0, 10.0),
            arm_stiffness_n_m_per_rad=_num(pickup, "arm_stiffness_n_m_per_rad", "pickup", 0.0, 1e4, lo_open=True),
            arm_length_m=_num(pickup, "arm_length_m", "pickup", 0.0, 1.0, lo_open=True),
            contact_force_n=_num(pickup, "contact_force_n", "pickup", 0.0, 10.0),
            range_m=_num(pickup, "range_m", "pickup", 0.0, 0.1, lo_open=True),
            resolution_m=_num(pickup, "resolution_m", "pickup", 0.0, 1e-3, lo_open=True),
            noise_m=_num(pickup, "noise_m", "pickup", 0.0, 1e-3),
            gain=_num({"gain": 1.0, **pickup}, "gain", "pickup", 0.5, 2.0),
        ),
        source=source,
    )


def load_params(path: str | Path | None = None) -> MachineParams:
    """Read and validate a machine parameter file (default: this package's ``config/machine.yaml``).

    Raises :class:`ParameterError` naming the file and the offending key.
    """
    p = Path(path) if path else default_params_path()
    try:
        with open(p, encoding="utf-8") as f:
            tree = yaml.safe_load(f)
    except OSError as exc:
        raise ParameterError(f"cannot read the parameter file {p}: {exc.strerror}") from exc
    except yaml.YAMLError as exc:
        raise ParameterError(f"{p} is not valid YAML: {exc}") from exc
    return parse_file_tree(tree, p)


def parse_file_tree(tree: Any, path: str | Path) -> MachineParams:
    """:func:`parse_params` of a tree read from the file ``path``: every error names the file."""
    try:
        return parse_params(tree, str(path))
    except ParameterError as exc:
        raise ParameterError(f"{path}: {exc}") from exc


def load_model(path: str | Path | None = None) -> MachineParams:
    """Read and validate a model file, the nodes' belief about the table (default: ``config/model.yaml``)."""
    return load_params(path or default_model_path())


def _config_path(source: Path) -> Path:
    """A config file of this package: the source tree's copy, else the installed share/ one."""
    if source.exists():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory("micropos_plant")) / "config" / source.name
    except Exception:  # noqa: BLE001 - fall back to the source layout's path for the message
        return source


def default_params_path() -> Path:
    """The default plant: the machine the simulation runs (``config/machine.yaml``)."""
    return _config_path(DEFAULT_PARAMS_PATH)


def default_model_path() -> Path:
    """The default model: what the nodes design from (``config/model.yaml``)."""
    return _config_path(DEFAULT_MODEL_PATH)
