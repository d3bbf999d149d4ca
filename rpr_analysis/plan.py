"""``rpr-plan``: a scenario's path and time law checked before anything runs.

For one scenario of ``config/scenarios.yaml`` it prints the path, each
crossing of the drive singularity (s, t, the path speed, the acceleration
the consistency condition (4.107) requires there and the planned one, the
relative residual of (4.107)), the efforts the controller's model predicts
along the desired motion under ideal tracking, their peaks against the
effort limits, and a verdict.

Ideal tracking: at every control step t_k = k dt the joint state is the
desired one (inverse kinematics of the desired pose and velocity), and the
controller's own switching law (:func:`rpr_control.law.switching_law`: the
regular law, Eq. 4.171, outside eps, the modified one, Eq. 4.224, inside
when switching is on) is evaluated there -- with no tracking error its
command acceleration and jerk are the desired ones.  The efforts are those
demanded, before any saturation.

A scenario with ``mechanism:`` (:attr:`rpr_analysis.scenarios.Scenario.mechanism`) is
checked the same way through the engine: its plan with the controller's model (a
:class:`rpr_mechanism.Mechanism`), the consistency condition (2.11) at each crossing, and
:func:`rpr_control.mechanism_law.switching_law` at the ideal state -- q solved from the
desired pose by continuation along the path (:func:`rpr_control.mechanism_paths.solve_path`)
and qd from the desired task velocity (Eq. 2.5,
:func:`rpr_mechanism.mechanism.joint_velocities`).  Its efforts and limits are named by the
actuated joints (``name_mot``), in N.m for a revolute joint and N for a prismatic one.

Exit codes: 0 the motion is consistent at every crossing (or the path has
none) and the predicted efforts stay within the limits; 1 it is not, one
line per reason; 2 bad input (the scenario cannot be loaded or planned).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from rpr_analysis.cli import atomic_write, fail, interruptible, output_problem, warn
from rpr_analysis.scenarios import ConfigError, Scenario, load_manipulator, load_scenarios
from rpr_analysis.sim import crossings_summary, singular_point_scenario, singular_point_summary
from rpr_control import mechanism_law
from rpr_control.law import MODIFIED, switching_law
from rpr_control.mechanism_paths import distance_unit, solve_path, task_columns
from rpr_control.paths import ArcPath, LinePath, WaypointPath
from rpr_control.paths import Path as PlatformPath
from rpr_control.planner import MotionPlan
from rpr_control.trajectory import DesiredMotion
from rpr_interfaces.contract import EFFORT_NAMES
from rpr_mechanism import Mechanism
from rpr_mechanism.compiled import compile_mechanism
from rpr_mechanism.mechanism import joint_velocities
from rpr_plant.model import ManipulatorParams, inverse_kinematics

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_CONSISTENT",
    "EXIT_NOT",
    "PlanCheck",
    "PredictedEfforts",
    "actuator_units",
    "build_parser",
    "check_document",
    "check_scenario",
    "describe_path",
    "describe_task_path",
    "format_check",
    "main",
    "predicted_efforts",
]

PROG = "rpr-plan"

EXIT_CONSISTENT, EXIT_NOT, EXIT_BAD_INPUT = 0, 1, 2
"""rpr-plan's exit codes: consistent and within the limits; not (reasons given); bad input."""

EFFORT_UNITS = ("N.m", "N", "N")
"""The units of the hand-derived 2-RPR's efforts (T1, F1, F2)."""


def actuator_units(mechanism: Mechanism) -> tuple[str, ...]:
    """The unit of each actuated joint's effort, ``name_mot`` order: N for prismatic, else N.m."""
    joints = mechanism.tree.joints
    return tuple("N" if joints[i].prismatic else "N.m" for i in mechanism.actuated)


@dataclass(frozen=True)
class PredictedEfforts:
    """The controller's efforts along the desired motion under ideal tracking.

    t (N,) [s] the control steps; efforts (N, n) demanded, one column per
    actuator ([N.m, N, N] for the hand-derived 2-RPR, ``name_mot`` order for a
    mechanism; before saturation; inf where the law's system is singular exactly);
    mode (N,) REGULAR / MODIFIED; distance (N,) to the singularity [rad, or
    unitless for a mechanism without ``singularity_angle``].
    """

    t: np.ndarray
    efforts: np.ndarray
    mode: np.ndarray
    distance: np.ndarray

    def peaks(self) -> tuple[np.ndarray, np.ndarray]:
        """Per effort, the largest |value| [N.m or N] and the time [s] of its sample, (n,) each."""
        k = np.argmax(np.abs(self.efforts), axis=0)
        return np.abs(self.efforts[k, np.arange(self.efforts.shape[1])]), self.t[k]


