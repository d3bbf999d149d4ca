"""The controller node's ROS parameters, each declared once: name, default, unit, range.

What the values mean is :mod:`rpr_control.configuration`'s business; this
module only declares them (:class:`rpr_interfaces.node_kit.ParameterSpec`),
as ros2_controllers declares a controller's parameters apart from its code.
The :data:`TUNABLE_SPECS` may change while the node runs; the others are
fixed at start-up.
"""

from __future__ import annotations

import math
from dataclasses import fields

from rpr_control.law import CONTROLLER_TYPES, ControllerSettings
from rpr_control.paths import PATH_TYPES, LinePath
from rpr_control.trajectory import TIME_LAWS
from rpr_interfaces.command_interface import COMMAND_INTERFACES, TOPIC_FORWARD_COMMANDS
from rpr_interfaces.contract import ACTUATED_JOINT_NAMES
from rpr_interfaces.parameter_spec import ParameterSpec
from rpr_plant.markers import DEFAULT_MARKERS_RATE, MAX_MARKERS_RATE
from rpr_plant.model import MODEL_ERROR_PARAMETERS, ManipulatorParams
from rpr_plant.ranges import DT, DURATION, MASS_SCALE

__all__ = [
    "COMMAND_SPECS",
    "MANIPULATOR_SPECS",
    "MARKER_SPECS",
    "MOTION_SPECS",
    "PARAMETER_SPECS",
    "TUNABLE_NAMES",
    "TUNABLE_SPECS",
]

_SETTINGS = ControllerSettings()
_LINE = LinePath()
_ARC = "path.type arc"
_WAYPOINTS = "path.type waypoints"
_GAINS = (
    "c1 > 0 and c2 > 0, or c1 = c2 = c3 = 0; set alone, the other gains start from the "
    "binomial ones, and c1 or c2 set to 0 returns to binomial gains"
)

TUNABLE_SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "controller_type",
        _SETTINGS.controller_type,
        "command acceleration: PD (Eq. 3.17) or PID (Eq. 4.236)",
        read_only=False,
        choices=CONTROLLER_TYPES,
    ),
    ParameterSpec(
        "omega0",
        _SETTINGS.omega0,
        "binomial gain frequency [rad/s]",
        low=0.0,
        high=1e4,
        read_only=False,
        low_open=True,
    ),
    ParameterSpec(
        "c1",
        0.0,
        "explicit gain C1 [1/s]; 0: binomial gains from omega0",
        low=0.0,
        high=1e9,
        read_only=False,
        constraints=_GAINS,
    ),
    ParameterSpec(
        "c2",
        0.0,
        "explicit gain C2 [1/s^2]; 0: binomial gains from omega0",
        low=0.0,
        high=1e9,
        read_only=False,
        constraints=_GAINS,
    ),
    ParameterSpec(
        "c3",
        0.0,
        "explicit integral gain C3 [1/s^3], used by PID only",
        low=0.0,
        high=1e9,
        read_only=False,
        constraints="needs c1 > 0 and c2 > 0; set alone, c1 and c2 start from the binomial gains",
    ),
    ParameterSpec(
        "singularity_eps",
        _SETTINGS.singularity_eps,
        "half-width of the singularity neighbourhood where the modified law runs [rad]",
        low=0.0,
        high=math.pi / 2,
        read_only=False,
        low_open=True,
        high_open=True,
    ),
    ParameterSpec(
        "blend_width",
        _SETTINGS.blend_width,
        "width of the band above singularity_eps over which the efforts pass smoothly from the "
        "modified to the regular law [rad]; 0: the thesis' hard switch",
        low=0.0,
        high=math.pi / 2,
        read_only=False,
        high_bound="pi/2 - singularity_eps",
    ),
    ParameterSpec(
        "switching",
        _SETTINGS.switching,
        "switch to the modified law (Eq. 4.224) near the singularity; false: regular law only",
        read_only=False,
    ),
    ParameterSpec(
        "saturate",
        _SETTINGS.saturate,
        "clip the efforts to +-effort_limits",
        read_only=False,
    ),
    ParameterSpec(
        "effort_limits",
        list(_SETTINGS.effort_limits),
        "actuator limits [T1 N.m, F1 N, F2 N]",
        read_only=False,
        constraints="three values, each in (0, 1e+09]",
    ),
)
"""The settings of the law (:func:`rpr_control.configuration.settings_from_parameters`)."""

