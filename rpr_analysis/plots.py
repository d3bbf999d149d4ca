"""Figures in the layout of the thesis (Figures 8-63), from offline runs or bags, and of a plan.

One figure per run with the thesis' four panels: errors in x_P and y_P,
error in theta3, motor torque T1, actuator forces F1 and F2.  The
neighbourhood of the singularity (modified law active) is shaded, the band
of the blended law above it lightly, and the saturation limits are drawn
where they apply; :func:`mechanism_figure` draws a mechanism's run in the same way, its
errors, efforts and distance by name.  The same functions serve
``rpr-sim`` and ``rpr-report``.  :func:`plan_figures` draws ``rpr-plan``'s
check of a scenario: the path over the workspace with the singularity
locus, the time law with its crossings, the predicted efforts.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

from rpr_analysis.cli import atomic_write
from rpr_analysis.mechanism_offline import MechanismTimeSeries
from rpr_analysis.metrics import (
    EFFORT_COLUMNS,
    EFFORT_UNITS,
    ERROR_COLUMNS,
    error_report_units,
    mechanism_columns,
)
from rpr_analysis.offline import TimeSeries
from rpr_analysis.scenarios import file_name_part
from rpr_control.law import BLENDED, MODIFIED
from rpr_control.mechanism_paths import distance_unit, initial_configuration, task_columns
from rpr_control.paths import sample_grid
from rpr_control.trajectory import DesiredMotion
from rpr_mechanism.mechanism import Mechanism, frame_positions
from rpr_plant.geometry import platform_polygon_at_pose, singularity_locus
from rpr_plant.model import ManipulatorParams

if TYPE_CHECKING:
    from rpr_analysis.plan import PlanCheck

__all__ = [
    "crossing_figure",
    "mechanism_figure",
    "overlay_figure",
    "metric_distribution_figure",
    "plan_figures",
    "scenario_figure",
    "success_heatmap",
    "sweep_figures",
    "time_law_figure",
]

_SWEPT_KEYS = ("eps_deg", "blend_width_deg", "omega0", "mass_scale")
"""The sweep keys a trade-off figure may group its lines by."""

# Files only, never a window: pyplot resolves its backend at the first figure, so choosing it
# after the import still takes effect.
matplotlib.use("Agg")


def _save(fig: plt.Figure, path: Path) -> Path:
    """Write a figure as PNG, whole or not at all (creating the directory), and release it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        with atomic_write(path) as partial:
            fig.savefig(partial, dpi=110)
    finally:
        plt.close(fig)
    return path


_SHADES = {MODIFIED: 0.25, BLENDED: 0.1}
"""Mode -> opacity of its shading: the neighbourhood (modified law) and the blending band."""
_SHADING_NOTE = "shaded: modified law; lightly shaded: blended"
_QUANTITIES = {"N.m": "torque", "N": "force"}
"""Effort unit -> the quantity's name, for an axis of several actuators."""
"""What the shading of a run's figures means, for their titles."""


def _shade_neighbourhood(
    ax: plt.Axes, t: np.ndarray, modes: np.ndarray, origin: float = 0.0, scale: float = 1.0
) -> None:
    """Shade every time span of the modified law, and lightly every span of the blended law.

    ``t`` (N,) [s] and ``modes`` (N,) the law's mode at each sample; the x axis is
    (t - origin) * scale (default: t [s]).
    """
    for mode, alpha in _SHADES.items():
        active = np.asarray(modes) == mode
        if not active.any():
            continue
        edges = np.flatnonzero(np.diff(np.concatenate(([0], active.astype(np.int8), [0]))))
        for start, stop in zip(edges[0::2], edges[1::2]):
            t0 = t[start]
            t1 = t[min(stop, len(t) - 1)]
            ax.axvspan(
                (t0 - origin) * scale, (t1 - origin) * scale, color="tab:orange", alpha=alpha, lw=0
            )


