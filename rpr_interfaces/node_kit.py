"""What every node of the system shares: parameter specs, the --help epilog, one ``main()``.

* :class:`ParameterSpec` -- one ROS parameter declared once: name, default
  (which fixes its type), description with units, accepted range or
  choices, and whether it may change while the node runs.  It gives the
  ParameterDescriptor, the --help line and the one-sentence error for a
  refused value.
* :func:`node_main` -- the one start-up and shutdown sequence of the plant,
  the controller, the recorder and the replay: the command line (``--help``,
  ``--ros-args``), the node's construction (a bad parameter is one line on
  stderr and exit code :data:`~rpr_interfaces.contract.EXIT_USAGE`), the
  node's own run function on an events executor, and the exit code
  convention of :mod:`rpr_interfaces.contract` (Ctrl-C / SIGTERM before the
  work is done: :data:`~rpr_interfaces.contract.EXIT_INTERRUPTED`).
* :func:`emit_event` -- a structured event on standard output (schema in
  :mod:`rpr_interfaces.contract`).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from rpr_interfaces.contract import (
    EVENT_ERROR,
    EXIT_FAILURE,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    format_event,
)

__all__ = [
    "EXIT_CODES_HELP",
    "ParameterError",
    "ParameterSpec",
    "RCLError",
    "emit_event",
    "help_epilog",
    "node_main",
    "ros_arguments_problem",
]

RCLError = rclpy_implementation.RCLError
"""What a publish raises when Ctrl-C / SIGTERM shut the context down in the middle of a callback."""

EXIT_CODES_HELP = (
    f"Exit codes: {EXIT_OK} done, {EXIT_USAGE} invalid argument or parameter "
    f"(nothing started), {EXIT_FAILURE} started but failed, {EXIT_INTERRUPTED} "
    "stopped by Ctrl-C / SIGTERM before the work was done."
)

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
        The accepted closed range of a number (both or neither).
    read_only
        Whether it is fixed once the node is up (default) or may change while it runs.
    choices
        The accepted values of a string.
    constraints
        Any other condition, in words, for --help.
    shown_default
        The default as --help shows it, where it depends on another parameter.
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

    def descriptor(self) -> ParameterDescriptor:
        """The ParameterDescriptor declared with this parameter (static typing, its range)."""
        d = ParameterDescriptor(
            description=self.description,
            read_only=self.read_only,
            additional_constraints=self.accepted(),
            dynamic_typing=False,
        )
        if self.low is None or isinstance(self.default, bool):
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

    def accepted(self) -> str:
        """What values are accepted, in words ('' if any value of the type is)."""
        parts = []
        if self.low is not None:
            parts.append(f"[{self.low:g}, {self.high:g}]")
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
            if not number or not self.low <= value <= self.high:
                raise ParameterError(
                    f"parameter {self.name}={value!r} is outside the accepted "
                    f"range [{self.low:g}, {self.high:g}]: {self.description}"
                )
        return value

    def declare(self, node: Node) -> Any:
        """Declare the parameter on ``node``; its checked value (ParameterError if refused)."""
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
                f"the accepted range [{self.low:g}, {self.high:g}]: "
                f"{self.description}"
            ) from None
        return self.check(value)


_TYPE_ERROR_VALUE = re.compile(r"to '(.*)' of type")
_RANGE_ERROR_VALUE = re.compile(r"value \((.*)\) for parameter")


def _given(exc: ParameterException, pattern: re.Pattern) -> str:
    """``=value`` as rclpy's refusal names the value given, or '' where it does not."""
    match = pattern.search(str(exc))
    return f"={match.group(1)}" if match else ""


_RCL_LOCATION = re.compile(r",? at [^,]*\.(?:c|cpp):\d+")
"""Where in rcl's C sources an error was raised, as rcl appends it to its messages."""


