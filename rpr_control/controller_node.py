"""The controller node: /joint_states in, saturated efforts out.

A thin adapter: the ROS parameters (declared in
:mod:`rpr_control.controller_parameters`) become a
:class:`~rpr_control.law.SampledController`
(:func:`rpr_control.configuration.controller_from_parameters`), run behind the
guard rail of :class:`rpr_control.guard.GuardedController`.  Every
/joint_states message (its joints read by name, in any order, others
ignored) is answered with one command -- an /effort_commands message stamped
like the state, or with ``command_interface`` ``forward_command`` a
ros2_control forward command on ``command_topic`` in the order of
``actuated_joints`` (:mod:`rpr_interfaces.command_interface`) -- the
desired pose, the tracking error and one /diagnostics status named
"controller"; a state that cannot be used (malformed, or not
newer than the last answered one) gets no command, only a "controller/input"
status saying why.  Each answered state also goes out as the distance to the
singularity with the law's thresholds (/controller/singularity_distance); the
desired path is drawn once on /controller/markers (transient local) and the
desired pose there every ``markers_rate``.  The gains, ``singularity_eps``, ``blend_width``,
``switching``, ``saturate`` and ``effort_limits`` can be changed while running.  Every
update is all or nothing, a plain (non-atomic) SetParameters request too
(:class:`rpr_interfaces.node_kit.AtomicParametersNode`), so a rejected one changes nothing.
The explicit gains ``c1 c2 c3`` can be set one at a time
(:func:`rpr_control.configuration.completed_gains`).
A forward command controller holds the last command forever, so on SIGINT /
SIGTERM the node sends one zero forward command before it stops.  The writers and the
messages of an answer are :class:`rpr_control.controller_outputs.ControllerOutputs`'.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Sequence
from functools import partial

import rclpy
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from rpr_control.configuration import (
    completed_gains,
    controller_from_parameters,
    settings_from_parameters,
)
from rpr_control.controller_outputs import ZERO_COMMAND_ACK_TIMEOUT, ControllerOutputs
from rpr_control.controller_parameters import PARAMETER_SPECS, TUNABLE_NAMES
from rpr_control.guard import GuardedController
from rpr_control.law import ControllerSettings
from rpr_interfaces.cdr import (
    MessageError,
    message_stamp,
    parse_joint_state,
    seconds_from_ns,
)
from rpr_interfaces.command_interface import (
    FORWARD_COMMAND,
    actuated_order,
    check_command_topic,
)
from rpr_interfaces.contract import (
    CONTROLLER_INPUT_STATUS,
    CONTROLLER_NODE,
    ERROR,
    EVENT_FINISHED,
    EVENT_STARTED,
    EXIT_OK,
    WARN,
)
from rpr_interfaces.node_kit import (
    AtomicParametersNode,
    ParameterError,
    RCLError,
    emit_event,
    help_epilog,
    node_main,
)
from rpr_interfaces.qos import LATEST_QOS
from rpr_interfaces.topics import (
    TOPIC_CONTROLLER_MARKERS,
    TOPIC_DESIRED_POSE,
    TOPIC_DIAGNOSTICS,
    TOPIC_EFFORT_COMMANDS,
    TOPIC_JOINT_STATES,
    TOPIC_SINGULARITY_DISTANCE,
    TOPIC_TRACKING_ERROR,
)
from rpr_plant.markers import marker_interval

__all__ = ["ControllerNode", "main", "run"]

NODE_NAME = CONTROLLER_NODE
LOG_THROTTLE_S = 2.0
"""Minimum wall-clock interval between two repeated warnings [s]."""
SPIN_PERIOD = 1.0
"""Longest wait of one spin [s]: how soon a shutdown is seen if no message arrives."""


class ControllerNode(AtomicParametersNode):
    """Switching inverse-dynamics controller answering every joint state with efforts.

    ``answered`` and ``rejected`` count the states answered and refused so far;
    ``start_values`` holds every parameter's value at start-up (name -> value,
    an array as a list), which its ``started`` event reports.

    Parameters
    ----------
    context
        rclpy context to use (the default context if None).
    parameter_overrides
        Parameter values that take precedence over the command line's.

    Raises
    ------
    rpr_interfaces.node_kit.ParameterError
        If a parameter value given at start-up is invalid.
    """

    def __init__(
        self,
        *,
        context: rclpy.Context | None = None,
        parameter_overrides: Sequence[Parameter] | None = None,
    ) -> None:
        super().__init__(
            NODE_NAME,
            context=context,
            parameter_overrides=None if parameter_overrides is None else list(parameter_overrides),
        )
        values = {spec.name: spec.declare(self) for spec in PARAMETER_SPECS}
        try:
            self.controller = GuardedController(controller_from_parameters(values))
            command_topic = check_command_topic(values["command_topic"])
            order = actuated_order(values["actuated_joints"])
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
        self.start_values = {
            name: value if isinstance(value, (str, bool, int, float)) else list(value)
            for name, value in values.items()
        }
        self.answered = 0
        self.rejected = 0
        self._last_ns: int | None = None
        self.add_pre_set_parameters_callback(self._complete_gains)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.outputs = ControllerOutputs(
            self,
            command_topic,
            order if values["command_interface"] == FORWARD_COMMAND else None,
            marker_interval(values["markers_rate"], values["dt"]),
            round(values["dt"] * 1e9),
            self.controller.sampled.motion.path,
        )
        # Only the newest state is worth answering: in lockstep there is one in flight,
        # in realtime an older one would only add delay.  Raw CDR bytes in and out on the
        # loop's critical topics: no message conversion (see rpr_interfaces.cdr).
        self.create_subscription(
            JointState, TOPIC_JOINT_STATES, self._on_joint_state, LATEST_QOS, raw=True
        )

    @property
    def settings(self) -> ControllerSettings:
        """The ControllerSettings in force."""
        return self.controller.sampled.settings

    def _tunable_values(self) -> dict[str, object]:
        """The tunable parameters' values in force."""
        return {name: self.get_parameter(name).value for name in TUNABLE_NAMES}

    def _complete_gains(self, parameters: list[Parameter]) -> list[Parameter]:
        """Add the gains an update of some of c1 c2 c3 sets with them (completed_gains)."""
        update = {p.name: p.value for p in parameters}
        added = completed_gains(self._tunable_values(), update)
        return parameters + [Parameter(name, value=value) for name, value in added.items()]

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Validate an update as a whole; swap the settings if it is valid."""
        values = self._tunable_values()
        values.update({p.name: p.value for p in parameters if p.name in values})
        try:
            settings = settings_from_parameters(values)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.controller.sampled.settings = settings
        return SetParametersResult(successful=True)

    def _reject_state(self, ns: int, level: bytes, reason: str) -> None:
        """Count, log (throttled) and diagnose a state that gets no command."""
        self.rejected += 1
        self.get_logger().warning(
            f"joint state rejected, no command sent: {reason}", throttle_duration_sec=LOG_THROTTLE_S
        )
        message, values = f"rejected state: {reason}", {"rejected_states": self.rejected}
        self.outputs.diagnose(ns, CONTROLLER_INPUT_STATUS, level, message, values)

    def _on_joint_state(self, msg: bytes) -> None:
        """Answer one /joint_states message (CDR bytes), or reject it with a diagnostic."""
        try:
            ns, q, qd = parse_joint_state(msg)
        except MessageError as exc:
            stamp = message_stamp(msg)
            self._reject_state(stamp if stamp is not None else self._last_ns or 0, ERROR, str(exc))
            return
        if self._last_ns is not None and ns <= self._last_ns:
            self._reject_state(
                ns,
                WARN,
                f"joint state stamp {ns} ns is not newer than the last answered "
                f"one ({self._last_ns} ns)",
            )
            return
        self._last_ns = ns
        t = seconds_from_ns(ns)
        answer = self.controller.answer(t, q, qd)
        if answer.failure is not None:
            self.get_logger().error(
                f"{answer.failure} at t={t!r} s; holding the last finite efforts",
                throttle_duration_sec=LOG_THROTTLE_S,
            )
        self.outputs.answer(ns, answer, self.settings, self.controller.sampled.model)
        self.answered += 1


def run(node: ControllerNode, executor: Executor, stop: Sequence[int] = ()) -> int:
    """Answer states until a stop signal is in ``stop`` (or ROS shuts down): EXIT_OK.

    The started event reports the parameter values it runs with (rpr-run checks
    them against the bag's custom_data).  Stopping is the end of a controller's
    work; with the forward_command interface the node then sends its zero
    command (while ROS is still up).
    The executor is spun with spin_once only: its spin() lags here (see docs/performance.md).
    """
    emit_event(EVENT_STARTED, NODE_NAME, parameters=node.start_values)
    try:
        while node.context.ok() and not stop:
            executor.spin_once(timeout_sec=SPIN_PERIOD)
        if node.context.ok() and not node.outputs.send_zero_command():
            node.get_logger().warning(
                f"the zero command was not acknowledged within {ZERO_COMMAND_ACK_TIMEOUT:g} s"
            )
    except ExternalShutdownException:
        pass
    except RCLError:
        if node.context.ok():
            raise  # a real failure, not ROS shut down from outside mid-publish
    emit_event(
        EVENT_FINISHED,
        NODE_NAME,
        code=EXIT_OK,
        message="stopped on request",
        answered=node.answered,
        rejected=node.rejected,
        nonfinite=node.controller.nonfinite_count,
    )
    return EXIT_OK


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``rpr-controller``; ``args``: the full argument vector (default sys.argv).

    SIGINT and SIGTERM are the node's own: they end its run, which sends the
    zero command before ROS shuts down.
    """
    stop: list[int] = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda number, _frame: stop.append(number))
    return node_main(
        args,
        prog="rpr-controller",
        node_name=NODE_NAME,
        description="Switching inverse-dynamics controller of the 2-RPR manipulator: answers every "
        f"{TOPIC_JOINT_STATES} message with {TOPIC_EFFORT_COMMANDS} (or a ros2_control forward "
        f"command on command_topic), {TOPIC_DESIRED_POSE}, {TOPIC_TRACKING_ERROR}, "
        f"{TOPIC_SINGULARITY_DISTANCE} and {TOPIC_DIAGNOSTICS}; draws the desired path and pose "
        f"on {TOPIC_CONTROLLER_MARKERS}.",
        epilog=help_epilog(PARAMETER_SPECS, "The others are fixed at start-up (read-only)."),
        make_node=ControllerNode,
        run=partial(run, stop=stop),
        handle_signals=False,
    )


if __name__ == "__main__":
    sys.exit(main())
