"""An animation of a run: the mechanism moving through the singularity, beside its efforts.

:func:`animate` draws a :class:`~rpr_analysis.offline.TimeSeries` (offline or
read from a bag) frame by frame: on the left the mechanism
(:mod:`rpr_plant.geometry`), the desired path and desired P, the
drive-singularity locus of P for the current platform angle, and the
platform coloured by its distance to the singularity; on the right the
three efforts over the whole run with a cursor at the current time.  It
writes a GIF (matplotlib draws the still parts once and blits the moving
ones; Pillow writes the frames) or an MP4 (matplotlib's ffmpeg writer, when
an ffmpeg executable is available).

Timing.  Frames are shown at ``fps`` frames per second.  Each frame advances
simulated time by 1/fps (real-time playback), except within ``slow_window``
[s] of a crossing of the drive singularity, where it advances by
``speed``/fps: ``speed`` is the playback speed there as a fraction of real
time (0.1 plays those 2 x 50 ms ten times slower).  A crossing is an instant
where sin(theta3 - theta2) changes sign between two samples (linearly
interpolated; a sample where it is exactly zero counts too).  Each frame
shows the sample nearest to its time.

Any mechanism.  Given a :class:`~rpr_mechanism.mechanism.Mechanism` instead of the
hand-derived parameters, :func:`animate` draws a
:class:`~rpr_analysis.mechanism_offline.MechanismTimeSeries` from the frames of its
description (:func:`rpr_mechanism.mechanism.frame_positions`), in the URDF's root frame
projected onto the plane's basis (:attr:`rpr_mechanism.planar.PlanarTree.basis`): each link
as the outline (convex hull) of its joint origins -- its parent joint's and those of the
joints and frames on it, a segment for two -- each prismatic joint as a barrel (thick, from
the joint's origin on its parent) and a rod (thin, ending at the child's origin), each of
:data:`BARREL_FRACTION` of the joint's shortest stroke in the run; the closure frames
(hollow), the effector and its desired path (x_d = x + e on the task's position
coordinates).  The links that carry the effector or a closure frame are coloured by the
distance to the singularity: red within ``eps`` (the controller's, in the distance's unit),
running to green at 10 eps.  A
crossing is then a sign change of the signed measure of |A|
(:func:`rpr_mechanism.mechanism.signed_singularity_measure`).  An animation has at most
:data:`MAX_FRAMES` frames (each is held in memory until the file is
written); :func:`check_frames` refuses more, naming a speed that fits.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, TextIO

import numpy as np

from rpr_analysis.cli import ProgressLine, atomic_write
from rpr_analysis.mechanism_offline import MechanismTimeSeries
from rpr_analysis.metrics import mechanism_columns
from rpr_analysis.offline import TimeSeries
from rpr_interfaces.contract import MODE_NAMES
from rpr_mechanism.mechanism import Mechanism, frame_positions, signed_singularity_measure
from rpr_plant.geometry import mechanism_points, singularity_locus
from rpr_plant.model import ManipulatorParams, platform_pose

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes
    from matplotlib.colors import Colormap, Normalize
    from matplotlib.figure import Figure
    from matplotlib.text import Text

__all__ = [
    "FORMATS",
    "MAX_FRAMES",
    "SLOW_WINDOW",
    "BARREL_FRACTION",
    "AnimationError",
    "RenderedAnimation",
    "add_animation_arguments",
    "animate",
    "check_frames",
    "check_request",
    "crossing_times",
    "frame_times",
    "progress_printer",
    "render",
]

FORMATS: tuple[str, ...] = (".gif", ".mp4")
"""The file suffixes :func:`animate` writes."""

SLOW_WINDOW = 0.05
"""Half-width [s of simulated time] of the span around each crossing played at ``speed``."""

MAX_FRAMES = 3000
"""The most frames an animation has: a minute of playback at 50 frames per second."""

BARREL_FRACTION = 0.6
"""Length of a prismatic joint's barrel and of its rod, as a fraction of its shortest stroke."""

_FIGURE_SIZE = (10.0, 4.5)
"""Inches; at _DPI, 800 x 360 pixels."""
_DPI = 80
_MARGIN = 0.1
"""Space [m] around the mechanism's extent in the drawing."""
_EFFORT_LABELS = ("T1 [N.m]", "F1 [N]", "F2 [N]")
_COLOUR_RANGE = 10.0
"""A mechanism's effector link is green at this many eps from the singularity."""


