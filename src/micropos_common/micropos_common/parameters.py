"""Parameter declaration with descriptors and ranges, so that rclpy itself refuses bad values.

Numbers get a ``FloatingPointRange`` / ``IntegerRange`` (rclpy rejects out-of-range values at
declaration from overrides and at run time from ``set_parameters``); strings with a fixed set of
choices get a validator registered as an on-set-parameters callback *before* the declaration, so
the declaration from an override is checked too.
"""

from __future__ import annotations

from collections.abc import Iterable

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter


class ParameterSet:
    """Declares a node's parameters and enforces choices for string parameters.

    Usage::

        p = ParameterSet(node)
        p.float("saturation_v", 2.5, 0.1, 2.84, "DA saturation (V)")
        p.choice("law", "deadbeat", ("deadbeat", "classic", "pid", "ptos"), "control law")
        value = p.value("law")
    """

    def __init__(self, node: Node):
        self._node = node
        self._choices: dict[str, tuple[str, ...]] = {}
        self._read_only: set[str] = set()
        node.add_on_set_parameters_callback(self._validate)

    def _validate(self, params) -> SetParametersResult:
        for param in params:
            choices = self._choices.get(param.name)
            if choices is not None and param.value not in choices:
                return SetParametersResult(
                    successful=False,
                    reason=f"parameter '{param.name}' = {param.value!r} is not one of {', '.join(choices)}")
        return SetParametersResult(successful=True)

    def float(self, name: str, default: float, lo: float, hi: float, description: str,
              read_only: bool = False) -> float:
        desc = ParameterDescriptor(
            name=name, type=ParameterType.PARAMETER_DOUBLE, description=description, read_only=read_only,
            floating_point_range=[FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)],
            additional_constraints=f"{lo} <= {name} <= {hi}")
        return self._node.declare_parameter(name, float(default), desc).value

    def int(self, name: str, default: int, lo: int, hi: int, description: str, read_only: bool = False) -> int:
        desc = ParameterDescriptor(
            name=name, type=ParameterType.PARAMETER_INTEGER, description=description, read_only=read_only,
            integer_range=[IntegerRange(from_value=int(lo), to_value=int(hi), step=1)],
            additional_constraints=f"{lo} <= {name} <= {hi}")
        return self._node.declare_parameter(name, int(default), desc).value

    def bool(self, name: str, default: bool, description: str, read_only: bool = False) -> bool:
        desc = ParameterDescriptor(name=name, type=ParameterType.PARAMETER_BOOL, description=description,
                                   read_only=read_only)
        return self._node.declare_parameter(name, bool(default), desc).value

    def string(self, name: str, default: str, description: str, read_only: bool = False) -> str:
        desc = ParameterDescriptor(name=name, type=ParameterType.PARAMETER_STRING, description=description,
                                   read_only=read_only)
        return self._node.declare_parameter(name, str(default), desc).value

    def topic_names(self, name: str, description: str, read_only: bool = True) -> list[str] | None:
        """A string-array parameter of absolute topic names with no default (None when not given; the node
        checks the names)."""
        desc = ParameterDescriptor(name=name, type=ParameterType.PARAMETER_STRING_ARRAY, description=description,
                                   read_only=read_only, additional_constraints="absolute topic names")
        return self._node.declare_parameter(name, Parameter.Type.STRING_ARRAY, desc).value

    def choice(self, name: str, default: str, choices: Iterable[str], description: str,
               read_only: bool = False) -> str:
        choices = tuple(choices)
        self._choices[name] = choices
        desc = ParameterDescriptor(name=name, type=ParameterType.PARAMETER_STRING, description=description,
                                   read_only=read_only, additional_constraints=f"one of: {', '.join(choices)}")
        return self._node.declare_parameter(name, str(default), desc).value

    def value(self, name: str):
        return self._node.get_parameter(name).value
