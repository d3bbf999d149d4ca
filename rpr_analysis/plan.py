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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rpr_analysis.cli import atomic_write, fail, interruptible, output_problem, warn
from rpr_analysis.scenarios import ConfigError, Scenario, load_manipulator, load_scenarios
from rpr_analysis.sim import crossings_summary, singular_point_scenario, singular_point_summary
from rpr_control.law import MODIFIED, switching_law
from rpr_control.paths import ArcPath, LinePath, WaypointPath
from rpr_control.paths import Path as PlatformPath
from rpr_control.planner import MotionPlan
from rpr_interfaces.contract import EFFORT_NAMES
from rpr_plant.model import ManipulatorParams, inverse_kinematics

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_CONSISTENT",
    "EXIT_NOT",
    "PlanCheck",
    "PredictedEfforts",
    "build_parser",
    "check_document",
    "check_scenario",
    "describe_path",
    "format_check",
    "main",
    "predicted_efforts",
]

PROG = "rpr-plan"

EXIT_CONSISTENT, EXIT_NOT, EXIT_BAD_INPUT = 0, 1, 2
"""rpr-plan's exit codes: consistent and within the limits; not (reasons given); bad input."""

EFFORT_UNITS = ("N.m", "N", "N")


@dataclass(frozen=True)
class PredictedEfforts:
    """The controller's efforts along the desired motion under ideal tracking.

    t (N,) [s] the control steps; efforts (N, 3) [N.m, N, N] demanded
    (before saturation; inf where the law's system is singular exactly);
    mode (N,) REGULAR / MODIFIED; distance (N,) to the singularity [rad].
    """

    t: np.ndarray
    efforts: np.ndarray
    mode: np.ndarray
    distance: np.ndarray

    def peaks(self) -> tuple[np.ndarray, np.ndarray]:
        """Per effort, the largest |value| [N.m, N, N] and the time [s] of its sample, (3,) each."""
        k = np.argmax(np.abs(self.efforts), axis=0)
        return np.abs(self.efforts[k, np.arange(3)]), self.t[k]


def predicted_efforts(scenario: Scenario, plant: ManipulatorParams) -> PredictedEfforts:
    """The efforts the scenario's controller predicts at each control step under ideal tracking.

    The controller's model (``plant`` scaled by the scenario's mass scale),
    its settings and its plan; the state at t_k is the inverse kinematics
    of the desired pose and velocity (module docstring).
    """
    model = scenario.controller_model(plant)
    motion = scenario.motion(model)
    terms = scenario.controller.law_terms()
    t = np.arange(scenario.steps + 1) * scenario.dt
    efforts = np.empty((t.size, 3))
    mode = np.empty(t.size, dtype=np.int8)
    distance = np.empty(t.size)
    for k, tk in enumerate(t):
        x, xd, _, _ = motion.evaluate(float(tk))
        q, qd = inverse_kinematics(model, x, xd)
        try:
            out = switching_law(terms, model, motion, float(tk), q, qd, np.zeros(3))
        except np.linalg.LinAlgError:  # exactly singular: the law has no finite efforts here
            efforts[k], mode[k], distance[k] = math.inf, MODIFIED, 0.0
            continue
        efforts[k], mode[k], distance[k] = out.demanded, out.mode, out.distance
    return PredictedEfforts(t, efforts, mode, distance)


def describe_path(path: PlatformPath) -> str:
    """The path in one line (lengths in m, angles in degrees)."""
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


@dataclass(frozen=True)
class PlanCheck:
    """What rpr-plan found for one scenario.

    ``plan`` the controller's (its model); ``predicted`` its efforts under
    ideal tracking; ``peaks`` (3,) [N.m, N, N] and ``peak_times`` (3,) [s]
    of their magnitudes; ``limits`` (3,) the effort limits; ``reasons``
    one sentence per failed check (empty: the verdict is good).
    """

    scenario: Scenario
    plan: MotionPlan
    predicted: PredictedEfforts
    peaks: np.ndarray
    peak_times: np.ndarray
    limits: tuple[float, float, float]
    reasons: tuple[str, ...]

    @property
    def ok(self) -> bool:
        """Consistent (or no crossing) and within the limits."""
        return not self.reasons


