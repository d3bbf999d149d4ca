"""The key figures of the thesis' Tables 2-9, computed from a time series.

Definitions (sign convention e = x_d - x; a "max" is the signed value of
the sample of largest magnitude, per column):

* onset: first sample where the modified law alone is active (mode
  modified, distance < eps); exit: first sample after the onset where it is
  not (mode regular, or blended: a blended law's steps in the band eps <=
  distance < eps + blend_width count as outside the neighbourhood, with the
  regular law's, so that the onset and the exit are where the hard switch
  has them);
* Table 2 ``ss_error_before``: last sample before the onset;
* Table 3 ``max_error_inside``: samples with the modified law active (the
  first stay in the neighbourhood);
* Table 4 ``max_error_after``: samples from the exit on;
* Table 5 ``ss_error_after``: the last sample of the run;
* Table 6 ``max_effort``: all samples;
* Tables 7 / 8 ``jump_onset`` / ``jump_exit``: effort at the first sample of
  the new mode minus effort at the last sample of the old one;
* Table 9 ``effort_at_singularity``: the sample nearest to the singularity
  (smallest distance of theta3 - theta2 to a multiple of pi);
* ``max_abs_error_after_0_3s``: the largest |e| per column over the samples
  with t >= 0.3 s, compared in integer nanoseconds (:func:`sample_times_ns`),
  so that a bag's series and an offline run select the same samples;
* ``max_effort_step``: per effort, the largest |change| between two
  consecutive samples that both lie within +-30 ms
  (:data:`STEP_WINDOW_NS`) of a crossing -- the planned crossing times, or
  for a series without them (a bag of an unknown scenario) the sample of
  smallest distance in each stretch of the modified law; None without a
  crossing.  ``ordinary_effort_step``: the same over every other pair of
  consecutive samples from t = 0.3 s on (the initial transient excluded),
  the scale a jump is judged against; ``modified_steps`` and
  ``blended_steps`` count the samples of each of those modes.

Several crossings: the run is split into one window per crossing of the
path, at the midpoints between the planned crossing times, and the
figures of the neighbourhood and of the singular point above (onset and
exit, Tables 2-4, 7-9) are taken in each window: ``<key>_per_crossing``
lists them in path order (:data:`PER_CROSSING_KEYS`), and ``<key>`` holds
the first crossing's.  With one crossing (or crossing times unknown, as for
a bag of an unknown scenario) the window is the whole run, so the figures
are those defined above; Tables 5 and 6, the saturated steps and the
errors after 0.3 s are the whole run's in every case.

Errors are reported in mm and degrees, efforts in N.m and N: for the
hand-derived 2-RPR in the columns of :data:`HAND_COLUMNS` (x_P, y_P,
theta3; T1, F1, F2), for a mechanism in those of :func:`mechanism_columns`
(its task coordinates and actuated joints by name, each figure n values);
:func:`named_figures` keys a result's figures by those names.  The distance
to the singularity is in degrees (``min_distance_deg``), or for a mechanism
without ``singularity_angle`` the unitless measure of A (``min_distance``).
A run that
never enters the neighbourhood has ``None`` for the figures that need it;
a path without a crossing has no singular point (``effort_at_singularity``
None, empty lists per crossing).  A series that ends before a planned
crossing time (a stopped, truncated or diverged run: the crossing is not
before the step that would follow its last sample) does not reach that
crossing: every figure of it is ``None`` (:func:`reached_crossings`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rpr_analysis.mechanism_offline import MechanismTimeSeries
from rpr_analysis.offline import TimeSeries
from rpr_control.law import BLENDED, MODIFIED
from rpr_control.mechanism_paths import distance_unit
from rpr_interfaces.contract import EFFORT_NAMES
from rpr_mechanism import Mechanism

Series = TimeSeries | MechanismTimeSeries
"""A run's time series: of the hand-derived 2-RPR, or of a mechanism (n efforts and errors)."""