def _robust_limits(ax: plt.Axes, values: np.ndarray) -> None:
    """Keep a diverging signal readable: clip the y range if a few samples dwarf the rest."""
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return
    lo, hi = np.percentile(finite, [2, 98])
    peak = np.abs(finite).max()
    span = max(hi - lo, 1e-9)
    if peak > 10.0 * max(abs(lo), abs(hi), 1e-9):
        ax.set_ylim(lo - 2.0 * span, hi + 2.0 * span)
        ax.text(
            0.99,
            0.02,
            f"out of range near the singularity (peak {peak:.3g})",
            transform=ax.transAxes,
            ha="right",
            va="bottom",
            fontsize=7,
        )


def _run_panel(
    ax: plt.Axes,
    series: TimeSeries | MechanismTimeSeries,
    curves: Sequence[tuple[np.ndarray, str]],
    ylabel: str,
    title: str,
    limits: dict[str, np.ndarray],
) -> None:
    """One panel of a run figure: its curves (values (K,), label) over t, the law's spans shaded.

    ``limits`` maps a curve's label to its saturation limit (K,) [the curve's unit], drawn
    as +-limit where given (NaN: saturation off).
    """
    _shade_neighbourhood(ax, series.t, series.mode)
    for values, label in curves:
        ax.plot(series.t, values, lw=1.0, label=label)
        if label in limits:
            for sign in (1.0, -1.0):
                ax.plot(
                    series.t,
                    sign * limits[label],
                    color="k",
                    ls="--",
                    lw=0.7,
                    drawstyle="steps-post",
                )
    _robust_limits(ax, np.concatenate([v for v, _ in curves]))
    ax.set_title(title, fontsize=10)
    ax.set_ylabel(ylabel)
    ax.grid(True, lw=0.3)
    if len(curves) > 1:
        ax.legend(fontsize=8)