MOTION_SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec("trajectory", "consistent", "time law along the path", choices=TIME_LAWS),
    ParameterSpec("path.type", "line", "kind of path", choices=tuple(PATH_TYPES)),
    ParameterSpec("path.x0", _LINE.x0, "start of the straight path, x [m]"),
    ParameterSpec("path.y0", _LINE.y0, "start of the straight path, y [m]"),
    ParameterSpec("path.direction", _LINE.direction, "direction of the straight path [rad]"),
    ParameterSpec(
        "path.length", _LINE.length, "length of the straight path [m]", constraints="> 0 m"
    ),
    ParameterSpec(
        "path.theta3",
        _LINE.theta3,
        "platform angle theta3: constant along the straight path, at the start of the arc [rad]",
    ),
    ParameterSpec(
        "path.center",
        [0.60, 0.69],
        "centre of the arc [x m, y m]",
        constraints=f"two values; {_ARC}",
    ),
    ParameterSpec("path.radius", 0.30, "radius of the arc [m]", constraints=f"> 0 m; {_ARC}"),
    ParameterSpec(
        "path.start",
        math.radians(50.0),
        "angle of the arc's first point seen from its centre, from the x axis [rad]",
        constraints=_ARC,
    ),
    ParameterSpec(
        "path.sweep",
        math.radians(300.0),
        "signed angle the arc sweeps, > 0 counter-clockwise [rad]",
        constraints=f"nonzero, within [-2 pi, 2 pi]; {_ARC}",
    ),
    ParameterSpec(
        "path.theta3_end",
        math.nan,
        "platform angle at the end of the arc, linear in s from path.theta3 [rad]",
        constraints=f"nan: constant; {_ARC}",
    ),
    ParameterSpec(
        "path.points",
        [0.80, 0.92, math.radians(320.0), -0.26, 0.30, math.radians(280.0)],
        "the waypoints' poses, flat: x [m], y [m], theta3 [rad] of each in turn",
        constraints=f"a multiple of 3 values, at least 6; {_WAYPOINTS}",
    ),
    ParameterSpec("duration", 1.0, "duration of the motion [s]", DURATION.low, DURATION.high),
    ParameterSpec(
        "crossings.t",
        [0.62],
        "time of each drive-singular crossing in path order, consistent trajectory [s]",
        constraints="increasing, within (0, duration); one per crossing of the path",
    ),
    ParameterSpec(
        "crossings.v",
        [1.7],
        "path speed at each crossing, consistent trajectory [m/s]",
        constraints="> 0; as many as crossings.t",
    ),
    ParameterSpec(
        "crossings.auto",
        False,
        "the planner chooses the crossings' times and speeds (crossings.t and .v unused)",
    ),
    ParameterSpec(
        "dt", 0.001, "sampling period, the step of the PID integral [s]", DT.low, DT.high
    ),
    ParameterSpec(
        "model.mass_scale",
        1.0,
        "controller model masses and inertias / manipulator.* ones",
        constraints=f"within {MASS_SCALE}",
    ),
    ParameterSpec(
        "model.factors",
        [1.0] * len(MODEL_ERROR_PARAMETERS),
        "parameter error: the factor on each of "
        f"{' '.join(MODEL_ERROR_PARAMETERS)} of the controller's model (after model.mass_scale)",
        constraints=f"{len(MODEL_ERROR_PARAMETERS)} numbers > 0",
    ),
)
"""The desired motion, the sampling period and the scale and factors of the controller's model."""

MANIPULATOR_SPECS: tuple[ParameterSpec, ...] = tuple(
    ParameterSpec(
        f"manipulator.{f.name}",
        float(f.default),
        f"manipulator parameter {f.name} of the controller's model "
        f"(before model.mass_scale) [{ManipulatorParams.unit(f.name)}]",
    )
    for f in fields(ManipulatorParams)
)
"""One per field of :class:`~rpr_plant.model.ManipulatorParams`, its default the thesis' value."""

MARKER_SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "markers_rate",
        DEFAULT_MARKERS_RATE,
        "rate of the desired-pose markers on /controller/markers, 0 for none (the desired path "
        "goes out once regardless); every round(1 / (markers_rate dt)) steps [Hz of simulated "
        "time]",
        0.0,
        MAX_MARKERS_RATE,
    ),
)
"""What the controller draws for a viewer."""

COMMAND_SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "command_interface",
        COMMAND_INTERFACES[0],
        "how the efforts go out: joint_state (sensor_msgs/JointState on /effort_commands, "
        "stamped like the state answered) or forward_command (std_msgs/Float64MultiArray on "
        "command_topic in the order of actuated_joints [N.m, N], what ros2_control's "
        "effort_controllers/JointGroupEffortController takes; one zero command on shutdown)",
        choices=COMMAND_INTERFACES,
    ),
    ParameterSpec(
        "command_topic",
        TOPIC_FORWARD_COMMANDS,
        "topic of the forward commands: /<controller name>/commands of the forward command "
        "controller (command_interface forward_command)",
        constraints="an absolute ROS topic name",
    ),
    ParameterSpec(
        "actuated_joints",
        list(ACTUATED_JOINT_NAMES),
        "the order of a forward command's values: the forward command controller's joints "
        "parameter (efforts T1 [N.m] on theta1, F1 [N] on zeta1, F2 [N] on zeta2)",
        constraints=f"each of {', '.join(ACTUATED_JOINT_NAMES)} exactly once",
    ),
)
"""How the efforts reach the plant or a robot (:mod:`rpr_interfaces.command_interface`)."""

PARAMETER_SPECS: tuple[ParameterSpec, ...] = (
    TUNABLE_SPECS + MOTION_SPECS + MANIPULATOR_SPECS + COMMAND_SPECS + MARKER_SPECS
)
"""Every parameter of the node, in declaration order."""

TUNABLE_NAMES: tuple[str, ...] = tuple(s.name for s in TUNABLE_SPECS)
"""The names of the parameters that may change while the node runs."""
