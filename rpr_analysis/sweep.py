"""Parameter sweeps: a grid of controller settings around one scenario, run as one batch.

Grammar of one axis (``rpr-sim --sweep AXIS [AXIS ...]``):

    key=start:stop:step    start, start + step, ... up to stop (inclusive)
    key=v1,v2,...          the listed values

with key one of :data:`SWEEP_KEYS`.  The grid is the Cartesian product of
the axes; every point is the base scenario with those settings, and all of
them run at once through :func:`rpr_analysis.offline.simulate_batch`.

A mechanism's scenario (``mechanism:``) is swept through the mechanism engine
(:func:`rpr_analysis.mechanism_offline.simulate_batch`, one batch, one controller model
``plant.scaled(mass_scale)`` per run), its figures keyed by actuated joint and task
coordinate (:func:`rpr_analysis.metrics.named_figures`).  The neighbourhood's keys follow the
unit of the singularity distance: ``eps_deg`` / ``blend_width_deg`` for the 2-RPR and a
mechanism with ``singularity_angle``, ``eps`` / ``blend_width`` for a unitless one
(:func:`unit_problem`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from rpr_analysis.mechanism_offline import simulate_batch as simulate_mechanism_batch
from rpr_analysis.metrics import compute_metrics, mechanism_columns, named_figures
from rpr_analysis.offline import simulate_batch
from rpr_analysis.scenarios import Scenario
from rpr_control.mechanism_paths import distance_unit
from rpr_plant.model import ManipulatorParams
from rpr_plant.ranges import DT, MASS_SCALE

__all__ = [
    "MAX_RUNS",
    "SETTING_KEYS",
    "SWEEP_KEYS",
    "SweepError",
    "UNITLESS_KEYS",
    "parse_axis",
    "parse_grid",
    "run_sweep",
    "sweep_scenario",
    "unit_problem",
]

SWEEP_KEYS: dict[str, tuple[str, float, float, bool, bool]] = {
    "eps_deg": ("neighbourhood half-width [deg]", 0.0, 90.0, False, False),
    "blend_width_deg": (
        "width of the band of the blended law above eps [deg]",
        0.0,
        90.0,
        True,
        False,
    ),
    "omega0": ("binomial gain parameter [rad/s]", 0.0, 1e4, False, True),
    "mass_scale": (
        "controller model masses / true masses",
        MASS_SCALE.low,
        MASS_SCALE.high,
        MASS_SCALE.low_included,
        MASS_SCALE.high_included,
    ),
}
"""key -> (meaning, lower bound, upper bound, whether the lower / the upper bound is accepted):
the ranges that scenario files and the controller accept (ControllerSettings: omega0 in
(0, 1e4], singularity_eps in (0, 90) deg, blend_width >= 0 (0: the hard switch); the
controller's model.mass_scale in :data:`rpr_plant.ranges.MASS_SCALE`)."""

UNITLESS_KEYS: dict[str, tuple[str, float, float, bool, bool]] = {
    "eps": ("unitless neighbourhood half-width (no singularity_angle)", 0.0, 1.0, False, False),
    "blend_width": (
        "unitless width of the band of the blended law above eps (no singularity_angle)",
        0.0,
        1.0,
        True,
        False,
    ),
}
"""The neighbourhood's keys of a mechanism whose singularity distance is unitless (no
``singularity_angle``), as :data:`SWEEP_KEYS`: eps in (0, 1), blend_width at most 1 - eps (the
ranges of its scenario file).  A sweep (:func:`parse_grid`) and ``rpr-sim --set`` take them; a
study's grid (the 2-RPR's) does not."""

_UNIT_KEYS = {"deg": ("eps_deg", "blend_width_deg"), "1": ("eps", "blend_width")}
"""The neighbourhood's keys of each unit of the singularity distance."""

SETTING_KEYS: dict[str, tuple[str, float, float, bool, bool]] = {
    **SWEEP_KEYS,
    "dt": ("control step and RK4 step [s]", DT.low, DT.high, DT.low_included, DT.high_included),
}
"""The keys :func:`sweep_scenario` applies: :data:`SWEEP_KEYS` and the step dt (a sweep's runs
share one dt; a study groups its runs by dt)."""

MAX_RUNS = 5000
"""The most runs a sweep may have."""


class SweepError(ValueError):
    """A sweep axis that cannot be parsed; the text says why."""


def _number(text: str, axis: str) -> float:
    """The finite number ``text`` of the sweep axis ``axis``; SweepError otherwise."""
    try:
        value = float(text)
    except ValueError:
        raise SweepError(f"sweep axis {axis!r}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise SweepError(f"sweep axis {axis!r}: {text!r} is not a finite number")
    return value


def parse_axis(
    axis: str, keys: dict[str, tuple[str, float, float, bool, bool]] = SWEEP_KEYS
) -> tuple[str, list[float]]:
    """``key=start:stop:step`` or ``key=v1,v2,...`` -> (key, values).

    ``keys``: the accepted keys and their ranges, as :data:`SWEEP_KEYS` (its default).
    """
    key, sep, spec = axis.partition("=")
    if not sep or not spec:
        raise SweepError(f"sweep axis {axis!r} must look like key=start:stop:step or key=v1,v2,...")
    if key not in keys:
        raise SweepError(f"sweep axis {axis!r}: unknown key {key!r}; accepted: {', '.join(keys)}")
    if ":" in spec:
        parts = spec.split(":")
        if len(parts) != 3:
            raise SweepError(f"sweep axis {axis!r}: a range is start:stop:step")
        start, stop, step = (_number(p, axis) for p in parts)
        if step <= 0.0:
            raise SweepError(f"sweep axis {axis!r}: step={step:g} must be > 0")
        if stop < start:
            raise SweepError(
                f"sweep axis {axis!r}: the range {start:g}:{stop:g} is empty (stop < start)"
            )
        count = int(math.floor((stop - start) / step + 1e-9)) + 1
        values = [start + i * step for i in range(count)]
    else:
        values = [_number(v, axis) for v in spec.split(",")]
    meaning, low, high, low_included, high_included = keys[key]
    for value in values:
        above = low <= value if low_included else low < value
        below = value <= high if high_included else value < high
        if not (above and below):
            raise SweepError(
                f"sweep axis {axis!r}: {key}={value:g} is outside the accepted range "
                f"{'[' if low_included else '('}{low:g}, {high:g}{']' if high_included else ')'} "
                f"({meaning})"
            )
    return key, values


def parse_grid(axes: Sequence[str]) -> list[dict[str, float]]:
    """The Cartesian product of the axes: one {key: value} per run.

    The keys of :data:`SWEEP_KEYS` and :data:`UNITLESS_KEYS`.
    """
    parsed = [parse_axis(a, {**SWEEP_KEYS, **UNITLESS_KEYS}) for a in axes]
    keys = [k for k, _ in parsed]
    if len(set(keys)) != len(keys):
        raise SweepError(f"sweep keys {keys} name an axis twice")
    grid = [dict(zip(keys, combo)) for combo in itertools.product(*(v for _, v in parsed))]
    if len(grid) > MAX_RUNS:
        raise SweepError(f"the sweep has {len(grid)} runs; at most {MAX_RUNS} are accepted")
    return grid


def _unit(scenario: Scenario) -> str:
    """The unit of the scenario's singularity distance: ``deg`` (an angle) or ``1``."""
    angle = scenario.mechanism is None or distance_unit(scenario.mechanism) == "rad"
    return "deg" if angle else "1"


def unit_problem(scenario: Scenario, keys: Sequence[str]) -> str | None:
    """The sentence refusing a neighbourhood key of the other unit than the scenario's, or None.

    ``eps_deg`` / ``blend_width_deg`` set an angle (the 2-RPR's, a mechanism's with
    ``singularity_angle``), ``eps`` / ``blend_width`` a unitless distance (the measure of A).
    """
    unit = _unit(scenario)
    ours, (other,) = _UNIT_KEYS[unit], [k for u, k in _UNIT_KEYS.items() if u != unit]
    wrong = [key for key in keys if key in other]
    if not wrong:
        return None
    right = ours[other.index(wrong[0])]
    what = (
        "the hand-derived 2-RPR"
        if scenario.mechanism is None
        else f"the mechanism {scenario.mechanism.name!r}"
    )
    distance = "an angle" if unit == "deg" else "the unitless measure of A (no singularity_angle)"
    return (
        f"{wrong[0]}: scenario {scenario.id} runs {what}, whose distance to the singularity is "
        f"{distance}: give {right} instead"
    )


def sweep_scenario(base: Scenario, point: dict[str, float]) -> Scenario:
    """The base scenario with one grid point's settings.

    The keys of :data:`SETTING_KEYS` and :data:`UNITLESS_KEYS`: ``eps_deg`` and
    ``blend_width_deg`` set a scenario whose singularity distance is an angle (the 2-RPR's, a
    mechanism's with ``singularity_angle``), ``eps`` and ``blend_width`` one whose distance is
    unitless; a scenario keeps its own under the keys of the other unit (``rpr-sim --set``
    applies one point to every scenario of the file, and those keys are not its).
    """
    eps_key, width_key = _UNIT_KEYS[_unit(base)]
    scale = math.radians if eps_key == "eps_deg" else float
    changes: dict[str, Any] = {}
    if eps_key in point:
        changes["singularity_eps"] = scale(point[eps_key])
    if width_key in point:
        changes["blend_width"] = scale(point[width_key])
    if "omega0" in point:
        changes.update(omega0=point["omega0"], c1=None, c2=None, c3=None)
    controller = base.controller.with_changes(**changes)
    if eps_key == "eps" and controller.singularity_eps + controller.blend_width > 1.0:
        raise SweepError(
            f"eps={controller.singularity_eps:g} and blend_width={controller.blend_width:g} must "
            "satisfy eps + blend_width <= 1 (the unitless distance is at most 1)"
        )
    return replace(
        base,
        id=f"{base.id}:" + ",".join(f"{k}={v:g}" for k, v in point.items()),
        controller=controller,
        mass_scale=point.get("mass_scale", base.mass_scale),
        dt=point.get("dt", base.dt),
    )


def _mechanism_sweep(
    base: Scenario, grid: list[dict[str, float]], sampling: str
) -> list[dict[str, Any]]:
    """The grid around a mechanism's scenario as one batch of the mechanism engine."""
    plant = base.mechanism
    scenarios = [sweep_scenario(base, point) for point in grid]
    models = [sc.controller_model(plant) for sc in scenarios]
    starts = [sc.initial_state(plant) for sc in scenarios]
    series = simulate_mechanism_batch(
        plant,
        models,
        [sc.controller for sc in scenarios],
        [sc.motion(model) for sc, model in zip(scenarios, models)],
        np.array([q for q, _ in starts]),
        np.array([qd for _, qd in starts]),
        base.duration,
        base.dt,
        sampling,
    )
    columns = mechanism_columns(plant)
    results = []
    for point, sc, model, s in zip(grid, scenarios, models, series):
        crossings = [c.t for c in sc.plan(model).crossings]
        figures = named_figures(compute_metrics(s, crossings, columns), columns)
        results.append({**point, "id": sc.id, **figures})
    return results


def run_sweep(
    base: Scenario, grid: list[dict[str, float]], plant: ManipulatorParams, sampling: str = "zoh"
) -> list[dict[str, Any]]:
    """Every grid point's settings and Tables 2-9 figures, in grid order.

    The 2-RPR's through :func:`rpr_analysis.offline.simulate_batch` on ``plant``; a
    mechanism's base scenario through the mechanism engine on its mechanism (``plant``
    unused), every figure keyed by its column's name (:func:`~rpr_analysis.metrics.named_figures`).
    SweepError for a key of the other unit of the distance (:func:`unit_problem`).
    """
    problem = unit_problem(base, [key for point in grid[:1] for key in point])
    if problem is not None:
        raise SweepError(f"sweep axis {problem}")
    if base.mechanism is not None:
        return _mechanism_sweep(base, grid, sampling)
    scenarios = [sweep_scenario(base, point) for point in grid]
    series = simulate_batch(scenarios, plant, sampling)
    return [
        {**point, "id": sc.id, **compute_metrics(s)}
        for point, sc, s in zip(grid, scenarios, series)
    ]
