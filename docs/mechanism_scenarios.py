"""The figures of docs/mechanism-scenarios.md: the shipped five-bar's and 3-RPR's scenarios.

Runs every scenario of config/scenarios.yaml that names a mechanism through the offline
engine (:func:`rpr_analysis.mechanism_offline.simulate`, zoh, the controller's model the
plant: no model error), then each crossing one's path again with the cubic time law and
switching off, unsaturated and saturated at the scenario's ``effort_limits``, and prints the
markdown rows of the document's tables.

    RPR_CACHE_DIR=.cache-mech .venv/bin/python docs/mechanism_scenarios.py
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from rpr_analysis.mechanism_offline import MechanismTimeSeries, simulate
from rpr_analysis.scenarios import Scenario, load_scenarios
from rpr_control.mechanism_paths import distance_unit
from rpr_control.planner import MotionPlan
from rpr_mechanism.mechanism import signed_singularity_measure


def run(scenario: Scenario) -> tuple[MotionPlan, MechanismTimeSeries]:
    """The plan and the zoh run of ``scenario`` from rest on its first pose."""
    plant = scenario.mechanism
    model = scenario.controller_model(plant)
    plan = scenario.plan(model)
    q0, qd0 = scenario.initial_state(plant)
    series = simulate(
        plant, model, scenario.controller, plan.motion, q0, qd0, scenario.duration, scenario.dt
    )
    return plan, series


def position_error(series: MechanismTimeSeries) -> np.ndarray:
    """|e| of the task's position coordinates per step [m]."""
    columns = [i for i, name in enumerate(series.task_names) if name != "yaw"]
    return np.linalg.norm(series.error[:, columns], axis=1)


def efforts_text(scenario: Scenario, values: np.ndarray, digits: int) -> str:
    """``joint value unit`` per actuated joint (N.m for a revolute one, N for a prismatic one)."""
    joints = {j.name: j.type for j in scenario.mechanism.description.joints}
    names = scenario.mechanism.actuated_names
    return ", ".join(
        f"{n} {v:.{digits}f} {'N' if joints[n] == 'prismatic' else 'N.m'}"
        for n, v in zip(names, values)
    )


def sign_changes(scenario: Scenario, series: MechanismTimeSeries) -> int:
    """How often the plant's signed singularity measure changes sign over the run."""
    measure, _ = signed_singularity_measure(scenario.mechanism, series.q, series.qd)
    return int(np.count_nonzero(np.diff(np.sign(measure))))


def main() -> None:
    """Run the six scenarios and print the rows of the three tables."""
    scenarios = {sid: sc for sid, sc in load_scenarios().items() if sc.mechanism is not None}
    method_rows, cubic_rows, margin_rows = [], [], []
    for sid, scenario in scenarios.items():
        plan, series = run(scenario)
        changes = sign_changes(scenario, series)
        peak = np.max(np.abs(series.efforts), axis=0)
        inside = np.flatnonzero(series.mode != 0)
        after = slice(inside[-1] + 1 if len(inside) else 0, None)
        error = f"{position_error(series)[after].max() * 1e3:.4f}"
        if "yaw" in series.task_names:
            yaw = np.abs(series.error[after, series.task_names.index("yaw")]).max()
            error += f" (yaw {math.degrees(yaw):.4f} deg)"
        if not len(inside):
            error += " (whole run)"
        unit = "rad" if distance_unit(scenario.mechanism) == "rad" else "1"
        margin_rows.append(
            f"| {sid} | {scenario.duration:g} | {series.distance[0]:.3f}, "
            f"{series.distance[-1]:.3f} (min {series.distance.min():.3g}) {unit} | "
            f"{3 * scenario.controller.singularity_eps:.3g} |"
        )
        if not plan.crossings:
            method_rows.append(
                f"| {sid} | - | - | - | - | never | {changes} | "
                f"{efforts_text(scenario, peak, 4)} | {error} |"
            )
            continue
        (c,) = plan.crossings
        method_rows.append(
            f"| {sid} | {c.s:.6f} | {c.t:.6f} | {c.v:.6f} | {c.a:.6f} | "
            f"{series.t[inside[0]]:.3f}-{series.t[inside[-1]]:.3f} | {changes} | "
            f"{efforts_text(scenario, peak, 4)} | {error} |"
        )
        regular = scenario.controller.with_changes(switching=False)
        cubic = replace(scenario, trajectory="cubic", crossings=(), controller=regular)
        _, unsaturated = run(cubic)
        saturated = replace(cubic, controller=regular.with_changes(saturate=True))
        _, limited = run(saturated)
        cubic_peak = np.max(np.abs(unsaturated.efforts), axis=0)
        ratio = cubic_peak / peak
        cubic_rows.append(
            f"| {sid} | {efforts_text(scenario, cubic_peak, 1)} | "
            f"{ratio.min():.0f}-{ratio.max():.0f} | {sign_changes(scenario, unsaturated)} | "
            f"{position_error(unsaturated).max() * 1e3:.3f} | "
            f"{position_error(limited).max() * 1e3:.3f} |"
        )
    for rows in (margin_rows, method_rows, cubic_rows):
        print("\n".join(rows), end="\n\n")


if __name__ == "__main__":
    main()
