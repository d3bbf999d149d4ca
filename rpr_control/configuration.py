"""What the controller node's parameter values mean: settings, model, motion; no ROS.

The controller node declares its parameters and hands their values here as
a plain ``{name: value}`` mapping (names as declared: ``omega0``,
``path.x0``, ``manipulator.m1``, ...):

* :func:`settings_from_parameters` -- the tunable values as a
  :class:`~rpr_control.law.ControllerSettings` (validated as a whole);
* :func:`completed_gains` -- the gains an update of some of ``c1 c2 c3``
  sets with them, so that they can be set one at a time;
* :func:`controller_from_parameters` -- the start-up values as a
  :class:`~rpr_control.law.SampledController`: the settings, the
  controller's own model (``manipulator.*`` scaled by ``model.mass_scale``
  and ``model.factors``) and the desired motion;
* :func:`plan_from_parameters` -- the motion plan the controller runs:
  its desired motion and the crossings it plans (their times and speeds);
* :func:`path_from_parameters` / :func:`path_parameters` and
  :func:`crossings_from_parameters` / :func:`crossing_parameters` -- the
  flat ``path.*`` and ``crossings.*`` values and the path and the crossing
  request they stand for, both ways (``rpr-run`` writes them from a scenario).

Every invalid value raises ValueError with one sentence naming it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import fields
from typing import Any

from rpr_control.law import (
    ControllerSettings,
    SampledController,
    binomial_gains,
    check_hand_effort_limits,
)
from rpr_control.paths import (
    PATH_TYPES,
    ArcPath,
    LinePath,
    Path,
    WaypointPath,
    check_end_clearance,
    check_workspace,
)
from rpr_control.planner import AUTO, MotionPlan, plan_motion
from rpr_plant.model import ManipulatorParams

__all__ = [
    "GAIN_NAMES",
    "completed_gains",
    "controller_from_parameters",
    "crossing_parameters",
    "crossings_from_parameters",
    "explicit_gains",
    "model_from_parameters",
    "path_from_parameters",
    "path_parameters",
    "plan_from_parameters",
    "settings_from_parameters",
]


GAIN_NAMES: tuple[str, ...] = ("c1", "c2", "c3")
"""The explicit gain parameters C1 [1/s], C2 [1/s^2], C3 [1/s^3]."""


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
        f"and c2 > 0 1/s^2 (c3 >= 0 1/s^3), and c1 = c2 = c3 = 0 selects "
        f"binomial gains from omega0"
    )


def completed_gains(in_force: Mapping[str, Any], update: Mapping[str, Any]) -> dict[str, float]:
    """The gains an update of some of c1, c2, c3 sets besides its own, so each can be set alone.

    ``in_force``: the tunable values in force (valid); ``update``: the values
    the update sets.  From binomial gains (c1 = c2 = c3 = 0 in force), an
    update setting a gain to anything but 0 switches to explicit gains, the
    ones it does not set starting from the binomial gains
    (:func:`rpr_control.law.binomial_gains`, Section 4.6) of the update's
    omega0 and controller_type, else those in force.  From explicit gains,
    an update setting c1 or c2 to 0 returns to binomial gains: the ones it
    does not set become 0.  Otherwise nothing is added.  The values the
    update sets are never changed; the completed update is validated as a
    whole (an invalid omega0 or controller_type adds nothing: the update is
    refused for it).
    """
    requested = {name: update[name] for name in GAIN_NAMES if name in update}
    missing = [name for name in GAIN_NAMES if name not in requested]
    if not requested or not missing:
        return {}
    binomial_in_force = all(in_force[name] == 0.0 for name in GAIN_NAMES)
    if binomial_in_force and any(value != 0.0 for value in requested.values()):
        omega0 = update.get("omega0", in_force["omega0"])
        kind = update.get("controller_type", in_force["controller_type"])
        try:
            start = dict(zip(GAIN_NAMES, binomial_gains(omega0, kind)))
        except (ArithmeticError, TypeError, ValueError):
            return {}
        return {name: float(start[name]) for name in missing}
    if not binomial_in_force and any(requested.get(name) == 0.0 for name in ("c1", "c2")):
        return dict.fromkeys(missing, 0.0)
    return {}


def settings_from_parameters(values: Mapping[str, Any]) -> ControllerSettings:
    """The validated ControllerSettings of the tunable parameter values (ValueError if invalid)."""
    c1, c2, c3 = explicit_gains(values["c1"], values["c2"], values["c3"])
    settings = ControllerSettings(
        controller_type=values["controller_type"],
        omega0=values["omega0"],
        c1=c1,
        c2=c2,
        c3=c3,
        singularity_eps=values["singularity_eps"],
        blend_width=values["blend_width"],
        switching=values["switching"],
        saturate=values["saturate"],
        effort_limits=tuple(values["effort_limits"]),
    )
    return check_hand_effort_limits(settings)


def model_from_parameters(values: Mapping[str, Any]) -> ManipulatorParams:
    """The controller's own model: ``manipulator.*`` scaled by ``model.mass_scale``, then factors.

    Masses and inertias are scaled (:meth:`ManipulatorParams.scaled`), then
    each body's mass, inertia and centre offset by its own ``model.factors``
    entry (:meth:`ManipulatorParams.with_factors`, the offline engine's
    parameter error); ValueError for an invalid parameter set, scale or factor.
    """
    plant = ManipulatorParams(
        **{f.name: values[f"manipulator.{f.name}"] for f in fields(ManipulatorParams)}
    )
    model = plant.scaled(values["model.mass_scale"])
    try:
        return model.with_factors(values["model.factors"])
    except ValueError as exc:
        raise ValueError(f"parameter model.factors: {exc}") from None


def _positive(name: str, value: float, unit: str) -> float:
    """Value if it is finite and > 0, else ValueError naming it."""
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name}={value!r} is outside the accepted range (0, inf) {unit}")
    return value


def path_from_parameters(values: Mapping[str, Any]) -> Path:
    """The path of ``path.type`` and its ``path.*`` values (SI units, radians).

    line: ``x0``, ``y0`` [m], ``direction`` [rad], ``length`` [m],
    ``theta3`` [rad]; arc: ``center`` [m, m], ``radius`` [m], ``start``,
    ``sweep``, ``theta3`` and ``theta3_end`` [rad] (NaN: theta3 constant);
    waypoints: ``points``, x [m], y [m], theta3 [rad] of each waypoint in
    turn.  ValueError naming the parameter for an invalid value.
    """
    kind = values["path.type"]
    try:
        if kind == "line":
            return LinePath(
                x0=values["path.x0"],
                y0=values["path.y0"],
                direction=values["path.direction"],
                length=values["path.length"],
                theta3=values["path.theta3"],
            )
        if kind == "arc":
            end = values["path.theta3_end"]
            return ArcPath(
                center=tuple(values["path.center"]),
                radius=values["path.radius"],
                start=values["path.start"],
                sweep=values["path.sweep"],
                theta3=values["path.theta3"],
                theta3_end=None if math.isnan(end) else end,
            )
        if kind == "waypoints":
            flat = list(values["path.points"])
            if len(flat) % 3 or len(flat) < 6:
                raise ValueError(
                    f"points has {len(flat)} values: x, y, theta3 of each waypoint in turn, "
                    "a multiple of 3 and at least 6"
                )
            return WaypointPath(tuple(tuple(flat[i : i + 3]) for i in range(0, len(flat), 3)))
    except ValueError as exc:
        raise ValueError(f"path.type={kind!r}: {exc}") from None
    raise ValueError(f"path.type={kind!r} is not one of {', '.join(PATH_TYPES)}")


def path_parameters(path: Path) -> dict[str, Any]:
    """The ``path.type`` and ``path.*`` values of ``path`` (the inverse of path_from_parameters).

    Plain floats and lists; only the values of the path's own type.
    """
    if isinstance(path, LinePath):
        names = ("x0", "y0", "direction", "length", "theta3")
        return {"path.type": "line", **{f"path.{n}": float(getattr(path, n)) for n in names}}
    if isinstance(path, ArcPath):
        return {
            "path.type": "arc",
            "path.center": [float(v) for v in path.center],
            "path.radius": float(path.radius),
            "path.start": float(path.start),
            "path.sweep": float(path.sweep),
            "path.theta3": float(path.theta3),
            "path.theta3_end": math.nan if path.theta3_end is None else float(path.theta3_end),
        }
    if isinstance(path, WaypointPath):
        return {"path.type": "waypoints", "path.points": [float(v) for p in path.points for v in p]}
    raise ValueError(f"path={path!r} is not a line, an arc or a waypoint curve")


def crossings_from_parameters(values: Mapping[str, Any]) -> str | tuple[tuple[float, float], ...]:
    """The crossing request of ``crossings.*``: AUTO, or one (t [s], v [m/s]) per crossing.

    ValueError if ``crossings.t`` and ``crossings.v`` differ in length.
    """
    if values["crossings.auto"]:
        return AUTO
    times, speeds = list(values["crossings.t"]), list(values["crossings.v"])
    if len(times) != len(speeds):
        raise ValueError(
            f"crossings.t has {len(times)} value(s) but crossings.v {len(speeds)}: "
            "give one time and one speed per crossing"
        )
    return tuple((float(t), float(v)) for t, v in zip(times, speeds))


def crossing_parameters(crossings: str | tuple[tuple[float, float], ...]) -> dict[str, Any]:
    """The ``crossings.*`` values of a crossing request (the inverse of crossings_from_parameters).

    No crossing at all is written as ``crossings.auto: true`` (a ROS
    parameter file cannot hold an empty list): a request without crossings
    fits only a path without any, where AUTO plans the same law.
    """
    if isinstance(crossings, str) or not crossings:
        return {"crossings.auto": True}
    return {
        "crossings.auto": False,
        "crossings.t": [float(t) for t, _ in crossings],
        "crossings.v": [float(v) for _, v in crossings],
    }


def controller_from_parameters(values: Mapping[str, Any]) -> SampledController:
    """The SampledController of all the node's parameter values; ValueError if one is invalid.

    Its settings come from :func:`settings_from_parameters`, its model from
    :func:`model_from_parameters`, its desired motion from
    :func:`plan_from_parameters`; ``dt`` [s] is its sampling period.
    """
    settings = settings_from_parameters(values)
    model = model_from_parameters(values)
    motion = plan_from_parameters(values).motion
    dt = _positive("dt", values["dt"], "s")
    return SampledController(settings, model, motion, dt)


def plan_from_parameters(values: Mapping[str, Any]) -> MotionPlan:
    """The motion plan of the node's parameter values; ValueError if one is invalid.

    ``trajectory``, the path (:func:`path_from_parameters`: within the model's
    reach, legs never zero, :func:`rpr_control.paths.check_workspace`, and both
    ends farther than ``singularity_eps`` from the drive singularity,
    :func:`rpr_control.paths.check_end_clearance`), ``duration`` [s] and the
    crossings (:func:`crossings_from_parameters`), planned with the
    controller's model (:func:`model_from_parameters`) by
    :func:`rpr_control.planner.plan_motion`.
    """
    model = model_from_parameters(values)
    path = path_from_parameters(values)
    check_workspace(model, path)
    check_end_clearance(model, path, settings_from_parameters(values).singularity_eps)
    duration = _positive("duration", values["duration"], "s")
    crossings = crossings_from_parameters(values)
    return plan_motion(model, path, values["trajectory"], duration, crossings)
