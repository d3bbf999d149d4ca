"""Parameter sweeps: a grid of controller settings around one scenario, run as one batch.

Grammar of one axis (``rpr-sim --sweep AXIS [AXIS ...]``):

    key=start:stop:step    start, start + step, ... up to stop (inclusive)
    key=v1,v2,...          the listed values

with key one of :data:`SWEEP_KEYS`.  The grid is the Cartesian product of
the axes; every point is the base scenario with those settings, and all of
them run at once through :func:`rpr_analysis.offline.simulate_batch`.

A mechanism's scenario (``mechanism:``) takes the settings (:func:`sweep_scenario`; the
angles ``eps_deg`` and ``blend_width_deg`` only when its singularity distance is an angle),
but a sweep around one is refused until issue 22 (a sweep's figures are the 2-RPR's Tables
2-9, :func:`rpr_analysis.metrics.compute_metrics`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

from rpr_analysis.metrics import compute_metrics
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
    "parse_axis",
    "parse_grid",
    "run_sweep",
    "sweep_scenario",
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
    """The Cartesian product of the axes: one {key: value} per run."""
    parsed = [parse_axis(a) for a in axes]
    keys = [k for k, _ in parsed]
    if len(set(keys)) != len(keys):
        raise SweepError(f"sweep keys {keys} name an axis twice")
    grid = [dict(zip(keys, combo)) for combo in itertools.product(*(v for _, v in parsed))]
    if len(grid) > MAX_RUNS:
        raise SweepError(f"the sweep has {len(grid)} runs; at most {MAX_RUNS} are accepted")
    return grid


def sweep_scenario(base: Scenario, point: dict[str, float]) -> Scenario:
    """The base scenario with one grid point's settings (:data:`SETTING_KEYS`).

    The angles ``eps_deg`` and ``blend_width_deg`` set a scenario whose singularity distance
    is an angle (the 2-RPR's, a mechanism's with ``singularity_angle``); a mechanism whose
    distance is unitless keeps its scenario's ``eps`` and ``blend_width`` (``rpr-sim --set``
    applies one point to every scenario of the file, and those keys are not its).
    """
    angles = base.mechanism is None or distance_unit(base.mechanism) == "rad"
    changes: dict[str, Any] = {}
    if "eps_deg" in point and angles:
        changes["singularity_eps"] = math.radians(point["eps_deg"])
    if "blend_width_deg" in point and angles:
        changes["blend_width"] = math.radians(point["blend_width_deg"])
    if "omega0" in point:
        changes.update(omega0=point["omega0"], c1=None, c2=None, c3=None)
    controller = base.controller.with_changes(**changes)
    return replace(
        base,
        id=f"{base.id}:" + ",".join(f"{k}={v:g}" for k, v in point.items()),
        controller=controller,
        mass_scale=point.get("mass_scale", base.mass_scale),
        dt=point.get("dt", base.dt),
    )


def run_sweep(
    base: Scenario, grid: list[dict[str, float]], plant: ManipulatorParams, sampling: str = "zoh"
) -> list[dict[str, Any]]:
    """Every grid point's settings and Tables 2-9 figures, in grid order.

    SweepError for a mechanism's base scenario: sweeps run the hand-derived 2-RPR only.
    """
    if base.mechanism is not None:
        raise SweepError(
            f"the base scenario {base.id} runs the mechanism {base.mechanism.name!r}, and sweeps "
            "run only the hand-derived 2-RPR until issue 22 (every tool takes any mechanism, "
            f"sweeps among them); run it alone with rpr-sim --scenario {base.id}"
        )
    scenarios = [sweep_scenario(base, point) for point in grid]
    series = simulate_batch(scenarios, plant, sampling)
    return [
        {**point, "id": sc.id, **compute_metrics(s)}
        for point, sc, s in zip(grid, scenarios, series)
    ]
