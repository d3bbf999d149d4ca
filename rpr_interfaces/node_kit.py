"""What every node of the system shares: parameter specs, the --help epilog, one ``main()``.

* :class:`ParameterSpec` -- one ROS parameter declared once
  (:mod:`rpr_interfaces.parameter_spec`, which loads without rclpy; re-exported here).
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
import re
import sys
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import SetParameters
from rclpy.exceptions import (
    ParameterException,
    ParameterNotDeclaredException,
)
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from rclpy.parameter import Parameter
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
from rpr_interfaces.parameter_spec import ParameterError, ParameterSpec

__all__ = [
    "EXIT_CODES_HELP",
    "AtomicParametersNode",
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


class AtomicParametersNode(Node):
    """A Node whose every parameter update is all or nothing, SetParameters requests too.

    rclpy's Node, and the SetParameters service it answers, set a request's
    parameters one by one, so a bad one after a good one left the good one
    set.  Here the node answers that service itself and sets each request
    with ``set_parameters_atomically``: a refused one sets nothing, and every
    result gives the same reason.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        for service in self.services:
            if service.srv_type is SetParameters:
                service.callback = self._answer_set_parameters

    def set_parameters(self, parameter_list: list[Parameter]) -> list[SetParametersResult]:
        """Set the parameters as one update, all or nothing: one equal result per parameter.

        ParameterNotDeclaredException for an undeclared name (nothing set).
        """
        result = self.set_parameters_atomically(parameter_list)
        reason = result.reason
        if not result.successful and len(parameter_list) > 1:
            names = ", ".join(p.name for p in parameter_list)
            reason = f"nothing of the update ({names}) was set: {reason}"
        return [
            SetParametersResult(successful=result.successful, reason=reason) for _ in parameter_list
        ]

    def _answer_set_parameters(
        self, request: SetParameters.Request, response: SetParameters.Response
    ) -> SetParameters.Response:
        """The SetParameters service: the request's parameters set as one update."""
        parameters = [Parameter.from_parameter_msg(p) for p in request.parameters]
        try:
            response.results = self.set_parameters(parameters)
        except ParameterNotDeclaredException:
            unknown = ", ".join(p.name for p in parameters if not self.has_parameter(p.name))
            reason = f"nothing was set: the node has no parameter {unknown}"
            refused = SetParametersResult(successful=False, reason=reason)
            response.results = [refused for _ in parameters]
        return response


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