class AnimationError(ValueError):
    """An animation that cannot be made as asked; the message is one sentence naming the value."""


@dataclass(frozen=True)
class RenderedAnimation:
    """What :func:`animate` wrote: the file, its frame count and its size [bytes]."""

    path: Path
    frames: int
    size: int


def crossing_times(
    series: TimeSeries | MechanismTimeSeries, mechanism: Mechanism | None = None
) -> np.ndarray:
    """The times [s] at which the run crosses a drive singularity, shape (n,), ascending.

    Where the sign of |A| changes between two samples, linearly interpolated between them; a
    sample where it is exactly zero is a crossing at its time.  The sign: sin(theta3 -
    theta2) (Eq. 4.104) for the hand-derived 2-RPR (``mechanism`` None), the signed measure
    det(D^-1 G) of :func:`rpr_mechanism.mechanism.signed_singularity_measure` for a
    mechanism's run.
    """
    t = np.asarray(series.t, dtype=float)
    if mechanism is None:
        s = np.sin(series.q[:, 4] - series.q[:, 2])
    else:
        s = signed_singularity_measure(mechanism, series.q, series.qd)[0]
    change = np.flatnonzero(s[:-1] * s[1:] < 0.0)
    at_change = t[change] + (t[change + 1] - t[change]) * s[change] / (s[change] - s[change + 1])
    return np.sort(np.concatenate((at_change, t[s == 0.0])))


