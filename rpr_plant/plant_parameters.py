"""The plant node's ROS parameters, each declared once: name, default, description, range.

One :class:`~rpr_interfaces.node_kit.ParameterSpec` per parameter, in
declaration order (as ros2_controllers declare a controller's parameters in
one table apart from its code); :func:`plant_settings` turns the declared
values into the :class:`~rpr_plant.stepping.PlantSettings` of a run.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any, NamedTuple

from rpr_interfaces import realtime
from rpr_interfaces.command_interface import COMMAND_INTERFACES, TOPIC_FORWARD_COMMANDS
from rpr_interfaces.parameter_spec import ParameterSpec
from rpr_mechanism import Description, load_description
from rpr_mechanism.directories import mechanism_directory, robot_description, shipped_mechanisms
from rpr_plant.markers import DEFAULT_MARKERS_RATE, MAX_MARKERS_RATE
from rpr_plant.model import ManipulatorParams
from rpr_plant.ranges import DT, DURATION
from rpr_plant.sensors import MEASURED_VALUES
from rpr_plant.stepping import MODES, TIMEOUT_POLICIES, PlantSettings

__all__ = [
    "COMMAND_TIMEOUT_DEFAULTS",
    "DEFAULT_CPU_WAKEUP_LATENCY_US",
    "DEFAULT_INITIAL_Q",
    "DEFAULT_MARKERS_EPS",
    "DEFAULT_MECHANISM",
    "DEFAULT_REALTIME_PRIORITY",
    "MAX_NOISE_SEED",
    "MODE_SPEC",
    "PlantMechanism",
    "parameter_specs",
    "plant_description",
    "plant_settings",
]

COMMAND_TIMEOUT_DEFAULTS: dict[str, float] = {"lockstep": 1.0, "realtime": 0.020}
"""Default command_timeout [s of wall time] per mode: realtime reacts within 20 control steps."""
DEFAULT_INITIAL_Q: tuple[float, ...] = (1.0439, 1.1960, 1.7023, 0.7729, 5.5501)
"""The thesis' initial pose [rad, m, rad, m, rad] (before projection onto the loop closure)."""
DEFAULT_REALTIME_PRIORITY = 50
"""Default SCHED_FIFO priority of the realtime plant (see :mod:`rpr_interfaces.realtime`)."""
DEFAULT_MARKERS_EPS = math.radians(0.5)
"""Default markers_eps [rad]: the controller's default singularity_eps, 0.5 deg."""
DEFAULT_CPU_WAKEUP_LATENCY_US = 0
"""Default CPU wake-up latency request [us] (see :mod:`rpr_interfaces.realtime`): idle CPUs poll."""
DEFAULT_MECHANISM = "2rpr"
"""The description the plant's model is: the shipped 2-RPR's (``config/mechanisms/2rpr``)."""
MAX_NOISE_SEED = 2**63 - 1
"""Largest noise_seed: a ROS integer parameter is 64-bit signed."""

MODE_SPEC = ParameterSpec(
    "mode",
    MODES[0],
    "stepping mode: lockstep (wait for each command) or "
    "realtime (wall-clock schedule, zero-order hold)",
    choices=MODES,
)
"""Declared first: the default of command_timeout depends on it."""


