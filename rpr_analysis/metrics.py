"""The key figures of the thesis' Tables 2-9, computed from a time series.

Definitions (sign convention e = x_d - x; a "max" is the signed value of
the sample of largest magnitude, per column):

* onset: first sample where the modified law is active; exit: first sample
  after the onset where the regular law is active again;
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
  so that a bag's series and an offline run select the same samples.

Errors are reported in mm and degrees, efforts in N.m and N.  A run that
never enters the neighbourhood has ``None`` for the figures that need it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rpr_analysis.offline import TimeSeries
from rpr_interfaces.contract import EFFORT_NAMES

__all__ = [
    "EFFORT_COLUMNS",
    "EFFORT_UNITS",
    "ERROR_COLUMNS",
    "ERROR_TABLES",
    "ERROR_UNITS",
    "LATE_WINDOW_START_NS",
    "TABLES",
    "compute_metrics",
    "error_report_units",
    "neighbourhood_interval",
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

LATE_WINDOW_START_NS = 300_000_000
"""Start of the window of ``max_abs_error_after_0_3s`` [ns]: the samples with t >= 0.3 s."""


def sample_times_ns(t: np.ndarray) -> np.ndarray:
    """The sample times t (N,) [s] as integer nanoseconds (N,), to the nearest nanosecond.

    The one time base of every comparison with a boundary: a bag's times are
    its stamps (integer ns) times 1e-9 and an offline run's are k dt, and the
    two floats of one instant may differ in the last bit (300 * 1e-3 is 0.3,
    300_000_000 * 1e-9 is 0.30000000000000004); in nanoseconds both are the
    same integer.
    """
    return np.rint(np.asarray(t, dtype=float) * 1e9).astype(np.int64)


def error_report_units(error: np.ndarray) -> np.ndarray:
    """Pose errors [m, m, rad] (..., 3) converted to [mm, mm, deg]."""
    return np.asarray(error) * np.array([1e3, 1e3, 180.0 / math.pi])


def signed_extreme(values: np.ndarray) -> list[float]:
    """Per column, the signed value of the sample of largest magnitude: (N, k) -> k floats."""
    idx = np.argmax(np.abs(values), axis=0)
    return [float(values[i, j]) for j, i in enumerate(idx)]


def _vector(row: np.ndarray) -> list[float]:
    """A row of an array as a list of floats."""
    return [float(v) for v in row]


def neighbourhood_interval(series: TimeSeries) -> tuple[int | None, int | None]:
    """Sample indices of the onset and the exit of the neighbourhood (None if they do not happen).

    Onset: the first sample with the modified law active; exit: the first
    sample after the onset with the regular law active again.
    """
    active = np.flatnonzero(series.mode == 1)
    if active.size == 0:
        return None, None
    onset = int(active[0])
    after = np.flatnonzero(series.mode[onset:] == 0)
    return onset, (onset + int(after[0]) if after.size else None)


def compute_metrics(series: TimeSeries) -> dict[str, Any]:
    """The per-scenario figures of the architecture's JSON schema (without id/sampling).

    Definitions in the module docstring; errors in [mm, mm, deg], efforts in
    [N.m, N, N], times in s.  The figures that need the neighbourhood are None
    for a run that never entered it.
    """
    err = error_report_units(series.error)
    eff = series.efforts
    onset, exit_ = neighbourhood_interval(series)
    nearest = int(np.argmin(series.distance))
    t = series.t
    late = sample_times_ns(t) >= LATE_WINDOW_START_NS
    out: dict[str, Any] = {
        "t_onset": None if onset is None else float(t[onset]),
        "t_exit": None if exit_ is None else float(t[exit_]),
        "t_singular": float(t[nearest]),
        "min_distance_deg": math.degrees(float(series.distance[nearest])),
        "ss_error_before": None if onset is None or onset == 0 else _vector(err[onset - 1]),
        "max_error_inside": None if onset is None else signed_extreme(err[onset:exit_]),
        "max_error_after": None if exit_ is None else signed_extreme(err[exit_:]),
        "ss_error_after": _vector(err[-1]),
        "max_effort": signed_extreme(eff),
        "jump_onset": None if onset is None or onset == 0 else _vector(eff[onset] - eff[onset - 1]),
        "jump_exit": None if exit_ is None else _vector(eff[exit_] - eff[exit_ - 1]),
        "effort_at_singularity": _vector(eff[nearest]),
        "saturated_steps": int(np.count_nonzero(series.limited.any(axis=1))),
        "max_abs_error_after_0_3s": (
            _vector(np.abs(err[late]).max(axis=0)) if late.any() else None
        ),
        "modified_steps": int(np.count_nonzero(series.mode == 1)),
    }
    return out