def _playback(
    t_start: float, t_end: float, crossings: np.ndarray, speed: float, slow_window: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The edges [s] of the spans of simulated time, which span is slow, and the playback [s]."""
    crossings = np.asarray(crossings, dtype=float)
    edges = np.concatenate(([t_start, t_end], crossings - slow_window, crossings + slow_window))
    edges = np.unique(np.clip(edges, t_start, t_end))
    middle = 0.5 * (edges[:-1] + edges[1:])
    slow = np.any(np.abs(middle[:, None] - crossings[None, :]) < slow_window, axis=1)
    with np.errstate(over="ignore"):
        playback = np.concatenate(([0.0], np.cumsum(np.diff(edges) / np.where(slow, speed, 1.0))))
    return edges, slow, playback


def _frame_count(playback: float, fps: float) -> float:
    """Frames of a playback of ``playback`` [s]: a last frame on the end up to round-off is kept."""
    return math.floor(playback * fps + 1e-9) + 1.0 if math.isfinite(playback * fps) else math.inf


def frame_times(
    t_start: float,
    t_end: float,
    crossings: np.ndarray,
    fps: float = 50.0,
    speed: float = 1.0,
    slow_window: float = SLOW_WINDOW,
) -> np.ndarray:
    """The simulated time [s] of each frame, shape (n,), from t_start to t_end.

    Playback time runs at ``fps`` frames per second; simulated time advances
    at the rate ``speed`` within ``slow_window`` of a crossing and 1
    elsewhere (see the module docstring).  The first frame is at t_start, the
    last at or just before t_end: (t_end - t_start) fps + 1 frames at speed 1.
    Call :func:`check_frames` first: the count is not bounded here.
    """
    edges, _, playback = _playback(t_start, t_end, crossings, speed, slow_window)
    count = int(_frame_count(float(playback[-1]), fps))
    return np.interp(np.arange(count) / fps, playback, edges)


def check_frames(
    t_start: float,
    t_end: float,
    crossings: np.ndarray,
    speed: float = 1.0,
    fps: float = 50.0,
    slow_window: float = SLOW_WINDOW,
) -> None:
    """AnimationError if :func:`frame_times` would give more than :data:`MAX_FRAMES` frames.

    The message gives the frame count and the slowest speed that fits (to
    two significant digits, rounded up), or says that no speed does (a run
    too long for :data:`MAX_FRAMES` even in real time).
    """
    edges, slow, playback = _playback(t_start, t_end, crossings, speed, slow_window)
    count = _frame_count(float(playback[-1]), fps)
    if count <= MAX_FRAMES:
        return
    frames = (
        f"{count:.0f} frames"
        if count < 1e9
        else f"about {count:.1e} frames"
        if count < math.inf
        else "too many frames to count"
    )
    spans = np.diff(edges)
    slow_time, fast_time = float(spans[slow].sum()), float(spans[~slow].sum())
    spare = (MAX_FRAMES - 1) / fps - fast_time - slow_time
    if spare < 0.0:
        raise AnimationError(
            f"a run of {t_end - t_start:g} s gives {frames} at speed={speed!r}, more "
            f"than {MAX_FRAMES}: even real time (speed 1) gives "
            f"{_frame_count(fast_time + slow_time, fps):.0f}"
        )
    # The slowest speed s with fast_time + slow_time / s <= (MAX_FRAMES - 1) / fps, rounded up.
    fits = slow_time / (spare + slow_time)
    digits = 1 - math.floor(math.log10(fits))
    fits = min(math.ceil(fits * 10.0**digits) / 10.0**digits, 1.0)
    raise AnimationError(
        f"speed={speed!r} gives {frames}, more than {MAX_FRAMES}: a speed of {fits:g} or more fits"
    )


def _nearest_samples(t: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Index of the sample of t (ascending) nearest to each of times."""
    right = np.clip(np.searchsorted(t, times), 1, len(t) - 1)
    left = right - 1
    return np.where(times - t[left] <= t[right] - times, left, right)


def check_request(
    path: Path,
    speed: float = 1.0,
    fps: float = 50.0,
    slow_window: float = SLOW_WINDOW,
    distance_range_deg: float = 10.0,
) -> None:
    """AnimationError naming the first value :func:`animate` cannot work with (see there).

    Tools call it before any work, so that a bad request fails at once.
    """
    if path.suffix not in FORMATS:
        raise AnimationError(f"animation file {path} must end in one of {', '.join(FORMATS)}")
    if path.suffix == ".mp4" and not _ffmpeg_available():
        raise AnimationError(
            f"cannot write {path}: no ffmpeg executable is available to matplotlib here "
            "(install ffmpeg, or write a .gif)"
        )
    if not 0.0 < speed <= 1.0:
        raise AnimationError(f"speed={speed!r} must be in (0, 1] (1 = real time throughout)")
    if not 0.0 < fps <= 100.0:
        raise AnimationError(f"fps={fps!r} must be in (0, 100] frames per second")
    if not 0.0 <= slow_window < math.inf:
        raise AnimationError(f"slow_window={slow_window!r} s must be finite and >= 0")
    if not 0.0 < distance_range_deg < math.inf:
        raise AnimationError(f"distance_range_deg={distance_range_deg!r} must be finite and > 0")


def _pyplot() -> ModuleType:
    """The pyplot of matplotlib, drawing into files only (Agg), imported at the first figure.

    The tools import this module to check their arguments; matplotlib is loaded only to draw.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _ffmpeg_available() -> bool:
    """Whether matplotlib finds an ffmpeg executable to write an .mp4 with."""
    from matplotlib import animation

    return animation.writers.is_available("ffmpeg")


def _extent(points: list[np.ndarray]) -> tuple[tuple[float, float], tuple[float, float]]:
    """The x and y limits [m] that hold every finite point of the arrays (..., 2), with a margin."""
    flat = np.concatenate([np.reshape(a, (-1, 2)) for a in points])
    flat = flat[np.all(np.isfinite(flat), axis=1)]
    low, high = flat.min(axis=0) - _MARGIN, flat.max(axis=0) + _MARGIN
    return (float(low[0]), float(high[0])), (float(low[1]), float(high[1]))


def _two_panels(title: str) -> tuple[Figure, Axes, Axes]:
    """The figure: the mechanism on the left, the efforts on the right (:func:`_set_margins`)."""
    fig, (ax_mech, ax_effort) = _pyplot().subplots(
        1, 2, figsize=_FIGURE_SIZE, dpi=_DPI, gridspec_kw={"width_ratios": [1.15, 1.0]}
    )
    if title:
        fig.suptitle(title, fontsize=10)
    return fig, ax_mech, ax_effort


def _set_margins(fig: Figure) -> None:
    """Fixed margins rather than tight_layout: a layout engine would draw every frame twice."""
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.2, top=0.86, wspace=0.25)


def _legend_and_colour_bar(
    fig: Figure, ax: Axes, norm: Normalize, colours: Colormap, label: str
) -> Text:
    """The mechanism panel's legend below it and colour bar beside it; its (empty) title."""
    from matplotlib.cm import ScalarMappable

    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=4, fontsize=7, frameon=False)
    fig.colorbar(ScalarMappable(norm, colours), ax=ax, fraction=0.05, pad=0.02, label=label)
    return ax.set_title(" ", fontsize=9)


