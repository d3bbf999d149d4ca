"""``rpr-sim``: the offline engine from the command line.

Runs scenarios of ``config/scenarios.yaml`` without ROS, prints Tables 2-9
-- for the thesis' scenarios with the printed values beside ours, for the
others per crossing of the path -- and optionally writes the JSON of the
architecture, a time series (CSV) and the figures.  A scenario with the
switching law on whose motion is inconsistent at a crossing is run, with a
warning (the thesis' Figures 8-14 are deliberately inconsistent runs).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from rpr_analysis.animate import (
    AnimationError,
    add_animation_arguments,
    check_frames,
    check_request,
    render,
)
from rpr_analysis.cli import atomic_write, fail, interruptible, output_problem, warn
from rpr_analysis.metrics import compute_metrics
from rpr_analysis.offline import (
    SAMPLINGS,
    RunFailure,
    TimeSeries,
    Uncertainty,
    controller_model,
    simulate_batch,
)
from rpr_analysis.scenarios import (
    ConfigError,
    Scenario,
    file_name_part,
    inconsistency_warning,
    load_manipulator,
    load_scenarios,
    thesis_scenario,
)
from rpr_analysis.sweep import (
    SETTING_KEYS,
    SWEEP_KEYS,
    SweepError,
    parse_axis,
    parse_grid,
    run_sweep,
    sweep_scenario,
)
from rpr_analysis.tables import (
    format_crossing_tables,
    format_tables,
    markdown_crossing_tables,
    markdown_tables,
)
from rpr_control.law import REGULAR
from rpr_control.planner import MotionPlan, plan_motion
from rpr_control.trajectory import THESIS_CONSISTENT_ACCELERATION, PolynomialTimeLaw
from rpr_plant.model import MODEL_ERROR_PARAMETERS, ManipulatorParams

__all__ = [
    "build_parser",
    "crossings_summary",
    "main",
    "run_batches",
    "scenario_result",
    "singular_point_line",
    "singular_point_scenario",
    "singular_point_summary",
    "sweep_main",
    "write_figures",
]

PROG = "rpr-sim"


def singular_point_summary(plant: ManipulatorParams, scenario: Scenario) -> dict[str, Any] | None:
    """The ``singular_point`` object of the JSON: the first crossing of the scenario's plan.

    Planned with the plant's own parameters (the thesis' planner, Section
    4.6): s [m], t [s], q, qd, qdd [SI], a_P [m/s^2] and the coefficients
    c2.. of a polynomial time law (None for a piecewise one); None when the
    path never crosses the drive singularity.
    """
    plan = scenario.plan(plant)
    if not plan.crossings:
        return None
    first = plan.crossings[0]
    law = plan.law
    return {
        "s": first.s,
        "t": first.t,
        "q": first.q.tolist(),
        "qd": first.qd.tolist(),
        "qdd": first.qdd.tolist(),
        "a_P": first.a,
        "coefficients": (
            list(law.coefficients[2:]) if isinstance(law, PolynomialTimeLaw) else None
        ),
    }


def crossings_summary(plan: MotionPlan) -> list[dict[str, float]]:
    """The JSON ``crossings`` list of a plan, one entry per crossing in path order.

    s [m], t [s], v [m/s], a and a_required [m/s^2] (:class:`~rpr_control.planner.CrossingPlan`)
    and the relative residual of (4.107).
    """
    return [
        {"s": c.s, "t": c.t, "v": c.v, "a": c.a, "a_required": c.a_required, "residual": c.residual}
        for c in plan.crossings
    ]


def scenario_result(
    scenario: Scenario,
    plant: ManipulatorParams,
    sampling: str,
    series: TimeSeries,
    uncertainty: Uncertainty | None = None,
) -> dict[str, Any]:
    """One entry of the JSON ``scenarios`` list: the plan's crossings and the run's figures.

    The crossings are those of the controller's plan (its model, the
    motion it tracks); their times split the run for the per-crossing
    figures (:func:`rpr_analysis.metrics.compute_metrics`).
    """
    plan = scenario.plan(controller_model(scenario, plant, uncertainty))
    return {
        "id": scenario.id,
        "sampling": sampling,
        "trajectory": scenario.trajectory,
        "crossings": crossings_summary(plan),
        **compute_metrics(series, [c.t for c in plan.crossings]),
    }


def write_figures(
    plant: ManipulatorParams,
    scenarios: dict[str, Scenario],
    runs: dict[str, TimeSeries],
    sampling: str,
    directory: Path,
    reference: Scenario,
) -> list[Path]:
    """One four-panel PNG per run plus the time-law figure (Figures 8 and 15).

    The time laws are those that fit the path of ``reference`` (the printed
    sextic fits the thesis' line only): its consistent one, as planned with
    the plant's parameters, and the thesis' cubic and sextic; its crossings
    marked.
    """
    from rpr_analysis.plots import scenario_figure, time_law_figure  # matplotlib: only to plot

    written = []
    for sid, series in runs.items():
        sc = scenarios[sid]
        ctrl = sc.controller
        limits = ctrl.effort_limits if ctrl.saturate else None
        title = (
            f"Scenario {sid} ({sc.trajectory}, {ctrl.controller_type}, "
            f"w0 = {ctrl.omega0:g} rad/s, eps = {math.degrees(ctrl.singularity_eps):g} deg, "
            + (f"blend {math.degrees(ctrl.blend_width):g} deg, " if ctrl.blend_width else "")
            + f"mass scale {sc.mass_scale:g}, {sampling})"
        )
        figure = directory / f"scenario-{file_name_part(sid)}.png"
        written.append(scenario_figure(series, title, figure, limits))
    plans = {reference.trajectory: reference.plan(plant)}
    for law in ("cubic", "thesis_sextic"):
        try:
            plans.setdefault(law, plan_motion(plant, reference.path, law, reference.duration))
        except ValueError:
            continue  # a law that does not fit this path
    crossings = [(c.t, c.s) for c in plans[reference.trajectory].crossings]
    order = ("cubic", "consistent", "thesis_sextic")  # the colours of Figures 8 and 15
    motions = {law: plans[law].motion for law in order if law in plans}
    written.append(time_law_figure(motions, crossings, directory / "time-laws.png"))
    return written


def run_batches(
    scenarios: dict[str, Scenario],
    plant: ManipulatorParams,
    sampling: str,
    quiet: bool,
    uncertainty: Uncertainty | None = None,
) -> dict[str, TimeSeries]:
    """Every scenario (each with ``uncertainty``), those sharing dt and duration in one batch.

    A group of one runs as one state (:func:`~rpr_analysis.offline.simulate_batch`).
    """
    groups: dict[tuple[float, int], list[str]] = {}
    for sid, sc in scenarios.items():
        groups.setdefault((sc.dt, sc.steps), []).append(sid)
    runs: dict[str, TimeSeries] = {}
    for ids in groups.values():
        t0 = time.perf_counter()
        uncertainties = None if uncertainty is None else [uncertainty] * len(ids)
        runs.update(
            zip(ids, simulate_batch([scenarios[i] for i in ids], plant, sampling, uncertainties))
        )
        elapsed = time.perf_counter() - t0
        if not quiet:
            what = f"scenario {ids[0]}" if len(ids) == 1 else f"{len(ids)} scenarios as one batch"
            print(f"ran {what} ({sampling}): {elapsed:.2f} s", file=sys.stderr)
    return runs


def sweep_main(
    args: argparse.Namespace, plant: ManipulatorParams, scenarios: dict[str, Scenario]
) -> int:
    """``--sweep``: the grid around the base scenario, JSON, trade-off figures, a table."""
    base_id = args.scenario or "5"
    if base_id not in scenarios:
        return fail(
            PROG, f"unknown base scenario {base_id!r} for the sweep; known: {', '.join(scenarios)}"
        )
    if args.timeseries is not None or args.markdown is not None:
        return fail(PROG, "--timeseries and --markdown do not apply to a sweep")
    problem = output_problem([("--json", args.json)], [("--plots", args.plots)])
    if problem is not None:
        return fail(PROG, problem)
    try:
        grid = parse_grid(args.sweep)
    except SweepError as exc:
        return fail(PROG, str(exc))
    t0 = time.perf_counter()
    try:
        results = run_sweep(scenarios[base_id], grid, plant, args.sampling)
    except RunFailure as exc:
        return fail(PROG, str(exc), 1)
    except (ValueError, ArithmeticError) as exc:
        return fail(PROG, f"the sweep could not be completed: {exc}")
    elapsed = time.perf_counter() - t0
    try:
        if args.json is not None:
            with atomic_write(args.json) as partial:
                partial.write_text(
                    json.dumps(
                        {
                            "sweep": {
                                "base": base_id,
                                "axes": list(args.sweep),
                                "sampling": args.sampling,
                                "runs": len(results),
                            },
                            "runs": results,
                        },
                        indent=1,
                    )
                    + "\n"
                )
        written = []
        if args.plots is not None:
            from rpr_analysis.plots import sweep_figures  # matplotlib: only to plot

            written = sweep_figures(results, args.plots)
    except OSError as exc:
        return fail(PROG, f"cannot write {exc.filename}: {exc.strerror}")
    if not args.quiet:
        print(f"{len(results)} runs around scenario {base_id} in {elapsed:.2f} s ({args.sampling})")
        keys = list(grid[0])
        print(
            "  ".join(f"{k:>10}" for k in keys)
            + "  jump onset T1  jump exit T1  peak T1   final x_P [mm]  max step F2 [N]"
        )
        for r in results:
            onset = r["jump_onset"][0] if r["jump_onset"] else float("nan")
            exit_ = r["jump_exit"][0] if r["jump_exit"] else float("nan")
            peak, final = r["max_effort"][0], r["ss_error_after"][0]
            step = r["max_effort_step"][2] if r["max_effort_step"] else float("nan")
            print(
                "  ".join(f"{r[k]:>10g}" for k in keys)
                + f"  {onset:13.2f}  {exit_:12.2f}  {peak:7.1f}  {final:14.4f}  {step:15.2f}"
            )
        if written:
            print(f"wrote {len(written)} figures to {args.plots}", file=sys.stderr)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``rpr-sim``: scenario choice, sampling, sweep and outputs."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Offline closed-loop runs of the 2-RPR switching inverse-dynamics controller "
        "(no ROS): Tables 2-9 of Özdemir (2008) beside the printed values.",
    )
    parser.add_argument(
        "--scenario",
        help="scenario id of config/scenarios.yaml (1..12, inconsistent, "
        "inconsistent-saturated, arc-two-crossings, 5-blend, ...) or 'all'; with --sweep the base "
        "scenario (default 5)",
    )
    parser.add_argument(
        "--sweep",
        nargs="+",
        metavar="KEY=RANGE",
        help="run a grid around the scenario, e.g. eps_deg=0.25:2.0:0.25 omega0=20:60:10 "
        "[mass_scale=0.9,0.95,1.0] [blend_width_deg=0,0.5,1]; keys: " + ", ".join(SWEEP_KEYS),
    )
    parser.add_argument(
        "--set",
        nargs="+",
        metavar="KEY=VALUE",
        help="run the scenario(s) with these settings, e.g. eps_deg=1.0 omega0=40 dt=0.002 "
        "(what rpr-study's worst runs name); keys: " + ", ".join(SETTING_KEYS),
    )
    parser.add_argument(
        "--noise-std",
        nargs=10,
        type=float,
        metavar="STD",
        help="measurement noise: standard deviations of theta1 zeta1 theta2 zeta2 theta3 "
        "[rad, m] then of their rates [per s] (zoh only)",
    )
    parser.add_argument(
        "--noise-seed", type=int, default=0, metavar="N", help="seed of the noise (default 0)"
    )
    parser.add_argument(
        "--delay-steps", type=int, default=0, metavar="K", help="command delay [control steps]"
    )
    parser.add_argument(
        "--model-factors",
        nargs=len(MODEL_ERROR_PARAMETERS),
        type=float,
        metavar="F",
        help="factors of the controller model's " + " ".join(MODEL_ERROR_PARAMETERS),
    )
    parser.add_argument(
        "--sampling",
        choices=SAMPLINGS,
        default="zoh",
        help="zoh: efforts held over each step, as the ROS nodes do (default); "
        "continuous: law re-evaluated at every RK4 stage, as the thesis' Simulink model",
    )
    parser.add_argument("--json", type=Path, metavar="FILE", help="write the results as JSON")
    parser.add_argument(
        "--markdown", type=Path, metavar="FILE", help="write Tables 2-9 as markdown"
    )
    parser.add_argument(
        "--plots", type=Path, metavar="DIR", help="write one PNG per scenario into DIR"
    )
    parser.add_argument(
        "--timeseries",
        type=Path,
        metavar="FILE.csv",
        help="write the time series of the (single) scenario as CSV",
    )
    parser.add_argument(
        "--scenarios-file",
        type=Path,
        metavar="FILE",
        help="scenario file to use instead of config/scenarios.yaml",
    )
    parser.add_argument(
        "--manipulator-file",
        type=Path,
        metavar="FILE",
        help="manipulator parameters instead of config/manipulator.yaml",
    )
    add_animation_arguments(parser)
    parser.add_argument("--quiet", action="store_true", help="print no tables, only errors")
    return parser


@interruptible(PROG)
def main(argv: Sequence[str] | None = None) -> int:
    """Run ``rpr-sim`` with ``argv`` (default: the process' arguments).

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments after the program name.

    Returns
    -------
    int
        The exit code: 0 on success, 1 for a run that diverged or whose law
        failed (one line naming the scenario, the step, the state and the
        likely cause), 2 for bad input or an output that cannot be written
        (one ``rpr-sim: error: ...`` line on stderr; every output is checked
        before anything runs, and no missing directory is created but the
        one of ``--plots``), 130 if interrupted.
    """
    args = build_parser().parse_args(argv)
    try:
        plant = load_manipulator(args.manipulator_file)
        chosen_id = args.scenario or ("5" if args.sweep else None)
        scenarios = load_scenarios(
            args.scenarios_file,
            plant,
            None if chosen_id == "all" else chosen_id,
            lambda message: warn(PROG, message),
        )
    except ConfigError as exc:
        return fail(PROG, str(exc))
    if args.set:
        try:
            point = dict(parse_axis(setting, SETTING_KEYS) for setting in args.set)
        except SweepError as exc:
            return fail(PROG, str(exc).replace("sweep axis", "--set"))
        if any(len(values) != 1 for values in point.values()):
            return fail(PROG, f"--set {' '.join(args.set)}: give one value per key")
        point = {key: values[0] for key, values in point.items()}
        try:
            scenarios = {
                sid: replace(sweep_scenario(sc, point), id=sid) for sid, sc in scenarios.items()
            }
        except ValueError as exc:
            return fail(PROG, f"--set {' '.join(args.set)}: {exc}")
    try:
        uncertainty = Uncertainty(
            noise_std=tuple(args.noise_std or (0.0,) * 10),
            noise_seed=args.noise_seed,
            delay_steps=args.delay_steps,
            model_factors=None if args.model_factors is None else tuple(args.model_factors),
        )
    except ValueError as exc:
        return fail(PROG, str(exc))
    if args.sweep:
        if uncertainty != Uncertainty():
            return fail(
                PROG, "--noise-std, --delay-steps and --model-factors do not apply to a sweep"
            )
        return sweep_main(args, plant, scenarios)
    if args.scenario is None:
        return fail(PROG, "give --scenario ID|all (or --sweep)")
    chosen = list(scenarios) if args.scenario == "all" else [args.scenario]
    for option, value in (("--timeseries", args.timeseries), ("--animate", args.animate)):
        if value is not None and len(chosen) != 1:
            return fail(PROG, f"{option} needs a single --scenario, not 'all'")
    shortest = min(chosen, key=lambda sid: scenarios[sid].steps)
    if args.delay_steps >= scenarios[shortest].steps:
        return fail(
            PROG,
            f"--delay-steps={args.delay_steps} must be below the {scenarios[shortest].steps} "
            f"control steps of scenario {shortest} (with a delay that long no command "
            "reaches the plant)",
        )
    problem = output_problem(
        [
            ("--json", args.json),
            ("--markdown", args.markdown),
            ("--timeseries", args.timeseries),
            ("--animate", args.animate),
        ],
        [("--plots", args.plots)],
    )
    if problem is not None:
        return fail(PROG, problem)
    if args.animate is not None:
        sc = scenarios[chosen[0]]
        planned = [c.t for c in sc.plan(sc.controller_model(plant)).crossings]
        try:
            check_request(args.animate, args.speed)
            check_frames(0.0, sc.steps * sc.dt, planned, args.speed)
        except AnimationError as exc:
            return fail(PROG, str(exc))

    for sid in chosen:
        sc = scenarios[sid]
        warning = inconsistency_warning(sc, plant)
        if warning is not None:
            print(f"{PROG}: warning: {warning}", file=sys.stderr)
    runs: dict[str, TimeSeries] = {}
    started = time.perf_counter()
    try:
        runs = run_batches(
            {sid: scenarios[sid] for sid in chosen}, plant, args.sampling, args.quiet, uncertainty
        )
    except RunFailure as exc:
        return fail(PROG, str(exc), 1)
    except (ValueError, ArithmeticError) as exc:
        return fail(PROG, f"the runs could not be completed: {exc}")
    results = [
        scenario_result(scenarios[sid], plant, args.sampling, runs[sid], uncertainty)
        for sid in chosen
    ]
    elapsed = time.perf_counter() - started
    reference = singular_point_scenario(scenarios, chosen)
    try:
        singular = singular_point_summary(plant, reference)
    except ValueError as exc:
        return fail(PROG, f"the planner with the plant's parameters: {exc}")
    document = {"singular_point": singular, "scenarios": results}
    thesis = [r for r in results if thesis_scenario(scenarios[r["id"]], plant)]
    others = [r for r in results if not thesis_scenario(scenarios[r["id"]], plant)]

    try:
        if args.json is not None:
            with atomic_write(args.json) as partial:
                partial.write_text(json.dumps(document, indent=1) + "\n")
        if args.markdown is not None:
            with atomic_write(args.markdown) as partial:
                partial.write_text(
                    f"# Tables 2-9, `rpr-sim --sampling {args.sampling}` vs the thesis\n\n"
                    + (markdown_tables(thesis, args.sampling) if thesis else "")
                    + (markdown_crossing_tables(others, args.sampling) if others else "")
                )
        if args.timeseries is not None:
            with atomic_write(args.timeseries) as partial:
                runs[chosen[0]].write_csv(partial)
        if args.animate is not None:
            title = f"scenario {chosen[0]}, rpr-sim --sampling {args.sampling}"
            render(runs[chosen[0]], args.animate, plant, args.speed, title)
        if args.plots is not None:
            chosen_scenarios = {s: scenarios[s] for s in chosen}
            written = write_figures(
                plant, chosen_scenarios, runs, args.sampling, args.plots, reference
            )
            if not args.quiet:
                print(f"wrote {len(written)} figures to {args.plots}", file=sys.stderr)
    except OSError as exc:
        return fail(PROG, f"cannot write {exc.filename}: {exc.strerror}")

    if not args.quiet:
        thesis_point = reference.trajectory == "consistent" and thesis_scenario(reference, plant)
        near = {sid: int(np.count_nonzero(runs[sid].mode != REGULAR)) for sid in chosen}
        print(singular_point_line(singular, thesis_point, near))
        print(f"{len(chosen)} run(s) in {elapsed:.2f} s wall time\n")
        if thesis:
            print(format_tables(thesis, args.sampling))
        if others:
            print(format_crossing_tables(others, args.sampling))
    return 0


def singular_point_scenario(scenarios: dict[str, Scenario], chosen: Sequence[str]) -> Scenario:
    """The scenario whose first crossing is the JSON's ``singular_point``.

    The first chosen one with the consistent law; else a scenario of the
    file with the consistent law on the first chosen one's path (the
    thesis' singular point for its inconsistent runs, as Figure 8 marks
    it); else the first chosen one.
    """
    first = scenarios[chosen[0]]
    candidates = [scenarios[s] for s in chosen] + [
        sc for sc in scenarios.values() if sc.path == first.path
    ]
    return next((sc for sc in candidates if sc.trajectory == "consistent"), first)


def singular_point_line(
    singular: dict[str, Any] | None, thesis: bool, near: dict[str, int] | None = None
) -> str:
    """The first line of rpr-sim's output: the first crossing, or that there is none.

    ``near``: per scenario run, its steps in the modified or blended law; a path without a
    crossing says which runs came close enough to use them (rather than "the regular law
    runs throughout").

    ``thesis``: the crossing is that of a thesis' scenario, printed as
    Section 4.6 does (the sextic's coefficients, the printed a_P beside).
    """
    if singular is None:
        switched = {sid: steps for sid, steps in (near or {}).items() if steps}
        if not switched:
            return "The path never crosses the drive singularity: the regular law runs throughout."
        runs = ", ".join(f"{steps} steps of scenario {sid}" for sid, steps in switched.items())
        return (
            "The path never crosses the drive singularity but comes within eps of it: "
            f"the modified law ran {runs}."
        )
    coefficients = singular["coefficients"]
    polynomial = (
        "" if coefficients is None else ", c2.. = " + ", ".join(f"{c:.4f}" for c in coefficients)
    )
    if thesis:
        return (
            f"Singular point: s = {singular['s']:.4f} m at T_d = {singular['t']:.3f} s, "
            f"a_P = {singular['a_P']:.4f} m/s^2 (thesis: {THESIS_CONSISTENT_ACCELERATION}), "
            "sextic c2..c6 = " + ", ".join(f"{c:.4f}" for c in coefficients)
        )
    return (
        f"First crossing: s = {singular['s']:.4f} m at t = {singular['t']:.3f} s, "
        f"a_P = {singular['a_P']:.4f} m/s^2{polynomial}"
    )


if __name__ == "__main__":
    sys.exit(main())
