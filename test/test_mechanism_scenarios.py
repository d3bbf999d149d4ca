"""The shipped five-bar's and 3-RPR's scenarios run through the engine (issue 21, item 4).

Each scenario of config/scenarios.yaml with ``mechanism:`` runs as rpr-sim's offline engine
runs it: :func:`rpr_analysis.mechanism_offline.simulate`, zoh at dt = 1 ms, the controller's
model the plant itself (mass_scale 1, no model error), from rest on the path's first pose.

- A crossing scenario (a line and an arc per mechanism, ``crossings: auto``, planned as the
  minimum-jerk law with a bump, consistent at the crossing): the plant's signed singularity
  measure (:func:`rpr_mechanism.mechanism.signed_singularity_measure`, on the run's q)
  changes sign exactly once, within 2 steps of the planned crossing time; the modified law
  runs over one interval that holds the crossing; every effort stays below the scenario's
  ``effort_limits`` (about twice the method's peaks; saturate is off, so nothing clips
  them); the position error after the neighbourhood, recomputed from the desired motion and
  the plant's q, stays below 0.5 mm (docs/mechanism-scenarios.md: 0.032-0.064 mm) and the
  yaw error below 0.2 deg (0.056 deg).
- The same path with the cubic time law and switching off (the regular law everywhere, the
  thesis' inconsistent run): its peak effort per actuator exceeds 100 times the method's (the
  designer measured 169 to 6567 times; docs/mechanism-scenarios.md).  With an exact model and
  unsaturated efforts the run does not diverge: the plant passes the singularity within a
  sample or two and the error recovers, so the effort ratio is the test, not a blow-up.
- A scenario that keeps away from the singularity: no crossing planned, the regular law at
  every step, the measure keeps its sign, the efforts below the limits, the error < 0.5 mm.

The runs are shared by the module (:func:`run_of`).  The kernels compile once into the
ambient kernel cache (``RPR_CACHE_DIR``, else the user's), as the tools do: a cold cache
costs a numba compilation per mechanism on the first run.
"""

from __future__ import annotations

import functools
import math
from dataclasses import replace

import numpy as np
import pytest

from rpr_analysis import mechanism_offline
from rpr_analysis.scenarios import Scenario, load_scenarios
from rpr_control.law import wrap_angle
from rpr_control.mechanism_paths import task_columns
from rpr_control.planner import MotionPlan
from rpr_mechanism.mechanism import signed_singularity_measure, task_pose

CROSSING = ("fivebar-line", "fivebar-arc", "3rpr-line", "3rpr-arc")
AWAY = ("fivebar-no-crossing", "3rpr-no-crossing")

ERROR_AFTER = 0.5e-3
"""Largest position error after the neighbourhood [m] (the brief's 0.5 mm)."""
YAW_ERROR_AFTER = math.radians(0.2)
"""Largest yaw error after the neighbourhood [rad]."""
EFFORT_RATIO = 100.0
"""Smallest ratio of the cubic law's peak effort to the method's, per actuator."""


@functools.cache
def shipped() -> dict[str, Scenario]:
    """The shipped scenarios that name a mechanism, loaded once."""
    return {sid: sc for sid, sc in load_scenarios().items() if sc.mechanism is not None}


def inconsistent(scenario: Scenario) -> Scenario:
    """``scenario``'s path with the cubic time law and the regular law everywhere."""
    regular = scenario.controller.with_changes(switching=False)
    return replace(scenario, trajectory="cubic", crossings=(), controller=regular)


@functools.cache
def run_of(
    sid: str, cubic: bool = False
) -> tuple[MotionPlan, mechanism_offline.MechanismTimeSeries]:
    """The plan and the zoh run of the shipped scenario ``sid`` (its cubic variant)."""
    scenario = inconsistent(shipped()[sid]) if cubic else shipped()[sid]
    plant = scenario.mechanism
    model = scenario.controller_model(plant)
    plan = scenario.plan(model)
    q0, qd0 = scenario.initial_state(plant)
    series = mechanism_offline.simulate(
        plant, model, scenario.controller, plan.motion, q0, qd0, scenario.duration, scenario.dt
    )
    return plan, series