def ros_arguments_problem(exc: RuntimeError) -> str:
    """One sentence for the ROS arguments that rcl refused with ``exc``, without rcl's C locations.

    rclpy raises UnknownROSArgsError (its text: the list of arguments) for
    arguments after ``--ros-args`` that are no ROS argument, and
    RCLInvalidROSArgsError ("Failed to parse ROS arguments: ...") for a ROS
    argument it cannot parse.
    """
    text = _RCL_LOCATION.sub("", str(exc)).strip()
    hint = "after --ros-args give -p NAME:=VALUE, --params-file FILE or --log-level LEVEL"
    if text.startswith("["):
        unknown = ", ".join(re.findall(r"'([^']*)'", text)) or text
        return f"unknown ROS argument(s) {unknown}; {hint}"
    text = text.removeprefix("Failed to parse ROS arguments: ")
    problem, _, detail = text.partition(". Error: ")
    problem = problem.rstrip(".")
    detail = detail.rstrip(".")
    return f"invalid ROS arguments: {problem}" + (f" ({detail})" if detail else "") + f"; {hint}"


def help_epilog(specs: Sequence[ParameterSpec], note: str = "") -> str:
    """The --help text after the options: every parameter, an optional note, the exit codes."""
    lines = ["ROS parameters (--ros-args -p NAME:=VALUE; tunable ones also while running):"]
    lines += [spec.help_line() for spec in specs]
    if note:
        lines += ["", note]
    lines += ["", EXIT_CODES_HELP]
    return "\n".join(lines)


def emit_event(kind: str, node: str, **fields: Any) -> None:
    """Write one event (JSON line) on standard output and flush it."""
    sys.stdout.write(format_event(kind, node, **fields) + "\n")
    sys.stdout.flush()


def _fail(prog: str, node: str, message: str, code: int) -> int:
    """One error line on stderr and an error event; returns ``code``."""
    print(f"{prog}: error: {message}", file=sys.stderr)
    emit_event(EVENT_ERROR, node, code=code, message=message)
    return code


def node_main(
    args: Sequence[str] | None,
    *,
    prog: str,
    node_name: str,
    description: str,
    epilog: str,
    make_node: Callable[[], Node],
    run: Callable[[Node, Executor], int],
    handle_signals: bool = True,
) -> int:
    """The command line, start-up, run and shutdown of one node; returns its exit code.

    Parameters
    ----------
    args
        The full argument vector (program name first); None: ``sys.argv``.
    prog, node_name, description, epilog
        For --help, the error lines and the events.
    make_node
        Builds the node once rclpy is initialised; a ParameterError,
        ParameterException or ValueError it raises is one line and exit code
        EXIT_USAGE.
    run
        Runs the node on the executor that holds it; returns the exit code.
    handle_signals
        False: rclpy installs no SIGINT / SIGTERM handlers (the node handles them itself).
    """
    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(
        prog=prog,
        description=description,
        epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    try:
        try:
            user_args = remove_ros_args(argv)[1:]
        except RuntimeError as exc:  # UnknownROSArgsError, RCLInvalidROSArgsError
            return _fail(prog, node_name, ros_arguments_problem(exc), EXIT_USAGE)
        parser.parse_args(user_args)
        options = SignalHandlerOptions.ALL if handle_signals else SignalHandlerOptions.NO
        rclpy.init(args=argv, signal_handler_options=options)
        try:
            node = make_node()
        except (ParameterError, ParameterException, ValueError) as exc:
            return _fail(prog, node_name, str(exc), EXIT_USAGE)
        executor = EventsExecutor()  # spun with spin_once only (see docs/performance.md)
        executor.add_node(node)
        try:
            return run(node, executor)
        except RCLError:
            if node.context.ok():
                raise
            return EXIT_INTERRUPTED  # Ctrl-C / SIGTERM shut the context down while publishing
        finally:
            executor.shutdown()
            node.destroy_node()
    except (KeyboardInterrupt, ExternalShutdownException):
        return EXIT_INTERRUPTED
    finally:
        rclpy.try_shutdown()