def predicted_efforts(scenario: Scenario, plant: ManipulatorParams) -> PredictedEfforts:
    """The efforts the scenario's controller predicts at each control step under ideal tracking.

    The controller's model (the plant scaled by the scenario's mass scale:
    ``plant`` for the hand-derived 2-RPR, ``scenario.mechanism`` for a
    mechanism's scenario, which does not use ``plant``), its settings and its
    plan; the state at t_k is the desired one (module docstring).
    """
    t = np.arange(scenario.steps + 1) * scenario.dt
    terms = scenario.controller.law_terms()
    if scenario.mechanism is None:
        model = law_model = scenario.controller_model(plant)
        motion = scenario.motion(model)
        law = switching_law
        states = [inverse_kinematics(model, *motion.evaluate(float(tk))[:2]) for tk in t]
    else:
        model = scenario.controller_model(scenario.mechanism)
        motion = scenario.motion(model)
        law, law_model = mechanism_law.switching_law, compile_mechanism(model)
        states = zip(*_ideal_states(model, motion, t))
    n = len(terms.effort_limits)
    efforts = np.empty((t.size, n))
    mode = np.empty(t.size, dtype=np.int8)
    distance = np.empty(t.size)
    for k, (tk, (q, qd)) in enumerate(zip(t, states)):
        try:
            out = law(terms, law_model, motion, float(tk), q, qd, np.zeros(n))
        except np.linalg.LinAlgError:  # exactly singular: the law has no finite efforts here
            efforts[k], mode[k], distance[k] = math.inf, MODIFIED, 0.0
            continue
        efforts[k], mode[k], distance[k] = out.demanded, out.mode, out.distance
    return PredictedEfforts(t, efforts, mode, distance)


