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
update is all or nothing, a plain (non-atomic) SetParameters request too: the node
answers that service itself and applies the request's parameters as one atomic update
(rclpy's own service would set them one by one), so a rejected one changes nothing.
The explicit gains ``c1 c2 c3`` can be set one at a time
(:func:`rpr_control.configuration.completed_gains`).
A forward command controller holds the last command forever, so on SIGINT /
SIGTERM the node sends one zero forward command before it stops.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Sequence
from functools import partial

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import SetParameters
from rclpy.duration import Duration
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from rpr_control.configuration import (
    completed_gains,
    controller_from_parameters,
    settings_from_parameters,
)
from rpr_control.controller_parameters import PARAMETER_SPECS, TUNABLE_NAMES
from rpr_control.guard import GuardedController
from rpr_control.law import ControllerSettings
from rpr_interfaces.cdr import (
    MessageError,
    diagnostics_cdr,
    effort_command_cdr,
    forward_command_cdr,
    marker_array_cdr,
    message_stamp,
    parse_joint_state,
    pose_cdr,
    seconds_from_ns,
    vector3_cdr,
)
from rpr_interfaces.command_interface import (
    FORWARD_COMMAND,
    actuated_order,
    check_command_topic,
)
from rpr_interfaces.contract import (
    CONTROLLER_INPUT_STATUS,
    CONTROLLER_NODE,
    CONTROLLER_STATUS,
    ERROR,
    EVENT_FINISHED,
    EVENT_STARTED,
    EXIT_OK,
    MODE_NAMES,
    WARN,
)
from rpr_interfaces.node_kit import ParameterError, RCLError, emit_event, help_epilog, node_main
from rpr_interfaces.qos import LATCHED_QOS, LATEST_QOS, STEP_QOS
from rpr_interfaces.topics import (
    TOPIC_CONTROLLER_MARKERS,
    TOPIC_DESIRED_POSE,
    TOPIC_DIAGNOSTICS,
    TOPIC_EFFORT_COMMANDS,
    TOPIC_JOINT_STATES,
    TOPIC_SINGULARITY_DISTANCE,
    TOPIC_TRACKING_ERROR,
)
from rpr_plant.markers import desired_path_markers, desired_pose_markers, marker_interval

__all__ = ["ControllerNode", "main", "run"]

NODE_NAME = CONTROLLER_NODE
LOG_THROTTLE_S = 2.0
"""Minimum wall-clock interval between two repeated warnings [s]."""
PATH_MARKER_POINTS = 201
"""Poses sampled (evenly in arc length) for the desired path's LINE_STRIP."""
SPIN_PERIOD = 1.0
"""Longest wait of one spin [s]: how soon a shutdown is seen if no message arrives."""
ZERO_COMMAND_ACK_TIMEOUT = 1.0
"""Bound [s] on the wait for the readers to acknowledge the zero command sent on shutdown."""


class ControllerNode(Node):
    """Switching inverse-dynamics controller answering every joint state with efforts.

    ``answered`` and ``rejected`` count the states answered and refused so far.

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
            self._order = actuated_order(values["actuated_joints"])
        except ValueError as exc:
            raise ParameterError(str(exc)) from None
        self.forward = values["command_interface"] == FORWARD_COMMAND
        self.answered = 0
        self.rejected = 0
        self._last_ns: int | None = None
        self.add_pre_set_parameters_callback(self._complete_gains)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        for service in self.services:
            if service.srv_type is SetParameters:
                service.callback = self._answer_set_parameters
        self._effort_pub = (
            self.create_publisher(Float64MultiArray, command_topic, STEP_QOS)
            if self.forward
            else self.create_publisher(JointState, TOPIC_EFFORT_COMMANDS, STEP_QOS)
        )
        self._desired_pub = self.create_publisher(PoseStamped, TOPIC_DESIRED_POSE, STEP_QOS)
        self._error_pub = self.create_publisher(Vector3Stamped, TOPIC_TRACKING_ERROR, STEP_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, TOPIC_DIAGNOSTICS, STEP_QOS)
        self._distance_pub = self.create_publisher(
            Vector3Stamped, TOPIC_SINGULARITY_DISTANCE, STEP_QOS
        )
        self._markers_pub = self.create_publisher(MarkerArray, TOPIC_CONTROLLER_MARKERS, STEP_QOS)
        self._dt_ns = round(values["dt"] * 1e9)
        self._markers_every = marker_interval(values["markers_rate"], values["dt"])
        # The path on a writer of its own that keeps it for late readers, stamped 0.
        path = self.controller.sampled.motion.path
        poses = path.pose(np.linspace(0.0, path.length, PATH_MARKER_POINTS))
        self._path_pub = self.create_publisher(MarkerArray, TOPIC_CONTROLLER_MARKERS, LATCHED_QOS)
        self._path_pub.publish(marker_array_cdr(0, desired_path_markers(poses)))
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

    def set_parameters(self, parameter_list: list[Parameter]) -> list[SetParametersResult]:
        """Set the parameters as one update, all or nothing: one equal result per parameter.

        rclpy's Node sets them one by one, so a bad one after a good one left the
        good one set; here they are set with :meth:`set_parameters_atomically`.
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
        self._diag_pub.publish(diagnostics_cdr(ns, CONTROLLER_INPUT_STATUS, level, message, values))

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
        self._effort_pub.publish(
            forward_command_cdr(answer.efforts[self._order])
            if self.forward
            else effort_command_cdr(ns, answer.efforts)
        )
        self._desired_pub.publish(pose_cdr(ns, answer.x_d))
        self._error_pub.publish(vector3_cdr(ns, answer.error))
        eps, width = self.settings.singularity_eps, self.settings.blend_width
        distance = answer.status.singularity_distance
        self._distance_pub.publish(vector3_cdr(ns, (distance, eps, eps + width)))
        if self._markers_every and round(ns / self._dt_ns) % self._markers_every == 0:
            markers = desired_pose_markers(self.controller.sampled.model, answer.x_d)
            self._markers_pub.publish(marker_array_cdr(ns, markers))
        mode, values = MODE_NAMES[answer.status.mode], answer.status.values()
        self._diag_pub.publish(diagnostics_cdr(ns, CONTROLLER_STATUS, answer.level, mode, values))
        self.answered += 1

    def send_zero_command(self) -> bool:
        """Send one zero forward command, so a ros2_control robot does not hold the last one.

        Waits (at most ZERO_COMMAND_ACK_TIMEOUT) until its readers have it;
        whether they all acknowledged it.  Nothing to do (True) with the
        joint_state interface, whose plant never holds a command beyond its
        watchdog.
        """
        if not self.forward:
            return True
        self._effort_pub.publish(forward_command_cdr(np.zeros(len(self._order))))
        return self._effort_pub.wait_for_all_acked(Duration(seconds=ZERO_COMMAND_ACK_TIMEOUT))


def run(node: ControllerNode, executor: Executor, stop: Sequence[int] = ()) -> int:
    """Answer states until a stop signal is in ``stop`` (or ROS shuts down): EXIT_OK.

    Stopping is the end of a controller's work; with the forward_command
    interface the node then sends its zero command (while ROS is still up).
    The executor is spun with spin_once only: its spin() lags here (see docs/performance.md).
    """
    emit_event(EVENT_STARTED, NODE_NAME)
    try:
        while node.context.ok() and not stop:
            executor.spin_once(timeout_sec=SPIN_PERIOD)
        if node.context.ok() and not node.send_zero_command():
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
