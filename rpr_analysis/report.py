"""``rpr-report``: Tables 2-9 and the thesis' figures from recorded bags.

Each bag's time series is rebuilt from its topics (:mod:`rpr_analysis.bagio`)
and goes through the same :mod:`rpr_analysis.metrics` and
:mod:`rpr_analysis.plots` as the offline engine, so a lockstep bag reports
exactly what ``rpr-sim --sampling zoh`` computes for the same scenario.

A truncated bag (:attr:`~rpr_analysis.bagio.RecordedRun.truncated`: its
.mcap file ends early, or it holds fewer control steps than its plant was to
run) is reported for the steps it holds, with a warning line naming the
steps found and expected and ``"complete": false`` in the JSON; with
``--strict`` it is an error (exit code 1, nothing written).  A corrupted bag
(:attr:`~rpr_analysis.bagio.RecordedRun.corruption`: a chunk in the middle
of its .mcap file cannot be read) is reported for the steps before the bad
chunk, then one error line names it and the exit code is
:data:`EXIT_CORRUPTED`; with ``--strict`` it is a bag that cannot be read
(exit code 2, nothing written).

Settings changed while the run was recorded (the bag's /parameter_events,
:attr:`~rpr_analysis.bagio.RecordedRun.parameter_changes`) are listed with
the time from which they apply (``"parameter_changes"`` in the JSON), and
the figures draw the saturation limits in force at each step
(:func:`effort_limits`).  The saturated steps are those the controller
reported limited, against the limits in force then.

``--animate FILE.gif`` (or ``.mp4``) draws one bag's run with
:mod:`rpr_analysis.animate`: the mechanism from /joint_states, the desired
path from the tracking error, the efforts of /effort_commands.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rpr_analysis.animate import (
    AnimationError,
    add_animation_arguments,
    check_frames,
    check_request,
    crossing_times,
    render,
)
from rpr_analysis.bagio import BagError, ParameterChange, RecordedRun, read_bag
from rpr_analysis.cli import atomic_write, fail, interruptible, output_problem, warn
from rpr_analysis.metrics import NEVER_ENTERED, compute_metrics, entered_neighbourhood
from rpr_analysis.plots import overlay_figure, scenario_figure
from rpr_analysis.scenarios import (
    ConfigError,
    load_manipulator,
    load_scenarios,
    recorded_crossing_times,
    recorded_thesis,
)
from rpr_analysis.sim import singular_point_scenario, singular_point_summary
from rpr_analysis.tables import format_summary, markdown_crossing_tables, markdown_tables
from rpr_interfaces.contract import CONTROLLER_NODE

__all__ = [
    "EXIT_CORRUPTED",
    "EXIT_TRUNCATED",
    "OVERLAY_NAME",
    "bag_result",
    "build_parser",
    "effort_limits",
    "figure_names",
    "main",
    "markdown_report",
    "parameter_change_lines",
    "run_label",
]

PROG = "rpr-report"

EXIT_TRUNCATED = 1
"""Exit code of ``--strict`` for a truncated bag (2: a bag that cannot be read, a bad output)."""

EXIT_CORRUPTED = 1
"""Exit code of a report of a corrupted bag, made of the steps before its bad chunk."""

OVERLAY_NAME = "overlay"
"""File name (without .png) of the overlay figure of several bags."""


def run_label(path: Path, run: RecordedRun) -> str:
    """How a bag is named in tables and legends: its scenario and directory name."""
    scenario = run.custom_data.get("scenario")
    return f"{path.name} (scenario {scenario})" if scenario else path.name


def bag_result(path: Path, run: RecordedRun) -> dict[str, Any]:
    """One entry of the JSON ``scenarios`` list for a bag.

    Besides rpr-sim's keys: ``source``, ``mode``, ``complete`` (False for a
    truncated bag), ``corruption`` (the sentence naming a corrupted bag's bad
    chunk, else null), ``steps`` (control steps recorded: states with their
    answer, the rows of the series), ``expected_steps`` (null if the bag does not say) and
    ``parameter_changes`` (``step``, the row of the first control step each
    applies to, null if it came after the last, and its ``t`` [s]; ``node``;
    ``values``: name -> new value).  The figures per
    crossing split the run at the crossing times the bag keeps
    (:func:`rpr_analysis.scenarios.recording_metadata`); a bag without them is
    taken as one crossing's.
    """
    return {
        "id": run.custom_data.get("scenario", path.name),
        "sampling": "zoh",
        "source": str(path),
        "mode": run.custom_data.get("mode", "unknown"),
        "complete": not run.truncated,
        "corruption": run.corruption,
        "steps": run.steps,
        "expected_steps": run.expected_states,
        "parameter_changes": [_change_entry(run, change) for change in run.parameter_changes],
        **compute_metrics(run.series, recorded_crossing_times(run.custom_data)),
    }


def figure_names(paths: Sequence[Path]) -> list[str]:
    """A figure file name (without .png) for each bag: unique among them, never OVERLAY_NAME.

    A bag's directory name, with as many of its parent directories before it
    as it takes to tell it from the others (``a/run``, ``b/run``: ``a-run``,
    ``b-run``); a bag given twice gets a number.
    """
    parts = [Path(os.path.abspath(p)).parts[1:] or ("bag",) for p in paths]
    depth = [1] * len(paths)
    while True:
        names = ["-".join(p[-d:]) for p, d in zip(parts, depth)]
        longer = [
            i
            for i, name in enumerate(names)
            if depth[i] < len(parts[i])
            and any(n == name and p != parts[i] for n, p in zip(names, parts))
        ]
        if not longer:
            break
        for i in longer:
            depth[i] += 1
    unique: list[str] = []
    for name in names:
        candidate, number = name, 1
        while candidate in unique or candidate == OVERLAY_NAME:
            number += 1
            candidate = f"{name}-{number}"
        unique.append(candidate)
    return unique


def effort_limits(run: RecordedRun) -> np.ndarray | None:
    """The saturation limits in force at each step, (steps, 3) [N.m, N, N]; NaN: saturation off.

    The run starts with the ``saturate`` and ``effort_limits`` of the bag's
    custom_data (no limits if it has none), then follows the controller's
    recorded changes (:meth:`~rpr_analysis.bagio.RecordedRun.in_force`).
    None if saturation is never on.
    """
    node = f"/{CONTROLLER_NODE}"
    recorded = run.custom_data.get("effort_limits")
    start = [float(v) for v in recorded.split(",")] if recorded else [np.nan] * 3
    on = np.array(run.in_force(node, "saturate", run.custom_data.get("saturate") == "true"))
    if not on.any():
        return None
    limits = np.array(run.in_force(node, "effort_limits", start), dtype=np.float64).reshape(-1, 3)
    limits[~on.astype(bool)] = np.nan
    return limits


def _change_entry(run: RecordedRun, change: ParameterChange) -> dict[str, Any]:
    """The JSON entry of a recorded parameter change."""
    row = run.first_row(change)
    step = row if row < len(run.series.t) else None
    t = None if step is None else float(run.series.t[step])
    return {"step": step, "t": t, "node": change.node, "values": change.values}


def parameter_change_lines(run: RecordedRun) -> list[str]:
    """One line per recorded parameter change: from which step, which node, what."""
    lines = []
    for change in run.parameter_changes:
        entry = _change_entry(run, change)
        when = "after the last step" if entry["step"] is None else f"t = {entry['t']:.3f} s"
        values = ", ".join(f"{name}={value!r}" for name, value in change.values.items())
        lines.append(f"{when}: {change.node} set {values}")
    return lines


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``rpr-report``: the bags and the outputs."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Tables 2-9 of Özdemir (2008) and the four-panel figures "
        "from recorded rosbag2 bags.",
    )
    parser.add_argument(
        "bags", nargs="+", type=Path, metavar="BAG", help="bag directory (or .mcap file)"
    )
    parser.add_argument(
        "--json", type=Path, metavar="FILE", help="write the results as JSON (rpr-sim's schema)"
    )
    parser.add_argument("--plots", type=Path, metavar="DIR", help="write the figures into DIR")
    parser.add_argument(
        "--markdown", type=Path, metavar="FILE", help="write a self-contained markdown report"
    )
    add_animation_arguments(parser)
    parser.add_argument(
        "--strict",
        action="store_true",
        help=f"a truncated bag is an error (exit code {EXIT_TRUNCATED}) instead of a warning, "
        "a corrupted one a bag that cannot be read (exit code 2) instead of a partial report",
    )
    return parser


def _singular_point(scenario_ids: list[str]) -> dict[str, Any] | None:
    """The JSON's ``singular_point`` for the bags' scenarios of the shipped file, as rpr-sim's.

    None if no bag's scenario is known there among the hand-derived 2-RPR's (the nodes run
    only those: a mechanism's scenario of the same id is not the bag's), or its path never
    crosses.
    """
    try:
        scenarios = {sid: sc for sid, sc in load_scenarios().items() if sc.mechanism is None}
        known = [s for s in scenario_ids if s in scenarios]
        if not known:
            return None
        return singular_point_summary(load_manipulator(), singular_point_scenario(scenarios, known))
    except (ConfigError, ValueError):
        return None


@interruptible(PROG)
def main(argv: Sequence[str] | None = None) -> int:
    """Run ``rpr-report`` with ``argv`` (default: the process' arguments).

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments after the program name.

    Returns
    -------
    int
        The exit code: 0 on success (a truncated bag gives a warning line),
        2 for a bag that cannot be read (a corrupted one with ``--strict``)
        or an output that cannot be written (one ``rpr-report: error: ...``
        line on stderr, nothing written), EXIT_TRUNCATED for a truncated bag
        with ``--strict``, EXIT_CORRUPTED after the report of a corrupted
        bag (one error line per bag naming its bad chunk), 130 if interrupted.
    """
    args = build_parser().parse_args(argv)
    problem = output_problem(
        [("--json", args.json), ("--markdown", args.markdown), ("--animate", args.animate)],
        [("--plots", args.plots)],
    )
    if problem is not None:
        return fail(PROG, problem)
    if args.animate is not None:
        if len(args.bags) != 1:
            return fail(PROG, f"--animate draws one bag, not {len(args.bags)}")
        try:
            check_request(args.animate, args.speed)
        except AnimationError as exc:
            return fail(PROG, str(exc))
    runs: list[tuple[Path, RecordedRun]] = []
    t0 = time.perf_counter()
    for path in args.bags:
        try:
            runs.append((path, read_bag(path)))
        except BagError as exc:
            return fail(PROG, str(exc))
    for path, run in runs:
        if run.corruption is not None and args.strict:
            return fail(PROG, f"{run.corruption} (--strict)")
        if run.truncated and args.strict:
            return fail(PROG, f"{path}: {run.truncation()} (--strict)", EXIT_TRUNCATED)
        if run.truncated and run.corruption is None:
            warn(PROG, f"{path}: {run.truncation()}; reporting the steps it holds")
    if args.animate is not None:
        ((_, run),) = runs
        t = run.series.t
        try:
            check_frames(t[0], t[-1], crossing_times(run.series), args.speed)
        except AnimationError as exc:
            return fail(PROG, str(exc))
    results = [bag_result(path, run) for path, run in runs]
    figures: list[Path] = []
    try:
        if args.plots is not None:
            names = figure_names([path for path, _ in runs])
            for (path, run), res, name in zip(runs, results, names):
                figures.append(
                    scenario_figure(
                        run.series,
                        f"{run_label(path, run)}, recorded",
                        args.plots / f"{name}.png",
                        effort_limits(run),
                    )
                )
            if len(runs) > 1:
                figures.append(
                    overlay_figure(
                        [r.series for _, r in runs],
                        [run_label(p, r) for p, r in runs],
                        args.plots / f"{OVERLAY_NAME}.png",
                    )
                )
        document = {
            "singular_point": _singular_point([str(r["id"]) for r in results]),
            "scenarios": results,
        }
        if args.json is not None:
            with atomic_write(args.json) as partial:
                partial.write_text(json.dumps(document, indent=1) + "\n")
        if args.markdown is not None:
            with atomic_write(args.markdown) as partial:
                partial.write_text(markdown_report(runs, results, figures, args.markdown.parent))
        if args.animate is not None:
            ((path, run),) = runs
            title = f"{run_label(path, run)}, recorded"
            render(run.series, args.animate, load_manipulator(), args.speed, title)
    except OSError as exc:
        return fail(PROG, f"cannot write {exc.filename}: {exc.strerror}")
    for (path, run), res in zip(runs, results):
        print(
            f"== {run_label(path, run)}: {len(run.series.t)} control steps, "
            + ", ".join(f"{t} {n}" for t, n in sorted(run.counts.items()))
        )
        if run.truncated:
            print(f"   {run.truncation()}")
        for line in parameter_change_lines(run):
            print(f"   parameters changed from {line}")
        print(format_summary(res, _step(run), recorded_thesis(run.custom_data)))
        print()
    if figures:
        print(f"wrote {len(figures)} figures to {args.plots}", file=sys.stderr)
    print(f"reported {len(runs)} bag(s) in {time.perf_counter() - t0:.2f} s", file=sys.stderr)
    corrupted = [run for _, run in runs if run.corruption is not None]
    for run in corrupted:
        fail(PROG, _corruption_line(run))
    return EXIT_CORRUPTED if corrupted else 0


def _corruption_line(run: RecordedRun) -> str:
    """What the report says of a corrupted bag: its bad chunk, and the steps reported before it."""
    return f"{run.corruption}; reported the {run.steps} control steps before it"


def _step(run: RecordedRun) -> float:
    """Control period of a recorded run [s]."""
    t = run.series.t
    return float(t[1] - t[0]) if len(t) > 1 else 0.0


def markdown_report(
    runs: list[tuple[Path, RecordedRun]],
    results: list[dict[str, Any]],
    figures: list[Path],
    base: Path,
) -> str:
    """A report readable on its own: per bag the counts and tables, then the figures linked."""
    out = ["# rpr-report", ""]
    for (path, run), res in zip(runs, results):
        out.append(f"## {run_label(path, run)}\n")
        out.append(
            f"Bag `{path}`: {len(run.series.t)} control steps; messages: "
            + ", ".join(f"`{t}` {n}" for t, n in sorted(run.counts.items()))
            + ".\n"
        )
        if run.corruption is not None:
            out.append(f"**Corrupted:** {_corruption_line(run)}.\n")
        elif run.truncated:
            out.append(f"**Truncated:** {run.truncation()}.\n")
        if changes := parameter_change_lines(run):
            out.append("Parameters changed while recording, from:\n")
            out.extend(f"- {line}" for line in changes)
            out.append("")
        if not entered_neighbourhood(res):
            out.append(f"{NEVER_ENTERED.capitalize()}: the tables that refer to it are empty.\n")
        if recorded_thesis(run.custom_data):
            out.append(markdown_tables([res]))
        else:
            out.append(markdown_crossing_tables([res]))
    if figures:
        out.append("## Figures\n")
        for fig in figures:
            out.append(f"![{fig.name}]({os.path.relpath(fig, base)})\n")
    return "\n".join(out)


if __name__ == "__main__":
    sys.exit(main())