def _ideal_states(
    mechanism: Mechanism, motion: DesiredMotion, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(q, qd) (N, m) of the desired motion at the times t (N,) [s]: ideal tracking.

    q from the desired pose, solved by continuation along the path from its start
    (:func:`rpr_control.mechanism_paths.solve_path`: the modes of ``home`` kept); qd from
    the desired task velocity by Gamma qd = [0; x-dot] (Eq. 2.5).
    """
    s = np.array([motion.law.evaluate(float(tk))[0] for tk in t])
    columns = list(task_columns(mechanism))
    xd = np.array([motion.evaluate(float(tk))[1][columns] for tk in t])
    q = solve_path(mechanism, motion.path, s)
    return q, joint_velocities(mechanism, q, xd)


def describe_path(path: PlatformPath, mechanism: Mechanism | None = None) -> str:
    """The path in one line (lengths in m, angles in degrees).

    ``mechanism``: the path is in its task coordinates (:func:`describe_task_path`); None,
    the hand-derived 2-RPR's (x, y, theta3).
    """
    if mechanism is not None:
        return describe_task_path(path, mechanism)
    if isinstance(path, LinePath):
        return (
            f"line from ({path.x0:.4f}, {path.y0:.4f}) m along {math.degrees(path.direction):.2f} "
            f"deg, theta3 {math.degrees(path.theta3):.2f} deg, L = {path.length:.4f} m"
        )
    if isinstance(path, ArcPath):
        end = path.theta3 if path.theta3_end is None else path.theta3_end
        return (
            f"arc about ({path.center[0]:.4f}, {path.center[1]:.4f}) m, radius "
            f"{path.radius:.4f} m, from {math.degrees(path.start):.2f} deg sweeping "
            f"{math.degrees(path.sweep):.2f} deg, theta3 {math.degrees(path.theta3):.2f} .. "
            f"{math.degrees(end):.2f} deg, L = {path.length:.4f} m"
        )
    if isinstance(path, WaypointPath):
        poses = ", ".join(f"({x:.3f}, {y:.3f}, {math.degrees(th):.1f})" for x, y, th in path.points)
        return (
            f"waypoint curve through {len(path.points)} poses (x m, y m, theta3 deg) {poses}, "
            f"L = {path.length:.4f} m"
        )
    raise ValueError(f"path={path!r} is not a line, an arc or a waypoint curve")


def describe_task_path(path: PlatformPath, mechanism: Mechanism) -> str:
    """A mechanism's path in one line, in its task coordinates (lengths in m, angles in deg).

    The two position coordinates by their names (x, y or z, in the task's order); the yaw
    only for a task that has one.
    """
    positions = ", ".join(name for name in mechanism.task_names if name != "yaw")
    has_yaw = "yaw" in mechanism.task_names
    if isinstance(path, LinePath):
        yaw = f", yaw {math.degrees(path.theta3):.2f} deg" if has_yaw else ""
        return (
            f"line from ({positions}) = ({path.x0:.4f}, {path.y0:.4f}) m along "
            f"{math.degrees(path.direction):.2f} deg{yaw}, L = {path.length:.4f} m"
        )
    if isinstance(path, ArcPath):
        end = path.theta3 if path.theta3_end is None else path.theta3_end
        yaw = (
            f", yaw {math.degrees(path.theta3):.2f} .. {math.degrees(end):.2f} deg"
            if has_yaw
            else ""
        )
        return (
            f"arc about ({positions}) = ({path.center[0]:.4f}, {path.center[1]:.4f}) m, radius "
            f"{path.radius:.4f} m, from {math.degrees(path.start):.2f} deg sweeping "
            f"{math.degrees(path.sweep):.2f} deg{yaw}, L = {path.length:.4f} m"
        )
    if isinstance(path, WaypointPath):
        if has_yaw:
            form = f"({positions} m, yaw deg)"
            poses = ", ".join(
                f"({x:.3f}, {y:.3f}, {math.degrees(th):.1f})" for x, y, th in path.points
            )
        else:
            form = f"({positions} m)"
            poses = ", ".join(f"({x:.3f}, {y:.3f})" for x, y, _ in path.points)
        return (
            f"waypoint curve through {len(path.points)} poses {form} {poses}, "
            f"L = {path.length:.4f} m"
        )
    raise ValueError(f"path={path!r} is not a line, an arc or a waypoint curve")


@dataclass(frozen=True)
class PlanCheck:
    """What rpr-plan found for one scenario.

    ``plan`` the controller's (its model); ``predicted`` its efforts under
    ideal tracking; ``peaks`` (n,) [N.m or N] and ``peak_times`` (n,) [s]
    of their magnitudes; ``limits`` (n,) the effort limits; ``reasons``
    one sentence per failed check (empty: the verdict is good).  The n
    efforts are :attr:`effort_names` in :attr:`effort_units`.
    """

    scenario: Scenario
    plan: MotionPlan
    predicted: PredictedEfforts
    peaks: np.ndarray
    peak_times: np.ndarray
    limits: tuple[float, ...]
    reasons: tuple[str, ...]

    @property
    def ok(self) -> bool:
        """Consistent (or no crossing) and within the limits."""
        return not self.reasons

    @property
    def effort_names(self) -> tuple[str, ...]:
        """The efforts' names: T1, F1, F2, or a mechanism's actuated joints (``name_mot``)."""
        mechanism = self.scenario.mechanism
        return EFFORT_NAMES if mechanism is None else mechanism.actuated_names

    @property
    def effort_units(self) -> tuple[str, ...]:
        """The efforts' units (N.m or N), in :attr:`effort_names`' order."""
        mechanism = self.scenario.mechanism
        return EFFORT_UNITS if mechanism is None else actuator_units(mechanism)

    @property
    def condition(self) -> str:
        """The consistency condition's equation: (4.107) of the 2-RPR, (2.11) of a mechanism."""
        return "(4.107)" if self.scenario.mechanism is None else "(2.11)"


def check_scenario(scenario: Scenario, plant: ManipulatorParams) -> PlanCheck:
    """Check the scenario's plan for consistency and its predicted efforts against the limits.

    ``plant``: the hand-derived 2-RPR's parameters (a mechanism's scenario uses its own
    mechanism instead, :attr:`Scenario.mechanism`).
    """
    model = scenario.controller_model(plant if scenario.mechanism is None else scenario.mechanism)
    plan = scenario.plan(model)
    predicted = predicted_efforts(scenario, plant)
    peaks, times = predicted.peaks()
    limits = tuple(scenario.controller.effort_limits)
    check = PlanCheck(scenario, plan, predicted, peaks, times, limits, ())
    reasons = [
        f"crossing {i + 1} (s = {c.s:.4f} m, t = {c.t:.4f} s) is inconsistent: the path "
        f"acceleration is {c.a:.4f} m/s^2 where {check.condition} needs {c.a_required:.4f} "
        f"m/s^2 at {c.v:.4f} m/s (relative residual {c.residual:.3g})"
        for i, c in enumerate(plan.crossings)
        if not c.consistent
    ]
    reasons += [
        f"the predicted {name} peaks at {peak:.4g} {unit} at t = {t:.3f} s, over its limit "
        f"{limit:g} {unit}"
        for name, unit, peak, t, limit in zip(
            check.effort_names, check.effort_units, peaks, times, limits
        )
        if not peak <= limit
    ]
    return replace(check, reasons=tuple(reasons))


def _law_text(check: PlanCheck) -> str:
    """The time law in one line."""
    sc, plan = check.scenario, check.plan
    text = f"time law: {sc.trajectory} over {sc.duration:g} s"
    if sc.trajectory == "consistent":
        chosen = ", times and speeds chosen by the planner" if plan.chosen else ""
        text += f" ({plan.kind} law{chosen})"
    return text


def _distance_text(check: PlanCheck, value: float) -> str:
    """A singularity distance as text: in degrees, or the unitless measure of a mechanism."""
    mechanism = check.scenario.mechanism
    if mechanism is not None and distance_unit(mechanism) == "1":
        return f"{value:g} (unitless)"
    return f"{math.degrees(value):g} deg"


def format_check(check: PlanCheck) -> str:
    """rpr-plan's report of one scenario: path, law, crossings, predicted efforts, verdict."""
    sc, plan = check.scenario, check.plan
    lines = [f"scenario {sc.id}"]
    if sc.mechanism is not None:
        lines.append(
            f"mechanism: {sc.mechanism.name} ({sc.mechanism.description.directory}), actuated "
            f"{', '.join(sc.mechanism.actuated_names)}, task ({', '.join(sc.mechanism.task_names)})"
        )
    lines += [f"path: {describe_path(sc.path, sc.mechanism)}", _law_text(check)]
    if not plan.crossings:
        lines.append("crossings: none (the path never meets the drive singularity)")
    for i, c in enumerate(plan.crossings):
        lines.append(
            f"crossing {i + 1}: s = {c.s:.4f} m, t = {c.t:.4f} s, v = {c.v:.4f} m/s, "
            f"a required {c.a_required:.4f} m/s^2, planned {c.a:.4f} m/s^2, "
            f"residual of {check.condition} {c.residual:.2e} "
            + ("(consistent)" if c.consistent else "(INCONSISTENT)")
        )
    settings = sc.controller
    band = settings.blend_width
    switching = (
        f"regular law outside eps = {_distance_text(check, settings.singularity_eps)}, "
        "modified inside"
        + (f", the two blended over {_distance_text(check, band)} above eps" if band else "")
        if settings.switching
        else "regular law throughout: switching off"
    )
    steps = int(np.count_nonzero(check.predicted.mode == MODIFIED))
    lines.append(
        f"predicted efforts under ideal tracking ({switching}; {steps} steps with the modified "
        "law):"
    )
    digits = ".2f" if sc.mechanism is None else ".4g"  # a mechanism's efforts may be small
    for name, unit, peak, t, limit in zip(
        check.effort_names, check.effort_units, check.peaks, check.peak_times, check.limits
    ):
        verdict = "within" if peak <= limit else "OVER"
        lines.append(
            f"  peak |{name}| = {peak:{digits}} {unit} at t = {t:.3f} s, limit {limit:g} {unit}: "
            f"{verdict}"
        )
    if check.ok:
        lines.append(
            "verdict: consistent"
            + (" (no crossing)" if not plan.crossings else "")
            + " and within the effort limits"
        )
    else:
        lines.append("verdict: not ready to run as planned:")
        lines.extend(f"  - {reason}" for reason in check.reasons)
    return "\n".join(lines)


def _finite(value: float) -> float | None:
    """A float for JSON: None for an effort the law could not give (exactly singular)."""
    return float(value) if math.isfinite(value) else None


def check_document(
    check: PlanCheck, plant: ManipulatorParams, scenarios: dict[str, Scenario]
) -> dict[str, Any]:
    """The ``--json`` document: the architecture's schema, one scenario entry of the check.

    ``singular_point`` as rpr-sim gives it (:func:`rpr_analysis.sim.singular_point_summary`,
    planned with the plant's own parameters; its reference scenario is taken among those of
    the same plant); the entry: the path, the plan's kind and crossings, the predicted signed
    peak efforts [N.m, N, N] (None where not finite) and their times [s], the limits, the
    checks and the reasons.

    For a mechanism's scenario the entry also names the ``mechanism``, the ``effort_units``
    and the ``distance_unit`` (rad or 1), its efforts, times and limits are mappings keyed by
    actuated joint (``name_mot``), and the singular point's q, qd, qdd by open-tree joint.
    """
    predicted = check.predicted
    k = np.argmax(np.abs(predicted.efforts), axis=0)
    sc = check.scenario
    values = {
        "predicted_max_effort": [_finite(predicted.efforts[k[j], j]) for j in range(k.size)],
        "predicted_peak_time": [float(t) for t in check.peak_times],
        "effort_limits": list(check.limits),
    }
    entry = {
        "id": sc.id,
        "trajectory": sc.trajectory,
        "path": describe_path(sc.path, sc.mechanism),
        "kind": check.plan.kind,
        "chosen": check.plan.chosen,
        "crossings": crossings_summary(check.plan),
        "predicted_max_effort": values["predicted_max_effort"],
        "predicted_peak_time": values["predicted_peak_time"],
        "predicted_modified_steps": int(np.count_nonzero(predicted.mode == MODIFIED)),
        "effort_limits": values["effort_limits"],
        "consistent": check.plan.consistent,
        "within_limits": bool(np.all(check.peaks <= np.array(check.limits))),
        "reasons": list(check.reasons),
    }
    same_plant = {sid: other for sid, other in scenarios.items() if other.mechanism is sc.mechanism}
    reference = singular_point_scenario(same_plant, [sc.id])
    if sc.mechanism is None:
        return {"singular_point": singular_point_summary(plant, reference), "scenarios": [entry]}
    mechanism = sc.mechanism
    names = check.effort_names
    entry.update({key: dict(zip(names, value)) for key, value in values.items()})
    entry.update(
        {
            "mechanism": mechanism.name,
            "effort_units": dict(zip(names, check.effort_units)),
            "distance_unit": distance_unit(mechanism),
        }
    )
    singular = singular_point_summary(mechanism, reference)
    if singular is not None:
        for key in ("q", "qd", "qdd"):
            singular[key] = dict(zip(mechanism.joint_names, singular[key]))
    return {"singular_point": singular, "scenarios": [entry]}


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``rpr-plan``."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Check a scenario before it runs: the path's crossings of the drive "
        "singularity, the consistency condition (4.107) at each, and the efforts the "
        "controller's model predicts under ideal tracking against the effort limits.",
        epilog="Exit codes: 0 consistent (or no crossing) and within the limits, 1 not (one line "
        "per reason), 2 bad input.",
    )
    parser.add_argument("--scenario", required=True, help="scenario id of config/scenarios.yaml")
    parser.add_argument(
        "--scenarios-file",
        type=Path,
        metavar="FILE",
        help="scenario file instead of config/scenarios.yaml",
    )
    parser.add_argument(
        "--manipulator-file",
        type=Path,
        metavar="FILE",
        help="manipulator parameters instead of config/manipulator.yaml",
    )
    parser.add_argument("--json", type=Path, metavar="FILE", help="write the check as JSON")
    parser.add_argument(
        "--plots",
        type=Path,
        metavar="DIR",
        help="write the path over the workspace, the time law and the predicted efforts as PNGs",
    )
    return parser


@interruptible(PROG)
def main(argv: Sequence[str] | None = None) -> int:
    """Run ``rpr-plan`` with ``argv`` (default: the process' arguments); returns the exit code.

    Every output is checked before the scenario is (no missing directory is
    created but the one of ``--plots``), and each is written whole or not at
    all.
    """
    args = build_parser().parse_args(argv)
    try:
        plant = load_manipulator(args.manipulator_file)
        scenarios = load_scenarios(
            args.scenarios_file, plant, args.scenario, lambda message: warn(PROG, message)
        )
    except ConfigError as exc:
        return fail(PROG, str(exc), EXIT_BAD_INPUT)
    problem = output_problem([("--json", args.json)], [("--plots", args.plots)])
    if problem is not None:
        return fail(PROG, problem, EXIT_BAD_INPUT)
    check = check_scenario(scenarios[args.scenario], plant)
    try:
        if args.json is not None:
            document = check_document(check, plant, scenarios)
            with atomic_write(args.json) as partial:
                partial.write_text(json.dumps(document, indent=1) + "\n")
        if args.plots is not None:
            from rpr_analysis.plots import plan_figures  # matplotlib: only to plot

            written = plan_figures(check, plant, args.plots)
            print(f"wrote {len(written)} figures to {args.plots}", file=sys.stderr)
    except OSError as exc:
        return fail(PROG, f"cannot write {exc.filename}: {exc.strerror}", EXIT_BAD_INPUT)
    print(format_check(check))
    return EXIT_CONSISTENT if check.ok else EXIT_NOT


if __name__ == "__main__":
    sys.exit(main())
