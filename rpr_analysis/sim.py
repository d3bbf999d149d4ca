"""``rpr-sim``: the offline engine from the command line.

Runs scenarios of ``config/scenarios.yaml`` without ROS, prints Tables 2-9
-- for the thesis' scenarios with the printed values beside ours, for the
others per crossing of the path -- and optionally writes the JSON of the
architecture, a time series (CSV) and the figures.  A scenario with the
switching law on whose motion is inconsistent at a crossing is run, with a
warning (the thesis' Figures 8-14 are deliberately inconsistent runs).

A scenario with ``mechanism:`` runs through the mechanism engine
(:mod:`rpr_analysis.mechanism_offline`: the plant its mechanism, the controller its model
scaled by ``mass_scale``), the runs of one mechanism, step and duration as one batch.  Its
summary and tables name the mechanism's actuated joints (``<joint>_effort``, N.m or N by
joint type) and task coordinates (``e_<coordinate>``, mm or deg); its JSON entry keys every
figure by those names (:func:`rpr_analysis.metrics.named_figures`) and adds the mechanism,
the law's settings and the units.  ``--noise-std`` takes 2 m values for a mechanism of m
joints (positions, then rates); the options that do not apply to a mechanism yet
(:data:`HAND_ONLY_OPTIONS`) are refused for one, but for ``--scenario all`` the markdown
tables cover the hand-derived runs; ``--set``, ``--sweep`` (:func:`sweep_main`; a sweep's
``--plots`` the 2-RPR's only), ``--animate`` and ``--plots`` apply to both
(:func:`rpr_analysis.animate.animate` and :func:`rpr_analysis.plots.mechanism_figure` draw
a mechanism from its description).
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
from rpr_analysis.mechanism_offline import (
    MechanismTimeSeries,
    MechanismUncertainty,
)
from rpr_analysis.mechanism_offline import simulate as simulate_mechanism
from rpr_analysis.mechanism_offline import simulate_batch as simulate_mechanism_batch
from rpr_analysis.metrics import (
    ReportColumns,
    compute_metrics,
    mechanism_columns,
    named_figures,
)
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
    UNITLESS_KEYS,
    SweepError,
    parse_axis,
    parse_grid,
    run_sweep,
    sweep_scenario,
    unit_problem,
)
from rpr_analysis.tables import (
    format_crossing_tables,
    format_tables,
    markdown_crossing_tables,
    markdown_tables,
)
from rpr_control.law import REGULAR
from rpr_control.mechanism_paths import distance_unit
from rpr_control.planner import Model, MotionPlan, plan_motion
from rpr_control.trajectory import THESIS_CONSISTENT_ACCELERATION, PolynomialTimeLaw
from rpr_plant.model import MODEL_ERROR_PARAMETERS, ManipulatorParams
from rpr_plant.sensors import MEASURED_VALUES

__all__ = [
    "HAND_ONLY_OPTIONS",
    "build_parser",
    "crossings_summary",
    "law_settings",
    "main",
    "mechanism_result",
    "mechanism_summary",
    "run_batches",
    "run_mechanism_batches",
    "scenario_result",
    "singular_point_line",
    "singular_point_scenario",
    "singular_point_summary",
    "sweep_main",
    "write_figures",
    "write_mechanism_figures",
    "write_time_laws",
]

PROG = "rpr-sim"

HAND_ONLY_OPTIONS: tuple[str, ...] = (
    "--model-factors",
    "--markdown",
)
"""The options that do not apply to a mechanism's scenario yet: refused for one (exit 2).