__all__ = [
    "EFFORT_COLUMNS",
    "EFFORT_KEYS",
    "EFFORT_UNITS",
    "ERROR_COLUMNS",
    "ERROR_KEYS",
    "ERROR_TABLES",
    "ERROR_UNITS",
    "HAND_COLUMNS",
    "LATE_WINDOW_START_NS",
    "NEVER_ENTERED",
    "PER_CROSSING_KEYS",
    "ReportColumns",
    "STEP_WINDOW_NS",
    "Series",
    "TABLES",
    "compute_metrics",
    "crossing_windows",
    "effort_steps",
    "entered_neighbourhood",
    "error_report_units",
    "mechanism_columns",
    "named_figures",
    "neighbourhood_interval",
    "reached_crossings",
    "sample_times_ns",
    "signed_extreme",
]

TABLES: dict[int, tuple[str, str]] = {
    2: ("ss_error_before", "Steady-state errors before the neighbourhood"),
    3: ("max_error_inside", "Maximum errors in the neighbourhood"),
    4: ("max_error_after", "Maximum errors after the neighbourhood"),
    5: ("ss_error_after", "Steady-state errors after the neighbourhood"),
    6: ("max_effort", "Maximum control torque and forces"),
    7: ("jump_onset", "Jumps at the onset of the neighbourhood"),
    8: ("jump_exit", "Jumps at the exit of the neighbourhood"),
    9: ("effort_at_singularity", "Torque and forces at the singularity"),
}
"""Table number -> (metrics key, title)."""

ERROR_TABLES = (2, 3, 4, 5)
ERROR_UNITS = ("mm", "mm", "deg")
EFFORT_UNITS = ("N.m", "N", "N")
ERROR_COLUMNS = ("x_P", "y_P", "theta3")
EFFORT_COLUMNS = EFFORT_NAMES

EFFORT_KEYS = (
    "max_effort",
    "jump_onset",
    "jump_exit",
    "effort_at_singularity",
    "max_effort_step",
    "ordinary_effort_step",
)
"""The figures of :func:`compute_metrics` that hold one value per effort (Tables 6-9, steps)."""

ERROR_KEYS = (
    "ss_error_before",
    "max_error_inside",
    "max_error_after",
    "ss_error_after",
    "max_abs_error_after_0_3s",
)
"""The figures of :func:`compute_metrics` that hold one value per task coordinate (Tables 2-5)."""


@dataclass(frozen=True)
class ReportColumns:
    """The names and report units of a run's efforts and task errors, and of its distance.

    ``efforts``, ``effort_units`` (n,) [N.m or N]; ``errors``, ``error_units`` (n,) [mm or
    deg] with ``error_scale`` (n,) the factor from SI [m, rad] to them; ``distance_unit``
    ``deg`` (an angle, reported in degrees) or ``1`` (the unitless measure of A);
    ``effort_decimals`` the decimals of an effort in the tables.
    """

    efforts: tuple[str, ...]
    effort_units: tuple[str, ...]
    errors: tuple[str, ...]
    error_units: tuple[str, ...]
    error_scale: tuple[float, ...]
    distance_unit: str = "deg"
    effort_decimals: int = 2

    @property
    def distance_key(self) -> str:
        """The key of the smallest distance: ``min_distance_deg`` or ``min_distance``."""
        return "min_distance_deg" if self.distance_unit == "deg" else "min_distance"

    @property
    def per_crossing_keys(self) -> tuple[str, ...]:
        """:data:`PER_CROSSING_KEYS` with :attr:`distance_key` for the distance."""
        return tuple(self.distance_key if k == "min_distance_deg" else k for k in PER_CROSSING_KEYS)


HAND_COLUMNS = ReportColumns(
    EFFORT_COLUMNS, EFFORT_UNITS, ERROR_COLUMNS, ERROR_UNITS, (1e3, 1e3, 180.0 / math.pi)
)
"""The report columns of the hand-derived 2-RPR's runs."""