def _draw_efforts(
    ax: Axes, series: TimeSeries | MechanismTimeSeries, labels: tuple[str, ...]
) -> Artist:
    """Every effort over the whole run (one label each), the modified law shaded; the cursor."""
    t = series.t
    for k, label in enumerate(labels):
        ax.plot(t, series.efforts[:, k], lw=1.0, label=label)
    ax.fill_between(
        t,
        0,
        1,
        where=np.asarray(series.mode) == 1,
        transform=ax.get_xaxis_transform(),
        color="tab:orange",
        alpha=0.25,
        lw=0,
    )
    ax.set(xlim=(t[0], t[-1]), xlabel="t [s]")
    ax.set_title("efforts (modified law shaded)", fontsize=9)
    ax.legend(loc="upper left", fontsize=7)
    ax.grid(alpha=0.3)
    return ax.axvline(t[0], color="k", lw=0.8)


class _Scene:
    """The figure of one run and its moving artists; ``update(n)`` poses them for frame n."""

    def __init__(
        self,
        series: TimeSeries,
        params: ManipulatorParams,
        samples: np.ndarray,
        distance_range_deg: float,
        title: str,
    ) -> None:
        self.series, self.samples = series, samples
        q = np.asarray(series.q, dtype=float)
        self.mechanism = mechanism_points(params, q[samples])
        self.desired = platform_pose(params, q)[:, 0:2] + np.asarray(series.error)[:, 0:2]
        self.locus = singularity_locus(params, q[samples, 4])
        self.distance_deg = np.degrees(np.asarray(series.distance, dtype=float)[samples])
        from matplotlib.colors import Normalize

        self.colours, self.norm = _pyplot().get_cmap("RdYlGn"), Normalize(0.0, distance_range_deg)
        self.fig, self.ax_mech, ax_effort = _two_panels(title)
        self._draw_mechanism_axes()
        self.cursor = _draw_efforts(ax_effort, series, _EFFORT_LABELS)
        _set_margins(self.fig)

    def _draw_mechanism_axes(self) -> None:
        ax, m = self.ax_mech, self.mechanism
        xlim, ylim = _extent(
            [m.cylinder1, m.piston1, m.cylinder2, m.piston2, m.platform, self.desired]
        )
        ax.set(xlim=xlim, ylim=ylim, aspect="equal", xlabel="x [m]", ylabel="y [m]")
        ax.plot(*self.desired.T, "--", color="tab:green", lw=1.0, label="desired path")
        self.locus_line = ax.axline(
            (0.0, 0.0), (1.0, 0.0), color="tab:red", ls=":", lw=1.2, label="singular P at theta3"
        )
        self.legs = [ax.plot([], [], color="0.6", lw=7, solid_capstyle="butt")[0] for _ in "12"]
        self.legs += [ax.plot([], [], color="0.25", lw=3, solid_capstyle="butt")[0] for _ in "12"]
        (self.platform,) = ax.plot([], [], lw=4, solid_joinstyle="round")
        (self.joints,) = ax.plot([], [], "o", color="0.1", ms=5)
        (self.point_p,) = ax.plot([], [], "o", color="tab:orange", ms=5, label="P")
        (self.desired_p,) = ax.plot([], [], "x", color="tab:green", ms=7, label="desired P")
        self.title = _legend_and_colour_bar(
            self.fig, ax, self.norm, self.colours, "distance to singularity [deg]"
        )

    @property
    def moving(self) -> list[Artist]:
        """The artists that change from frame to frame, in drawing order."""
        return [
            self.locus_line,
            *self.legs,
            self.platform,
            self.joints,
            self.point_p,
            self.desired_p,
            self.cursor,
            self.title,
        ]

    def update(self, n: int) -> None:
        """Pose the moving artists for frame n."""
        m, sample = self.mechanism, self.samples[n]
        segments = (m.cylinder1, m.cylinder2, m.piston1, m.piston2)
        for line, segment in zip(self.legs, segments):
            line.set_data(segment[n, :, 0], segment[n, :, 1])
        polygon = np.concatenate((m.platform[n], m.platform[n, :1]))
        self.platform.set_data(polygon[:, 0], polygon[:, 1])
        self.platform.set_color(self.colours(self.norm(self.distance_deg[n])))
        corners = np.stack((m.A[n], m.C[n], m.B[n], m.D[n]))
        self.joints.set_data(corners[:, 0], corners[:, 1])
        self.point_p.set_data(m.P[n, 0:1], m.P[n, 1:2])
        self.desired_p.set_data(self.desired[sample, 0:1], self.desired[sample, 1:2])
        point, direction = self.locus[0][n], self.locus[1][n]
        self.locus_line.set_xy1(tuple(point))
        self.locus_line.set_xy2(tuple(point + direction))
        t = self.series.t[sample]
        self.cursor.set_xdata([t, t])
        law = f"{MODE_NAMES[int(self.series.mode[sample])]} law"
        self.title.set_text(f"t = {t:.3f} s   {self.distance_deg[n]:.2f} deg   {law}")