``--set`` and ``--sweep`` apply (omega0, mass_scale; eps_deg and blend_width_deg to a
mechanism with ``singularity_angle``, whose distance is an angle, eps and blend_width to one
without; ``--set`` also dt)."""


def singular_point_summary(plant: ManipulatorParams, scenario: Scenario) -> dict[str, Any] | None:
    """The ``singular_point`` object of the JSON: the first crossing of the scenario's plan.

    Planned with the plant's own parameters (the thesis' planner, Section
    4.6; for a mechanism's scenario its mechanism, ``plant`` unused): s [m],
    t [s], q, qd, qdd [SI], a_P [m/s^2] and the coefficients c2.. of a
    polynomial time law (None for a piecewise one); None when the path never
    crosses the drive singularity.  A mechanism's adds ``joints``, the names
    of q's entries (URDF order).
    """
    mechanism = scenario.mechanism
    if mechanism is None:
        plan = scenario.plan(plant)
    else:  # at mass scale 1 the controller's model has the plant's parameters: its plan
        plan = scenario.plan(
            scenario.controller_model(mechanism) if scenario.mass_scale == 1.0 else mechanism
        )
    if not plan.crossings:
        return None
    first = plan.crossings[0]
    law = plan.law
    joints = {} if mechanism is None else {"joints": list(mechanism.joint_names)}
    return {
        **joints,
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
    from rpr_analysis.plots import scenario_figure  # matplotlib: only to plot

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
    written.append(write_time_laws(plant, reference, directory))
    return written


def write_time_laws(plant: Model, reference: Scenario, directory: Path) -> Path:
    """The time-law figure (Figures 8 and 15) of the path of ``reference``: ``time-laws.png``.

    Its own law, as planned with ``plant`` (the hand-derived parameters, or a mechanism's
    scenario's Mechanism), and the thesis' cubic and sextic where they fit the path; its
    crossings marked.
    """
    from rpr_analysis.plots import time_law_figure  # matplotlib: only to plot

    plans = {reference.trajectory: reference.plan(plant)}
    for law in ("cubic", "thesis_sextic"):
        try:
            plans.setdefault(law, plan_motion(plant, reference.path, law, reference.duration))
        except ValueError:
            continue  # a law that does not fit this path
    crossings = [(c.t, c.s) for c in plans[reference.trajectory].crossings]
    order = ("cubic", "consistent", "thesis_sextic")  # the colours of Figures 8 and 15
    motions = {law: plans[law].motion for law in order if law in plans}
    return time_law_figure(motions, crossings, directory / "time-laws.png")


def write_mechanism_figures(
    scenarios: dict[str, Scenario],
    runs: dict[str, MechanismTimeSeries],
    sampling: str,
    directory: Path,
) -> list[Path]:
    """One run figure per mechanism run (:func:`rpr_analysis.plots.mechanism_figure`).

    Named as the hand-derived runs' (``scenario-<id>.png``); its title the scenario's
    mechanism, path, law and settings.  Without hand-derived runs, ``rpr-sim`` adds
    :func:`write_time_laws` of the reference scenario.
    """
    from rpr_analysis.plots import mechanism_figure  # matplotlib: only to plot

    written = []
    for sid, series in runs.items():
        sc = scenarios[sid]
        ctrl = sc.controller
        eps = (
            f"{math.degrees(ctrl.singularity_eps):g} deg"
            if distance_unit(sc.mechanism) == "rad"
            else f"{ctrl.singularity_eps:g}"
        )
        title = (
            f"Scenario {sid} ({sc.mechanism.name}, {sc.trajectory}, {ctrl.controller_type}, "
            f"w0 = {ctrl.omega0:g} rad/s, eps = {eps}, "
            f"mass scale {sc.mass_scale:g}, {sampling})"
        )
        figure = directory / f"scenario-{file_name_part(sid)}.png"
        limits = ctrl.effort_limits if ctrl.saturate else None
        written.append(
            mechanism_figure(series, sc.mechanism, title, figure, ctrl.singularity_eps, limits)
        )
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


def run_mechanism_batches(
    scenarios: dict[str, Scenario],
    sampling: str,
    quiet: bool,
    uncertainty: MechanismUncertainty | None = None,
) -> dict[str, MechanismTimeSeries]:
    """Every mechanism scenario (each with ``uncertainty``) through the mechanism engine.

    The plant is the scenario's mechanism, the controller its model
    (:meth:`Scenario.controller_model`) and motion; those sharing a mechanism, dt and duration
    run as one batch (:func:`rpr_analysis.mechanism_offline.simulate_batch`), a group of one
    as one state (:func:`~rpr_analysis.mechanism_offline.simulate`).  A RunFailure names the
    scenario it happened in (or those it may have).
    """
    groups: dict[tuple[int, float, float], list[str]] = {}
    for sid, sc in scenarios.items():
        groups.setdefault((id(sc.mechanism), sc.dt, sc.duration), []).append(sid)
    runs: dict[str, MechanismTimeSeries] = {}
    for ids in groups.values():
        chosen = [scenarios[i] for i in ids]
        plant, first = chosen[0].mechanism, chosen[0]
        models = [sc.controller_model(plant) for sc in chosen]
        motions = [sc.motion(model) for sc, model in zip(chosen, models)]
        starts = [sc.initial_state(plant) for sc in chosen]
        t0 = time.perf_counter()
        try:
            if len(ids) == 1:
                (q0, qd0), (model,), (motion,) = starts[0], models, motions
                series = [
                    simulate_mechanism(
                        plant,
                        model,
                        first.controller,
                        motion,
                        q0,
                        qd0,
                        first.duration,
                        first.dt,
                        sampling,
                        uncertainty,
                    )
                ]
            else:
                series = simulate_mechanism_batch(
                    plant,
                    models,
                    [sc.controller for sc in chosen],
                    motions,
                    np.array([q for q, _ in starts]),
                    np.array([qd for _, qd in starts]),
                    first.duration,
                    first.dt,
                    sampling,
                    None if uncertainty is None else [uncertainty] * len(ids),
                )
        except RunFailure as exc:
            named = [ids[exc.run[0]]] if exc.run else ids
            which = (
                f"scenario {named[0]}"
                if len(named) == 1
                else f"one of scenarios {', '.join(named)}"
            )
            raise RunFailure(f"{which}: {exc}", exc.run) from None
        runs.update(zip(ids, series))
        elapsed = time.perf_counter() - t0
        if not quiet:
            what = f"scenario {ids[0]}" if len(ids) == 1 else f"{len(ids)} scenarios as one batch"
            print(
                f"ran {what} of the mechanism {plant.name!r} ({sampling}): {elapsed:.2f} s",
                file=sys.stderr,
            )
    return runs


def law_settings(scenario: Scenario) -> dict[str, Any]:
    """The JSON ``law`` of a mechanism's scenario: its controller's settings, by name.

    eps and the blend's width as ``eps_deg`` / ``blend_width_deg`` [deg] for a mechanism
    with ``singularity_angle``, else ``eps`` / ``blend_width`` (unitless); ``effort_limits``
    keyed by actuated joint [N.m or N]; the gains c1..c3 None when omega0 sets them.
    """
    ctrl, mechanism = scenario.controller, scenario.mechanism
    if distance_unit(mechanism) == "rad":
        eps = {
            "eps_deg": math.degrees(ctrl.singularity_eps),
            "blend_width_deg": math.degrees(ctrl.blend_width),
        }
    else:
        eps = {"eps": ctrl.singularity_eps, "blend_width": ctrl.blend_width}
    return {
        "controller_type": ctrl.controller_type,
        "omega0": ctrl.omega0,
        "c1": ctrl.c1,
        "c2": ctrl.c2,
        "c3": ctrl.c3,
        **eps,
        "switching": ctrl.switching,
        "saturate": ctrl.saturate,
        "effort_limits": dict(zip(mechanism.actuated_names, map(float, ctrl.effort_limits))),
        "mass_scale": scenario.mass_scale,
    }


def mechanism_result(
    scenario: Scenario, sampling: str, series: MechanismTimeSeries
) -> tuple[dict[str, Any], dict[str, Any]]:
    """(figures, JSON entry) of a mechanism's run.

    The figures as :func:`scenario_result`'s, one value per column of
    :func:`rpr_analysis.metrics.mechanism_columns` (what the tables take); the JSON entry
    the same keyed by column name (:func:`rpr_analysis.metrics.named_figures`), with
    ``mechanism`` (name, directory), ``law`` (:func:`law_settings`), ``dt``, ``duration``
    and ``units`` (per column, and of the distance).
    """
    mechanism = scenario.mechanism
    columns = mechanism_columns(mechanism)
    plan = scenario.plan(scenario.controller_model(mechanism))
    figures = {
        "id": scenario.id,
        "sampling": sampling,
        "trajectory": scenario.trajectory,
        "crossings": crossings_summary(plan),
        **compute_metrics(series, [c.t for c in plan.crossings], columns),
    }
    units = {
        **dict(zip(columns.efforts, columns.effort_units)),
        **dict(zip(columns.errors, columns.error_units)),
        "distance": columns.distance_unit,
    }
    named = named_figures(figures, columns)
    entry = {
        "id": scenario.id,
        "mechanism": {"name": mechanism.name, "directory": str(mechanism.description.directory)},
        "sampling": sampling,
        "trajectory": scenario.trajectory,
        "dt": scenario.dt,
        "duration": scenario.duration,
        "law": law_settings(scenario),
        "units": units,
        **{k: v for k, v in named.items() if k not in ("id", "sampling", "trajectory")},
    }
    return figures, entry


def _cells(values: list[float] | None, names: Sequence[str], units: Sequence[str]) -> str:
    """``name value unit, ...`` of one figure (``-`` for None)."""
    if values is None:
        return "-"
    return ", ".join(f"{n} {v:.4f} {u}" for n, v, u in zip(names, values, units))


def mechanism_summary(result: dict[str, Any], scenario: Scenario, columns: ReportColumns) -> str:
    """The lines of one mechanism run: settings, crossings, error after, peaks, steps.

    ``result`` the figures of :func:`mechanism_result`: each crossing's (s, t, v, a,
    residual), the largest error after each neighbourhood (Table 4), the peak |effort| of
    each actuated joint, the steps of the modified and blended laws.
    """
    ctrl = scenario.controller
    eps = (
        f"eps = {math.degrees(ctrl.singularity_eps):g} deg"
        if columns.distance_unit == "deg"
        else f"eps = {ctrl.singularity_eps:g} (unitless)"
    )
    lines = [
        f"scenario {scenario.id} ({scenario.trajectory}, {ctrl.controller_type}, "
        f"w0 = {ctrl.omega0:g} rad/s, {eps}, mass scale {scenario.mass_scale:g}, "
        f"{result['sampling']}):"
    ]
    crossings = result["crossings"]
    if not crossings:
        lines.append("  no crossing of the drive singularity on the path")
    after = result["max_error_after_per_crossing"]
    for k, c in enumerate(crossings):
        lines.append(
            f"  crossing #{k + 1}: s = {c['s']:.6f} m, t = {c['t']:.6f} s, v = {c['v']:.6f} m/s, "
            f"a = {c['a']:.6f} m/s^2 (consistency residual {c['residual']:.2g})"
        )
        lines.append(
            "    error after the neighbourhood: "
            + _cells(after[k], columns.errors, columns.error_units)
        )
    peaks = [abs(v) for v in result["max_effort"]]
    lines.append(
        "  "
        + ", ".join(
            f"peak |{n}| {v:.4f} {u}"
            for n, v, u in zip(columns.efforts, peaks, columns.effort_units)
        )
    )
    lines.append(
        f"  modified-law steps: {result['modified_steps']}, blended: {result['blended_steps']}, "
        f"saturated: {result['saturated_steps']}"
    )
    return "\n".join(lines)


def sweep_main(
    args: argparse.Namespace, plant: ManipulatorParams, scenarios: dict[str, Scenario]
) -> int:
    """``--sweep``: the grid around the base scenario, JSON, trade-off figures, a table.

    A mechanism's base scenario runs through the mechanism engine
    (:func:`rpr_analysis.sweep.run_sweep`): its JSON adds the mechanism's name and the units
    of its named figures, its table the peak |effort| of each actuated joint, the largest
    error after the neighbourhood of each task coordinate and the modified-law steps; the
    trade-off figures (``--plots``) are the 2-RPR's.
    """
    base_id = args.scenario or "5"
    if base_id not in scenarios:
        return fail(
            PROG, f"unknown base scenario {base_id!r} for the sweep; known: {', '.join(scenarios)}"
        )
    base = scenarios[base_id]
    if args.timeseries is not None or args.markdown is not None:
        return fail(PROG, "--timeseries and --markdown do not apply to a sweep")
    if base.mechanism is not None and args.plots is not None:
        return fail(
            PROG,
            f"--plots of a sweep draws the 2-RPR's trade-offs only: scenario {base_id} runs the "
            f"mechanism {base.mechanism.name!r}; sweep it without --plots (its figures are in "
            "--json)",
        )
    problem = output_problem([("--json", args.json)], [("--plots", args.plots)])
    if problem is not None:
        return fail(PROG, problem)
    try:
        grid = parse_grid(args.sweep)
    except SweepError as exc:
        return fail(PROG, str(exc))
    t0 = time.perf_counter()
    try:
        results = run_sweep(base, grid, plant, args.sampling)
    except SweepError as exc:
        return fail(PROG, str(exc))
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
                                **_sweep_mechanism(base),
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
        if base.mechanism is not None:
            print(_mechanism_sweep_table(results, keys, mechanism_columns(base.mechanism)))
            return 0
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


def _sweep_mechanism(base: Scenario) -> dict[str, Any]:
    """The JSON header's ``mechanism`` and ``units`` of a mechanism's sweep ({} for the 2-RPR)."""
    if base.mechanism is None:
        return {}
    columns = mechanism_columns(base.mechanism)
    return {
        "mechanism": base.mechanism.name,
        "units": {
            **dict(zip(columns.efforts, columns.effort_units)),
            **dict(zip(columns.errors, columns.error_units)),
            "distance": columns.distance_unit,
        },
    }


def _mechanism_sweep_table(
    results: list[dict[str, Any]], keys: Sequence[str], columns: ReportColumns
) -> str:
    """The table of a mechanism's sweep: the settings, peak |effort|, error after, steps.

    One row per run; the peak |effort| of each actuated joint, the largest error after the
    neighbourhood (Table 4, ``-`` if the run never leaves it) of each task coordinate in its
    report unit, and the steps of the modified law.
    """
    heads = [
        *(f"{k:>10}" for k in keys),
        *(f"peak |{n}| [{u}]" for n, u in zip(columns.efforts, columns.effort_units)),
        *(f"{n} after [{u}]" for n, u in zip(columns.errors, columns.error_units)),
        "modified steps",
    ]
    lines = ["  ".join(heads)]
    for r in results:
        after = r["max_error_after"]
        cells = [
            *(f"{r[k]:g}" for k in keys),
            *(f"{abs(r['max_effort'][n]):.4f}" for n in columns.efforts),
            *("-" if after is None else f"{after[n]:.4f}" for n in columns.errors),
            str(r["modified_steps"]),
        ]
        lines.append("  ".join(c.rjust(len(h)) for c, h in zip(cells, heads)))
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``rpr-sim``: scenario choice, sampling, sweep and outputs."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Offline closed-loop runs of the 2-RPR switching inverse-dynamics controller "
        "(no ROS): Tables 2-9 of Özdemir (2008) beside the printed values; a scenario with "
        "'mechanism:' runs that mechanism through the engine, its tables by joint and task "
        "coordinate.",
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
        nargs="+",
        type=float,
        metavar="STD",
        help="measurement noise: standard deviations of theta1 zeta1 theta2 zeta2 theta3 "
        "[rad, m] then of their rates [per s] (zoh only); for a mechanism's scenario 2 m "
        "values, one per joint position then one per joint rate",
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
    sweep_base = (args.scenario or "5") if args.sweep else None
    if args.scenario is None and sweep_base is None:
        return fail(PROG, "give --scenario ID|all (or --sweep)")
    every = args.scenario == "all" and sweep_base is None
    chosen = list(scenarios) if every else [sweep_base or args.scenario]
    machines = [sid for sid in chosen if sid in scenarios and scenarios[sid].mechanism is not None]
    hand = [sid for sid in chosen if sid not in machines]
    problem = _hand_only_problem(args, scenarios, machines, every)
    if problem is not None:
        return fail(PROG, problem)
    if every and machines:
        if args.markdown is not None:
            warn(
                PROG,
                "--markdown covers the runs of the hand-derived 2-RPR only: the "
                f"{len(machines)} mechanism scenario(s) ({', '.join(machines)}) are left out",
            )
    if args.set:
        try:
            point = dict(
                parse_axis(setting, {**SETTING_KEYS, **UNITLESS_KEYS}) for setting in args.set
            )
        except SweepError as exc:
            return fail(PROG, str(exc).replace("sweep axis", "--set"))
        if any(len(values) != 1 for values in point.values()):
            return fail(PROG, f"--set {' '.join(args.set)}: give one value per key")
        point = {key: values[0] for key, values in point.items()}
        problem = _set_unit_problem(point, scenarios, [sid for sid in chosen if sid in scenarios])
        if problem is not None:
            return fail(PROG, problem)
        try:
            scenarios = {
                sid: replace(sweep_scenario(sc, point), id=sid) for sid, sc in scenarios.items()
            }
        except ValueError as exc:
            return fail(PROG, f"--set {' '.join(args.set)}: {exc}")
    problem = _noise_count_problem(args.noise_std, scenarios, hand + machines)
    if problem is not None:
        return fail(PROG, problem)
    uncertainty = Uncertainty()
    if hand:
        try:
            uncertainty = Uncertainty(
                noise_std=tuple(args.noise_std or (0.0,) * 10),
                noise_seed=args.noise_seed,
                delay_steps=args.delay_steps,
                model_factors=None if args.model_factors is None else tuple(args.model_factors),
            )
        except ValueError as exc:
            return fail(PROG, str(exc))
    mechanism_uncertainty = MechanismUncertainty()
    if machines:
        try:
            mechanism_uncertainty = MechanismUncertainty(
                tuple(args.noise_std or ()), args.noise_seed, args.delay_steps
            )
        except ValueError as exc:
            return fail(PROG, f"--noise-std, --noise-seed or --delay-steps: {exc}")
    if args.sweep:
        if uncertainty != Uncertainty() or mechanism_uncertainty != MechanismUncertainty():
            return fail(
                PROG, "--noise-std, --delay-steps and --model-factors do not apply to a sweep"
            )
        return sweep_main(args, plant, scenarios)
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
        drawn = plant if sc.mechanism is None else sc.mechanism
        planned = [c.t for c in sc.plan(sc.controller_model(drawn)).crossings]
        try:
            check_request(args.animate, args.speed)
            check_frames(0.0, sc.steps * sc.dt, planned, args.speed)
        except AnimationError as exc:
            return fail(PROG, str(exc))

    for sid in chosen:
        sc = scenarios[sid]
        warning = inconsistency_warning(sc, plant if sc.mechanism is None else sc.mechanism)
        if warning is not None:
            print(f"{PROG}: warning: {warning}", file=sys.stderr)
    runs: dict[str, TimeSeries | MechanismTimeSeries] = {}
    started = time.perf_counter()
    try:
        if hand:
            runs.update(
                run_batches(
                    {sid: scenarios[sid] for sid in hand},
                    plant,
                    args.sampling,
                    args.quiet,
                    uncertainty,
                )
            )
        if machines:
            runs.update(
                run_mechanism_batches(
                    {sid: scenarios[sid] for sid in machines},
                    args.sampling,
                    args.quiet,
                    mechanism_uncertainty,
                )
            )
    except RunFailure as exc:
        return fail(PROG, str(exc), 1)
    except (ValueError, ArithmeticError) as exc:
        return fail(PROG, f"the runs could not be completed: {exc}")
    figures: dict[str, dict[str, Any]] = {}
    entries: dict[str, dict[str, Any]] = {}
    for sid in hand:
        figures[sid] = entries[sid] = scenario_result(
            scenarios[sid], plant, args.sampling, runs[sid], uncertainty
        )
    for sid in machines:
        figures[sid], entries[sid] = mechanism_result(scenarios[sid], args.sampling, runs[sid])
    elapsed = time.perf_counter() - started
    reference = singular_point_scenario(scenarios, hand or machines)
    try:
        singular = singular_point_summary(plant, reference)
    except ValueError as exc:
        return fail(PROG, f"the planner with the plant's parameters: {exc}")
    document = {"singular_point": singular, "scenarios": [entries[sid] for sid in chosen]}
    thesis = [figures[s] for s in hand if thesis_scenario(scenarios[s], plant)]
    others = [figures[s] for s in hand if not thesis_scenario(scenarios[s], plant)]

    try:
        if args.json is not None:
            with atomic_write(args.json) as partial:
                partial.write_text(json.dumps(document, indent=1) + "\n")
        if args.markdown is not None and hand:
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
            eps = scenarios[chosen[0]].controller.singularity_eps
            render(runs[chosen[0]], args.animate, drawn, args.speed, title, eps=eps)
        if args.plots is not None and machines:
            written = write_mechanism_figures(
                {s: scenarios[s] for s in machines},
                {s: runs[s] for s in machines},
                args.sampling,
                args.plots,
            )
            if not hand:
                model = reference.controller_model(reference.mechanism)
                written.append(write_time_laws(model, reference, args.plots))
            if not args.quiet:
                print(f"wrote {len(written)} figures to {args.plots}", file=sys.stderr)
        if args.plots is not None and hand:
            written = write_figures(
                plant,
                {s: scenarios[s] for s in hand},
                {s: runs[s] for s in hand},
                args.sampling,
                args.plots,
                reference,
            )
            if not args.quiet:
                print(f"wrote {len(written)} figures to {args.plots}", file=sys.stderr)
    except OSError as exc:
        return fail(PROG, f"cannot write {exc.filename}: {exc.strerror}")

    if not args.quiet:
        thesis_point = reference.trajectory == "consistent" and thesis_scenario(reference, plant)
        near = {sid: int(np.count_nonzero(runs[sid].mode != REGULAR)) for sid in hand or machines}
        print(singular_point_line(singular, thesis_point, near))
        print(f"{len(chosen)} run(s) in {elapsed:.2f} s wall time\n")
        if thesis:
            print(format_tables(thesis, args.sampling))
        if others:
            print(format_crossing_tables(others, args.sampling))
        print(_mechanism_sections(scenarios, machines, figures, args.sampling), end="")
    return 0


def _hand_only_problem(
    args: argparse.Namespace,
    scenarios: dict[str, Scenario],
    machines: Sequence[str],
    every: bool,
) -> str | None:
    """The sentence refusing an option of :data:`HAND_ONLY_OPTIONS` for a mechanism, or None.

    With ``--scenario all`` (``every``) ``--markdown`` is not refused (it covers the
    hand-derived runs).
    """
    values = dict(zip(HAND_ONLY_OPTIONS, (args.model_factors, args.markdown)))
    given = [
        option
        for option, value in values.items()
        if value is not None and not (every and option == "--markdown")
    ]
    if not machines or not given:
        return None
    sc = scenarios[machines[0]]
    return (
        f"{given[0]} does not apply to a mechanism's scenario yet: scenario {sc.id} runs the "
        f"mechanism {sc.mechanism.name!r} through the engine; run it without {given[0]}"
    )


def _set_unit_problem(
    point: dict[str, float], scenarios: dict[str, Scenario], chosen: Sequence[str]
) -> str | None:
    """The sentence refusing a ``--set`` key of the neighbourhood in the other unit, or None.

    ``eps_deg`` / ``blend_width_deg`` for a ``chosen`` scenario whose distance is unitless,
    ``eps`` / ``blend_width`` for one whose distance is an angle
    (:func:`rpr_analysis.sweep.unit_problem`).
    """
    for sid in chosen:
        problem = unit_problem(scenarios[sid], list(point))
        if problem is not None:
            return f"--set {problem}"
    return None


def _noise_count_problem(
    noise: Sequence[float] | None, scenarios: dict[str, Scenario], chosen: Sequence[str]
) -> str | None:
    """The sentence refusing a ``--noise-std`` of another count than 2 m, or None.

    m = 5 for the hand-derived 2-RPR (:data:`rpr_plant.sensors.MEASURED_VALUES`), else the
    joints of the scenario's mechanism.
    """
    for sid in chosen:
        mechanism = scenarios[sid].mechanism
        if mechanism is None:
            if noise and len(noise) != MEASURED_VALUES:
                return (
                    f"--noise-std has {len(noise)} values; scenario {sid} runs the hand-derived "
                    f"2-RPR, which takes {MEASURED_VALUES}: theta1 zeta1 theta2 zeta2 theta3 "
                    "[rad, m], then their rates [per s]"
                )
            continue
        m = len(mechanism.joint_names)
        if noise and len(noise) != 2 * m:
            return (
                f"--noise-std has {len(noise)} values; scenario {sid} runs the mechanism "
                f"{mechanism.name!r} of m = {m} joints ({', '.join(mechanism.joint_names)}), "
                f"which takes 2 m = {2 * m}: one standard deviation per joint position [rad or "
                "m], then one per joint rate [per s]"
            )
    return None


def _mechanism_sections(
    scenarios: dict[str, Scenario],
    machines: Sequence[str],
    figures: dict[str, dict[str, Any]],
    sampling: str,
) -> str:
    """The printed output of the mechanism runs, one section per mechanism.

    Its name and directory, each run's :func:`mechanism_summary`, then Tables 2-9 per
    crossing in its columns (:func:`rpr_analysis.tables.format_crossing_tables`).
    """
    groups: dict[int, list[str]] = {}
    for sid in machines:
        groups.setdefault(id(scenarios[sid].mechanism), []).append(sid)
    out = []
    for ids in groups.values():
        mechanism = scenarios[ids[0]].mechanism
        columns = mechanism_columns(mechanism)
        out.append(
            f"Mechanism {mechanism.name!r} ({mechanism.description.directory}), through the "
            f"engine: {len(ids)} run(s)"
        )
        out += [mechanism_summary(figures[sid], scenarios[sid], columns) for sid in ids]
        out.append("")
        label = f"{mechanism.name}, {sampling}"
        out.append(format_crossing_tables([figures[sid] for sid in ids], label, columns))
    return "\n".join(out) + ("\n" if out else "")


def singular_point_scenario(scenarios: dict[str, Scenario], chosen: Sequence[str]) -> Scenario:
    """The scenario whose first crossing is the JSON's ``singular_point``.

    The first chosen one with the consistent law; else a scenario of the
    file with the consistent law on the first chosen one's path (the
    thesis' singular point for its inconsistent runs, as Figure 8 marks
    it, and of the same mechanism); else the first chosen one.
    """
    first = scenarios[chosen[0]]
    candidates = [scenarios[s] for s in chosen] + [
        sc for sc in scenarios.values() if sc.path == first.path and sc.mechanism is first.mechanism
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