def mechanism_columns(mechanism: Mechanism) -> ReportColumns:
    """The report columns of a mechanism's run, by name.

    Efforts ``<actuated joint>_effort`` in ``name_mot`` order, in N for a prismatic joint
    and N.m otherwise (the joint types of the description); errors ``e_<task coordinate>``
    in mm (positions) and deg (``yaw``); the distance in deg with a ``singularity_angle``,
    else unitless; efforts with 4 decimals (a small mechanism's are fractions of a N.m).
    """
    types = {joint.name: joint.type for joint in mechanism.description.joints}
    angular = [name == "yaw" for name in mechanism.task_names]
    return ReportColumns(
        efforts=tuple(f"{name}_effort" for name in mechanism.actuated_names),
        effort_units=tuple(
            "N" if types[name] == "prismatic" else "N.m" for name in mechanism.actuated_names
        ),
        errors=tuple(f"e_{name}" for name in mechanism.task_names),
        error_units=tuple("deg" if a else "mm" for a in angular),
        error_scale=tuple(180.0 / math.pi if a else 1e3 for a in angular),
        distance_unit="deg" if distance_unit(mechanism) == "rad" else "1",
        effort_decimals=4,
    )


LATE_WINDOW_START_NS = 300_000_000
"""Start of the window of ``max_abs_error_after_0_3s`` [ns]: the samples with t >= 0.3 s."""

STEP_WINDOW_NS = 30_000_000
"""Half-width of the window around a crossing of ``max_effort_step`` [ns]: +-30 ms."""

PER_CROSSING_KEYS: tuple[str, ...] = (
    "t_onset",
    "t_exit",
    "t_singular",
    "min_distance_deg",
    "ss_error_before",
    "max_error_inside",
    "max_error_after",
    "jump_onset",
    "jump_exit",
    "effort_at_singularity",
)
"""The figures taken per crossing, listed as ``<key>_per_crossing``."""

NEVER_ENTERED = "the run never entered a neighbourhood of the singularity"
"""What the reports say of a run whose modified law never ran, instead of Tables 2-5, 7-9."""


def sample_times_ns(t: np.ndarray) -> np.ndarray:
    """The sample times t (N,) [s] as integer nanoseconds (N,), to the nearest nanosecond.

    The one time base of every comparison with a boundary: a bag's times are
    its stamps (integer ns) times 1e-9 and an offline run's are k dt, and the
    two floats of one instant may differ in the last bit (300 * 1e-3 is 0.3,
    300_000_000 * 1e-9 is 0.30000000000000004); in nanoseconds both are the
    same integer.
    """
    return np.rint(np.asarray(t, dtype=float) * 1e9).astype(np.int64)


def error_report_units(error: np.ndarray, columns: ReportColumns = HAND_COLUMNS) -> np.ndarray:
    """Task errors [m, rad] (..., n) converted to ``columns``' units (default [mm, mm, deg])."""
    return np.asarray(error) * np.array(columns.error_scale)


def signed_extreme(values: np.ndarray) -> list[float]:
    """Per column, the signed value of the sample of largest magnitude: (N, k) -> k floats."""
    idx = np.argmax(np.abs(values), axis=0)
    return [float(values[i, j]) for j, i in enumerate(idx)]


def _vector(row: np.ndarray) -> list[float]:
    """A row of an array as a list of floats."""
    return [float(v) for v in row]


def neighbourhood_interval(
    series: Series, window: slice = slice(None)
) -> tuple[int | None, int | None]:
    """Sample indices of the onset and the exit of the neighbourhood (None if they do not happen).

    Onset: the first sample of ``window`` (default: the whole run) with the
    modified law active; exit: the first sample after the onset, in the
    window, with the regular law active again.
    """
    lo = window.start or 0
    mode = series.mode[window]
    active = np.flatnonzero(mode == MODIFIED)
    if active.size == 0:
        return None, None
    onset = int(active[0])
    after = np.flatnonzero(mode[onset:] != MODIFIED)
    return lo + onset, (lo + onset + int(after[0]) if after.size else None)


