"""What the controller node's parameter values mean: settings, model, motion; no ROS.

The controller node declares its parameters and hands their values here as
a plain ``{name: value}`` mapping (names as declared: ``omega0``,
``path.x0``, ``manipulator.m1``, ...):

* :func:`settings_from_parameters` -- the tunable values as a
  :class:`~rpr_control.law.ControllerSettings` (validated as a whole);
* :func:`controller_from_parameters` -- the start-up values as a
  :class:`~rpr_control.law.SampledController`: the settings, the
  controller's own model (``manipulator.*`` scaled by ``model.mass_scale``)
  and the desired motion.

Every invalid value raises ValueError with one sentence naming it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import fields
from typing import Any

from rpr_control.law import ControllerSettings, SampledController
from rpr_control.trajectory import StraightLinePath, deployment_motion
from rpr_plant.model import ManipulatorParams

__all__ = [
    "controller_from_parameters",
    "explicit_gains",
    "model_from_parameters",
    "settings_from_parameters",
]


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


def model_from_parameters(values: Mapping[str, Any]) -> ManipulatorParams:
    """The controller's own model: ``manipulator.*`` scaled by ``model.mass_scale``.

    Masses and inertias are scaled (:meth:`ManipulatorParams.scaled`);
    ValueError for an invalid parameter set or scale.
    """
    plant = ManipulatorParams(
        **{f.name: values[f"manipulator.{f.name}"] for f in fields(ManipulatorParams)}
    )
    return plant.scaled(values["model.mass_scale"])


def _positive(name: str, value: float, unit: str) -> float:
    """Value if it is finite and > 0, else ValueError naming it."""
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name}={value!r} is outside the accepted range (0, inf) {unit}")
    return value


def controller_from_parameters(values: Mapping[str, Any]) -> SampledController:
    """The SampledController of all the node's parameter values; ValueError if one is invalid.

    Its settings come from :func:`settings_from_parameters`, its model from
    :func:`model_from_parameters`, its desired motion from ``trajectory``,
    ``path.*``, ``duration`` [s], ``t_d`` [s] and ``v_d`` [m/s]; ``dt`` [s]
    is its sampling period.
    """
    settings = settings_from_parameters(values)
    model = model_from_parameters(values)
    path = StraightLinePath(
        x0=values["path.x0"],
        y0=values["path.y0"],
        direction=values["path.direction"],
        length=values["path.length"],
        theta3=values["path.theta3"],
    )
    duration = _positive("duration", values["duration"], "s")
    dt = _positive("dt", values["dt"], "s")
    motion = deployment_motion(
        model, values["trajectory"], path, duration, values["t_d"], values["v_d"]
    )
    return SampledController(settings, model, motion, dt)
