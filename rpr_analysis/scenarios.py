"""Scenario files (``config/scenarios.yaml``) turned into run definitions.

A scenario is the thesis' Table 1 row (or one of the inconsistent runs, or
a path of one's own) merged over the file's ``defaults``.
:func:`load_scenario` validates every key and value, the path against the
manipulator and the time law (:func:`scenario_from_dict`), and reports a
problem as one sentence naming the file, the scenario, the key and what is
accepted.

The keys (SI units; angles named ``*_deg`` in degrees):

* ``path``: ``{type: line, x0, y0, direction_deg, length, theta3_deg}`` (no
  ``type``: a line), ``{type: arc, center: [x, y], radius, start_deg,
  sweep_deg, theta3_deg, theta3_end_deg (optional)}`` or ``{type:
  waypoints, points: [[x, y, theta3_deg], ...]}``; a scenario's path of
  another type than the defaults' replaces it whole;
* ``trajectory``: ``consistent | cubic | thesis_sextic``; for
  ``consistent``, ``crossings``: ``auto`` or ``[{t: s, v: m/s}, ...]``
  (one per crossing, in path order), or ``t_d`` / ``v_d``, the shorthand
  for a path that crosses once (not used by a path that never crosses);
* ``initial_q``: [rad, m, rad, m, rad], projected onto the loop closure;
  absent or null: the run starts exactly on the path's first pose, at rest;
* ``duration``, ``dt``, ``mass_scale`` and ``controller`` (the settings;
  its optional ``blend_width_deg``, 0 if absent, is the band of the blended
  law above ``eps_deg``, :class:`~rpr_control.law.ControllerSettings`).

A scenario with ``mechanism: DIR`` (relative to the file, or a name under
``config/mechanisms/``) runs that mechanism through the engine
(:func:`mechanism_scenario`; docs/mechanisms.md, "Scenarios for a mechanism"):
its path in task coordinates (``yaw_deg`` / ``yaw_end_deg``), ``effort_limits``
one per actuated joint, ``initial_q`` null or ``{joint: value}``, and only the
mechanism-independent keys taken from the defaults (:func:`mechanism_defaults`).
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from rpr_control import mechanism_paths, paths
from rpr_control.configuration import crossing_parameters, path_parameters
from rpr_control.law import ControllerSettings, check_hand_effort_limits
from rpr_control.planner import AUTO, Model, MotionPlan, find_crossings, plan_motion
from rpr_control.trajectory import TIME_LAWS, DesiredMotion
from rpr_mechanism import DescriptionError, Mechanism, load_mechanism
from rpr_mechanism.directories import mechanism_directory
from rpr_mechanism.kinematics import KinematicsError, project_onto_closure
from rpr_mechanism.yaml_files import RefusedYamlError, load_yaml
from rpr_plant import ranges
from rpr_plant.model import (
    MODEL_ERROR_PARAMETERS,
    ManipulatorParams,
    inverse_kinematics,
    project_onto_loop_closure,
)

__all__ = [
    "CONFIG_DIR_NAME",
    "LOOP_CLOSURE_TOLERANCE",
    "MIN_LEG_LENGTH",
    "SCENARIO_ID_MAX_LENGTH",
    "SCENARIO_ID_PATTERN",
    "THESIS_SCENARIOS",
    "ConfigError",
    "Scenario",
    "check_keys",
    "check_scenario_id",
    "config_dir",
    "file_name_part",
    "inconsistency_warning",
    "load_manipulator",
    "load_scenario",
    "load_scenarios",
    "mechanism_defaults",
    "mechanism_scenario",
    "node_parameters",
    "read_yaml",
    "recorded_crossing_times",
    "recorded_thesis",
    "recording_metadata",
    "ros_parameter_file",
    "run_metadata",
    "scenario_from_dict",
    "scenario_mechanism",
    "thesis_scenario",
    "with_timing",
]

CONFIG_DIR_NAME = "config"


SCENARIO_ID_PATTERN = "[A-Za-z0-9][A-Za-z0-9._-]*"
"""The scenario ids accepted (a regular expression the whole id must match): they name files."""

SCENARIO_ID_MAX_LENGTH = 64
"""The longest scenario id accepted [characters]: with the tools' prefixes and time stamps
its file names stay far below the 255 bytes a file name may have."""

LOOP_CLOSURE_TOLERANCE = 0.05
"""Largest change of theta2 [rad] and of zeta2 [m] that projecting initial_q
onto the loop closure may make: beyond it initial_q is not a pose of the
manipulator (a typo, or another manipulator's pose), not a rounded one.  For a
mechanism's scenario, the largest change of any joint [rad or m]."""

MIN_LEG_LENGTH = 0.01
"""Shortest leg length [m] a scenario's path may reach: 1 cm.  A leg's joint rates grow as
1 / zeta near its base (|Gamma| = zeta1 zeta2): at the thesis' path speeds of 1-3 m/s a 1 cm leg
turns at 100-300 rad/s, so a path that close to a base is a mistake, not a motion."""

THESIS_SCENARIOS: tuple[str, ...] = (
    *(str(i) for i in range(1, 13)),
    "inconsistent",
    "inconsistent-saturated",
)
"""The ids of the thesis' runs in the shipped scenario file: Table 1 and Figures 8-14."""


def config_dir() -> Path:
    """Directory holding manipulator.yaml and scenarios.yaml.

    The source tree's ``config/`` (editable install) or, on a colcon install,
    ``share/rpr_singularity_control/config``.
    """
    here = Path(__file__).resolve().parents[1] / CONFIG_DIR_NAME
    if here.is_dir():
        return here
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory("rpr_singularity_control")) / CONFIG_DIR_NAME


class ConfigError(ValueError):
    """A configuration file is unreadable or holds an invalid value."""


def read_yaml(path: Path) -> dict[str, Any]:
    """Parse a YAML mapping; ConfigError naming the file on any problem.

    Numbers are read as YAML 1.2 and ROS 2 read them (``3.5e1`` is 35.0); a key given
    twice in one mapping, or an integer the two read differently (``017``), is refused
    (:class:`rpr_mechanism.yaml_files.Yaml12Loader`).
    """
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    try:
        data = load_yaml(text)
    except RefusedYamlError as exc:
        raise ConfigError(f"{path}: {exc.sentence}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{path}: is not valid YAML{where}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: must hold a mapping of keys to values")
    return data


