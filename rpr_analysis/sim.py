"""``rpr-sim``: the offline engine from the command line.

Runs scenarios of ``config/scenarios.yaml`` without ROS, prints Tables 2-9
with the thesis' printed values beside ours, and optionally writes the JSON
of the architecture, a time series (CSV) and the figures.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rpr_analysis.cli import fail, interruptible, output_problem
from rpr_analysis.metrics import compute_metrics
from rpr_analysis.offline import SAMPLINGS, TimeSeries, simulate_batch
from rpr_analysis.plots import scenario_figure, sweep_figures, time_law_figure
from rpr_analysis.scenarios import ConfigError, Scenario, load_manipulator, load_scenarios
from rpr_analysis.sweep import SWEEP_KEYS, SweepError, parse_grid, run_sweep
from rpr_analysis.tables import format_tables, markdown_tables
from rpr_control.trajectory import deployment_motion, plan_consistent
from rpr_plant.model import ManipulatorParams

__all__ = [
    "build_parser",
    "main",
    "run_batches",
    "scenario_result",
    "singular_point_summary",
    "sweep_main",
    "write_figures",
]

PROG = "rpr-sim"


def singular_point_summary(plant: ManipulatorParams, scenario: Scenario) -> dict[str, Any]:
    """The ``singular_point`` object of the JSON: the consistent planner's solution."""
    sp = plan_consistent(plant, scenario.path, scenario.duration, scenario.t_d, scenario.v_d)
    return {
        "s": sp.s,
        "t": sp.t,
        "q": sp.q.tolist(),
        "qd": sp.qd.tolist(),
        "qdd": sp.qdd.tolist(),
        "a_P": sp.a_P,
        "coefficients": list(sp.coefficients),
    }


def scenario_result(scenario: Scenario, sampling: str, series: TimeSeries) -> dict[str, Any]:
    """One entry of the JSON ``scenarios`` list."""
    return {
        "id": scenario.id,
        "sampling": sampling,
        "trajectory": scenario.trajectory,
        **compute_metrics(series),
    }


def write_figures(
    plant: ManipulatorParams,
    scenarios: dict[str, Scenario],
    runs: dict[str, TimeSeries],
    sampling: str,
    directory: Path,
) -> list[Path]:
    """One four-panel PNG per run plus the time-law figure (Figures 8 and 15)."""
    written = []
    for sid, series in runs.items():
        sc = scenarios[sid]
        ctrl = sc.controller
        limits = ctrl.effort_limits if ctrl.saturate else None
        title = (
            f"Scenario {sid} ({sc.trajectory}, {ctrl.controller_type}, "
            f"w0 = {ctrl.omega0:g} rad/s, eps = {math.degrees(ctrl.singularity_eps):g} deg, "
            f"mass scale {sc.mass_scale:g}, {sampling})"
        )
        written.append(scenario_figure(series, title, directory / f"scenario-{sid}.png", limits))
    reference = next(iter(scenarios.values()))
    motions = {
        law: deployment_motion(
            plant, law, reference.path, reference.duration, reference.t_d, reference.v_d
        )
        for law in ("cubic", "consistent", "thesis_sextic")
    }
    sp = plan_consistent(plant, reference.path, reference.duration, reference.t_d, reference.v_d)
    written.append(time_law_figure(motions, (sp.t, sp.s), directory / "time-laws.png"))
    return written


