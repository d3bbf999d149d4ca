"""The controller node: /joint_states in, saturated /effort_commands out.

A thin adapter around :class:`rpr_control.law.SampledController`: the ROS
parameters become a :class:`ControllerSettings`, the controller's own
:class:`ManipulatorParams` (``manipulator.*`` scaled by ``model.mass_scale``)
and the desired motion; every /joint_states message is answered with one
/effort_commands message stamped like the state, the desired pose, the
tracking error and one /diagnostics status named "controller"; a state that
cannot be used (malformed, or not newer than the last answered one) gets no
command, only a "controller/input" status saying why.  The gains, ``singularity_eps``,
``switching``, ``saturate`` and ``effort_limits`` can be changed while
running; an update is validated as a whole and a rejected one changes nothing.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any, NoReturn

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import JointState

from rpr_control.law import (
    CONTROLLER_TYPES,
    MODIFIED,
    REGULAR,
    ControllerSettings,
    SampledController,
    in_neighbourhood,
    saturate,
)
from rpr_control.trajectory import TIME_LAWS, StraightLinePath, deployment_motion
from rpr_interfaces.cdr import (
    MessageError,
    diagnostics_cdr,
    effort_command_cdr,
    message_stamp,
    parse_joint_state,
    pose_cdr,
    seconds_from_ns,
    vector3_cdr,
)
from rpr_interfaces.contract import (
    CONTROLLER_INPUT_STATUS,
    CONTROLLER_STATUS,
    ERROR,
    MODE_NAMES,
    OK,
    WARN,
    ControllerStatus,
)
from rpr_interfaces.node_kit import RCLError
from rpr_interfaces.qos import LATEST_QOS, STEP_QOS
from rpr_interfaces.topics import (
    TOPIC_DESIRED_POSE,
    TOPIC_DIAGNOSTICS,
    TOPIC_EFFORT_COMMANDS,
    TOPIC_JOINT_STATES,
    TOPIC_TRACKING_ERROR,
)
from rpr_plant.model import ManipulatorParams, singularity_distance

NODE_NAME = "controller"
LOG_THROTTLE_S = 2.0
"""Minimum wall-clock interval between two repeated warnings [s]."""
SPIN_PERIOD = 1.0
"""Longest wait of one spin [s]: how soon a shutdown is seen if no message arrives."""


class StartupError(ValueError):
    """A start-up parameter combination cannot be used; the text says why."""


@dataclass(frozen=True)
class ParameterSpec:
    """One declared parameter: name, default (fixes the type), description with units.

    ``value_range`` (low, high) becomes a FloatingPointRange; ``constraints``
    the descriptor's additional_constraints; ``read_only`` parameters cannot
    change while running.
    """

    name: str
    default: Any
    description: str
    read_only: bool = True
    value_range: tuple[float, float] | None = None
    constraints: str = ""

    def descriptor(self) -> ParameterDescriptor:
        """The ParameterDescriptor declared with this parameter (static typing)."""
        desc = ParameterDescriptor(
            description=self.description,
            read_only=self.read_only,
            additional_constraints=self.constraints,
            dynamic_typing=False,
        )
        if self.value_range is not None:
            desc.floating_point_range = [
                FloatingPointRange(
                    from_value=float(self.value_range[0]),
                    to_value=float(self.value_range[1]),
                    step=0.0,
                )
            ]
        return desc


_DEFAULT_SETTINGS = ControllerSettings()
_DEFAULT_PATH = StraightLinePath()

TUNABLE_SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "controller_type",
        _DEFAULT_SETTINGS.controller_type,
        "command acceleration: PD (Eq. 3.17) or PID (Eq. 4.236)",
        False,
        constraints=f"one of {', '.join(CONTROLLER_TYPES)}",
    ),
    ParameterSpec(
        "omega0",
        _DEFAULT_SETTINGS.omega0,
        "binomial gain frequency [rad/s]",
        False,
        (0.0, 1e4),
        "0 < omega0 <= 1e4 rad/s",
    ),
    ParameterSpec(
        "c1",
        0.0,
        "explicit gain C1 [1/s]; 0 with c2 = 0 selects binomial gains",
        False,
        (0.0, 1e9),
        "c1 > 0 and c2 > 0 together, or c1 = c2 = c3 = 0",
    ),
    ParameterSpec(
        "c2",
        0.0,
        "explicit gain C2 [1/s^2]; 0 with c1 = 0 selects binomial gains",
        False,
        (0.0, 1e9),
        "c1 > 0 and c2 > 0 together, or c1 = c2 = c3 = 0",
    ),
    ParameterSpec(
        "c3",
        0.0,
        "explicit integral gain C3 [1/s^3], used by PID only",
        False,
        (0.0, 1e9),
        "needs c1 > 0 and c2 > 0",
    ),
    ParameterSpec(
        "singularity_eps",
        _DEFAULT_SETTINGS.singularity_eps,
        "half-width of the singularity neighbourhood where the modified law runs [rad]",
        False,
        (0.0, math.pi / 2),
        "0 < singularity_eps < pi/2 rad",
    ),
    ParameterSpec(
        "switching",
        _DEFAULT_SETTINGS.switching,
        "switch to the modified law (Eq. 4.224) near the singularity; false: regular law only",
        False,
    ),
    ParameterSpec(
        "saturate", _DEFAULT_SETTINGS.saturate, "clip the efforts to +-effort_limits", False
    ),
    ParameterSpec(
        "effort_limits",
        list(_DEFAULT_SETTINGS.effort_limits),
        "actuator limits [T1 N.m, F1 N, F2 N]",
        False,
        constraints="three values > 0",
    ),
)

MOTION_SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "trajectory",
        "consistent",
        "time law along the path",
        constraints=f"one of {', '.join(TIME_LAWS)}",
    ),
    ParameterSpec("path.x0", _DEFAULT_PATH.x0, "start of the straight path, x [m]"),
    ParameterSpec("path.y0", _DEFAULT_PATH.y0, "start of the straight path, y [m]"),
    ParameterSpec("path.direction", _DEFAULT_PATH.direction, "direction of the path [rad]"),
    ParameterSpec(
        "path.length", _DEFAULT_PATH.length, "length of the path [m]", constraints="> 0 m"
    ),
    ParameterSpec("path.theta3", _DEFAULT_PATH.theta3, "platform angle along the path [rad]"),
    ParameterSpec("duration", 1.0, "duration of the motion [s]", constraints="> 0 s"),
    ParameterSpec(
        "t_d",
        0.62,
        "time of the singular point, consistent trajectory [s]",
        constraints="0 < t_d < duration",
    ),
    ParameterSpec("v_d", 1.7, "speed at the singular point, consistent trajectory [m/s]"),
    ParameterSpec(
        "dt", 0.001, "sampling period, the step of the PID integral [s]", constraints="> 0 s"
    ),
    ParameterSpec(
        "model.mass_scale",
        1.0,
        "controller model masses and inertias / manipulator.* ones",
        constraints="0 < mass_scale < 10",
    ),
)


MANIPULATOR_SPECS: tuple[ParameterSpec, ...] = tuple(
    ParameterSpec(
        f"manipulator.{f.name}",
        float(f.default),
        f"manipulator parameter {f.name} of the controller's model "
        f"(before model.mass_scale) [{ManipulatorParams.unit(f.name)}]",
    )
    for f in fields(ManipulatorParams)
)

PARAMETER_SPECS: tuple[ParameterSpec, ...] = TUNABLE_SPECS + MOTION_SPECS + MANIPULATOR_SPECS
TUNABLE_NAMES: tuple[str, ...] = tuple(s.name for s in TUNABLE_SPECS)


def explicit_gains(
    c1: float, c2: float, c3: float
) -> tuple[float | None, float | None, float | None]:
    """Map the c1, c2, c3 parameters to ControllerSettings' explicit gains.

    c1 = c2 = c3 = 0 selects the binomial gains (None, None, None); c1 > 0 and
    c2 > 0 give explicit gains (c3 >= 0, PID only); anything else raises ValueError.
    """
    if c1 == 0.0 and c2 == 0.0 and c3 == 0.0:
        return None, None, None
    if c1 > 0.0 and c2 > 0.0:
        return c1, c2, c3
    raise ValueError(
        f"c1={c1!r}, c2={c2!r}, c3={c3!r} is not accepted: explicit gains need c1 > 0 1/s "
        f"and c2 > 0 1/s^2 set together (c3 >= 0 1/s^3), and c1 = c2 = c3 = 0 selects "
        f"binomial gains from omega0"
    )


def settings_from_parameters(values: Mapping[str, Any]) -> ControllerSettings:
    """The validated ControllerSettings of the tunable parameter values (ValueError if invalid)."""
    c1, c2, c3 = explicit_gains(values["c1"], values["c2"], values["c3"])
    return ControllerSettings(
        controller_type=values["controller_type"],
        omega0=values["omega0"],
        c1=c1,
        c2=c2,
        c3=c3,
        singularity_eps=values["singularity_eps"],
        switching=values["switching"],
        saturate=values["saturate"],
        effort_limits=tuple(values["effort_limits"]),
    )


def _positive(name: str, value: float, unit: str) -> float:
    """Value if it is finite and > 0, else ValueError naming it."""
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name}={value!r} is outside the accepted range (0, inf) {unit}")
    return value


class ControllerNode(Node):
    """Switching inverse-dynamics controller answering every joint state with efforts.

    Parameters
    ----------
    context
        rclpy context to use (the default context if None).
    parameter_overrides
        Parameter values that take precedence over the command line's.

    Raises
    ------
    StartupError, rclpy.exceptions.ParameterException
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
        for spec in PARAMETER_SPECS:
            self.declare_parameter(spec.name, spec.default, spec.descriptor())
        self._controller = self._build_controller()
        self._last_ns: int | None = None
        self._last_effort = np.zeros(3)
        self._nonfinite_count = 0
        self._rejected_count = 0
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._effort_pub = self.create_publisher(JointState, TOPIC_EFFORT_COMMANDS, STEP_QOS)
        self._desired_pub = self.create_publisher(PoseStamped, TOPIC_DESIRED_POSE, STEP_QOS)
        self._error_pub = self.create_publisher(Vector3Stamped, TOPIC_TRACKING_ERROR, STEP_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, TOPIC_DIAGNOSTICS, STEP_QOS)
        # Only the newest state is worth answering: in lockstep there is one in flight,
        # in realtime an older one would only add delay.
        # Raw CDR bytes in and out on the loop's critical topics: no message conversion (see
        # rpr_interfaces.cdr).
        self.create_subscription(
            JointState, TOPIC_JOINT_STATES, self._on_joint_state, LATEST_QOS, raw=True
        )

    def _value(self, name: str) -> Any:
        return self.get_parameter(name).value

    def _build_controller(self) -> SampledController:
        """The SampledController of the declared parameters; StartupError if they are invalid."""
        try:
            settings = settings_from_parameters({name: self._value(name) for name in TUNABLE_NAMES})
            plant = ManipulatorParams(
                **{f.name: self._value(f"manipulator.{f.name}") for f in fields(ManipulatorParams)}
            )
            model = plant.scaled(self._value("model.mass_scale"))
            path = StraightLinePath(
                x0=self._value("path.x0"),
                y0=self._value("path.y0"),
                direction=self._value("path.direction"),
                length=self._value("path.length"),
                theta3=self._value("path.theta3"),
            )
            duration = _positive("duration", self._value("duration"), "s")
            dt = _positive("dt", self._value("dt"), "s")
            motion = deployment_motion(
                model,
                self._value("trajectory"),
                path,
                duration,
                self._value("t_d"),
                self._value("v_d"),
            )
        except ValueError as exc:
            raise StartupError(str(exc)) from None
        return SampledController(settings, model, motion, dt)

    @property
    def settings(self) -> ControllerSettings:
        """The ControllerSettings in force."""
        return self._controller.settings

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Validate an update as a whole; swap the settings if it is valid."""
        values = {name: self._value(name) for name in TUNABLE_NAMES}
        values.update({p.name: p.value for p in parameters if p.name in values})
        try:
            settings = settings_from_parameters(values)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._controller.settings = settings
        return SetParametersResult(successful=True)

    def _reject_state(self, ns: int, level: bytes, reason: str) -> None:
        """Count, log (throttled) and diagnose a state that gets no command."""
        self._rejected_count += 1
        self.get_logger().warning(
            f"joint state rejected, no command sent: {reason}", throttle_duration_sec=LOG_THROTTLE_S
        )
        self._diag_pub.publish(
            diagnostics_cdr(
                ns,
                CONTROLLER_INPUT_STATUS,
                level,
                f"rejected state: {reason}",
                {"rejected_states": self._rejected_count},
            )
        )

    def _guard(
        self, ns: int, settings: ControllerSettings, failure: str
    ) -> tuple[np.ndarray, np.ndarray]:
        """Guard rail: count and log a failed evaluation; (held efforts (3,), limited (3,) bool).

        The held efforts are the last finite applied ones (zeros before any),
        clipped to the limits in force if saturation is on.
        """
        self._nonfinite_count += 1
        self.get_logger().error(
            f"{failure} at t={seconds_from_ns(ns)!r} s; holding the last finite efforts",
            throttle_duration_sec=LOG_THROTTLE_S,
        )
        if settings.saturate:
            return saturate(self._last_effort, settings.effort_limits)
        return self._last_effort, np.zeros(3, dtype=bool)

    def _on_joint_state(self, msg: bytes) -> None:
        """Answer one /joint_states message, received as CDR bytes (or reject it with a diagnostic)."""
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
        settings = self._controller.settings
        try:
            with np.errstate(all="ignore"):
                out = self._controller.step(seconds_from_ns(ns), q, qd)
            failure = (
                None
                if np.all(np.isfinite(out.efforts))
                else f"non-finite efforts {out.efforts.tolist()}"
            )
        except (ArithmeticError, ValueError) as exc:
            out, failure = None, f"the control law failed ({exc})"
        if failure is None:
            efforts, limited = out.efforts, out.limited
            self._last_effort = efforts
            level = WARN if limited.any() else OK
        else:
            efforts, limited = self._guard(ns, settings, failure)
            level = ERROR
        if out is not None:
            mode, distance, demanded, x_d, error = (
                out.mode,
                out.distance,
                out.demanded,
                out.x_d,
                out.error,
            )
        else:
            distance = singularity_distance(q)
            mode = (
                MODIFIED
                if settings.switching and in_neighbourhood(distance, settings.singularity_eps)
                else REGULAR
            )
            demanded = x_d = error = np.full(3, math.nan)
        self._effort_pub.publish(effort_command_cdr(ns, efforts))
        self._desired_pub.publish(pose_cdr(ns, x_d))
        self._error_pub.publish(vector3_cdr(ns, error))
        status = ControllerStatus(
            int(mode),
            float(distance),
            tuple(bool(v) for v in limited),
            tuple(float(v) for v in demanded),
            self._nonfinite_count,
        )
        self._diag_pub.publish(
            diagnostics_cdr(ns, CONTROLLER_STATUS, level, MODE_NAMES[mode], status.values())
        )


def _help_epilog() -> str:
    """The parameter list shown by --help."""
    lines = ["parameters (--ros-args -p NAME:=VALUE; read-only ones only at start-up):"]
    for spec in PARAMETER_SPECS:
        extra = f"; {spec.constraints}" if spec.constraints else ""
        ro = ", read-only" if spec.read_only else ""
        lines.append(f"  {spec.name} (default {spec.default!r}{ro}): {spec.description}{extra}")
    return "\n".join(lines)


def _fail(message: str) -> NoReturn:
    """Print one error line on stderr and exit with status 2."""
    print(f"rpr-controller: error: {message}", file=sys.stderr)
    raise SystemExit(2)


def main(args: list[str] | None = None) -> None:
    """Run the controller node until Ctrl-C; exit 2 with one line on a bad parameter."""
    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(
        prog="rpr-controller",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Switching inverse-dynamics controller of the 2-RPR manipulator: answers every "
        f"{TOPIC_JOINT_STATES} message with {TOPIC_EFFORT_COMMANDS}, {TOPIC_DESIRED_POSE}, "
        f"{TOPIC_TRACKING_ERROR} and {TOPIC_DIAGNOSTICS}.",
        epilog=_help_epilog(),
    )
    try:
        user_args = remove_ros_args(argv)[1:]
    except RuntimeError as exc:
        _fail(str(exc).split(". Error:")[0])
    parser.parse_args(user_args)
    rclpy.init(args=argv)
    try:
        node = ControllerNode()
    except (StartupError, ParameterException) as exc:
        rclpy.try_shutdown()
        hint = (
            " (a double needs a decimal point, e.g. 40.0 or [250.0, 300.0, 300.0])"
            if isinstance(exc, InvalidParameterTypeException)
            else ""
        )
        _fail(f"{exc}{hint}")
    # rclpy's C++ EventsExecutor: in a bare ping-pong its round trip is about 170 us
    # shorter than the SingleThreadedExecutor's (pinned, 2026-12-15).  Its spin() stalls after a few dozen
    # messages with this rclpy (measured: answers then lag by about 1 s), spin_once() does not.
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        while node.context.ok():
            executor.spin_once(timeout_sec=SPIN_PERIOD)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        if node.context.ok():
            raise  # a real failure, not Ctrl-C / SIGTERM shutting ROS down mid-publish
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