def _outline(points: np.ndarray) -> list[int]:
    """Indices of the convex hull of points (k, 2), closed; two for collinear, none for one."""
    order = sorted(range(len(points)), key=lambda i: (points[i, 0], points[i, 1]))
    scale = max(float(np.ptp(points, axis=0).max()) if len(points) else 0.0, 1e-12)

    def chain(indices: list[int]) -> list[int]:
        kept: list[int] = []
        for i in indices:
            while len(kept) >= 2:
                (ux, uy), (vx, vy) = (
                    points[kept[-1]] - points[kept[-2]],
                    points[i] - points[kept[-2]],
                )
                if ux * vy - uy * vx > 1e-9 * scale**2:
                    break
                kept.pop()
            kept.append(i)
        return kept

    hull = chain(order)[:-1] + chain(order[::-1])[:-1]
    if len(hull) < 2 or np.ptp(points[hull], axis=0).max() <= 1e-9 * scale:
        return []
    return hull + hull[:1] if len(hull) > 2 else hull


def _plane_label(row: np.ndarray) -> str:
    """An in-plane axis (3,) of the root frame as an axis label: ``x [m]`` or its components."""
    for k, name in enumerate("xyz"):
        if abs(abs(row[k]) - 1.0) < 1e-9:
            return f"{'-' if row[k] < 0 else ''}{name} [m]"
    return f"({', '.join(f'{c:.3g}' for c in row)}) of the root frame [m]"