def parameter_specs(mode: str = MODES[0]) -> list[ParameterSpec]:
    """Every parameter of the plant after ``mode``, in declaration order, for that mode."""
    defaults = ManipulatorParams()
    return [
        ParameterSpec(
            "mechanism",
            DEFAULT_MECHANISM,
            "the mechanism's description (robot.urdf + robot.yaml), published on "
            "/robot_description, whose root link is the frame of the markers: a directory "
            "relative to the working directory, or the name of one under config/mechanisms",
            constraints="a description of the 2-RPR (the plant simulates the hand-derived 2-RPR)",
        ),
        ParameterSpec("dt", 1e-3, "integration and control step [s]", DT.low, DT.high),
        ParameterSpec(
            "duration", 1.0, "simulated duration of the run [s]", DURATION.low, DURATION.high
        ),
        ParameterSpec(
            "initial_q",
            list(DEFAULT_INITIAL_Q),
            "initial joint positions theta1 zeta1 theta2 "
            "zeta2 theta3 [rad, m, rad, m, rad], projected onto the loop closure, at rest",
        ),
        ParameterSpec(
            "command_timeout",
            COMMAND_TIMEOUT_DEFAULTS[mode],
            "wall time without a valid command before the watchdog applies timeout_policy; "
            "lockstep then stops with exit code 3, realtime goes on until commands resume [s]",
            1e-3,
            3600.0,
            shown_default=", ".join(f"{v:g} in {m}" for m, v in COMMAND_TIMEOUT_DEFAULTS.items()),
        ),
        ParameterSpec(
            "timeout_policy",
            TIMEOUT_POLICIES[0],
            "efforts applied after a command timeout: "
            "zero_effort (all 0) or hold_last (the last valid command)",
            choices=TIMEOUT_POLICIES,
        ),
        ParameterSpec(
            "command_interface",
            COMMAND_INTERFACES[0],
            "how the efforts come: joint_state (sensor_msgs/JointState on /effort_commands, "
            "stamped) or forward_command (std_msgs/Float64MultiArray on command_topic, "
            "T1 [N.m], F1 [N], F2 [N] in the order theta1, zeta1, zeta2, as ros2_control's "
            "forward command controllers take them; paired with the states by order of arrival)",
            choices=COMMAND_INTERFACES,
        ),
        ParameterSpec(
            "command_topic",
            TOPIC_FORWARD_COMMANDS,
            "topic of the forward commands (command_interface forward_command)",
            constraints="an absolute ROS topic name",
        ),
        ParameterSpec("publish_clock", True, "publish the simulated time on /clock"),
        ParameterSpec(
            "required_subscribers",
            1,
            "subscriptions on /joint_states to wait for before stepping",
            1,
            1000,
        ),
        ParameterSpec(
            "startup_timeout",
            30.0,
            "wall time to wait for subscribers and a controller before exit code 3 [s]",
            0.1,
            3600.0,
        ),
        ParameterSpec(
            "realtime_priority",
            DEFAULT_REALTIME_PRIORITY,
            "realtime mode: SCHED_FIFO priority of the plant's loop thread while it keeps its "
            "deadlines, 0 for the normal scheduler (needs CAP_SYS_NICE; without, the plant logs "
            "so and runs normally)",
            0,
            realtime.MAX_PRIORITY,
        ),
        ParameterSpec(
            "cpu_wakeup_latency_us",
            DEFAULT_CPU_WAKEUP_LATENCY_US,
            "CPU wake-up latency requested from the kernel (/dev/cpu_dma_latency) while the run "
            f"goes on, {realtime.NO_REQUEST} for no request; 0 keeps idle CPUs polling, so "
            "messages and deadlines are served without a wake-up delay [us]",
            realtime.NO_REQUEST,
            realtime.MAX_LATENCY_US,
        ),
        ParameterSpec(
            "measurement_noise_std",
            [0.0] * MEASURED_VALUES,
            "standard deviations of the Gaussian noise on the measured theta1 zeta1 theta2 zeta2 "
            "theta3 and then their rates, which go out on /joint_states; when any is > 0 the true "
            "state goes out on /plant/true_joint_states too [rad, m, rad, m, rad, then per s]",
            constraints=f"{MEASURED_VALUES} numbers >= 0",
        ),
        ParameterSpec(
            "noise_seed",
            0,
            "seed of the measurement noise: the same seed draws the same noise as the offline "
            "engine (rpr_plant.sensors)",
            0,
            MAX_NOISE_SEED,
        ),
        ParameterSpec(
            "markers_rate",
            DEFAULT_MARKERS_RATE,
            "rate of /platform/markers, the mechanism drawn for a viewer, 0 for none; every "
            "round(1 / (markers_rate dt)) steps [Hz of simulated time]",
            0.0,
            MAX_MARKERS_RATE,
        ),
        ParameterSpec(
            "markers_eps",
            DEFAULT_MARKERS_EPS,
            "distance to the drive singularity below which /platform/markers draws the "
            "platform red; give it the controller's singularity_eps [rad]",
            0.0,
            math.pi / 2,
        ),
    ] + [
        ParameterSpec(
            f"manipulator.{f.name}",
            float(getattr(defaults, f.name)),
            f"plant model: {f.name} [{ManipulatorParams.unit(f.name)}]",
        )
        for f in fields(ManipulatorParams)
    ]


def plant_settings(mode: str, values: Mapping[str, Any]) -> PlantSettings:
    """The settings of a run from the declared values (``values``: name -> value, after ``mode``).

    ValueError naming a value that cannot be used.
    """
    return PlantSettings.from_values(
        mode=mode,
        dt=values["dt"],
        duration=values["duration"],
        command_timeout=values["command_timeout"],
        timeout_policy=values["timeout_policy"],
        initial_q=values["initial_q"],
        measurement_noise_std=values["measurement_noise_std"],
        noise_seed=values["noise_seed"],
        manipulator={f.name: values[f"manipulator.{f.name}"] for f in fields(ManipulatorParams)},
    )


class PlantMechanism(NamedTuple):
    """The description the plant runs and its URDF text, exactly as robot.urdf holds it."""

    description: Description
    urdf: str


def _structure(description: Description) -> tuple:
    """What the plant's model fixes: open-tree joints and types, actuators, loops, task."""
    joints = tuple((j.name, j.type) for j in description.moving_joints)
    return joints, description.actuated, description.closure_types, description.task


def _structure_text(description: Description) -> str:
    """:func:`_structure` in words, for the refusal."""
    joints, actuated, loops, task = _structure(description)
    return (
        f"joints {', '.join(f'{name} ({kind})' for name, kind in joints)}, actuated "
        f"{', '.join(actuated)}, loops {', '.join(loops)}, task {', '.join(task)}"
    )


def plant_description(value: str, base: str | Path | None = None) -> PlantMechanism:
    """The description ``mechanism`` names (relative to ``base``, default the cwd), its URDF.

    Resolved by :func:`rpr_mechanism.directories.mechanism_directory`.  ValueError (a
    :class:`~rpr_mechanism.DescriptionError`, one sentence) if it names no usable
    description, or one whose open-tree joints, actuated joints, loop types or task differ
    from the shipped 2-RPR's: the plant's model is the hand-derived 2-RPR.
    """
    directory = mechanism_directory(
        value, Path.cwd() if base is None else base, "the working directory"
    )
    description = load_description(directory)
    reference = load_description(shipped_mechanisms() / DEFAULT_MECHANISM)
    if _structure(description) != _structure(reference):
        raise ValueError(
            f"mechanism={value!r} ({directory}) is not a description of the 2-RPR, the one "
            f"mechanism the plant simulates: it has {_structure_text(description)} where the "
            f"2-RPR has {_structure_text(reference)}"
        )
    return PlantMechanism(description, robot_description(directory))
