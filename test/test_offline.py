"""The offline engine against the thesis: Table 1's scenarios, Tables 2-9, Figures 8-14.

Tolerances are those of the issue, and why they are not tighter is in
../shared/thesis-notes.md item 4: with the model-consistent sextic a
continuous-time controller reproduces the printed tables to a few per cent;
the 1 kHz sampled one (what the nodes do) by up to ~10 % under modelling error.
"""

from __future__ import annotations

from dataclasses import replace
from functools import cache

import numpy as np
import pytest

from rpr_analysis.metrics import TABLES, compute_metrics
from rpr_analysis.offline import SAMPLINGS, simulate, simulate_batch
from rpr_analysis.scenarios import load_manipulator, load_scenarios
from rpr_analysis.tables import thesis_tables
from rpr_plant.dynamics import rk4_step
from rpr_plant.model import loop_closure

TABLE_SCENARIOS = [str(i) for i in range(1, 12)]


@cache
def all_runs(sampling: str) -> dict:
    """Every hand-path scenario of the file, run as one batch (test_batch: batch == single)."""
    scenarios = {sid: sc for sid, sc in load_scenarios().items() if sc.mechanism is None}
    return dict(
        zip(scenarios, simulate_batch(list(scenarios.values()), load_manipulator(), sampling))
    )


def run(sid: str, sampling: str):
    return all_runs(sampling)[sid]


@cache
def metrics(sid: str, sampling: str) -> dict:
    return compute_metrics(run(sid, sampling))


def close(ours: float, printed: float, rel: float, abs_: float) -> bool:
    return abs(ours - printed) <= max(rel * abs(printed), abs_)


@pytest.mark.parametrize("sampling", SAMPLINGS)
@pytest.mark.parametrize("sid", ["1", "2", "3", "4"])
def test_no_modelling_error_tracks_tightly(sid: str, sampling: str) -> None:
    # Continuous: the law is exact up to RK4 error, so 0.01 mm / 0.01 deg;
    # zoh: holding the efforts for 1 ms leaves a ~0.1 mm residual (measured 0.10 mm).
    limit = 0.01 if sampling == "continuous" else 0.2
    m = metrics(sid, sampling)
    for number in (2, 3, 4, 5):
        values = m[TABLES[number][0]]
        assert max(abs(v) for v in values) < limit, (number, values)


@pytest.mark.parametrize("sampling", SAMPLINGS)
@pytest.mark.parametrize("sid", [str(i) for i in range(5, 12)])
def test_modelling_error_errors_match_tables_2_to_5(sid: str, sampling: str) -> None:
    rel, abs_ = (0.05, 0.002) if sampling == "continuous" else (0.15, 0.01)
    m = metrics(sid, sampling)
    printed = thesis_tables()
    for number in (2, 3, 4, 5):
        ours = m[TABLES[number][0]]
        for j in (0, 1):
            assert close(ours[j], printed[number][sid][j], rel, abs_), (
                number,
                j,
                ours,
                printed[number][sid],
            )


@pytest.mark.parametrize("sampling", SAMPLINGS)
@pytest.mark.parametrize("sid", TABLE_SCENARIOS)
def test_efforts_match_tables_6_to_9(sid: str, sampling: str) -> None:
    m = metrics(sid, sampling)
    printed = thesis_tables()
    for number in (6, 9):
        ours = m[TABLES[number][0]]
        for j in (0, 1):  # T1 and F1; F2 at the singularity is a small difference of large terms
            assert close(ours[j], printed[number][sid][j], 0.15, 0.0), (
                number,
                j,
                ours,
                printed[number][sid],
            )
    for number in (7, 8):
        ours = m[TABLES[number][0]]
        for j in range(3):
            assert np.sign(ours[j]) == np.sign(printed[number][sid][j]), (number, j, ours)
            assert abs(ours[j]) < 20.0, (number, j, ours)


@pytest.mark.parametrize("sid", TABLE_SCENARIOS + ["12"])
def test_efforts_stay_bounded_through_the_singularity(sid: str) -> None:
    m = metrics(sid, "zoh")
    assert m["t_onset"] < 0.62 < m["t_exit"]
    assert max(abs(v) for v in m["effort_at_singularity"]) < 100.0
    assert m["min_distance_deg"] < 0.05


def test_inconsistent_cubic_without_limits_blows_up_at_the_singularity() -> None:
    series = run("inconsistent", "zoh")
    peak = np.abs(series.efforts).max(axis=1)
    near = np.abs(series.t - 0.461) <= 0.005
    assert peak[near].max() > 2000.0
    assert (
        peak[series.t < 0.4].max() < 300.0
    )  # bounded away from it: the growth is the singularity's
    assert not series.mode.any()


def test_inconsistent_cubic_with_limits_saturates_and_tracks_poorly() -> None:
    series = run("inconsistent-saturated", "zoh")
    m = compute_metrics(series)
    assert m["saturated_steps"] > 0
    assert np.all(np.abs(series.efforts) <= np.array([250.0, 300.0, 300.0]) + 1e-12)
    assert m["max_abs_error_after_0_3s"][0] > 10.0  # mm: the thesis' "very poor tracking"


def test_zoh_run_is_the_plant_integrated_with_the_recorded_efforts() -> None:
    # The time series' efforts are the ones held over the step that starts at t_k.
    series = run("5", "zoh")
    plant = load_manipulator()
    for k in (0, 100, 617, 999):
        q, qd = rk4_step(plant, series.q[k], series.qd[k], series.efforts[k], 1e-3)
        np.testing.assert_allclose(q, series.q[k + 1], atol=1e-13)
        np.testing.assert_allclose(qd, series.qd[k + 1], atol=1e-12)
    assert max(np.abs(loop_closure(plant, q)).max() for q in series.q) < 1e-9


