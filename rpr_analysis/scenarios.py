"""Scenario files (``config/scenarios.yaml``) turned into run definitions.

A scenario is the thesis' Table 1 row (or one of the inconsistent runs)
merged over the file's ``defaults``.  :func:`load_scenario` validates every
key and value, and the geometry against the manipulator
(:func:`check_geometry`), and reports a problem as one sentence naming the
file, the key and what is accepted.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from rpr_control.law import ControllerSettings
from rpr_control.trajectory import (
    TIME_LAWS,
    DesiredMotion,
    StraightLinePath,
    deployment_motion,
    find_singular_distance,
)
from rpr_plant.model import ManipulatorParams, inverse_kinematics, project_onto_loop_closure

__all__ = [
    "CONFIG_DIR_NAME",
    "LOOP_CLOSURE_TOLERANCE",
    "PATH_SAMPLES",
    "ConfigError",
    "Scenario",
    "check_geometry",
    "config_dir",
    "load_manipulator",
    "load_scenario",
    "load_scenarios",
    "node_parameters",
    "read_yaml",
    "ros_parameter_file",
    "scenario_from_dict",
]

CONFIG_DIR_NAME = "config"

LOOP_CLOSURE_TOLERANCE = 0.05
"""Largest change of theta2 [rad] and of zeta2 [m] that projecting initial_q
onto the loop closure may make: beyond it initial_q is not a pose of the
manipulator (a typo, or another manipulator's pose), not a rounded one."""

PATH_SAMPLES = 100
"""The path is checked at PATH_SAMPLES + 1 evenly spaced points."""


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
    """Parse a YAML mapping; ConfigError naming the file on any problem."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    try:
        data = yaml.safe_load(text)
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
    """Everything one run needs; SI units and radians."""

    id: str
    duration: float
    dt: float
    initial_q: tuple[float, ...]
    path: StraightLinePath
    trajectory: str
    t_d: float
    v_d: float
    controller: ControllerSettings
    mass_scale: float

    @property
    def steps(self) -> int:
        """Number of control steps (duration / dt, rounded)."""
        return int(round(self.duration / self.dt))

    def controller_model(self, plant: ManipulatorParams) -> ManipulatorParams:
        """The controller's own model: the plant's parameters scaled by ``mass_scale``."""
        return plant.scaled(self.mass_scale)

    def motion(self, model: ManipulatorParams) -> DesiredMotion:
        """The desired motion, planned with the controller's model."""
        return deployment_motion(
            model, self.trajectory, self.path, self.duration, self.t_d, self.v_d
        )

    def initial_state(self, plant: ManipulatorParams) -> tuple[np.ndarray, np.ndarray]:
        """initial_q projected onto the loop closure, at rest."""
        return project_onto_loop_closure(plant, np.array(self.initial_q), np.zeros(5))


_TOP_KEYS = {
    "duration",
    "dt",
    "initial_q",
    "path",
    "trajectory",
    "t_d",
    "v_d",
    "controller",
    "mass_scale",
}
_PATH_KEYS = {"x0", "y0", "direction_deg", "length", "theta3_deg"}
_CONTROLLER_KEYS = {
    "controller_type",
    "omega0",
    "c1",
    "c2",
    "c3",
    "eps_deg",
    "switching",
    "saturate",
    "effort_limits",
}


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        out[key] = (
            _merge(out[key], value)
            if isinstance(value, dict) and isinstance(out.get(key), dict)
            else value
        )
    return out


def _number(where: str, key: str, value: Any, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{where}: {key}={value!r} must be a finite number")
    if positive and value <= 0:
        raise ConfigError(f"{where}: {key}={value!r} must be > 0")
    return float(value)


def _check_keys(where: str, section: str, data: Any, allowed: set[str]) -> dict[str, Any]:
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: {section} must be a mapping")
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ConfigError(
            f"{where}: unknown key '{section + '.' if section else ''}{unknown[0]}'; "
            f"accepted: {', '.join(sorted(allowed))}"
        )
    missing = sorted(allowed - set(data) - {"c1", "c2", "c3"})
    if missing:
        raise ConfigError(f"{where}: missing key '{section + '.' if section else ''}{missing[0]}'")
    return data


def scenario_from_dict(scenario_id: str, data: dict[str, Any], where: str) -> Scenario:
    """Validate a merged scenario mapping and build the :class:`Scenario`."""
    where = f"{where} (scenario {scenario_id})"
    data = _check_keys(where, "", data, _TOP_KEYS)
    path = _check_keys(where, "path", data["path"], _PATH_KEYS)
    ctrl = _check_keys(where, "controller", data["controller"], _CONTROLLER_KEYS)
    q0 = data["initial_q"]
    if not isinstance(q0, list) or len(q0) != 5:
        raise ConfigError(
            f"{where}: initial_q={q0!r} must be a list of 5 numbers [rad, m, rad, m, rad]"
        )
    q0 = tuple(_number(where, "initial_q", v) for v in q0)
    if q0[1] <= 0.0 or q0[3] <= 0.0:
        raise ConfigError(
            f"{where}: initial_q has zeta1={q0[1]!r}, zeta2={q0[3]!r}; leg lengths must be > 0 m"
        )
    if data["trajectory"] not in TIME_LAWS:
        raise ConfigError(
            f"{where}: trajectory={data['trajectory']!r} is not one of {', '.join(TIME_LAWS)}"
        )
    try:
        line = StraightLinePath(
            x0=_number(where, "path.x0", path["x0"]),
            y0=_number(where, "path.y0", path["y0"]),
            direction=math.radians(_number(where, "path.direction_deg", path["direction_deg"])),
            length=_number(where, "path.length", path["length"], positive=True),
            theta3=math.radians(_number(where, "path.theta3_deg", path["theta3_deg"])),
        )
        limits = ctrl["effort_limits"]
        settings = ControllerSettings(
            controller_type=ctrl["controller_type"],
            omega0=_number(where, "controller.omega0", ctrl["omega0"]),
            c1=ctrl.get("c1"),
            c2=ctrl.get("c2"),
            c3=ctrl.get("c3"),
            singularity_eps=math.radians(_number(where, "controller.eps_deg", ctrl["eps_deg"])),
            switching=ctrl["switching"],
            saturate=ctrl["saturate"],
            effort_limits=tuple(limits) if isinstance(limits, list) else limits,
        )
    except ValueError as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"{where}: {exc}") from None
    duration = _number(where, "duration", data["duration"], positive=True)
    dt = _number(where, "dt", data["dt"], positive=True)
    if dt > duration:
        raise ConfigError(f"{where}: dt={dt!r} s must not exceed duration={duration!r} s")
    t_d = _number(where, "t_d", data["t_d"])
    if not 0.0 < t_d < duration:
        raise ConfigError(f"{where}: t_d={t_d!r} s must lie in (0, duration={duration!r}) s")
    mass_scale = _number(where, "mass_scale", data["mass_scale"], positive=True)
    return Scenario(
        id=scenario_id,
        duration=duration,
        dt=dt,
        initial_q=q0,
        path=line,
        trajectory=data["trajectory"],
        t_d=t_d,
        v_d=_number(where, "v_d", data["v_d"]),
        controller=settings,
        mass_scale=mass_scale,
    )


def _check_initial_pose(scenario: Scenario, plant: ManipulatorParams, where: str) -> None:
    """initial_q must close the loop to within LOOP_CLOSURE_TOLERANCE."""
    given = scenario.initial_q
    try:
        closed, _ = scenario.initial_state(plant)
    except ValueError:
        raise ConfigError(
            f"{where}: initial_q puts the platform joint D on the base joint C "
            "(zeta2 would be 0 m; leg lengths must be > 0 m)"
        ) from None
    if max(abs(closed[2] - given[2]), abs(closed[3] - given[3])) > LOOP_CLOSURE_TOLERANCE:
        raise ConfigError(
            f"{where}: initial_q does not close the loop of the manipulator: it needs theta2 = "
            f"{closed[2]:.4f} rad and zeta2 = {closed[3]:.4f} m, "
            f"not {given[2]!r} rad and {given[3]!r} m "
            f"(accepted: within {LOOP_CLOSURE_TOLERANCE} rad and {LOOP_CLOSURE_TOLERANCE} m)"
        )


@functools.lru_cache(maxsize=64)
def _path_problem(plant: ManipulatorParams, path: StraightLinePath, consistent: bool) -> str | None:
    """What makes ``path`` unusable for ``plant``, or None if nothing does.

    Cached, since scenarios share paths.

    Both leg lengths must stay above h/2 at PATH_SAMPLES + 1 points spaced h
    along the path: theta3 is constant along a straight-line path, so the leg
    tips B and D move exactly as far as P does, a leg length changes by at
    most h/2 between a sample and the middle of its interval, and cannot
    reach zero there.  A consistent time law also needs the path to meet a
    drive singularity (the planner's own search).
    """
    step = path.length / PATH_SAMPLES
    for s in np.linspace(0.0, path.length, PATH_SAMPLES + 1):
        try:
            q, _ = inverse_kinematics(plant, path.pose(float(s)))
        except ValueError:
            q = np.zeros(5)
        for index, name in ((1, "zeta1"), (3, "zeta2")):
            if q[index] <= step / 2:
                return (
                    f"the path leaves the workspace: {name} falls to {q[index]:.4f} m at "
                    f"s = {s:.4f} m of path.length = {path.length!r} m "
                    f"(leg lengths must stay above {step / 2:.4g} m, "
                    f"half the {step:.4g} m sampling step, all along the path)"
                )
    if consistent:
        try:
            find_singular_distance(plant, path)
        except ValueError:
            return (
                "trajectory='consistent' needs a path that meets the drive singularity, but "
                "theta3 - theta2 never reaches a multiple of pi along this path; change path "
                "or use trajectory cubic"
            )
    return None


def check_geometry(scenario: Scenario, plant: ManipulatorParams, where: str) -> None:
    """Reject a scenario the manipulator ``plant`` cannot run, with one sentence naming the key.

    Checks that initial_q closes the loop (projecting it changes theta2 and
    zeta2 by at most :data:`LOOP_CLOSURE_TOLERANCE`), that the path keeps
    both leg lengths above zero (sampled with inverse kinematics at
    :data:`PATH_SAMPLES` + 1 points) and, for the consistent time law, that
    the path meets a drive singularity.

    Raises
    ------
    ConfigError
        The first problem found.
    """
    where = f"{where} (scenario {scenario.id})"
    _check_initial_pose(scenario, plant, where)
    problem = _path_problem(plant, scenario.path, scenario.trajectory == "consistent")
    if problem is not None:
        raise ConfigError(f"{where}: {problem}")


def load_scenarios(
    path: Path | None = None, plant: ManipulatorParams | None = None
) -> dict[str, Scenario]:
    """All scenarios of ``config/scenarios.yaml`` (or ``path``), in file order.

    Each is checked against the geometry of ``plant`` (default: the
    parameters of ``config/manipulator.yaml``) by :func:`check_geometry`.
    """
    path = config_dir() / "scenarios.yaml" if path is None else Path(path)
    plant = load_manipulator() if plant is None else plant
    data = read_yaml(path)
    if set(data) != {"defaults", "scenarios"}:
        raise ConfigError(f"{path}: top-level keys must be exactly 'defaults' and 'scenarios'")
    if not isinstance(data["defaults"], dict) or not isinstance(data["scenarios"], dict):
        raise ConfigError(f"{path}: 'defaults' and 'scenarios' must be mappings")
    out = {}
    for sid, over in data["scenarios"].items():
        if not isinstance(over, dict):
            raise ConfigError(f"{path}: scenario {sid!r} must be a mapping")
        out[str(sid)] = scenario_from_dict(str(sid), _merge(data["defaults"], over), str(path))
        check_geometry(out[str(sid)], plant, str(path))
    return out


def load_scenario(
    scenario_id: str, path: Path | None = None, plant: ManipulatorParams | None = None
) -> Scenario:
    """One scenario by id; ConfigError listing the known ids if it does not exist."""
    scenarios = load_scenarios(path, plant)
    if scenario_id not in scenarios:
        raise ConfigError(f"unknown scenario {scenario_id!r}; known: {', '.join(scenarios)}")
    return scenarios[scenario_id]


def node_parameters(
    scenario: Scenario, plant: ManipulatorParams, realtime: bool = False
) -> dict[str, dict[str, Any]]:
    """The ROS parameters of the plant and the controller for one scenario.

    Returns ``{"plant": {...}, "controller": {...}}`` with plain YAML-able
    values (floats, bools, strings, lists), the manipulator parameters
    flattened as ``manipulator.<name>``.  The plant waits for two
    /joint_states subscribers (controller and recorder).
    """
    manipulator = {f"manipulator.{k}": v for k, v in plant.to_dict().items()}
    ctrl = scenario.controller
    explicit = ctrl.c1 is not None
    plant_params: dict[str, Any] = {
        "mode": "realtime" if realtime else "lockstep",
        "dt": scenario.dt,
        "duration": scenario.duration,
        "initial_q": [float(v) for v in scenario.initial_q],
        "required_subscribers": 2,
        **manipulator,
    }
    controller_params: dict[str, Any] = {
        "controller_type": ctrl.controller_type,
        "omega0": float(ctrl.omega0),
        "c1": float(ctrl.c1) if explicit else 0.0,
        "c2": float(ctrl.c2) if explicit else 0.0,
        "c3": float(ctrl.c3) if explicit else 0.0,
        "singularity_eps": float(ctrl.singularity_eps),
        "switching": ctrl.switching,
        "saturate": ctrl.saturate,
        "effort_limits": [float(v) for v in ctrl.effort_limits],
        "trajectory": scenario.trajectory,
        "path.x0": scenario.path.x0,
        "path.y0": scenario.path.y0,
        "path.direction": scenario.path.direction,
        "path.length": scenario.path.length,
        "path.theta3": scenario.path.theta3,
        "duration": scenario.duration,
        "t_d": scenario.t_d,
        "v_d": scenario.v_d,
        "dt": scenario.dt,
        "model.mass_scale": scenario.mass_scale,
        **manipulator,
    }
    return {"plant": plant_params, "controller": controller_params}


def ros_parameter_file(node: str, parameters: dict[str, Any]) -> str:
    """YAML text of a ROS 2 parameter file (``node: ros__parameters: ...``)."""
    return yaml.safe_dump({node: {"ros__parameters": parameters}}, sort_keys=False)
