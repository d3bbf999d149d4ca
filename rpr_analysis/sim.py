"""``rpr-sim``: the offline engine from the command line.

Runs scenarios of ``config/scenarios.yaml`` without ROS, prints Tables 2-9
with the thesis' printed values beside ours, and optionally writes the JSON
of the architecture, a time series (CSV) and the figures.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Sequence

from rpr_analysis.metrics import compute_metrics
from rpr_analysis.offline import SAMPLINGS, TimeSeries, simulate
from rpr_analysis.plots import scenario_figure, time_law_figure
from rpr_analysis.scenarios import ConfigError, Scenario, load_manipulator, load_scenarios
from rpr_analysis.tables import format_tables, markdown_tables
from rpr_control.trajectory import deployment_motion, plan_consistent
from rpr_plant.model import ManipulatorParams


def singular_point_summary(plant: ManipulatorParams, scenario: Scenario) -> dict[str, Any]:
    """The ``singular_point`` object of the JSON: the consistent planner's solution."""
    sp = plan_consistent(plant, scenario.path, scenario.duration, scenario.t_d, scenario.v_d)
    return {"s": sp.s, "t": sp.t, "q": sp.q.tolist(), "qd": sp.qd.tolist(), "qdd": sp.qdd.tolist(),
            "a_P": sp.a_P, "coefficients": list(sp.coefficients)}


def scenario_result(scenario: Scenario, sampling: str, series: TimeSeries) -> dict[str, Any]:
    """One entry of the JSON ``scenarios`` list."""
    return {"id": scenario.id, "sampling": sampling, "trajectory": scenario.trajectory,
            **compute_metrics(series)}


def write_figures(plant: ManipulatorParams, scenarios: dict[str, Scenario],
                  runs: dict[str, TimeSeries], sampling: str, directory: Path) -> list[Path]:
    """One four-panel PNG per run plus the time-law figure (Figures 8 and 15)."""
    written = []
    for sid, series in runs.items():
        sc = scenarios[sid]
        limits = sc.controller.effort_limits if sc.controller.saturate else None
        title = f"Scenario {sid} ({sc.trajectory}, {sc.controller.controller_type}, " \
                f"w0 = {sc.controller.omega0:g} rad/s, eps = {sc.controller.singularity_eps * 57.29577951308232:g} deg, " \
                f"mass scale {sc.mass_scale:g}, {sampling})"
        written.append(scenario_figure(series, title, directory / f"scenario-{sid}.png", limits))
    reference = next(iter(scenarios.values()))
    motions = {law: deployment_motion(plant, law, reference.path, reference.duration,
                                      reference.t_d, reference.v_d)
               for law in ("cubic", "consistent", "thesis_sextic")}
    sp = plan_consistent(plant, reference.path, reference.duration, reference.t_d, reference.v_d)
    written.append(time_law_figure(motions, (sp.t, sp.s), directory / "time-laws.png"))
    return written


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rpr-sim",
        description="Offline closed-loop runs of the 2-RPR switching inverse-dynamics controller "
                    "(no ROS): Tables 2-9 of Özdemir (2008) beside the printed values.")
    parser.add_argument("--scenario", required=True,
                        help="scenario id of config/scenarios.yaml (1..12, inconsistent, "
                             "inconsistent-saturated) or 'all'")
    parser.add_argument("--sampling", choices=SAMPLINGS, default="zoh",
                        help="zoh: efforts held over each step, as the ROS nodes do (default); "
                             "continuous: law re-evaluated at every RK4 stage, as the thesis' Simulink model")
    parser.add_argument("--json", type=Path, metavar="FILE", help="write the results as JSON")
    parser.add_argument("--markdown", type=Path, metavar="FILE", help="write Tables 2-9 as markdown")
    parser.add_argument("--plots", type=Path, metavar="DIR", help="write one PNG per scenario into DIR")
    parser.add_argument("--timeseries", type=Path, metavar="FILE.csv",
                        help="write the time series of the (single) scenario as CSV")
    parser.add_argument("--scenarios-file", type=Path, metavar="FILE",
                        help="scenario file to use instead of config/scenarios.yaml")
    parser.add_argument("--manipulator-file", type=Path, metavar="FILE",
                        help="manipulator parameters instead of config/manipulator.yaml")
    parser.add_argument("--quiet", action="store_true", help="print no tables, only errors")
    return parser


def _fail(message: str) -> int:
    print(f"rpr-sim: error: {message}", file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        plant = load_manipulator(args.manipulator_file)
        scenarios = load_scenarios(args.scenarios_file)
    except ConfigError as exc:
        return _fail(str(exc))
    if args.scenario == "all":
        chosen = list(scenarios)
    elif args.scenario in scenarios:
        chosen = [args.scenario]
    else:
        return _fail(f"unknown scenario {args.scenario!r}; known: {', '.join(scenarios)}, all")
    if args.timeseries is not None and len(chosen) != 1:
        return _fail("--timeseries needs a single --scenario, not 'all'")

    runs: dict[str, TimeSeries] = {}
    results = []
    started = time.perf_counter()
    for i, sid in enumerate(chosen, 1):
        t0 = time.perf_counter()
        try:
            runs[sid] = simulate(scenarios[sid], plant, args.sampling)
        except (ValueError, ArithmeticError) as exc:
            return _fail(f"scenario {sid} could not be run: {exc}")
        results.append(scenario_result(scenarios[sid], args.sampling, runs[sid]))
        if not args.quiet:
            print(f"[{i}/{len(chosen)}] scenario {sid} ({args.sampling}): "
                  f"{time.perf_counter() - t0:.2f} s", file=sys.stderr)
    elapsed = time.perf_counter() - started
    consistent = next((scenarios[s] for s in chosen if scenarios[s].trajectory == "consistent"),
                      next(iter(scenarios.values())))
    try:
        singular = singular_point_summary(plant, consistent)
    except ValueError as exc:
        return _fail(f"consistent planner: {exc}")
    document = {"singular_point": singular, "scenarios": results}

    try:
        if args.json is not None:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(document, indent=1) + "\n")
        if args.markdown is not None:
            args.markdown.parent.mkdir(parents=True, exist_ok=True)
            args.markdown.write_text(f"# Tables 2-9, `rpr-sim --sampling {args.sampling}` vs the thesis\n\n"
                                     + markdown_tables(results, args.sampling))
        if args.timeseries is not None:
            args.timeseries.parent.mkdir(parents=True, exist_ok=True)
            runs[chosen[0]].write_csv(args.timeseries)
        if args.plots is not None:
            written = write_figures(plant, {s: scenarios[s] for s in chosen}, runs, args.sampling, args.plots)
            if not args.quiet:
                print(f"wrote {len(written)} figures to {args.plots}", file=sys.stderr)
    except OSError as exc:
        return _fail(f"cannot write {exc.filename}: {exc.strerror}")

    if not args.quiet:
        print(f"Singular point: s = {singular['s']:.4f} m at T_d = {singular['t']:.3f} s, "
              f"a_P = {singular['a_P']:.4f} m/s^2 (thesis: 10.5922), sextic c2..c6 = "
              + ", ".join(f"{c:.4f}" for c in singular["coefficients"]))
        print(f"{len(chosen)} run(s) in {elapsed:.2f} s wall time\n")
        print(format_tables(results, args.sampling))
    return 0


if __name__ == "__main__":
    sys.exit(main())