def test_series_layout() -> None:
    series = run("9", "zoh")
    assert (
        series.t.shape == (1001,)
        and series.q.shape == (1001, 5)
        and series.efforts.shape == (1001, 3)
    )
    np.testing.assert_allclose(series.t, np.arange(1001) * 1e-3, atol=1e-15)
    # The initial error of the mispositioned start (thesis-notes item 2), x_d(0) - x(q0),
    # with x(q0) from Eqs. (4.5)-(4.7) written out: x_P = zeta1 cos theta1 + c cos(theta3 +
    # alpha), y_P likewise with sin; the projection onto the loop closure keeps theta1, zeta1
    # and theta3, so this holds to round-off (1e-15 on O(1) terms; 1e-12 asked).
    theta1, zeta1, _, _, theta3 = load_scenarios()["9"].initial_q
    p = load_manipulator()
    start = np.array(
        [
            zeta1 * np.cos(theta1) + p.c * np.cos(theta3 + p.alpha),
            zeta1 * np.sin(theta1) + p.c * np.sin(theta3 + p.alpha),
            theta3,
        ]
    )
    desired = np.array([0.8, 0.916, np.radians(320.0)])  # the path's first pose
    np.testing.assert_allclose(series.error[0], desired - start, rtol=0, atol=1e-12)
    # ... which is the note's "about 50 mm, 16 mm, 2 deg" to its rounding (half a unit).
    np.testing.assert_allclose(
        series.error[0] * [1e3, 1e3, np.degrees(1.0)], [50, 16, 2], rtol=0, atol=0.5
    )


def test_desired_motion_starts_at_the_printed_pose() -> None:
    motion = load_scenarios()["1"].motion(load_manipulator())
    x, xd, _, _ = motion.evaluate(0.0)
    np.testing.assert_allclose(x, [0.8, 0.916, np.radians(320.0)])
    np.testing.assert_allclose(xd, 0.0)


def test_unknown_sampling_is_rejected() -> None:
    with pytest.raises(ValueError, match="sampling='fast'"):
        simulate(load_scenarios()["1"], load_manipulator(), "fast")


# ---------------------------------------------------------------------------
# Paths of our own (issue 14)
# ---------------------------------------------------------------------------

CROSSING_SCENARIOS = {"arc-two-crossings": 2, "waypoints-rotating": 1}


@pytest.mark.parametrize("sampling", SAMPLINGS)
@pytest.mark.parametrize("sid", list(CROSSING_SCENARIOS))
def test_new_crossings_are_passed_with_bounded_efforts_and_tight_tracking(
    sid: str, sampling: str
) -> None:
    """The issue's bounds: peak |effort| < 300 N.m / N, |e| < 5 mm, 0.1 deg from t = 0.3 s on."""
    scenario = load_scenarios()[sid]
    plan = scenario.plan(scenario.controller_model(load_manipulator()))
    m = compute_metrics(run(sid, sampling), [c.t for c in plan.crossings])
    assert max(abs(v) for v in m["max_effort"]) < 300.0, m["max_effort"]
    x_mm, y_mm, theta_deg = m["max_abs_error_after_0_3s"]
    assert x_mm < 5.0 and y_mm < 5.0 and theta_deg < 0.1, m["max_abs_error_after_0_3s"]
    # The modified law ran at every crossing, and the platform passed close by each: the
    # 1 ms samples straddle the singular instant, theta3 - theta2 moving ~0.1 deg per ms.
    assert len(m["t_onset_per_crossing"]) == CROSSING_SCENARIOS[sid]
    assert all(t is not None for t in m["t_onset_per_crossing"] + m["t_exit_per_crossing"])
    for crossing, t, distance in zip(
        plan.crossings, m["t_singular_per_crossing"], m["min_distance_deg_per_crossing"]
    ):
        assert abs(t - crossing.t) <= 0.002 and distance < 0.1


@pytest.mark.parametrize("sid", list(CROSSING_SCENARIOS))
def test_the_same_paths_with_the_cubic_law_and_no_switching_blow_up_at_a_crossing(sid: str) -> None:
    """The singularity is real there: the regular law on the inconsistent cubic exceeds 2000."""
    base = load_scenarios()[sid]
    cubic = replace(
        base,
        trajectory="cubic",
        crossings=(),
        controller=base.controller.with_changes(switching=False),
    )
    plant = load_manipulator()
    series = simulate(cubic, plant, "zoh")
    peak = np.abs(series.efforts).max(axis=1)
    k = int(np.argmax(peak))
    assert peak[k] > 2000.0
    times = [c.t for c in cubic.plan(plant).crossings]
    assert min(abs(series.t[k] - t) for t in times) <= 0.005  # at a crossing of the cubic
    assert peak[series.t < min(times) - 0.05].max() < 300.0  # and bounded before it


def test_a_mechanism_scenario_is_refused_by_the_hand_derived_engine() -> None:
    """The hand path runs no mechanism's scenario: it names the engine that does."""
    scenario = load_scenarios(chosen="fivebar-line")["fivebar-line"]
    with pytest.raises(ValueError, match="scenario fivebar-line runs a mechanism through the"):
        simulate_batch([scenario], load_manipulator(), "zoh")