def check_scenario(scenario: Scenario, plant: ManipulatorParams) -> PlanCheck:
    """Check the scenario's plan for consistency and its predicted efforts against the limits."""
    plan = scenario.plan(scenario.controller_model(plant))
    predicted = predicted_efforts(scenario, plant)
    peaks, times = predicted.peaks()
    limits = scenario.controller.effort_limits
    reasons = [
        f"crossing {i + 1} (s = {c.s:.4f} m, t = {c.t:.4f} s) is inconsistent: the path "
        f"acceleration is {c.a:.4f} m/s^2 where (4.107) needs {c.a_required:.4f} m/s^2 at "
        f"{c.v:.4f} m/s (relative residual {c.residual:.3g})"
        for i, c in enumerate(plan.crossings)
        if not c.consistent
    ]
    reasons += [
        f"the predicted {name} peaks at {peak:.4g} {unit} at t = {t:.3f} s, over its limit "
        f"{limit:g} {unit}"
        for name, unit, peak, t, limit in zip(EFFORT_NAMES, EFFORT_UNITS, peaks, times, limits)
        if not peak <= limit
    ]
    return PlanCheck(scenario, plan, predicted, peaks, times, limits, tuple(reasons))


def _law_text(check: PlanCheck) -> str:
    """The time law in one line."""
    sc, plan = check.scenario, check.plan
    text = f"time law: {sc.trajectory} over {sc.duration:g} s"
    if sc.trajectory == "consistent":
        chosen = ", times and speeds chosen by the planner" if plan.chosen else ""
        text += f" ({plan.kind} law{chosen})"
    return text


def format_check(check: PlanCheck) -> str:
    """rpr-plan's report of one scenario: path, law, crossings, predicted efforts, verdict."""
    sc, plan = check.scenario, check.plan
    lines = [f"scenario {sc.id}", f"path: {describe_path(sc.path)}", _law_text(check)]
    if not plan.crossings:
        lines.append("crossings: none (the path never meets the drive singularity)")
    for i, c in enumerate(plan.crossings):
        lines.append(
            f"crossing {i + 1}: s = {c.s:.4f} m, t = {c.t:.4f} s, v = {c.v:.4f} m/s, "
            f"a required {c.a_required:.4f} m/s^2, planned {c.a:.4f} m/s^2, "
            f"residual of (4.107) {c.residual:.2e} "
            + ("(consistent)" if c.consistent else "(INCONSISTENT)")
        )
    settings = sc.controller
    band = math.degrees(settings.blend_width)
    switching = (
        f"regular law outside eps = {math.degrees(settings.singularity_eps):g} deg, modified inside"
        + (f", the two blended over {band:g} deg above eps" if band else "")
        if settings.switching
        else "regular law throughout: switching off"
    )
    steps = int(np.count_nonzero(check.predicted.mode == MODIFIED))
    lines.append(
        f"predicted efforts under ideal tracking ({switching}; {steps} steps with the modified "
        "law):"
    )
    for name, unit, peak, t, limit in zip(
        EFFORT_NAMES, EFFORT_UNITS, check.peaks, check.peak_times, check.limits
    ):
        verdict = "within" if peak <= limit else "OVER"
        lines.append(
            f"  peak |{name}| = {peak:.2f} {unit} at t = {t:.3f} s, limit {limit:g} {unit}: "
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

    ``singular_point`` as rpr-sim gives it (:func:`rpr_analysis.sim.singular_point_summary`);
    the entry: the path, the plan's kind and crossings, the predicted signed peak efforts
    [N.m, N, N] (None where not finite) and their times [s], the limits, the checks and
    the reasons.
    """
    predicted = check.predicted
    k = np.argmax(np.abs(predicted.efforts), axis=0)
    sc = check.scenario
    entry = {
        "id": sc.id,
        "trajectory": sc.trajectory,
        "path": describe_path(sc.path),
        "kind": check.plan.kind,
        "chosen": check.plan.chosen,
        "crossings": crossings_summary(check.plan),
        "predicted_max_effort": [_finite(predicted.efforts[k[j], j]) for j in range(3)],
        "predicted_peak_time": [float(t) for t in check.peak_times],
        "predicted_modified_steps": int(np.count_nonzero(predicted.mode == MODIFIED)),
        "effort_limits": list(check.limits),
        "consistent": check.plan.consistent,
        "within_limits": bool(np.all(check.peaks <= np.array(check.limits))),
        "reasons": list(check.reasons),
    }
    reference = singular_point_scenario(scenarios, [sc.id])
    return {"singular_point": singular_point_summary(plant, reference), "scenarios": [entry]}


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