def sign_changes(sid: str, series: mechanism_offline.MechanismTimeSeries) -> np.ndarray:
    """The steps k at which the plant's signed singularity measure differs in sign from k - 1."""
    measure, _ = signed_singularity_measure(shipped()[sid].mechanism, series.q, series.qd)
    assert np.all(measure != 0.0)
    return np.flatnonzero(np.diff(np.sign(measure))) + 1


def tracking_errors(
    sid: str, plan: MotionPlan, series: mechanism_offline.MechanismTimeSeries
) -> tuple[np.ndarray, np.ndarray | None]:
    """|position error| [m] and |yaw error| [rad] (None without yaw) per step, shape (K,).

    Recomputed from the desired motion and the plant's q (the numpy reference task_pose).
    """
    mechanism = shipped()[sid].mechanism
    desired = np.array([plan.motion.evaluate(t)[0] for t in series.t])
    error = desired[:, list(task_columns(mechanism))] - task_pose(mechanism, series.q)
    names = mechanism.task_names
    position = np.linalg.norm(error[:, [i for i, n in enumerate(names) if n != "yaw"]], axis=1)
    yaw = np.abs(wrap_angle(error[:, names.index("yaw")])) if "yaw" in names else None
    return position, yaw


def test_the_shipped_mechanism_scenarios_are_these() -> None:
    assert tuple(shipped()) == CROSSING[:2] + AWAY[:1] + CROSSING[2:] + AWAY[1:]


@pytest.mark.parametrize("sid", CROSSING)
def test_a_crossing_scenario_crosses_once_within_its_limits_and_tracks(sid: str) -> None:
    plan, series = run_of(sid)
    scenario = shipped()[sid]
    (crossing,) = plan.crossings
    # crossings: auto plans the minimum-jerk law with a bump (docs/mechanism-scenarios.md).
    assert plan.kind == "local" and plan.consistent
    (k,) = sign_changes(sid, series)
    assert abs(series.t[k] - crossing.t) <= 2 * scenario.dt, (series.t[k], crossing.t)
    modified = np.flatnonzero(series.mode == 1)
    assert set(np.unique(series.mode)) == {0, 1}
    assert np.all(np.diff(modified) == 1)  # one interval
    assert series.t[modified[0]] < crossing.t < series.t[modified[-1]]
    limits = np.array(scenario.controller.effort_limits)
    assert np.all(np.isfinite(series.efforts)) and not series.limited.any()
    assert np.all(np.max(np.abs(series.efforts), axis=0) < limits)
    position, yaw = tracking_errors(sid, plan, series)
    after = slice(modified[-1] + 1, None)
    assert position[after].max() < ERROR_AFTER
    assert yaw is None or yaw[after].max() < YAW_ERROR_AFTER


@pytest.mark.parametrize("sid", CROSSING)
def test_the_cubic_law_without_switching_needs_a_hundred_times_the_efforts(sid: str) -> None:
    _, method = run_of(sid)
    _, cubic = run_of(sid, cubic=True)
    # It crosses too, on the regular law alone, and with the exact model it does not diverge.
    assert len(sign_changes(sid, cubic)) == 1 and not cubic.mode.any()
    assert np.all(np.isfinite(cubic.q)) and np.all(np.isfinite(cubic.efforts))
    ratio = np.max(np.abs(cubic.efforts), axis=0) / np.max(np.abs(method.efforts), axis=0)
    assert np.all(ratio > EFFORT_RATIO), ratio


@pytest.mark.parametrize("sid", AWAY)
def test_a_scenario_away_from_the_singularity_never_uses_the_modified_law(sid: str) -> None:
    plan, series = run_of(sid)
    scenario = shipped()[sid]
    assert plan.crossings == () and not series.mode.any()
    assert series.distance.min() > scenario.controller.singularity_eps
    assert len(sign_changes(sid, series)) == 0
    limits = np.array(scenario.controller.effort_limits)
    assert np.all(np.max(np.abs(series.efforts), axis=0) < limits)
    position, yaw = tracking_errors(sid, plan, series)
    assert position.max() < ERROR_AFTER
    assert yaw is None or yaw.max() < YAW_ERROR_AFTER