def load_manipulator(path: Path | None = None) -> ManipulatorParams:
    """The manipulator parameters of ``config/manipulator.yaml`` (or ``path``)."""
    path = config_dir() / "manipulator.yaml" if path is None else Path(path)
    data = read_yaml(path)
    try:
        return ManipulatorParams.from_dict(data)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: {exc}") from None


@dataclass(frozen=True)
class Scenario:
    """Everything one run needs; SI units and radians.

    ``initial_q`` (5,) the plant's start (projected onto the loop closure),
    or None to start exactly on the path's first pose; ``crossings`` the
    consistent planner's request (AUTO or one (t [s], v [m/s]) per crossing,
    the t_d / v_d shorthand resolved; empty for the other time laws).

    ``mechanism``: None for the hand-derived 2-RPR (``plant`` below is a
    ManipulatorParams), else the scenario's :class:`rpr_mechanism.Mechanism`, which
    is then the plant the methods take (``scenario.mechanism`` for the true plant);
    ``initial_q`` is then (m,) in its joint order, the path's pose (x, y, theta3)
    holds its task (:func:`rpr_control.mechanism_paths.task_columns`) and the
    controller's ``singularity_eps`` / ``blend_width`` are in the unit of its
    singularity distance (rad, or unitless).
    """

    id: str
    duration: float
    dt: float
    initial_q: tuple[float, ...] | None
    path: paths.Path
    trajectory: str
    crossings: str | tuple[tuple[float, float], ...]
    controller: ControllerSettings
    mass_scale: float
    mechanism: Mechanism | None = None

    @property
    def steps(self) -> int:
        """Number of control steps (duration / dt, rounded)."""
        return int(round(self.duration / self.dt))

    def controller_model(self, plant: Model) -> Model:
        """The controller's own model: the plant's parameters scaled by ``mass_scale``.

        For a mechanism, one model per plant and scale (cached), so that its plans are too;
        its plant is a Mechanism of the scenario's description (TypeError otherwise: the
        hand-derived parameters would plan another manipulator's motion).
        """
        if self.mechanism is not None:
            if not isinstance(plant, Mechanism):
                raise TypeError(
                    f"scenario {self.id} runs the mechanism {self.mechanism.name!r}: its plant is "
                    f"a Mechanism (scenario.mechanism), not {type(plant).__name__}"
                )
            return _scaled_mechanism(plant, self.mass_scale)
        return plant.scaled(self.mass_scale)

    def plan(self, model: Model) -> MotionPlan:
        """The desired motion and its crossings, planned with the controller's model (cached)."""
        return plan_motion(model, self.path, self.trajectory, self.duration, self.crossings)

    def motion(self, model: Model) -> DesiredMotion:
        """The desired motion, planned with the controller's model."""
        return self.plan(model).motion

    def start_q(self, plant: Model) -> np.ndarray:
        """The plant's initial joint values before projection, shape (5,) [rad, m, rad, m, rad].

        initial_q, or the path's first pose by inverse kinematics (a mechanism's: (m,),
        solved near its home, :func:`rpr_control.mechanism_paths.initial_configuration`).
        """
        if self.initial_q is not None:
            return np.array(self.initial_q)
        if self.mechanism is not None:
            return mechanism_paths.initial_configuration(plant, self.path)
        q, _ = inverse_kinematics(plant, self.path.pose(0.0))
        return q

    def initial_state(self, plant: Model) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`start_q` projected onto the loop closure, at rest.

        A mechanism's keeps its effector's branch
        (:func:`rpr_mechanism.kinematics.project_onto_closure`).
        """
        if self.mechanism is not None:
            q = self.start_q(plant)
            return project_onto_closure(plant, q, np.zeros_like(q))
        return project_onto_loop_closure(plant, self.start_q(plant), np.zeros(5))


_TOP_KEYS = {"duration", "dt", "path", "trajectory", "controller", "mass_scale"}
_OPTIONAL_TOP_KEYS = {"initial_q", "t_d", "v_d", "crossings"}
_PATH_KEYS: dict[str, tuple[set[str], set[str]]] = {
    "line": ({"x0", "y0", "direction_deg", "length", "theta3_deg"}, set()),
    "arc": ({"center", "radius", "start_deg", "sweep_deg", "theta3_deg"}, {"theta3_end_deg"}),
    "waypoints": ({"points"}, set()),
}
"""path.type -> (required keys, optional keys) besides ``type``."""
_CONTROLLER_KEYS = {
    "controller_type",
    "omega0",
    "eps_deg",
    "switching",
    "saturate",
    "effort_limits",
}
_OPTIONAL_CONTROLLER_KEYS = {"c1", "c2", "c3", "blend_width_deg"}


def _path_type(path: Any) -> Any:
    """The ``type`` of a scenario's path mapping (``line`` when it has none)."""
    return path.get("type", "line") if isinstance(path, dict) else None


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` merged into ``base``, mapping by mapping.

    A ``path`` of another type than the base's replaces it whole: the keys
    of one path type mean nothing to another.
    """
    out = dict(base)
    for key, value in over.items():
        replace_path = key == "path" and _path_type(value) != _path_type(out.get(key))
        out[key] = (
            _merge(out[key], value)
            if isinstance(value, dict) and isinstance(out.get(key), dict) and not replace_path
            else value
        )
    return out


def _number(where: str, key: str, value: Any, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{where}: {key}={value!r} must be a finite number")
    if positive and value <= 0:
        raise ConfigError(f"{where}: {key}={value!r} must be > 0")
    return float(value)


def _ranged(where: str, key: str, value: Any, accepted: ranges.Range) -> float:
    """A finite number within ``accepted``, the range the nodes take (:mod:`rpr_plant.ranges`)."""
    number = _number(where, key, value)
    try:
        return accepted.check(key, number)
    except ValueError as exc:
        raise ConfigError(f"{where}: {exc} (the range of the plant and controller nodes)") from None


def _timing(where: str, duration: Any, dt: Any) -> tuple[float, float]:
    """(duration, dt) [s] checked: each within its range, dt not longer than the duration."""
    duration = _ranged(where, "duration", duration, ranges.DURATION)
    dt = _ranged(where, "dt", dt, ranges.DT)
    if dt > duration:
        raise ConfigError(f"{where}: dt={dt!r} s must not exceed duration={duration!r} s")
    return duration, dt


def with_timing(
    scenario: Scenario, duration: Any, dt: Any, plant: ManipulatorParams, where: str
) -> Scenario:
    """``scenario`` over ``duration`` with the step ``dt`` [s], checked as a scenario file's are.

    The ranges (:mod:`rpr_plant.ranges`) and the time law planned anew with
    the controller's model; ConfigError naming ``where`` (the file that
    sets them) and the scenario.
    """
    if (duration, dt) == (scenario.duration, scenario.dt):
        return scenario
    where = f"{where} (scenario {scenario.id})"
    duration, dt = _timing(where, duration, dt)
    changed = replace(scenario, duration=duration, dt=dt)
    try:
        changed.plan(changed.controller_model(plant))
    except ValueError as exc:
        raise ConfigError(f"{where}: duration: {exc}") from None
    return changed


def check_keys(
    where: str | Path,
    section: str,
    data: Any,
    required: set[str],
    optional: set[str] = frozenset(),
    error: type[ValueError] = ConfigError,
    whole: str = "the file",
) -> dict[str, Any]:
    """``data`` as a mapping with the ``required`` keys and no key beyond ``optional``.

    Otherwise ``error`` naming ``where`` and the key (``section.key``); ``whole`` names the
    top-level mapping (``section`` "") in the message that it is not a mapping.
    """
    if not isinstance(data, dict):
        raise error(f"{where}: {section or whole} must be a mapping")
    prefix = section + "." if section else ""
    unknown = sorted(str(k) for k in set(data) - required - optional)
    if unknown:
        raise error(
            f"{where}: unknown key '{prefix}{unknown[0]}'; "
            f"accepted: {', '.join(sorted(required | optional))}"
        )
    missing = sorted(required - set(data))
    if missing:
        raise error(f"{where}: missing key '{prefix}{missing[0]}'")
    return data


def _pair(where: str, key: str, value: Any) -> tuple[float, float]:
    """Two numbers [x, y] of a path key."""
    if not isinstance(value, list) or len(value) != 2:
        raise ConfigError(f"{where}: {key}={value!r} must be two numbers [x, y] in m")
    return tuple(_number(where, key, v) for v in value)


def _path(where: str, data: Any) -> paths.Path:
    """The path of a scenario's ``path`` mapping (lengths in m, angles named *_deg in degrees)."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: path must be a mapping")
    kind = _path_type(data)
    if kind not in _PATH_KEYS:
        raise ConfigError(f"{where}: path.type={kind!r} is not one of {', '.join(_PATH_KEYS)}")
    required, optional = _PATH_KEYS[kind]
    data = check_keys(where, "path", data, required, optional | {"type"})

    def angle(key: str) -> float:
        return math.radians(_number(where, f"path.{key}", data[key]))

    if kind == "line":
        return paths.LinePath(
            x0=_number(where, "path.x0", data["x0"]),
            y0=_number(where, "path.y0", data["y0"]),
            direction=angle("direction_deg"),
            length=_number(where, "path.length", data["length"], positive=True),
            theta3=angle("theta3_deg"),
        )
    if kind == "arc":
        return paths.ArcPath(
            center=_pair(where, "path.center", data["center"]),
            radius=_number(where, "path.radius", data["radius"], positive=True),
            start=angle("start_deg"),
            sweep=angle("sweep_deg"),
            theta3=angle("theta3_deg"),
            theta3_end=angle("theta3_end_deg") if "theta3_end_deg" in data else None,
        )
    points = data["points"]
    if not isinstance(points, list) or len(points) < 2:
        raise ConfigError(
            f"{where}: path.points={points!r} must list at least two poses [x m, y m, theta3_deg]"
        )
    poses = []
    for i, point in enumerate(points):
        if not isinstance(point, list) or len(point) != 3:
            raise ConfigError(
                f"{where}: path.points[{i}]={point!r} must be three numbers [x m, y m, theta3_deg]"
            )
        x, y, theta3 = (_number(where, f"path.points[{i}]", v) for v in point)
        poses.append((x, y, math.radians(theta3)))
    return paths.WaypointPath(tuple(poses))


def _crossing_list(where: str, value: Any) -> str | tuple[tuple[float, float], ...]:
    """``crossings``: ``auto``, or a list of ``{t: s, v: m/s}`` mappings, one per crossing."""
    if value == AUTO:
        return AUTO
    if not isinstance(value, list):
        raise ConfigError(
            f"{where}: crossings={value!r} must be auto or a list of {{t: s, v: m/s}}, "
            "one per crossing of the path in path order"
        )
    out = []
    for i, item in enumerate(value):
        item = check_keys(where, f"crossings[{i}]", item, {"t", "v"})
        out.append(
            (
                _number(where, f"crossings[{i}].t", item["t"]),
                _number(where, f"crossings[{i}].v", item["v"]),
            )
        )
    return tuple(out)


def _crossing_request(
    where: str, data: dict[str, Any], path: paths.Path, plant: Model
) -> str | tuple[tuple[float, float], ...]:
    """The consistent planner's request: ``crossings``, else the t_d / v_d shorthand.

    The shorthand times the crossing of a path that crosses once; a path
    without crossings has nothing to time (it is not used), and one that
    crosses several times needs ``crossings``.
    """
    if "crossings" in data:
        return _crossing_list(where, data["crossings"])
    missing = sorted({"t_d", "v_d"} - set(data))
    if missing:
        raise ConfigError(
            f"{where}: missing key '{missing[0]}' (or crossings): trajectory='consistent' needs "
            "the time and the speed of each crossing, or crossings auto"
        )
    found = find_crossings(plant, path).s
    if len(found) > 1:
        where_s = ", ".join(f"{s:.4f}" for s in found)
        raise ConfigError(
            f"{where}: t_d/v_d time one crossing, but the path crosses the drive singularity "
            f"{len(found)} times (at s = {where_s} m); give crossings: [{{t, v}}, ...] "
            "(one per crossing) or crossings: auto"
        )
    return ((float(data["t_d"]), float(data["v_d"])),) if found else ()


def _settings(where: str, ctrl: dict[str, Any], unit: str) -> ControllerSettings:
    """The ControllerSettings of a scenario's ``controller`` mapping (its keys checked).

    ``unit``: ``deg`` -- eps_deg and blend_width_deg, in degrees (the hand-derived 2-RPR
    and a mechanism with ``singularity_angle``) -- or ``1``: eps and blend_width, the
    unitless measure of a mechanism without one, eps in (0, 1) and blend_width at most
    1 - eps.
    """
    omega0 = _number(where, "controller.omega0", ctrl["omega0"])
    if unit == "deg":
        eps = math.radians(_number(where, "controller.eps_deg", ctrl["eps_deg"]))
        blend = math.radians(
            _number(where, "controller.blend_width_deg", ctrl.get("blend_width_deg", 0.0))
        )
    else:
        eps = _number(where, "controller.eps", ctrl["eps"])
        blend = _number(where, "controller.blend_width", ctrl.get("blend_width", 0.0))
        if not 0.0 < eps < 1.0 or not 0.0 <= blend <= 1.0 - eps:
            raise ConfigError(
                f"{where}: controller.eps={eps!r} and controller.blend_width={blend!r} must "
                "satisfy 0 < eps < 1 and 0 <= blend_width <= 1 - eps (the unitless distance "
                "to the drive singularity, in [0, 1])"
            )
    limits = ctrl["effort_limits"]
    return ControllerSettings(
        controller_type=ctrl["controller_type"],
        omega0=omega0,
        c1=ctrl.get("c1"),
        c2=ctrl.get("c2"),
        c3=ctrl.get("c3"),
        singularity_eps=eps,
        blend_width=blend,
        switching=ctrl["switching"],
        saturate=ctrl["saturate"],
        effort_limits=tuple(limits) if isinstance(limits, list) else limits,
    )


def _check_trajectory(where: str, data: dict[str, Any]) -> None:
    """ConfigError unless ``trajectory`` is one of :data:`~rpr_control.trajectory.TIME_LAWS`."""
    if data["trajectory"] not in TIME_LAWS:
        raise ConfigError(
            f"{where}: trajectory={data['trajectory']!r} is not one of {', '.join(TIME_LAWS)}"
        )


def _timing_keys(where: str, data: dict[str, Any]) -> tuple[float, float, dict[str, Any], float]:
    """(duration, dt, data with t_d / v_d as numbers, mass_scale), each checked."""
    duration, dt = _timing(where, data["duration"], data["dt"])
    for key in ("t_d", "v_d"):
        if key in data:
            data = {**data, key: _number(where, key, data[key])}
    if "t_d" in data and not 0.0 < data["t_d"] < duration:
        raise ConfigError(
            f"{where}: t_d={data['t_d']!r} s must lie in (0, duration={duration!r}) s"
        )
    mass_scale = _ranged(where, "mass_scale", data["mass_scale"], ranges.MASS_SCALE)
    return duration, dt, data, mass_scale


def _planned_scenario(where: str, data: dict[str, Any], plant: Model, **fields: Any) -> Scenario:
    """The Scenario of ``fields`` with its crossing request, its time law planned.

    ``plant`` the true model (a ManipulatorParams, or the scenario's mechanism); the plan
    is made with the controller's (:meth:`Scenario.controller_model`).
    """
    consistent = data["trajectory"] == "consistent"
    scenario = Scenario(
        trajectory=data["trajectory"],
        crossings=_crossing_request(where, data, fields["path"], plant) if consistent else (),
        **fields,
    )
    try:
        scenario.plan(scenario.controller_model(plant))
    except ValueError as exc:
        key = ("crossings" if "crossings" in data else "t_d/v_d") if consistent else "trajectory"
        raise ConfigError(f"{where}: {key}: {exc}") from None
    return scenario


def scenario_from_dict(
    scenario_id: str, data: dict[str, Any], where: str, plant: ManipulatorParams
) -> Scenario:
    """Validate a merged scenario mapping and build the :class:`Scenario` for ``plant``.

    Besides every key and value: initial_q (if given) must close the loop
    (projecting it changes theta2 and zeta2 by at most
    :data:`LOOP_CLOSURE_TOLERANCE`), both leg lengths must stay above
    :data:`MIN_LEG_LENGTH` and within reach all along the path
    (:func:`rpr_control.paths.check_workspace`), the path must start and end
    farther than eps from the drive singularity
    (:func:`rpr_control.paths.check_end_clearance`), and the time law must be
    planned with the controller's model (:func:`rpr_control.planner.plan_motion`:
    a consistent law through every crossing, a given law that stays on the
    path).  ``where`` names the file in a message.  A mapping with ``mechanism``
    is a mechanism's scenario (:func:`mechanism_scenario`; ``plant`` is not used).

    Raises
    ------
    ConfigError
        The first problem found, in one sentence naming the file, the scenario and the key.
    """
    if isinstance(data, dict) and "mechanism" in data:
        return mechanism_scenario(scenario_id, data, where)
    where = f"{where} (scenario {scenario_id})"
    data = check_keys(where, "", data, _TOP_KEYS, _OPTIONAL_TOP_KEYS)
    ctrl = check_keys(
        where, "controller", data["controller"], _CONTROLLER_KEYS, _OPTIONAL_CONTROLLER_KEYS
    )
    q0 = data.get("initial_q")
    if q0 is not None:
        if not isinstance(q0, list) or len(q0) != 5:
            raise ConfigError(
                f"{where}: initial_q={q0!r} must be a list of 5 numbers [rad, m, rad, m, rad] "
                "(or null: start on the path's first pose)"
            )
        q0 = tuple(_number(where, "initial_q", v) for v in q0)
        if q0[1] <= 0.0 or q0[3] <= 0.0:
            raise ConfigError(
                f"{where}: initial_q has zeta1={q0[1]!r}, zeta2={q0[3]!r}; "
                "leg lengths must be > 0 m"
            )
    _check_trajectory(where, data)
    try:
        path = _path(where, data["path"])
        settings = check_hand_effort_limits(_settings(where, ctrl, "deg"))
    except ValueError as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"{where}: {exc}") from None
    duration, dt, data, mass_scale = _timing_keys(where, data)
    if q0 is not None:
        _check_initial_pose(q0, plant, where)
    try:
        paths.check_workspace(plant, path, MIN_LEG_LENGTH)
        paths.check_end_clearance(plant, path, settings.singularity_eps)
    except ValueError as exc:
        raise ConfigError(f"{where}: path: {exc}") from None
    return _planned_scenario(
        where,
        data,
        plant,
        id=scenario_id,
        duration=duration,
        dt=dt,
        initial_q=q0,
        path=path,
        controller=settings,
        mass_scale=mass_scale,
    )


_MECHANISM_KEYS = {"mechanism", "duration", "dt", "path", "trajectory", "controller", "mass_scale"}
_MECHANISM_DEFAULTS = {"duration", "dt", "trajectory", "mass_scale", "controller"}
"""The defaults' keys a mechanism's scenario takes: those that mean the same for any mechanism."""
_MECHANISM_CONTROLLER_DEFAULTS = {
    "controller_type",
    "omega0",
    "c1",
    "c2",
    "c3",
    "switching",
    "saturate",
}
_POSITION_KEYS: dict[str, set[str]] = {
    "line": {"x0", "y0", "direction_deg", "length"},
    "arc": {"center", "radius", "start_deg", "sweep_deg"},
    "waypoints": {"points"},
}
"""path.type -> the keys of a mechanism's path besides ``type`` and the yaw keys."""
_YAW_ALIASES = {"theta3_deg": "yaw_deg", "theta3_end_deg": "yaw_end_deg"}
"""The 2-RPR's names of the yaw keys, accepted for any task with yaw."""


def mechanism_defaults(defaults: dict[str, Any]) -> dict[str, Any]:
    """What a scenario naming a mechanism takes from the file's ``defaults``.

    The keys that mean the same for every mechanism: duration, dt, trajectory, mass_scale
    and the controller's type, gains, switching and saturate.  Its path, initial_q, the
    crossings' timing, effort_limits and eps are its own (the defaults' are the 2-RPR's).
    """
    out = {k: v for k, v in defaults.items() if k in _MECHANISM_DEFAULTS}
    if isinstance(out.get("controller"), dict):
        controller = out["controller"]
        out["controller"] = {
            k: v for k, v in controller.items() if k in _MECHANISM_CONTROLLER_DEFAULTS
        }
    return out


@functools.cache
def _mechanism_at(directory: Path) -> Mechanism:
    """The mechanism of ``directory`` (resolved), loaded once per process."""
    return load_mechanism(directory)


@functools.lru_cache(maxsize=64)
def _scaled_mechanism(plant: Mechanism, mass_scale: float) -> Mechanism:
    """``plant.scaled(mass_scale)``, one object per plant and scale (plans are cached by it)."""
    return plant.scaled(mass_scale)


def scenario_mechanism(where: str, file: str | Path, value: Any) -> Mechanism:
    """The mechanism a scenario's ``mechanism`` names, loaded and checked (cached).

    ``value``: a directory relative to the scenario file ``file``, or the name of one under
    ``config/mechanisms/``.  ConfigError naming ``where`` if it is neither, or if the
    description is refused (:class:`rpr_mechanism.DescriptionError`, its sentence).
    """
    try:
        return _mechanism_at(mechanism_directory(value, Path(file).parent, "the scenario file"))
    except DescriptionError as exc:
        raise ConfigError(f"{where}: mechanism={value!r}: {exc}") from None


def _task_path(where: str, data: Any, mechanism: Mechanism) -> paths.Path:
    """The path of a mechanism's scenario: its ``path`` mapping in the task's coordinates.

    Positions as the 2-RPR's (x0, y0 and center [x, y] are the task's two positions, in
    its order); the yaw as ``yaw_deg`` and optional ``yaw_end_deg`` (``theta3_deg``,
    ``theta3_end_deg`` accepted), linear in the path length, required for a task with yaw
    and refused for one without; waypoints [x, y] or [x, y, yaw_deg] as the task has.
    A line whose yaw changes is the two-point waypoint curve (straight, yaw linear in s).
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: path must be a mapping")
    kind = _path_type(data)
    if kind not in _POSITION_KEYS:
        raise ConfigError(f"{where}: path.type={kind!r} is not one of {', '.join(_POSITION_KEYS)}")
    task = f"the task of the mechanism {mechanism.name!r} is ({', '.join(mechanism.task_names)})"
    has_yaw = "yaw" in mechanism.task_names
    yaw_keys = [k for k in data if k in _YAW_ALIASES or k in _YAW_ALIASES.values()]
    if yaw_keys and not has_yaw:
        raise ConfigError(f"{where}: path.{yaw_keys[0]} gives a yaw, but {task}, without yaw")
    for alias, key in _YAW_ALIASES.items():
        if alias in data and key in data:
            raise ConfigError(f"{where}: path.{alias} and path.{key} name one value; give one")
    data = {_YAW_ALIASES.get(k, k): v for k, v in data.items()}
    yaw_required = {"yaw_deg"} if has_yaw and kind != "waypoints" else set()
    yaw_optional = {"yaw_end_deg"} if has_yaw and kind != "waypoints" else set()
    data = check_keys(
        where, "path", data, _POSITION_KEYS[kind] | yaw_required, yaw_optional | {"type"}
    )

    def angle(key: str, default: float | None = 0.0) -> float | None:
        if key not in data:
            return default
        return math.radians(_number(where, f"path.{key}", data[key]))

    yaw, yaw_end = angle("yaw_deg"), angle("yaw_end_deg", None)
    if kind == "line":
        x0, y0 = (_number(where, f"path.{k}", data[k]) for k in ("x0", "y0"))
        direction = angle("direction_deg")
        length = _number(where, "path.length", data["length"], positive=True)
        if yaw_end is None:
            return paths.LinePath(x0=x0, y0=y0, direction=direction, length=length, theta3=yaw)
        end = (x0 + length * math.cos(direction), y0 + length * math.sin(direction), yaw_end)
        return paths.WaypointPath(((x0, y0, yaw), end))
    if kind == "arc":
        return paths.ArcPath(
            center=_pair(where, "path.center", data["center"]),
            radius=_number(where, "path.radius", data["radius"], positive=True),
            start=angle("start_deg"),
            sweep=angle("sweep_deg"),
            theta3=yaw,
            theta3_end=yaw_end,
        )
    size = 3 if has_yaw else 2
    form = "[x m, y m, yaw_deg]" if has_yaw else "[x m, y m]"
    points = data["points"]
    if not isinstance(points, list) or len(points) < 2:
        raise ConfigError(f"{where}: path.points={points!r} must list at least two poses {form}")
    poses = []
    for i, point in enumerate(points):
        if not isinstance(point, list) or len(point) != size:
            raise ConfigError(
                f"{where}: path.points[{i}]={point!r} must be {size} numbers {form} ({task})"
            )
        values = [_number(where, f"path.points[{i}]", v) for v in point]
        poses.append((values[0], values[1], math.radians(values[2]) if has_yaw else 0.0))
    return paths.WaypointPath(tuple(poses))


def _mechanism_start(
    where: str, value: Any, mechanism: Mechanism, path: paths.Path
) -> tuple[float, ...] | None:
    """A mechanism scenario's initial_q: None (start on the path), or the start (m,).

    ``{joint: value}`` by joint name, the unlisted joints from the path's first pose
    solved near home; the start must close the loop to within LOOP_CLOSURE_TOLERANCE per
    joint (:func:`rpr_mechanism.kinematics.project_onto_closure`, the effector's branch
    kept).
    """
    if value is None:
        return None
    joints = mechanism.joint_names
    if not isinstance(value, dict):
        raise ConfigError(
            f"{where}: initial_q={value!r} must be a mapping {{joint: value}} of joints of the "
            f"mechanism {mechanism.name!r} ({', '.join(joints)}; rad or m), or null: start on "
            "the path's first pose"
        )
    unknown = [str(k) for k in value if k not in joints]
    if unknown:
        raise ConfigError(
            f"{where}: initial_q names the joint {unknown[0]!r}, which the mechanism "
            f"{mechanism.name!r} does not have (its joints: {', '.join(joints)})"
        )
    q = mechanism_paths.initial_configuration(mechanism, path)
    for name, v in value.items():
        q[mechanism.joint_index(name)] = _number(where, f"initial_q.{name}", v)
    try:
        closed, _ = project_onto_closure(mechanism, q, np.zeros_like(q))
    except KinematicsError:
        closed = np.full_like(q, np.nan)
    moved = np.where(np.isfinite(closed), np.abs(closed - q), np.inf)
    worst = int(np.argmax(moved))
    if moved[worst] > LOOP_CLOSURE_TOLERANCE:
        needs = f"it needs {joints[worst]} = {closed[worst]:.4f}, not {q[worst]:.4f}"
        raise ConfigError(
            f"{where}: initial_q does not close the loop of the mechanism {mechanism.name!r}: "
            + (needs if np.isfinite(closed[worst]) else "no closed configuration is near it")
            + f" (accepted: within {LOOP_CLOSURE_TOLERANCE} rad or m of the closed one)"
        )
    return tuple(float(v) for v in q)


def mechanism_scenario(scenario_id: str, data: dict[str, Any], where: str) -> Scenario:
    """Validate a mechanism's merged scenario mapping and build its :class:`Scenario`.

    The keys of :func:`scenario_from_dict` for the mechanism ``mechanism`` names
    (:func:`scenario_mechanism`), with its path in task coordinates (:func:`_task_path`),
    ``controller.effort_limits`` one per actuated joint (``name_mot`` order), eps_deg /
    blend_width_deg with a ``singularity_angle`` else eps / blend_width (unitless), and
    ``initial_q`` null (the path's first pose, solved near home) or ``{joint: value}``.
    Checked before anything runs, in this order: the mechanism loads, the keys and values,
    the workspace (:func:`rpr_control.mechanism_paths.check_workspace`), the end clearance,
    initial_q, the plan.  ``where`` names the file (and the directory is relative to it).

    Raises
    ------
    ConfigError
        The first problem found, in one sentence naming the file, the scenario and the key.
    """
    file = where
    where = f"{where} (scenario {scenario_id})"
    optional = {"initial_q", "t_d", "v_d", "crossings"}
    data = check_keys(where, "", data, _MECHANISM_KEYS, optional)
    mechanism = scenario_mechanism(where, file, data["mechanism"])
    unit = "deg" if mechanism_paths.distance_unit(mechanism) == "rad" else "1"
    eps_keys = ({"eps_deg"}, {"blend_width_deg"}) if unit == "deg" else ({"eps"}, {"blend_width"})
    ctrl = check_keys(
        where,
        "controller",
        data["controller"],
        (_CONTROLLER_KEYS - {"eps_deg"}) | eps_keys[0],
        (_OPTIONAL_CONTROLLER_KEYS - {"blend_width_deg"}) | eps_keys[1],
    )
    _check_trajectory(where, data)
    actuated = mechanism.actuated_names
    limits = ctrl["effort_limits"]
    if not isinstance(limits, list) or len(limits) != len(actuated):
        raise ConfigError(
            f"{where}: controller.effort_limits={limits!r} must list {len(actuated)} values, "
            f"one per actuated joint of the mechanism {mechanism.name!r} ({', '.join(actuated)}, "
            "in name_mot order) [N.m or N]"
        )
    path = _task_path(where, data["path"], mechanism)
    try:
        settings = _settings(where, ctrl, unit)
    except ValueError as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"{where}: {exc}") from None
    duration, dt, data, mass_scale = _timing_keys(where, data)
    try:
        mechanism_paths.check_workspace(mechanism, path)
        mechanism_paths.check_end_clearance(mechanism, path, settings.singularity_eps)
    except ValueError as exc:
        raise ConfigError(f"{where}: path: {exc}") from None
    return _planned_scenario(
        where,
        data,
        mechanism,
        id=scenario_id,
        duration=duration,
        dt=dt,
        initial_q=_mechanism_start(where, data.get("initial_q"), mechanism, path),
        path=path,
        controller=settings,
        mass_scale=mass_scale,
        mechanism=mechanism,
    )


def _check_initial_pose(q0: tuple[float, ...], plant: ManipulatorParams, where: str) -> None:
    """initial_q must close the loop to within LOOP_CLOSURE_TOLERANCE."""
    try:
        closed, _ = project_onto_loop_closure(plant, np.array(q0), np.zeros(5))
    except ValueError:
        raise ConfigError(
            f"{where}: initial_q puts the platform joint D on the base joint C "
            "(zeta2 would be 0 m; leg lengths must be > 0 m)"
        ) from None
    if max(abs(closed[2] - q0[2]), abs(closed[3] - q0[3])) > LOOP_CLOSURE_TOLERANCE:
        raise ConfigError(
            f"{where}: initial_q does not close the loop of the manipulator: it needs theta2 = "
            f"{closed[2]:.4f} rad and zeta2 = {closed[3]:.4f} m, "
            f"not {q0[2]!r} rad and {q0[3]!r} m "
            f"(accepted: within {LOOP_CLOSURE_TOLERANCE} rad and {LOOP_CLOSURE_TOLERANCE} m)"
        )


def thesis_scenario(scenario: Scenario, plant: ManipulatorParams) -> bool:
    """Whether ``scenario`` on ``plant`` is one of the thesis' runs (its printed values apply).

    True for the ids of :data:`THESIS_SCENARIOS` whose scenario equals the
    one of the shipped ``config/scenarios.yaml``, on the thesis' manipulator
    (Section 4.6): a scenario of another file under the same id, or the same
    one on another manipulator, is not the thesis' run.
    """
    if scenario.id not in THESIS_SCENARIOS or plant != ManipulatorParams():
        return False
    return _shipped_scenario(scenario.id) == scenario


@functools.cache
def _shipped_scenario(scenario_id: str) -> Scenario | None:
    """The scenario ``scenario_id`` of the shipped config/scenarios.yaml on the thesis' manipulator.

    Only that one is built (None if the file lacks it): a tool that runs one scenario checks one.
    """
    builders = _scenario_builders(config_dir() / "scenarios.yaml", ManipulatorParams())
    return builders[scenario_id].build() if scenario_id in builders else None


def check_scenario_id(where: str | Path, scenario_id: str) -> str:
    """``scenario_id`` if it is an accepted id (:data:`SCENARIO_ID_PATTERN`); ConfigError otherwise.

    An id names files (``rpr-sim --plots``' ``scenario-<id>.png``, ``rpr-run``'s
    ``bags/<id>-...``): a ``/``, a leading ``.`` or ``-`` or a space would put them
    elsewhere or read as an option.
    """
    if len(scenario_id) <= SCENARIO_ID_MAX_LENGTH and re.fullmatch(
        SCENARIO_ID_PATTERN, scenario_id
    ):
        return scenario_id
    raise ConfigError(
        f"{where}: scenario id {scenario_id!r} is not accepted: an id names files, so it must "
        f"be 1 to {SCENARIO_ID_MAX_LENGTH} letters, digits, '.', '_' or '-' beginning with a "
        f"letter or a digit ({SCENARIO_ID_PATTERN})"
    )


def file_name_part(text: str) -> str:
    """``text`` made a part of a file name that stays in its directory.

    Every character outside those of :data:`SCENARIO_ID_PATTERN` becomes ``_``, and so
    does a leading ``.`` or ``-``: an accepted scenario id is returned as it is, and no
    text gives ``/``, ``..`` or an empty name.
    """
    safe = re.sub(r"[^A-Za-z0-9._-]", "_", text)
    return re.sub(r"^[.-]", "_", safe) or "_"


@dataclass(frozen=True)
class _Builder:
    """A scenario of a file not built yet: its ``mechanism`` key (None: the hand path) and how."""

    mechanism: Any
    build: Callable[[], Scenario]


def _mechanism_key(over: Any) -> Any:
    """A scenario mapping's ``mechanism`` value (None without one, or for a non-mapping)."""
    return over.get("mechanism") if isinstance(over, dict) else None


def _scenario_builders(path: Path | None, plant: ManipulatorParams | None) -> dict[str, _Builder]:
    """The scenarios of a file, in file order: id -> what builds and checks it.

    The file as a whole is read and checked here (its YAML, its top-level keys, an id
    given twice); each scenario (its id, its mapping, its values) when it is built.
    """
    path = config_dir() / "scenarios.yaml" if path is None else Path(path)
    plant = load_manipulator() if plant is None else plant
    data = read_yaml(path)
    if set(data) != {"defaults", "scenarios"}:
        raise ConfigError(f"{path}: top-level keys must be exactly 'defaults' and 'scenarios'")
    if not isinstance(data["defaults"], dict) or not isinstance(data["scenarios"], dict):
        raise ConfigError(f"{path}: 'defaults' and 'scenarios' must be mappings")
    given: dict[str, Any] = {}
    for key in data["scenarios"]:
        if str(key) in given:
            raise ConfigError(
                f"{path}: the scenario id {str(key)!r} is given twice (as {given[str(key)]!r} "
                f"and as {key!r}); give each id once"
            )
        given[str(key)] = key

    def build(sid: str, over: Any) -> Scenario:
        check_scenario_id(path, sid)
        if not isinstance(over, dict):
            raise ConfigError(f"{path}: scenario {sid!r} must be a mapping")
        defaults = data["defaults"]
        if "mechanism" in over:
            defaults = mechanism_defaults(defaults)
        return scenario_from_dict(sid, _merge(defaults, over), str(path), plant)

    return {
        sid: _Builder(
            _mechanism_key(data["scenarios"][key]),
            functools.partial(build, sid, data["scenarios"][key]),
        )
        for sid, key in given.items()
    }


def load_scenarios(
    path: Path | None = None,
    plant: ManipulatorParams | None = None,
    chosen: str | None = None,
    warn: Callable[[str], None] | None = None,
) -> dict[str, Scenario]:
    """The scenarios of ``config/scenarios.yaml`` (or ``path``), in file order.

    Each is checked against the geometry of ``plant`` (default: the
    parameters of ``config/manipulator.yaml``) by :func:`scenario_from_dict`.

    Parameters
    ----------
    path, plant
        The scenario file and the manipulator.
    chosen
        The id of the scenario asked for, or None: every scenario must be valid.  Given,
        its problem is raised (and an id the file lacks), while a problem of another
        scenario leaves that one out and is passed to ``warn`` (one line each; None:
        dropped): one broken scenario does not block the others of its file.  The
        scenarios of another mechanism than the chosen one's are left out unbuilt (checking
        a mechanism's path solves hundreds of poses: a tool that runs a hand-path scenario
        does not pay for the five-bar's).
    warn
        What receives the other scenarios' problems.

    Raises
    ------
    ConfigError
        The file's first problem, or the chosen scenario's, in one sentence.
    """
    builders = _scenario_builders(path, plant)
    if chosen is None:
        return {sid: builder.build() for sid, builder in builders.items()}
    if chosen not in builders:
        raise ConfigError(f"unknown scenario {chosen!r}; known: {', '.join(builders)}")
    built = {chosen: builders[chosen].build()}
    for sid, builder in builders.items():
        if sid == chosen or builder.mechanism not in (None, builders[chosen].mechanism):
            continue
        try:
            built[sid] = builder.build()
        except ConfigError as exc:
            if warn is not None:
                warn(str(exc))
    return {sid: built[sid] for sid in builders if sid in built}


def load_scenario(
    scenario_id: str,
    path: Path | None = None,
    plant: ManipulatorParams | None = None,
    warn: Callable[[str], None] | None = None,
) -> Scenario:
    """One scenario by id; ConfigError listing the known ids if it does not exist.

    Only that scenario must be valid; each problem of another one of the file is passed
    to ``warn`` (:func:`load_scenarios` with ``chosen``).
    """
    return load_scenarios(path, plant, scenario_id, warn)[scenario_id]


def node_parameters(
    scenario: Scenario, plant: ManipulatorParams, realtime: bool = False
) -> dict[str, dict[str, Any]]:
    """The ROS parameters of the plant and the controller for one scenario.

    Returns ``{"plant": {...}, "controller": {...}}`` with plain YAML-able
    values (floats, bools, strings, lists), the manipulator parameters
    flattened as ``manipulator.<name>``, the path and the crossing request
    as :mod:`rpr_control.configuration` reads them (``path.*``,
    ``crossings.*``).  The plant starts at :meth:`Scenario.start_q` and waits
    for two /joint_states subscribers (controller and recorder) and draws the
    platform red in its markers below the controller's ``singularity_eps``.
    """
    manipulator = {f"manipulator.{k}": v for k, v in plant.to_dict().items()}
    ctrl = scenario.controller
    explicit = ctrl.c1 is not None
    plant_params: dict[str, Any] = {
        "mode": "realtime" if realtime else "lockstep",
        "dt": scenario.dt,
        "duration": scenario.duration,
        "initial_q": [float(v) for v in scenario.start_q(plant)],
        "required_subscribers": 2,
        "markers_eps": float(ctrl.singularity_eps),
        **manipulator,
    }
    controller_params: dict[str, Any] = {
        "controller_type": ctrl.controller_type,
        "omega0": float(ctrl.omega0),
        "c1": float(ctrl.c1) if explicit else 0.0,
        "c2": float(ctrl.c2) if explicit else 0.0,
        "c3": float(ctrl.c3) if explicit else 0.0,
        "singularity_eps": float(ctrl.singularity_eps),
        "blend_width": float(ctrl.blend_width),
        "switching": ctrl.switching,
        "saturate": ctrl.saturate,
        "effort_limits": [float(v) for v in ctrl.effort_limits],
        "trajectory": scenario.trajectory,
        **path_parameters(scenario.path),
        "duration": scenario.duration,
        **crossing_parameters(scenario.crossings),
        "dt": scenario.dt,
        "model.mass_scale": scenario.mass_scale,
        "model.factors": [1.0] * len(MODEL_ERROR_PARAMETERS),
        **manipulator,
    }
    return {"plant": plant_params, "controller": controller_params}


def ros_parameter_file(node: str, parameters: dict[str, Any]) -> str:
    """YAML text of a ROS 2 parameter file (``node: ros__parameters: ...``)."""
    return yaml.safe_dump({node: {"ros__parameters": parameters}}, sort_keys=False)


def inconsistency_warning(scenario: Scenario, plant: ManipulatorParams) -> str | None:
    """One line saying where a switching scenario's motion violates (4.107), or None.

    The controller's plan (its model); None when switching is off (the
    regular law alone: the thesis' Figures 8-14) or when every crossing is
    consistent.
    """
    plan = scenario.plan(scenario.controller_model(plant))
    bad = [(i, c) for i, c in enumerate(plan.crossings) if not c.consistent]
    if not scenario.controller.switching or not bad:
        return None
    where = "; ".join(
        f"crossing {i + 1} (s = {c.s:.4f} m, t = {c.t:.3f} s): a = {c.a:.4g} m/s^2 where "
        f"(4.107) needs {c.a_required:.4g} m/s^2, relative residual {c.residual:.2g}"
        for i, c in bad
    )
    return (
        f"scenario {scenario.id}: the {scenario.trajectory} motion is inconsistent at {where}; "
        f"the modified law runs on it anyway (check with rpr-plan --scenario {scenario.id})"
    )


def recording_metadata(scenario: Scenario, plant: ManipulatorParams) -> dict[str, str]:
    """What a bag of the scenario, run as it says on ``plant``, keeps about it (``custom_data``).

    :func:`run_metadata` of the scenario's plan and whether it is one of the
    thesis' runs (:func:`thesis_scenario`).
    """
    plan = scenario.plan(scenario.controller_model(plant))
    return run_metadata(plan, thesis_scenario(scenario, plant))


def run_metadata(plan: MotionPlan, thesis: bool) -> dict[str, str]:
    """What a bag keeps about its run (``custom_data``) for its report.

    ``thesis``: ``true`` or ``false`` as ``thesis`` says whether the run is
    one of the thesis' (its scenario is, :func:`thesis_scenario`, run as it
    says); ``crossings``: the crossing times [s] of ``plan``, the one the
    controller runs, comma-separated (empty without a crossing).
    """
    return {
        "thesis": "true" if thesis else "false",
        "crossings": ",".join(repr(c.t) for c in plan.crossings),
    }


def recorded_crossing_times(custom_data: dict[str, str]) -> list[float] | None:
    """The crossing times [s] of a bag's :func:`run_metadata` (None if it has none)."""
    text = custom_data.get("crossings")
    try:
        return None if text is None else [float(v) for v in text.split(",") if v]
    except ValueError:
        return None  # not written by run_metadata: unknown, as for an older bag


def recorded_thesis(custom_data: dict[str, str]) -> bool:
    """Whether a bag is of a thesis' run, by its :func:`run_metadata`.

    A bag without it (recorded before it was kept) is taken by its scenario id.
    """
    if "thesis" in custom_data:
        return custom_data["thesis"] == "true"
    return custom_data.get("scenario") in THESIS_SCENARIOS