class _MechanismScene:
    """The figure of a mechanism's run (see the module docstring); ``update(n)`` poses frame n."""

    def __init__(
        self,
        series: MechanismTimeSeries,
        mechanism: Mechanism,
        samples: np.ndarray,
        eps: float,
        title: str,
    ) -> None:
        self.series, self.samples = series, samples
        description, basis = mechanism.description, mechanism.tree.basis
        links = list(description.links)
        q = np.asarray(series.q, dtype=float)
        shown = q[samples]
        frames = frame_positions(mechanism, shown) @ basis.T
        anchors = [frames]
        self.barrels, self.rods = [], []
        for joint in (j for j in description.joints if j.type == "prismatic"):
            at_zero = shown.copy()
            at_zero[:, mechanism.joint_index(joint.name)] = 0.0
            fixed = frame_positions(mechanism, at_zero)[:, links.index(joint.child)] @ basis.T
            anchors.append(fixed[:, None, :])
            child = frames[:, links.index(joint.child)]
            stroke = np.linalg.norm(child - fixed, axis=-1, keepdims=True)
            unit = np.divide(child - fixed, stroke, out=np.zeros_like(fixed), where=stroke > 0.0)
            length = BARREL_FRACTION * float(stroke.min())
            self.barrels.append(np.stack((fixed, fixed + length * unit), axis=1))
            self.rods.append(np.stack((child - length * unit, child), axis=1))
        self.anchors = np.concatenate(anchors, axis=1)
        attached: dict[str, list[int]] = {link: [links.index(link)] for link in links}
        prismatic = iter(range(len(links), self.anchors.shape[1]))
        for joint in description.joints:
            point = next(prismatic) if joint.type == "prismatic" else links.index(joint.child)
            attached[joint.parent].append(point)
        self.outlines = {
            link: [points[i] for i in _outline(self.anchors[0, points])]
            for link, points in attached.items()
        }
        self.outlines = {link: points for link, points in self.outlines.items() if points}
        self.closures = [links.index(f) for pair in description.closed_loop for f in pair]
        self.effector = links.index(description.effector)
        closing = {self.effector, *self.closures}
        self.coloured = {
            link for link, points in attached.items() if closing.intersection(points[1:])
        }
        everything = frame_positions(mechanism, q)
        offset = np.zeros_like(everything[:, 0])
        for k, name in enumerate(mechanism.task_names):
            if name in ("x", "y", "z"):
                offset[:, "xyz".index(name)] = np.asarray(series.error)[:, k]
        self.desired = (everything[:, self.effector] + offset) @ basis.T
        columns = mechanism_columns(mechanism)
        self.in_degrees = columns.distance_unit == "deg"
        self.distance = np.asarray(series.distance, dtype=float)[samples]
        self.eps = eps
        from matplotlib.colors import Normalize

        self.colours = _pyplot().get_cmap("RdYlGn")
        self.scale = math.degrees(1.0) if self.in_degrees else 1.0
        self.norm = Normalize(0.0, _COLOUR_RANGE * eps * self.scale)
        self.fig, ax, ax_effort = _two_panels(title)
        self._draw_mechanism_axes(ax, basis)
        labels = tuple(
            f"{name} [{unit}]" for name, unit in zip(mechanism.actuated_names, columns.effort_units)
        )
        self.cursor = _draw_efforts(ax_effort, series, labels)
        _set_margins(self.fig)

    def _draw_mechanism_axes(self, ax: Axes, basis: np.ndarray) -> None:
        xlim, ylim = _extent([self.anchors, *self.barrels, *self.rods, self.desired])
        ax.set(
            xlim=xlim,
            ylim=ylim,
            aspect="equal",
            xlabel=_plane_label(basis[0]),
            ylabel=_plane_label(basis[1]),
        )
        ax.plot(*self.desired.T, "--", color="tab:green", lw=1.0, label="desired path")
        self.barrel_lines = [
            ax.plot([], [], color="0.6", lw=7, solid_capstyle="butt")[0] for _ in self.barrels
        ]
        self.rod_lines = [
            ax.plot([], [], color="0.25", lw=3, solid_capstyle="butt")[0] for _ in self.rods
        ]
        self.link_lines = {
            link: ax.plot(
                [],
                [],
                color="0.35",
                lw=4 if link in self.coloured else 3,
                solid_joinstyle="round",
                solid_capstyle="round",
            )[0]
            for link in self.outlines
        }
        (self.joints,) = ax.plot([], [], "o", color="0.1", ms=4)
        (self.closure_points,) = ax.plot(
            [], [], "o", mfc="none", mec="tab:blue", ms=8, label="closure"
        )
        (self.effector_point,) = ax.plot([], [], "o", color="tab:orange", ms=5, label="effector")
        (self.desired_point,) = ax.plot(
            [], [], "x", color="tab:green", ms=7, label="desired effector"
        )
        unit = "deg" if self.in_degrees else "1"
        self.title = _legend_and_colour_bar(
            self.fig, ax, self.norm, self.colours, f"distance to singularity [{unit}]"
        )

    @property
    def moving(self) -> list[Artist]:
        """The artists that change from frame to frame, in drawing order."""
        return [
            *self.barrel_lines,
            *self.rod_lines,
            *self.link_lines.values(),
            self.joints,
            self.closure_points,
            self.effector_point,
            self.desired_point,
            self.cursor,
            self.title,
        ]

    def update(self, n: int) -> None:
        """Pose the moving artists for frame n."""
        sample, points = self.samples[n], self.anchors[n]
        for line, segment in zip(
            self.barrel_lines + self.rod_lines, self.barrels + self.rods, strict=True
        ):
            line.set_data(segment[n, :, 0], segment[n, :, 1])
        distance = self.distance[n]
        colour = self.colours(0.0 if distance <= self.eps else self.norm(distance * self.scale))
        for link, line in self.link_lines.items():
            outline = points[self.outlines[link]]
            line.set_data(outline[:, 0], outline[:, 1])
            if link in self.coloured:
                line.set_color(colour)
        self.joints.set_data(points[:, 0], points[:, 1])
        closures = points[self.closures]
        self.closure_points.set_data(closures[:, 0], closures[:, 1])
        self.effector_point.set_data(points[self.effector, 0:1], points[self.effector, 1:2])
        self.desired_point.set_data(self.desired[sample, 0:1], self.desired[sample, 1:2])
        t = self.series.t[sample]
        self.cursor.set_xdata([t, t])
        law = f"{MODE_NAMES[int(self.series.mode[sample])]} law"
        shown = f"{distance * self.scale:.2f} deg" if self.in_degrees else f"{distance:.4f}"
        self.title.set_text(f"t = {t:.3f} s   distance {shown}   {law}")