def crossing_windows(t: np.ndarray, crossing_times: Sequence[float] | None) -> list[slice]:
    """The samples of each crossing: the run split at the midpoints between crossing times.

    ``t`` (N,) [s] the sample times, ``crossing_times`` [s] ascending
    (None: unknown, one window over the whole run; empty: no window).
    Times are compared in integer nanoseconds (:func:`sample_times_ns`).
    """
    if crossing_times is None:
        return [slice(0, len(t))]
    ns = sample_times_ns(t)
    middles = [0.5 * (a + b) for a, b in zip(crossing_times[:-1], crossing_times[1:])]
    bounds = [0, *(int(np.searchsorted(ns, round(m * 1e9))) for m in middles), len(t)]
    return [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])] if crossing_times else []


def _series_crossing_times(series: Series) -> list[float]:
    """The time [s] of the smallest distance in each stretch of the modified law, in order."""
    active = (np.asarray(series.mode) == MODIFIED).astype(np.int8)
    edges = np.flatnonzero(np.diff(np.concatenate(([0], active, [0]))))
    return [
        float(series.t[a + int(np.argmin(series.distance[a:b]))])
        for a, b in zip(edges[0::2], edges[1::2])
    ]


def effort_steps(
    series: Series, crossing_times: Sequence[float] | None = None
) -> tuple[list[float] | None, list[float] | None]:
    """(max_effort_step, ordinary_effort_step): the largest |change| of each effort per step.

    Near: both samples of a step within +-:data:`STEP_WINDOW_NS` of a
    crossing (``crossing_times`` [s]; None: taken from the series, see the
    module docstring); ordinary: the other steps whose first sample has t >=
    0.3 s.  Each is one value per effort (the hand 2-RPR's [T1, F1, F2] [N.m, N, N]), or
    None if no step is of its kind.
    """
    times = _series_crossing_times(series) if crossing_times is None else crossing_times
    ns = sample_times_ns(series.t)
    near = np.zeros(ns.shape, dtype=bool)
    for t_c in times:
        near |= np.abs(ns - round(t_c * 1e9)) <= STEP_WINDOW_NS
    steps = np.abs(np.diff(series.efforts, axis=0))
    near_step = near[1:] & near[:-1]
    ordinary_step = ~near_step & (ns[:-1] >= LATE_WINDOW_START_NS)
    return tuple(
        _vector(steps[chosen].max(axis=0)) if chosen.any() else None
        for chosen in (near_step, ordinary_step)
    )


def _crossing_figures(
    series: Series,
    err: np.ndarray,
    window: slice,
    columns: ReportColumns,
    reached: bool = True,
) -> dict[str, float | list[float] | None]:
    """The figures of ``columns.per_crossing_keys`` of the samples of ``window``.

    All None for a crossing the series does not reach (``reached`` False, or
    an empty window).
    """
    if not reached or window.start >= window.stop:
        return dict.fromkeys(columns.per_crossing_keys)
    eff, t = series.efforts, series.t
    onset, exit_ = neighbourhood_interval(series, window)
    end = window.stop
    nearest = window.start + int(np.argmin(series.distance[window]))
    return {
        "t_onset": None if onset is None else float(t[onset]),
        "t_exit": None if exit_ is None else float(t[exit_]),
        "t_singular": float(t[nearest]),
        columns.distance_key: (
            math.degrees(float(series.distance[nearest]))
            if columns.distance_unit == "deg"
            else float(series.distance[nearest])
        ),
        "ss_error_before": None if onset is None or onset == 0 else _vector(err[onset - 1]),
        "max_error_inside": None
        if onset is None
        else signed_extreme(err[onset : end if exit_ is None else exit_]),
        "max_error_after": None if exit_ is None else signed_extreme(err[exit_:end]),
        "jump_onset": None if onset is None or onset == 0 else _vector(eff[onset] - eff[onset - 1]),
        "jump_exit": None if exit_ is None else _vector(eff[exit_] - eff[exit_ - 1]),
        "effort_at_singularity": _vector(eff[nearest]),
    }


