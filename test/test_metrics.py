"""Tables 2-9 definitions on a hand-made time series, where every figure is known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rpr_analysis.metrics import (
    STEP_WINDOW_NS,
    compute_metrics,
    effort_steps,
    neighbourhood_interval,
    sample_times_ns,
    signed_extreme,
)
from rpr_analysis.offline import TimeSeries


def synthetic_series() -> TimeSeries:
    n = 11
    t = np.arange(n) * 0.1
    mode = np.array([0, 0, 0, 1, 1, 1, 0, 0, 0, 0, 0], dtype=np.int8)
    error = np.zeros((n, 3))
    error[:, 0] = np.arange(n) * 1e-3  # x: k mm
    error[:, 1] = -np.arange(n) * 2e-3  # y: -2k mm
    error[:, 2] = math.radians(1.0) * (np.arange(n) % 3 - 1)
    efforts = np.column_stack([np.arange(n) * 10.0, -np.arange(n) * 1.0, np.full(n, 5.0)])
    efforts[7, 2] = -50.0
    distance = np.abs(t - 0.42) + 0.001
    limited = np.zeros((n, 3), dtype=bool)
    limited[7, 2] = True
    return TimeSeries(
        t=t,
        q=np.zeros((n, 5)),
        qd=np.zeros((n, 5)),
        efforts=efforts,
        demanded=efforts.copy(),
        limited=limited,
        error=error,
        mode=mode,
        distance=distance,
    )


def test_signed_extreme_keeps_the_sign_of_the_largest_magnitude() -> None:
    assert signed_extreme(np.array([[1.0, -3.0], [-2.0, 2.0]])) == [-2.0, -3.0]


def test_interval_and_every_table_figure() -> None:
    s = synthetic_series()
    assert neighbourhood_interval(s) == (3, 6)
    m = compute_metrics(s)
    assert m["t_onset"] == s.t[3] and m["t_exit"] == s.t[6]
    assert m["t_singular"] == s.t[4]  # distance smallest at t = 0.4
    np.testing.assert_allclose(m["ss_error_before"], [2.0, -4.0, 1.0])  # sample 2 (mm, mm, deg)
    np.testing.assert_allclose(m["max_error_inside"], [5.0, -10.0, -1.0])  # samples 3..5
    np.testing.assert_allclose(m["max_error_after"], [10.0, -20.0, -1.0])  # samples 6..10
    np.testing.assert_allclose(m["ss_error_after"], [10.0, -20.0, 0.0])
    np.testing.assert_allclose(m["max_effort"], [100.0, -10.0, -50.0])
    np.testing.assert_allclose(m["jump_onset"], [10.0, -1.0, 0.0])  # sample 3 - sample 2
    np.testing.assert_allclose(m["jump_exit"], [10.0, -1.0, 0.0])  # sample 6 - sample 5
    np.testing.assert_allclose(m["effort_at_singularity"], [40.0, -4.0, 5.0])
    assert m["saturated_steps"] == 1
    np.testing.assert_allclose(m["max_abs_error_after_0_3s"], [10.0, 20.0, 1.0])
    assert m["modified_steps"] == 3


def test_run_that_never_switches_reports_none_for_what_needs_the_neighbourhood() -> None:
    s = synthetic_series()
    s.mode[:] = 0
    m = compute_metrics(s)
    for key in (
        "t_onset",
        "t_exit",
        "ss_error_before",
        "max_error_inside",
        "max_error_after",
        "jump_onset",
        "jump_exit",
    ):
        assert m[key] is None
    assert m["ss_error_after"] is not None and m["max_effort"] is not None


def test_after_0_3_s_includes_the_sample_at_0_3_s_on_either_time_base() -> None:
    """After 0.3 s means t >= 0.3 s, for a bag's times (stamp ns * 1e-9) and a run's (k dt)."""
    k = np.arange(1001)
    offline_t, bag_t = k * 1e-3, (k * 1_000_000).astype(np.float64) * 1e-9
    assert np.count_nonzero(offline_t != bag_t) > 0  # the two float time bases differ in places
    np.testing.assert_array_equal(sample_times_ns(offline_t), k * 1_000_000)
    np.testing.assert_array_equal(sample_times_ns(bag_t), k * 1_000_000)
    for t in (offline_t, bag_t):
        n = len(t)
        s = TimeSeries(
            t=t,
            q=np.zeros((n, 5)),
            qd=np.zeros((n, 5)),
            efforts=np.zeros((n, 3)),
            demanded=np.zeros((n, 3)),
            limited=np.zeros((n, 3), dtype=bool),
            error=np.zeros((n, 3)),
            mode=np.zeros(n, dtype=np.int8),
            distance=np.ones(n),
        )
        s.error[299] = [9e-3, 9e-3, math.radians(9.0)]  # t = 0.299 s: before the window
        s.error[300] = [1e-3, -2e-3, math.radians(-3.0)]  # t = 0.3 s: the window's first sample
        s.error[301:] = 0.5e-3
        np.testing.assert_allclose(
            compute_metrics(s)["max_abs_error_after_0_3s"], [1.0, 2.0, 3.0], rtol=1e-12
        )


def stepped_series(mode: list[int]) -> TimeSeries:
    """1 ms steps from 0.5 s: F1 ramps by 0.1 N a step, T1 jumps by 5 N.m at 0.62 s."""
    n = len(mode)
    t = 0.5 + np.arange(n) * 1e-3
    efforts = np.zeros((n, 3))
    efforts[:, 1] = 0.1 * np.arange(n)
    efforts[t >= 0.6195, 0] = 5.0
    efforts[n - 1, 2] = 3.0  # a step of 3 N in F2 at the end, far from the crossing
    return TimeSeries(
        t=t,
        q=np.zeros((n, 5)),
        qd=np.zeros((n, 5)),
        efforts=efforts,
        demanded=efforts.copy(),
        limited=np.zeros((n, 3), dtype=bool),
        error=np.zeros((n, 3)),
        mode=np.array(mode, dtype=np.int8),
        distance=np.abs(t - 0.62) + 1e-4,
    )


def test_effort_steps_near_a_crossing_and_elsewhere() -> None:
    n = 201  # 0.5 .. 0.7 s
    mode = [0] * n
    for k in range(115, 126):  # 0.615 .. 0.625 s: the modified law, the band around it
        mode[k] = 1
    for k in (*range(110, 115), *range(126, 131)):
        mode[k] = 2
    s = stepped_series(mode)
    for times in ([0.62], None):  # the planned crossing, or found in the series (0.62 s)
        near, ordinary = effort_steps(s, times)
        np.testing.assert_allclose(near, [5.0, 0.1, 0.0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(ordinary, [0.0, 0.1, 3.0], rtol=0, atol=1e-12)
    m = compute_metrics(s, [0.62])
    assert m["max_effort_step"] == near and m["ordinary_effort_step"] == ordinary
    assert (m["modified_steps"], m["blended_steps"]) == (11, 10)
    # Blended steps count outside the neighbourhood: onset and exit are the modified law's.
    assert neighbourhood_interval(s) == (115, 126)
    assert m["t_onset"] == s.t[115] and m["t_exit"] == s.t[126]
    # A crossing 40 ms away from the jump: the jump is an ordinary step.
    near, ordinary = effort_steps(s, [0.66])
    assert near[0] == 0.0 and ordinary[0] == 5.0
    # No crossing: nothing is near one, every step from 0.3 s on is ordinary.
    assert effort_steps(s, []) == (None, [5.0, pytest.approx(0.1), 3.0])


def test_the_window_is_30_ms_each_side_in_integer_nanoseconds() -> None:
    assert STEP_WINDOW_NS == 30_000_000
    s = stepped_series([0] * 201)
    s.efforts[:] = 0.0
    s.efforts[80:, 2] = 1.0  # a step between 0.579 and 0.580 s: 41 / 40 ms before 0.62 s
    s.efforts[90:, 0] = 1.0  # between 0.589 and 0.590 s: 31 / 30 ms before, one sample outside
    s.efforts[91:, 1] = 1.0  # between 0.590 and 0.591 s: both within 30 ms
    near, ordinary = effort_steps(s, [0.62])
    assert near == [0.0, 1.0, 0.0] and ordinary == [1.0, 0.0, 1.0]