def _write_gif(
    scene: _Scene | _MechanismScene,
    path: Path,
    fps: float,
    progress: Callable[[int, int], None] | None,
) -> None:
    """Render the frames by blitting (the still parts drawn once) and save them with Pillow."""
    from PIL import Image

    canvas = scene.fig.canvas
    for artist in scene.moving:
        artist.set_animated(True)
    canvas.draw()
    background = canvas.copy_from_bbox(scene.fig.bbox)
    images = []
    total = len(scene.samples)
    for n in range(total):
        scene.update(n)
        canvas.restore_region(background)
        for artist in scene.moving:
            scene.fig.draw_artist(artist)
        rgba = Image.frombuffer(
            "RGBA", canvas.get_width_height(), canvas.buffer_rgba(), "raw", "RGBA", 0, 1
        )
        images.append(rgba.convert("RGB"))
        if progress is not None:
            progress(n + 1, total)
    images[0].save(
        path, save_all=True, append_images=images[1:], duration=round(1000.0 / fps), loop=0
    )


def _write_movie(
    scene: _Scene | _MechanismScene,
    path: Path,
    fps: float,
    progress: Callable[[int, int], None] | None,
) -> None:
    """Render the frames through matplotlib's ffmpeg writer (each frame a full draw)."""
    from matplotlib import animation

    writer = animation.FFMpegWriter(fps=fps)
    total = len(scene.samples)
    with writer.saving(scene.fig, str(path), _DPI):
        for n in range(total):
            scene.update(n)
            writer.grab_frame()
            if progress is not None:
                progress(n + 1, total)


