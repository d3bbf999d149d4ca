"""One ROS parameter declared once (:class:`ParameterSpec`), loadable without ROS.

A spec holds the parameter's name, default (which fixes its type),
description with units, accepted range or choices, and whether it may
change while the node runs.  It gives the ParameterDescriptor, the --help
line and the one-sentence error for a refused value.  The nodes' tables of
specs (:mod:`rpr_plant.plant_parameters`,
:mod:`rpr_control.controller_parameters`,
:mod:`rpr_analysis.record_parameters`) import this module rather than
:mod:`rpr_interfaces.node_kit`, so that ``rpr-run`` reads them (the names a
``--params`` file may set) without loading rclpy; :meth:`ParameterSpec.declare`
imports rclpy when it declares a parameter on a node.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

if TYPE_CHECKING:
    from rclpy.exceptions import ParameterException
    from rclpy.node import Node

__all__ = ["ParameterError", "ParameterSpec"]

_TYPE_NAMES = {
    bool: "true or false",
    int: "an integer",
    float: "a double (e.g. 1.0)",
    str: "a string",
    list: "a list",
}


class ParameterError(ValueError):
    """A parameter value cannot be used; the text names it, its value and what is accepted."""


@dataclass(frozen=True)
class ParameterSpec:
    """One ROS parameter of a node, declared once.

    Parameters
    ----------
    name
        The parameter's name.
    default
        Its default value; its Python type is the parameter's type.
    description
        What it is, with its unit in brackets (``"integration step [s]"``).
    low, high
        The accepted range of a number (both or neither), its ends included unless
        ``low_open`` / ``high_open``.
    read_only
        Whether it is fixed once the node is up (default) or may change while it runs.
    choices
        The accepted values of a string.
    constraints
        Any other condition, in words, for --help.
    shown_default
        The default as --help shows it, where it depends on another parameter.
    low_open, high_open
        Whether ``low`` / ``high`` itself is refused (``(0, 10000]``).
    high_bound
        The upper bound in words where it depends on another parameter
        (``pi/2 - singularity_eps``): the range states it, the spec checks the widest,
        ``high``, and the node the rest.

    A tunable parameter's range is not declared to ROS: rclpy would refuse a value
    outside it before the node's own check, in its own words, with the widest bound
    and without the open ends; the node checks every update (the controller's law
    settings) and states the range as :meth:`range_text` does.
    """

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    read_only: bool = True
    choices: tuple[str, ...] = ()
    constraints: str = ""
    shown_default: str | None = None
    low_open: bool = False
    high_open: bool = False
    high_bound: str = ""

    def descriptor(self) -> ParameterDescriptor:
        """The ParameterDescriptor of this parameter: static typing, a read-only one's range."""
        d = ParameterDescriptor(
            description=self.description,
            read_only=self.read_only,
            additional_constraints=self.accepted(),
            dynamic_typing=False,
        )
        if self.low is None or isinstance(self.default, bool) or not self.read_only:
            return d
        if isinstance(self.default, int):
            d.integer_range = [
                IntegerRange(from_value=int(self.low), to_value=int(self.high), step=0)
            ]
        else:
            d.floating_point_range = [
                FloatingPointRange(from_value=float(self.low), to_value=float(self.high), step=0.0)
            ]
        return d

    def range_text(self) -> str:
        """The accepted range with its ends, ``(0, 10000]`` ('' for a parameter without one)."""
        if self.low is None:
            return ""
        left, right = "(" if self.low_open else "[", ")" if self.high_open else "]"
        return f"{left}{self.low:g}, {self.high_bound or format(self.high, 'g')}{right}"

    def accepted(self) -> str:
        """What values are accepted, in words ('' if any value of the type is)."""
        parts = []
        if self.low is not None:
            parts.append(self.range_text())
        if self.choices:
            parts.append("one of " + ", ".join(self.choices))
        if self.constraints:
            parts.append(self.constraints)
        return "; ".join(parts)

    def help_line(self) -> str:
        """One --help line: name, default, description and what is accepted."""
        default = self.shown_default if self.shown_default is not None else repr(self.default)
        changes = "" if self.read_only else ", tunable"
        accepted = f"; accepted {self.accepted()}" if self.accepted() else ""
        return f"  {self.name} (default {default}{changes}): {self.description}{accepted}"

    def check(self, value: Any) -> Any:
        """``value`` if this parameter accepts it, else ParameterError in one sentence."""
        if self.choices and value not in self.choices:
            raise ParameterError(
                f"parameter {self.name}={value!r} is not one of "
                f"{', '.join(self.choices)}: {self.description}"
            )
        if self.low is not None and not isinstance(value, bool):
            number = isinstance(value, (int, float)) and math.isfinite(value)
            above = number and (value > self.low if self.low_open else value >= self.low)
            below = number and (value < self.high if self.high_open else value <= self.high)
            if not (above and below):
                raise ParameterError(
                    f"parameter {self.name}={value!r} is outside the accepted "
                    f"range {self.range_text()}: {self.description}"
                )
        return value

    def declare(self, node: Node) -> Any:
        """Declare the parameter on ``node``; its checked value (ParameterError if refused)."""
        # rclpy is imported here, where a node exists, so that the parameter tables load
        # without ROS: rpr-run checks --params files against them.
        from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

        try:
            value = node.declare_parameter(self.name, self.default, self.descriptor()).value
        except InvalidParameterTypeException as exc:
            raise ParameterError(
                f"parameter {self.name}{_given(exc, _TYPE_ERROR_VALUE)} must be "
                f"{_TYPE_NAMES[type(self.default)]}: {self.description}"
            ) from None
        except InvalidParameterValueException as exc:
            raise ParameterError(
                f"parameter {self.name}{_given(exc, _RANGE_ERROR_VALUE)} is outside "
                f"the accepted range {self.range_text()}: {self.description}"
            ) from None
        return self.check(value)


_TYPE_ERROR_VALUE = re.compile(r"to '(.*)' of type")
_RANGE_ERROR_VALUE = re.compile(r"value \((.*)\) for parameter")


def _given(exc: ParameterException, pattern: re.Pattern) -> str:
    """``=value`` as rclpy's refusal names the value given, or '' where it does not."""
    match = pattern.search(str(exc))
    return f"={match.group(1)}" if match else ""