def run_batches(
    scenarios: dict[str, Scenario], plant: ManipulatorParams, sampling: str, quiet: bool
) -> dict[str, TimeSeries]:
    """Every scenario, those sharing dt and duration in one batch."""
    groups: dict[tuple[float, int], list[str]] = {}
    for sid, sc in scenarios.items():
        groups.setdefault((sc.dt, sc.steps), []).append(sid)
    runs: dict[str, TimeSeries] = {}
    for ids in groups.values():
        t0 = time.perf_counter()
        runs.update(zip(ids, simulate_batch([scenarios[i] for i in ids], plant, sampling)))
        elapsed = time.perf_counter() - t0
        if not quiet:
            print(
                f"ran {len(ids)} scenario(s) as one batch ({sampling}): {elapsed:.2f} s",
                file=sys.stderr,
            )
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
    except (ValueError, ArithmeticError) as exc:
        return fail(PROG, f"the sweep could not be completed: {exc}")
    elapsed = time.perf_counter() - t0
    try:
        if args.json is not None:
            args.json.write_text(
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
        written = sweep_figures(results, args.plots) if args.plots is not None else []
    except OSError as exc:
        return fail(PROG, f"cannot write {exc.filename}: {exc.strerror}")
    if not args.quiet:
        print(f"{len(results)} runs around scenario {base_id} in {elapsed:.2f} s ({args.sampling})")
        keys = list(grid[0])
        print(
            "  ".join(f"{k:>10}" for k in keys)
            + "  jump onset T1  jump exit T1  peak T1   final x_P [mm]"
        )
        for r in results:
            onset = r["jump_onset"][0] if r["jump_onset"] else float("nan")
            exit_ = r["jump_exit"][0] if r["jump_exit"] else float("nan")
            peak, final = r["max_effort"][0], r["ss_error_after"][0]
            print(
                "  ".join(f"{r[k]:>10g}" for k in keys)
                + f"  {onset:13.2f}  {exit_:12.2f}  {peak:7.1f}  {final:14.4f}"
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
        "inconsistent-saturated) or 'all'; with --sweep the base scenario (default 5)",
    )
    parser.add_argument(
        "--sweep",
        nargs="+",
        metavar="KEY=RANGE",
        help="run a grid around the scenario, e.g. eps_deg=0.25:2.0:0.25 omega0=20:60:10 "
        "[mass_scale=0.9,0.95,1.0]; keys: " + ", ".join(SWEEP_KEYS),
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
        The exit code: 0 on success, 2 for bad input or an output that cannot
        be written (one ``rpr-sim: error: ...`` line on stderr; every output
        is checked before anything runs, and no missing directory is created
        but the one of ``--plots``), 130 if interrupted.
    """
    args = build_parser().parse_args(argv)
    try:
        plant = load_manipulator(args.manipulator_file)
        scenarios = load_scenarios(args.scenarios_file, plant)
    except ConfigError as exc:
        return fail(PROG, str(exc))
    if args.sweep:
        return sweep_main(args, plant, scenarios)
    if args.scenario is None:
        return fail(PROG, "give --scenario ID|all (or --sweep)")
    if args.scenario == "all":
        chosen = list(scenarios)
    elif args.scenario in scenarios:
        chosen = [args.scenario]
    else:
        return fail(PROG, f"unknown scenario {args.scenario!r}; known: {', '.join(scenarios)}, all")
    if args.timeseries is not None and len(chosen) != 1:
        return fail(PROG, "--timeseries needs a single --scenario, not 'all'")
    problem = output_problem(
        [("--json", args.json), ("--markdown", args.markdown), ("--timeseries", args.timeseries)],
        [("--plots", args.plots)],
    )
    if problem is not None:
        return fail(PROG, problem)

    runs: dict[str, TimeSeries] = {}
    started = time.perf_counter()
    try:
        runs = run_batches(
            {sid: scenarios[sid] for sid in chosen}, plant, args.sampling, args.quiet
        )
    except (ValueError, ArithmeticError) as exc:
        return fail(PROG, f"the runs could not be completed: {exc}")
    results = [scenario_result(scenarios[sid], args.sampling, runs[sid]) for sid in chosen]
    elapsed = time.perf_counter() - started
    consistent = next(
        (scenarios[s] for s in chosen if scenarios[s].trajectory == "consistent"),
        next(iter(scenarios.values())),
    )
    try:
        singular = singular_point_summary(plant, consistent)
    except ValueError as exc:
        return fail(PROG, f"consistent planner: {exc}")
    document = {"singular_point": singular, "scenarios": results}

    try:
        if args.json is not None:
            args.json.write_text(json.dumps(document, indent=1) + "\n")
        if args.markdown is not None:
            args.markdown.write_text(
                f"# Tables 2-9, `rpr-sim --sampling {args.sampling}` vs the thesis\n\n"
                + markdown_tables(results, args.sampling)
            )
        if args.timeseries is not None:
            runs[chosen[0]].write_csv(args.timeseries)
        if args.plots is not None:
            written = write_figures(
                plant, {s: scenarios[s] for s in chosen}, runs, args.sampling, args.plots
            )
            if not args.quiet:
                print(f"wrote {len(written)} figures to {args.plots}", file=sys.stderr)
    except OSError as exc:
        return fail(PROG, f"cannot write {exc.filename}: {exc.strerror}")

    if not args.quiet:
        print(
            f"Singular point: s = {singular['s']:.4f} m at T_d = {singular['t']:.3f} s, "
            f"a_P = {singular['a_P']:.4f} m/s^2 (thesis: 10.5922), sextic c2..c6 = "
            + ", ".join(f"{c:.4f}" for c in singular["coefficients"])
        )
        print(f"{len(chosen)} run(s) in {elapsed:.2f} s wall time\n")
        print(format_tables(results, args.sampling))
    return 0


if __name__ == "__main__":
    sys.exit(main())
