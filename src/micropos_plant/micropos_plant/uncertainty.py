"""How far a built table may lie from its model: the uncertainty ranges, and a plant drawn from them.

Pure core (no rclpy). A model file (the machine.yaml format) says what the nodes believe; a real table differs
from it by amounts whose ranges are in :data:`RANGES` (their reasons: docs/UNCERTAINTY.md). :func:`draw_plant`
draws one table from a model, reproducibly from a seed::

    scale      value = model value * f,          f ~ U[lo, hi]
    log-scale  value = model value * f,          ln f ~ U[ln lo, ln hi]   (factors like x0.5-2)
    offset     value = model value + d,          d ~ U[lo, hi]
    ratio      value = f * (drawn value of `of`), f ~ U[lo, hi]          (the Coulomb/static friction ratio)

Draws are independent per axis, in the order of :data:`RANGES` (x before y), from
``numpy.random.default_rng(seed)``. Tied values follow the drawn one: the back-EMF constant equals the torque
constant (SI), the arm damping scales with the arm resonance (same damping ratio), the mass the lower slide
carries (``coupling.upper_stage_mass_kg``) changes by as much as the upper table's mass.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from micropos_plant.params import parse_params

AXES = ("x", "y")


@dataclass(frozen=True)
class Range:
    """One uncertain value: its key path (``{axis}`` for both axes), how it is drawn, its bounds."""

    path: str
    kind: str            # scale | log-scale | offset | ratio
    lo: float
    hi: float
    of: str = ""         # ratio: the path of the drawn value it multiplies

    def paths(self) -> list[str]:
        return [self.path.format(axis=a) for a in AXES] if "{axis}" in self.path else [self.path]


RANGES: tuple[Range, ...] = (
    Range("axes.{axis}.moving_mass_kg", "scale", 0.7, 1.3),
    Range("axes.{axis}.static_friction_n", "log-scale", 0.5, 2.0),
    Range("axes.{axis}.coulomb_friction_n", "ratio", 0.6, 0.9, of="axes.{axis}.static_friction_n"),
    Range("axes.{axis}.viscous_friction_n_s_per_m", "log-scale", 0.5, 2.0),
    Range("axes.{axis}.amplifier_gain", "scale", 0.9, 1.1),
    Range("axes.{axis}.motor.torque_constant_nm_per_a", "scale", 0.9, 1.1),
    Range("axes.{axis}.motor.resistance_ohm", "scale", 0.85, 1.15),
    Range("coupling.orthogonality_error_rad", "offset", -3e-4, 3e-4),
    Range("part.radius_m", "offset", -1e-3, 1e-3),
    Range("pickup.gain", "scale", 0.98, 1.02),
    Range("pickup.arm_resonance", "scale", 0.8, 1.2),   # drawn as the arm stiffness, ka * f^2
)


def _get(tree: dict, path: str):
    node = tree
    for key in path.split("."):
        node = node[key]
    return node


def _set(tree: dict, path: str, value: float) -> None:
    *head, last = path.split(".")
    node = tree
    for key in head:
        node = node[key]
    node[last] = value


def draw_plant(model_tree: dict, seed: int) -> tuple[dict, dict[str, float]]:
    """A table drawn around ``model_tree`` (a parsed machine.yaml tree): ``(plant tree, {path: drawn value})``.

    The model tree is not changed. Raises ValueError for a seed outside [0, 2^31) or a tree without the keys of
    :data:`RANGES`; the drawn tree is validated as a machine file (ParameterError, a ValueError, if not).
    """
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**31:
        raise ValueError(f"plant perturbation seed must be an integer in [0, 2^31), got {seed!r}")
    rng = np.random.default_rng(seed)
    model_tree = copy.deepcopy(model_tree)
    if isinstance(model_tree.get("pickup"), dict):
        model_tree["pickup"].setdefault("gain", 1.0)   # optional key: its default
    tree = copy.deepcopy(model_tree)
    drawn: dict[str, float] = {}
    for r in RANGES:
        for axis_index, path in enumerate(r.paths()):
            u = float(rng.uniform(0.0, 1.0))
            if r.kind == "log-scale":
                f = math.exp(math.log(r.lo) + u * (math.log(r.hi) - math.log(r.lo)))
            else:
                f = r.lo + u * (r.hi - r.lo)
            try:
                if path == "pickup.arm_resonance":
                    _scale_arm_resonance(tree, model_tree, f)
                    drawn[path] = f
                    continue
                if r.kind == "ratio":
                    of = r.of.format(axis=AXES[axis_index]) if "{axis}" in r.of else r.of
                    value = f * float(_get(tree, of))
                elif r.kind == "offset":
                    value = float(_get(model_tree, path)) + f
                else:
                    value = float(_get(model_tree, path)) * f
            except (KeyError, TypeError, ValueError, AttributeError) as exc:
                raise ValueError(f"the model has no value {path} to draw around") from exc
            _set(tree, path, value)
            drawn[path] = value
    for axis in AXES:
        motor = tree["axes"][axis]["motor"]
        motor["back_emf_constant_v_s_per_rad"] = motor["torque_constant_nm_per_a"]
    upper_model = float(model_tree["axes"]["y"]["moving_mass_kg"])
    tree["coupling"]["upper_stage_mass_kg"] = (float(model_tree["coupling"]["upper_stage_mass_kg"])
                                               + float(tree["axes"]["y"]["moving_mass_kg"]) - upper_model)
    parse_params(tree, f"a plant drawn with seed {seed}")
    return tree, drawn


def _scale_arm_resonance(tree: dict, model_tree: dict, f: float) -> None:
    """The arm's resonance times ``f``: stiffness times f^2, damping times f (the same damping ratio)."""
    arm = model_tree["pickup"]
    tree["pickup"]["arm_stiffness_n_m_per_rad"] = float(arm["arm_stiffness_n_m_per_rad"]) * f * f
    tree["pickup"]["arm_damping_n_m_s_per_rad"] = float(arm["arm_damping_n_m_s_per_rad"]) * f