def compute_metrics(
    series: Series,
    crossing_times: Sequence[float] | None = None,
    columns: ReportColumns = HAND_COLUMNS,
) -> dict[str, Any]:
    """The per-scenario figures of the architecture's JSON schema (without id/sampling).

    Definitions in the module docstring; errors and efforts in ``columns``' units (the
    hand 2-RPR's: [mm, mm, deg] and [N.m, N, N]; a mechanism's: :func:`mechanism_columns`,
    n values each), times in s.  ``crossing_times`` [s]: the planned times of
    the path's crossings, ascending (None: unknown, the whole run is one
    crossing's; empty: the path has none).  The figures that need the
    neighbourhood are None for a run that never entered it.
    """
    keys = columns.per_crossing_keys
    err = error_report_units(series.error, columns)
    eff = series.efforts
    windows = crossing_windows(series.t, crossing_times)
    ns = sample_times_ns(series.t)
    after_end = int(ns[-1]) + (int(ns[1] - ns[0]) if len(ns) > 1 else 1)  # the next step's
    reached = (
        [True]
        if crossing_times is None
        else [round(t_c * 1e9) < after_end for t_c in crossing_times]
    )
    per_crossing = [_crossing_figures(series, err, w, columns, r) for w, r in zip(windows, reached)]
    first = (
        per_crossing[0]
        if per_crossing
        else {
            **_crossing_figures(series, err, slice(0, len(series.t)), columns),
            "effort_at_singularity": None,
        }
    )
    late = ns >= LATE_WINDOW_START_NS
    max_step, ordinary_step = effort_steps(series, crossing_times)
    first_keys = keys[:7]  # the order of the architecture's schema
    out: dict[str, Any] = {
        **{key: first[key] for key in first_keys},
        "ss_error_after": _vector(err[-1]),
        "max_effort": signed_extreme(eff),
        **{key: first[key] for key in keys if key not in first_keys},
        "saturated_steps": int(np.count_nonzero(series.limited.any(axis=1))),
        "max_abs_error_after_0_3s": (
            _vector(np.abs(err[late]).max(axis=0)) if late.any() else None
        ),
        "max_effort_step": max_step,
        "ordinary_effort_step": ordinary_step,
        "modified_steps": int(np.count_nonzero(series.mode == MODIFIED)),
        "blended_steps": int(np.count_nonzero(series.mode == BLENDED)),
        **{f"{key}_per_crossing": [c[key] for c in per_crossing] for key in keys},
    }
    return out


def named_figures(result: dict[str, Any], columns: ReportColumns) -> dict[str, Any]:
    """A :func:`compute_metrics` result with each figure's values keyed by column name.

    The figures of :data:`EFFORT_KEYS` become ``{<effort name>: value}``, those of
    :data:`ERROR_KEYS` ``{<error name>: value}`` (their ``_per_crossing`` lists one such
    mapping, or None, per crossing); the others are kept as they are.
    """

    def named(values: list[float] | None, names: tuple[str, ...]) -> dict[str, float] | None:
        return None if values is None else dict(zip(names, values))

    out = {}
    for key, value in result.items():
        base = key.removesuffix("_per_crossing")
        names = (
            columns.efforts
            if base in EFFORT_KEYS
            else columns.errors
            if base in ERROR_KEYS
            else None
        )
        if names is None:
            out[key] = value
        elif key.endswith("_per_crossing"):
            out[key] = [named(v, names) for v in value]
        else:
            out[key] = named(value, names)
    return out


def reached_crossings(result: dict[str, Any]) -> list[bool]:
    """Per crossing of a :func:`compute_metrics` result, whether the series reaches it.

    A crossing the series ends before (a stopped, truncated or diverged run)
    has every figure None, ``t_singular`` included.
    """
    return [t is not None for t in result.get("t_singular_per_crossing", [])]


def entered_neighbourhood(result: dict[str, Any]) -> bool:
    """Whether the run of a :func:`compute_metrics` result ever ran the modified law."""
    return result["modified_steps"] > 0