def scenario_figure(
    series: TimeSeries,
    title: str,
    path: Path,
    effort_limits: Sequence[float] | np.ndarray | None = None,
) -> Path:
    """Write the four-panel figure of one run as PNG; returns the path.

    ``effort_limits`` draws the saturation limits when given: (T1, F1, F2)
    [N.m, N, N] for the whole run, or one row of them per step (steps, 3),
    NaN where saturation is off (the limits in force of a recorded run).
    """
    limits = None
    if effort_limits is not None:
        limits = np.broadcast_to(np.asarray(effort_limits, dtype=np.float64), (len(series.t), 3))
    err = error_report_units(series.error)
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    panels = [
        (
            axes[0, 0],
            [(err[:, 0], "x_P"), (err[:, 1], "y_P")],
            "error [mm]",
            "Errors in x_P and y_P",
        ),
        (axes[0, 1], [(err[:, 2], "theta3")], "error [deg]", "Error in theta3"),
        (axes[1, 0], [(series.efforts[:, 0], "T1")], "T1 [N.m]", "Motor torque T1"),
        (
            axes[1, 1],
            [(series.efforts[:, 1], "F1"), (series.efforts[:, 2], "F2")],
            "force [N]",
            "Actuator forces F1 and F2",
        ),
    ]
    by_label = (
        {} if limits is None else {"T1": limits[:, 0], "F1": limits[:, 1], "F2": limits[:, 2]}
    )
    for ax, curves, ylabel, panel_title in panels:
        _run_panel(ax, series, curves, ylabel, panel_title, by_label)
    for ax in axes[1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(f"{title}   ({_SHADING_NOTE})", fontsize=11)
    fig.tight_layout()
    return _save(fig, path)


def mechanism_figure(
    series: MechanismTimeSeries,
    mechanism: Mechanism,
    title: str,
    path: Path,
    eps: float,
    effort_limits: Sequence[float] | np.ndarray | None = None,
) -> Path:
    """Write the run figure of a mechanism's run as PNG; returns the path.

    The hand-derived 2-RPR's four panels (:func:`scenario_figure`) by name: one panel per
    unit of the errors (``e_<task coordinate>`` in mm or deg), one per unit of the efforts
    (``<actuated joint>`` in N.m or N), and the distance to the singularity (deg, or the
    unitless measure) with ``eps`` (the controller's threshold, in the distance's SI unit:
    rad or 1) marked; two panels a row, the law's spans shaded in each.  ``effort_limits``
    (n,) [N.m or N] in ``name_mot`` order draws the saturation limits when given.
    """
    columns = mechanism_columns(mechanism)
    panels: list[tuple[list[tuple[np.ndarray, str]], str, str]] = []
    for unit in dict.fromkeys(columns.error_units):
        curves = [
            (series.error[:, k] * columns.error_scale[k], name)
            for k, name in enumerate(mechanism.task_names)
            if columns.error_units[k] == unit
        ]
        panels.append((curves, f"error [{unit}]", f"Errors in {', '.join(c[1] for c in curves)}"))
    for unit in dict.fromkeys(columns.effort_units):
        curves = [
            (series.efforts[:, k], name)
            for k, name in enumerate(mechanism.actuated_names)
            if columns.effort_units[k] == unit
        ]
        names = ", ".join(c[1] for c in curves)
        panels.append((curves, f"effort [{unit}]", f"Efforts of {names}"))
    scale = 180.0 / np.pi if columns.distance_unit == "deg" else 1.0
    panels.append(
        (
            [(np.asarray(series.distance) * scale, "distance")],
            f"distance [{columns.distance_unit}]",
            "Distance to the singularity",
        )
    )
    limits = {}
    if effort_limits is not None:
        values = np.broadcast_to(np.asarray(effort_limits, dtype=np.float64), series.efforts.shape)
        limits = {name: values[:, k] for k, name in enumerate(mechanism.actuated_names)}
    rows = (len(panels) + 1) // 2
    fig, axes = plt.subplots(rows, 2, figsize=(11, 3.5 * rows), sharex=True, squeeze=False)
    for ax, (curves, ylabel, panel_title) in zip(axes.flat, panels):
        _run_panel(ax, series, curves, ylabel, panel_title, limits)
    distance_ax = axes.flat[len(panels) - 1]
    distance_ax.axhline(eps * scale, color="tab:red", ls=":", lw=1.0, label="eps")
    distance_ax.legend(fontsize=8)
    for ax in axes.flat[len(panels) :]:
        ax.remove()
    for ax in axes.flat[max(len(panels) - 2, 0) : len(panels)]:
        ax.set_xlabel("t [s]")
        ax.xaxis.set_tick_params(labelbottom=True)
    fig.suptitle(f"{title}   ({_SHADING_NOTE})", fontsize=11)
    fig.tight_layout()
    return _save(fig, path)


def crossing_figure(
    runs: Sequence[TimeSeries],
    labels: Sequence[str],
    t_crossing: float,
    title: str,
    path: Path,
    half_width: float = 0.05,
) -> Path:
    """T1, F1 and F2 of several runs within +-``half_width`` [s] of a crossing at ``t_crossing``.

    One panel per effort, one colour per run, markers at the samples (the
    steps between them are what a jump is); the last run's neighbourhood
    and band are shaded.
    """
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4), sharex=True)
    for j, (ax, name, unit) in enumerate(zip(axes, EFFORT_COLUMNS, EFFORT_UNITS)):
        _shade_neighbourhood(ax, runs[-1].t, runs[-1].mode, t_crossing, 1e3)
        for index, (series, label) in enumerate(zip(runs, labels)):
            near = np.abs(series.t - t_crossing) <= half_width + 1e-12
            ax.plot(
                (series.t[near] - t_crossing) * 1e3,
                series.efforts[near, j],
                color=f"C{index % 10}",
                lw=0.9,
                marker=".",
                ms=2.5,
                label=label,
            )
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("t - t_crossing [ms]")
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(True, lw=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{title}   ({_SHADING_NOTE}, of {labels[-1]})", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def time_law_figure(
    motions: dict[str, DesiredMotion], crossings: Sequence[tuple[float, float]], path: Path
) -> Path:
    """s(t) of each time law (Figures 8 and 15), with the crossings (t [s], s [m]) marked."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name, motion in motions.items():
        t = np.linspace(0.0, motion.law.duration, 501)
        ax.plot(t, [motion.law.evaluate(tt)[0] for tt in t], label=name)
    for k, (t_c, s_c) in enumerate(crossings):
        ax.axhline(s_c, color="k", ls=":", lw=0.8)
        ax.plot([t_c], [s_c], "ko", label=f"crossing {k + 1}: s = {s_c:.4f} m")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("s [m]")
    ax.set_title("Time laws along the path")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def overlay_figure(runs: Sequence[TimeSeries], labels: Sequence[str], path: Path) -> Path:
    """Several runs in the four panels, one colour per run (e.g. eps 0.5 deg vs 1 deg).

    Solid lines: x_P error, T1, F1; dashed: y_P error, F2.
    """
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    for index, (series, label) in enumerate(zip(runs, labels)):
        colour = f"C{index % 10}"
        err = error_report_units(series.error)
        axes[0, 0].plot(series.t, err[:, 0], color=colour, lw=1.0, label=f"{label} x_P")
        axes[0, 0].plot(series.t, err[:, 1], color=colour, lw=1.0, ls="--", label=f"{label} y_P")
        axes[0, 1].plot(series.t, err[:, 2], color=colour, lw=1.0, label=label)
        axes[1, 0].plot(series.t, series.efforts[:, 0], color=colour, lw=1.0, label=label)
        axes[1, 1].plot(series.t, series.efforts[:, 1], color=colour, lw=1.0, label=f"{label} F1")
        axes[1, 1].plot(
            series.t, series.efforts[:, 2], color=colour, lw=1.0, ls="--", label=f"{label} F2"
        )
    for ax, (ylabel, title) in zip(
        axes.flat,
        (
            ("error [mm]", "Errors in x_P (solid) and y_P (dashed)"),
            ("error [deg]", "Error in theta3"),
            ("T1 [N.m]", "Motor torque T1"),
            ("force [N]", "Actuator forces F1 (solid) and F2 (dashed)"),
        ),
    ):
        ax.set_title(title, fontsize=10)
        ax.set_ylabel(ylabel)
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=7)
    for ax in axes[1]:
        ax.set_xlabel("t [s]")
    fig.suptitle("Comparison of runs", fontsize=11)
    fig.tight_layout()
    return _save(fig, path)


def _tradeoff_figure(
    results: Sequence[dict],
    x_key: str,
    x_label: str,
    rows: Sequence[tuple[str, str, Sequence[str]]],
    title: str,
    path: Path,
) -> Path:
    """Metrics of a sweep against one swept key, one line per combination of the other keys.

    ``rows``: (metrics key, y label, column names); |value| is plotted (a
    jump or a peak of either sign is judged by its size).
    """
    others = sorted({k for r in results for k in _SWEPT_KEYS if k in r} - {x_key})
    groups: dict[tuple, list[dict]] = {}
    for r in results:
        groups.setdefault(tuple(r[k] for k in others), []).append(r)
    fig, axes = plt.subplots(len(rows), 3, figsize=(12, 3.4 * len(rows)), squeeze=False)
    for (key, ylabel, names), row_axes in zip(rows, axes):
        for j, (ax, name) in enumerate(zip(row_axes, names)):
            for label, members in groups.items():
                members = sorted(members, key=lambda r: r[x_key])
                xs = [r[x_key] for r in members if r.get(key) is not None]
                ys = [abs(r[key][j]) for r in members if r.get(key) is not None]
                text = ", ".join(f"{k} = {v:g}" for k, v in zip(others, label)) or "base"
                ax.plot(xs, ys, marker="o", ms=3, lw=1.0, label=text)
            ax.set_title(name, fontsize=10)
            ax.set_xlabel(x_label)
            ax.set_ylabel(ylabel)
            ax.grid(True, lw=0.3)
    if len(groups) <= 12:
        axes[0, 0].legend(fontsize=7)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return _save(fig, path)


def sweep_figures(results: Sequence[dict], directory: Path) -> list[Path]:
    """The thesis' trade-offs from a sweep, one PNG per swept axis; the paths written.

    Effort jumps against eps, effort steps near the crossing and errors
    against the blend's width, peak efforts and final errors against omega0,
    final errors against the controller's mass scale.
    """
    directory = Path(directory)
    written = []
    swept = {k for k in _SWEPT_KEYS if len({r.get(k) for r in results}) > 1}
    if "blend_width_deg" in swept:
        written.append(
            _tradeoff_figure(
                results,
                "blend_width_deg",
                "blend width [deg]",
                [
                    ("max_effort_step", "|largest step near a crossing| [N.m, N]", EFFORT_COLUMNS),
                    (
                        "max_error_inside",
                        "|max error in the neighbourhood| [mm, deg]",
                        ERROR_COLUMNS,
                    ),
                    ("max_error_after", "|max error after it| [mm, deg]", ERROR_COLUMNS),
                ],
                "Effort steps near the crossing and tracking errors against the blend's width",
                directory / "sweep-blend-width.png",
            )
        )
    if "eps_deg" in swept:
        written.append(
            _tradeoff_figure(
                results,
                "eps_deg",
                "eps [deg]",
                [
                    ("jump_onset", "|jump at onset| [N.m, N]", EFFORT_COLUMNS),
                    ("jump_exit", "|jump at exit| [N.m, N]", EFFORT_COLUMNS),
                ],
                "Effort jumps at the neighbourhood boundary against its size",
                directory / "sweep-jumps-vs-eps.png",
            )
        )
    if "omega0" in swept:
        written.append(
            _tradeoff_figure(
                results,
                "omega0",
                "omega0 [rad/s]",
                [
                    ("max_effort", "|peak effort| [N.m, N]", EFFORT_COLUMNS),
                    ("ss_error_after", "|final error| [mm, deg]", ERROR_COLUMNS),
                ],
                "Peak efforts and final errors against the gain",
                directory / "sweep-vs-omega0.png",
            )
        )
    if "mass_scale" in swept:
        written.append(
            _tradeoff_figure(
                results,
                "mass_scale",
                "controller mass scale",
                [("ss_error_after", "|final error| [mm, deg]", ERROR_COLUMNS)],
                "Final errors against the modelling error",
                directory / "sweep-vs-mass-scale.png",
            )
        )
    return written


def _mark_crossings(ax: plt.Axes, times: Sequence[float]) -> None:
    """A dotted vertical line at each crossing time [s]."""
    for t in times:
        ax.axvline(t, color="k", ls=":", lw=0.8)


def _path_figure(check: PlanCheck, plant: ManipulatorParams, path: Path) -> Path:
    """P's path over the workspace: base joints, the drive-singularity locus, the platform.

    The locus (:func:`rpr_plant.geometry.singularity_locus`) depends on
    theta3: it is drawn for the platform angle at each crossing (at the
    start, for a path without one), the platform where the path starts,
    ends and crosses.
    """
    motion_path = check.scenario.path
    s = sample_grid(motion_path)
    poses = motion_path.pose(s)
    crossings = check.plan.crossings
    fig, ax = plt.subplots(figsize=(7.5, 6.5))
    ax.plot(poses[:, 0], poses[:, 1], color="C0", lw=1.5, label="path of P")
    ax.plot([0.0, plant.a], [0.0, 0.0], "ks", ms=6, label="base joints A, C")
    angles: dict[float, str] = {}
    for k, c in enumerate(crossings):  # one locus per distinct platform angle
        angles.setdefault(round(float(motion_path.pose(c.s)[2]), 9), f"crossing {k + 1}")
    span = np.linspace(-3.0, 3.0, 2)
    for theta3, where in angles.items() or {float(poses[0, 2]): "the start"}.items():
        point, direction = singularity_locus(plant, np.array(theta3))
        line = point + span[:, None] * direction
        label = f"singularity locus, theta3 at {where}"
        ax.plot(line[:, 0], line[:, 1], color="tab:red", ls="--", lw=0.9, label=label)
    start = platform_polygon_at_pose(plant, poses[0])
    for base, tip in (((0.0, 0.0), start[0]), ((plant.a, 0.0), start[1])):
        ax.plot([base[0], tip[0]], [base[1], tip[1]], color="0.7", lw=2.0)
    shown = [("start", 0.0), ("end", motion_path.length)] + [
        (f"crossing {k + 1}", c.s) for k, c in enumerate(crossings)
    ]
    for name, at in shown:
        polygon = platform_polygon_at_pose(plant, motion_path.pose(at))
        closed = np.vstack((polygon, polygon[:1]))
        ax.plot(closed[:, 0], closed[:, 1], color="0.4", lw=0.8)
        ax.annotate(name, polygon[2], fontsize=7, xytext=(4, 4), textcoords="offset points")
    if crossings:
        xy = motion_path.pose(np.array([c.s for c in crossings]))
        ax.plot(xy[:, 0], xy[:, 1], "rx", ms=9, mew=2, label="crossings")
    margin = 0.3
    xs, ys = np.concatenate((poses[:, 0], [0.0, plant.a])), np.concatenate((poses[:, 1], [0.0]))
    ax.set_xlim(xs.min() - margin, xs.max() + margin)
    ax.set_ylim(ys.min() - margin, ys.max() + margin)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(
        f"Scenario {check.scenario.id}: path over the workspace (grey: legs at the start, "
        "platform B, D, P)",
        fontsize=10,
    )
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return _save(fig, path)


def _time_law_panels(check: PlanCheck, path: Path) -> Path:
    """s(t), s'(t) and s''(t) of the plan, the crossings and (4.107)'s accelerations marked."""
    law = check.plan.law
    t = np.linspace(0.0, law.duration, 1001)
    values = np.array([law.evaluate(float(tt)) for tt in t])
    crossings = check.plan.crossings
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 8), sharex=True)
    for ax, column, label in zip(axes, range(3), ("s [m]", "s' [m/s]", "s'' [m/s^2]")):
        ax.plot(t, values[:, column], color="C0", lw=1.2)
        _mark_crossings(ax, [c.t for c in crossings])
        ax.set_ylabel(label)
        ax.grid(True, lw=0.3)
    for k, c in enumerate(crossings):
        axes[0].plot([c.t], [c.s], "ko", ms=4)
        axes[1].plot([c.t], [c.v], "ko", ms=4)
        axes[2].plot([c.t], [c.a], "ko", ms=4, label="planned" if k == 0 else None)
        axes[2].plot(
            [c.t],
            [c.a_required],
            "rx",
            ms=8,
            label=f"{check.condition} requires" if k == 0 else None,
        )
    if crossings:
        axes[2].legend(fontsize=8)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(
        f"Scenario {check.scenario.id}: {check.scenario.trajectory} time law "
        "(dotted: crossings of the drive singularity)",
        fontsize=10,
    )
    fig.tight_layout()
    return _save(fig, path)


def _effort_panels(check: PlanCheck, path: Path) -> Path:
    """The predicted efforts under ideal tracking and the distance to the singularity.

    One panel per effort unit (N.m, N), each actuator by name with its limits dashed, then
    the distance with eps dashed (in degrees, or unitless for a mechanism without
    ``singularity_angle``); the modified law shaded.
    """
    predicted = check.predicted
    names, units = check.effort_names, check.effort_units
    groups = [[j for j, u in enumerate(units) if u == unit] for unit in dict.fromkeys(units)]
    fig, axes = plt.subplots(
        len(groups) + 1, 1, figsize=(7.5, 3.0 * len(groups) + 2.5), sharex=True
    )
    crossing_times = [c.t for c in check.plan.crossings]
    for ax, columns in zip(axes, groups):
        unit = units[columns[0]]
        _shade_neighbourhood(ax, predicted.t, predicted.mode)
        for j in columns:
            ax.plot(predicted.t, predicted.efforts[:, j], lw=1.0, label=names[j], color=f"C{j}")
            ax.axhline(check.limits[j], color=f"C{j}", ls="--", lw=0.7)
            ax.axhline(-check.limits[j], color=f"C{j}", ls="--", lw=0.7)
        _mark_crossings(ax, crossing_times)
        _robust_limits(ax, predicted.efforts[:, columns].ravel())
        quantity = names[columns[0]] if len(columns) == 1 else _QUANTITIES[unit]
        ax.set_ylabel(f"{quantity} [{unit}]")
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=8)
    ax = axes[-1]
    mechanism = check.scenario.mechanism
    in_degrees = mechanism is None or distance_unit(mechanism) == "rad"
    scale = np.degrees(1.0) if in_degrees else 1.0
    _shade_neighbourhood(ax, predicted.t, predicted.mode)
    ax.plot(predicted.t, predicted.distance * scale, color="C0", lw=1.0)
    ax.axhline(check.scenario.controller.singularity_eps * scale, color="r", ls="--", lw=0.7)
    _mark_crossings(ax, crossing_times)
    ax.set_ylabel("distance [deg]" if in_degrees else "distance [1]")
    ax.grid(True, lw=0.3)
    ax.set_xlabel("t [s]")
    fig.suptitle(
        f"Scenario {check.scenario.id}: efforts predicted under ideal tracking\n"
        f"(dashed: limits, eps; {_SHADING_NOTE})",
        fontsize=10,
    )
    fig.tight_layout()
    return _save(fig, path)


def _task_path_figure(check: PlanCheck, path: Path) -> Path:
    """A mechanism's path in its task's two position coordinates, its links at the start.

    The links (each joint's parent and child frame origins joined, along the root's axes
    that the task names), the path, its start, end and crossings.
    """
    mechanism = check.scenario.mechanism
    motion_path = check.scenario.path
    named = [(i, name) for i, name in zip(task_columns(mechanism), mechanism.task_names)]
    columns = [i for i, name in named if name != "yaw"]
    axes_names = [name for _, name in named if name != "yaw"]
    poses = motion_path.pose(sample_grid(motion_path))[:, columns]
    fig, ax = plt.subplots(figsize=(7.5, 6.5))
    ax.plot(poses[:, 0], poses[:, 1], color="C0", lw=1.5, label="path of the effector")
    origins = frame_positions(mechanism, initial_configuration(mechanism, motion_path))
    links = list(mechanism.description.links)
    along = ["xyz".index(name) for name in axes_names]
    for k, joint in enumerate(mechanism.description.joints):
        ends = origins[[links.index(joint.parent), links.index(joint.child)]][:, along]
        label = "links at the start" if k == 0 else None
        ax.plot(ends[:, 0], ends[:, 1], color="0.6", lw=2.0, label=label)
    ax.plot(poses[[0, -1], 0], poses[[0, -1], 1], "ko", ms=4, label="start, end")
    crossings = check.plan.crossings
    if crossings:
        xy = motion_path.pose(np.array([c.s for c in crossings]))[:, columns]
        ax.plot(xy[:, 0], xy[:, 1], "rx", ms=9, mew=2, label="crossings")
    ax.set_aspect("equal")
    ax.set_xlabel(f"{axes_names[0]} [m]")
    ax.set_ylabel(f"{axes_names[1]} [m]")
    ax.set_title(
        f"Scenario {check.scenario.id}: the path of {mechanism.name} (grey: its links at the "
        "start)",
        fontsize=10,
    )
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return _save(fig, path)


def plan_figures(check: PlanCheck, plant: ManipulatorParams, directory: Path) -> list[Path]:
    """rpr-plan's figures of a check into ``directory``: the paths written.

    ``plan-<id>-path.png`` (the path over the workspace with the
    singularity locus; for a mechanism, the path and its links at the start),
    ``plan-<id>-time-law.png`` (s, speed and acceleration with the crossings
    marked) and ``plan-<id>-efforts.png`` (the predicted efforts per actuator
    against the limits, and the distance to the singularity).
    """
    directory = Path(directory)
    stem = f"plan-{file_name_part(check.scenario.id)}"
    figure = directory / f"{stem}-path.png"
    return [
        _path_figure(check, plant, figure)
        if check.scenario.mechanism is None
        else _task_path_figure(check, figure),
        _time_law_panels(check, directory / f"{stem}-time-law.png"),
        _effort_panels(check, directory / f"{stem}-efforts.png"),
    ]


def success_heatmap(
    settings: Sequence[dict[str, float]],
    rates: Sequence[float],
    axes: dict[str, Sequence[float]],
    x_key: str,
    y_key: str,
    path: Path,
) -> Path:
    """A study's success rate over two of its axes, averaged over the others; the path written.

    ``settings``/``rates``: each grid point's settings and success rate (in [0, 1]);
    ``axes``: every axis' values.
    """
    xs, ys = list(axes[x_key]), list(axes[y_key])
    total = np.zeros((len(ys), len(xs)))
    count = np.zeros((len(ys), len(xs)))
    for point, rate in zip(settings, rates):
        i, j = ys.index(point[y_key]), xs.index(point[x_key])
        total[i, j] += rate
        count[i, j] += 1
    grid = total / np.maximum(count, 1)
    fig, ax = plt.subplots(figsize=(1.2 + 0.9 * len(xs), 1.2 + 0.6 * len(ys)))
    image = ax.imshow(grid, origin="lower", cmap="RdYlGn", vmin=0.0, vmax=1.0, aspect="auto")
    for i in range(len(ys)):
        for j in range(len(xs)):
            ax.text(j, i, f"{grid[i, j]:.2f}", ha="center", va="center", fontsize=8)
    ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs])
    ax.set_yticks(range(len(ys)), [f"{v:g}" for v in ys])
    ax.set_xlabel(x_key)
    ax.set_ylabel(y_key)
    others = [k for k in axes if k not in (x_key, y_key) and len(axes[k]) > 1]
    note = f" (mean over {', '.join(others)})" if others else ""
    ax.set_title(f"Success rate{note}", fontsize=10)
    fig.colorbar(image, ax=ax, fraction=0.05)
    fig.tight_layout()
    return _save(fig, path)


def metric_distribution_figure(
    labels: Sequence[str],
    values: Sequence[Sequence[Sequence[float]]],
    names: Sequence[str],
    units: Sequence[str],
    limits: Sequence[float] | None,
    title: str,
    path: Path,
) -> Path:
    """Box plots of one metric of a study per grid point, one panel per component.

    ``values[j][p]``: component j's values over the runs of grid point p (labelled
    ``labels[p]``); ``limits``: the success bound of each component, drawn if given and finite.
    A panel whose values span more than a factor 20 has a logarithmic axis.
    """
    fig, axes = plt.subplots(
        len(names), 1, figsize=(max(6.0, 0.35 * len(labels) + 2.0), 2.6 * len(names)), sharex=True
    )
    for j, (ax, name, unit) in enumerate(zip(np.atleast_1d(axes), names, units)):
        ax.boxplot([v if len(v) else [np.nan] for v in values[j]], whis=(5, 95), showfliers=False)
        if limits is not None and np.isfinite(limits[j]):  # an unnamed bound: inf
            ax.axhline(limits[j], color="r", lw=0.8, ls="--", label="success bound")
            ax.legend(fontsize=7)
        spread = [v for per_point in values[j] for v in per_point if v > 0.0]
        if spread and max(spread) > 20.0 * min(spread):
            ax.set_yscale("log")
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(True, lw=0.3)
    ax.set_xticks(range(1, len(labels) + 1), labels, rotation=90, fontsize=7)
    fig.suptitle(f"{title} per grid point (boxes: quartiles, whiskers: 5-95 %)", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)