def animate(
    series: TimeSeries | MechanismTimeSeries,
    path: str | Path,
    params: ManipulatorParams | Mechanism | None = None,
    *,
    speed: float = 1.0,
    fps: float = 50.0,
    slow_window: float = SLOW_WINDOW,
    distance_range_deg: float = 10.0,
    eps: float | None = None,
    title: str = "",
    progress: Callable[[int, int], None] | None = None,
) -> RenderedAnimation:
    """Write an animation of ``series`` to ``path`` (.gif, or .mp4 with ffmpeg); see the module.

    Parameters
    ----------
    series
        The run: q for the mechanism, error for the desired path (x_d = x + e),
        distance for the platform's colour, efforts, mode; a
        :class:`~rpr_analysis.mechanism_offline.MechanismTimeSeries` for a Mechanism.
    path
        The file to write; its suffix picks the format (:data:`FORMATS`).
    params
        The manipulator drawn: the hand-derived 2-RPR's parameters (default: the thesis'),
        or the Mechanism that ran ``series``.
    speed
        Playback speed within ``slow_window`` [s] of each crossing, a fraction
        of real time in (0, 1]; 1 plays the whole run in real time.
    fps
        Frames per second of playback, in (0, 100]; a GIF stores each frame's
        duration in whole centiseconds, so 100 / fps should be a whole number.
    slow_window
        Half-width [s of simulated time] of the span played at ``speed``.
    distance_range_deg
        The hand-derived 2-RPR's: the distance to the singularity [deg] at and beyond which
        the platform is drawn green; it runs to red at 0.
    eps
        A Mechanism's: the controller's singularity threshold, in the unit of the run's
        distance (rad, or unitless); the effector's link is red within it.
    title
        A title over the figure.
    progress
        Called with (frames done, total) after each frame.

    Returns
    -------
    RenderedAnimation
        The file written, its frame count and size.

    Raises
    ------
    AnimationError
        A suffix other than :data:`FORMATS`, an .mp4 without ffmpeg, a value out of range,
        or a Mechanism without a finite ``eps`` > 0.
    """
    path = Path(path)
    check_request(path, speed, fps, slow_window, distance_range_deg)
    if len(series.t) < 2:
        raise AnimationError(f"a run of {len(series.t)} sample(s) cannot be animated (need >= 2)")
    machine = params if isinstance(params, Mechanism) else None
    if machine is not None and not (eps is not None and 0.0 < eps < math.inf):
        raise AnimationError(f"eps={eps!r} must be finite and > 0 to draw a mechanism")
    t = np.asarray(series.t, dtype=float)
    crossings = crossing_times(series, machine)
    check_frames(t[0], t[-1], crossings, speed, fps, slow_window)
    times = frame_times(t[0], t[-1], crossings, fps, speed, slow_window)
    samples = _nearest_samples(t, times)
    if machine is not None:
        scene: _Scene | _MechanismScene = _MechanismScene(series, machine, samples, eps, title)
    else:
        scene = _Scene(
            series,
            ManipulatorParams() if params is None else params,
            samples,
            distance_range_deg,
            title,
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        with atomic_write(path) as partial:
            (_write_gif if path.suffix == ".gif" else _write_movie)(scene, partial, fps, progress)
    finally:
        _pyplot().close(scene.fig)
    return RenderedAnimation(path, len(times), path.stat().st_size)


def progress_printer(
    label: str, stream: TextIO | None = None, clock: Callable[[], float] = time.monotonic
) -> Callable[[int, int], None]:
    """A ``progress`` callback for :func:`animate`: a :class:`~rpr_analysis.cli.ProgressLine`.

    The line reads ``label: done/total frames``: rewritten in place on a
    terminal, plain lines a period apart into a file or pipe; the first
    frame and the last are always shown.  ``clock`` [s] is monotonic.
    """
    line = ProgressLine(stream)

    def report(done: int, total: int) -> None:
        now = clock()
        if line.due(now) or done == total:
            line.write(now, f"{label}: {done}/{total} frames")
        if done == total:
            line.close()

    return report


def add_animation_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--animate FILE`` and ``--speed S`` to a tool's command line (rpr-report, rpr-sim)."""
    parser.add_argument(
        "--animate",
        type=Path,
        metavar="FILE.gif|FILE.mp4",
        help="write an animation of the run: the mechanism, the desired path, the singularity "
        "locus and the efforts (.mp4 needs ffmpeg)",
    )
    parser.add_argument(
        "--speed",
        type=float,
        default=1.0,
        metavar="S",
        help=f"with --animate: playback speed within {SLOW_WINDOW * 1e3:g} ms of each crossing "
        "of the singularity, a fraction of real time in (0, 1] (default 1: real time "
        "throughout; 0.1 plays the crossings ten times slower)",
    )


def render(
    series: TimeSeries | MechanismTimeSeries,
    path: Path,
    params: ManipulatorParams | Mechanism,
    speed: float,
    title: str,
    stream: TextIO | None = None,
    eps: float | None = None,
) -> RenderedAnimation:
    """:func:`animate` for a tool: a progress line on ``stream``, then what was written.

    ``params`` and ``eps`` as for :func:`animate`.  The last line reads ``wrote FILE: N
    frames, S MB in T s``; ``stream`` defaults to the standard error of the moment.
    """
    stream = sys.stderr if stream is None else stream
    started = time.perf_counter()
    result = animate(
        series,
        path,
        params,
        speed=speed,
        eps=eps,
        title=title,
        progress=progress_printer(str(path), stream),
    )
    stream.write(
        f"wrote {result.path}: {result.frames} frames, {result.size / 1e6:.2f} MB "
        f"in {time.perf_counter() - started:.1f} s\n"
    )
    return result
