"""Tests of rpr_control.trajectory: time laws, desired motions, and the thesis' consistent case.

Numbers are those of Özdemir (2008), Section 4.6, and thesis-notes items 3
and 6 (the printed a_P(T_d) = 10.5922 m/s^2 does not satisfy (4.107) under
the printed model; the planner computes its own).  The consistent motion
comes from :func:`rpr_control.planner.plan_motion`; its one-crossing law is
the sextic of Eqs. (4.225)-(4.234).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rpr_control.paths import ArcPath, LinePath, LinePathBatch, PathBatch, WaypointPath
from rpr_control.planner import AUTO, law_crossings, plan_motion, polynomial_time_law
from rpr_control.trajectory import (
    THESIS_CONSISTENT_ACCELERATION,
    THESIS_SEXTIC,
    DesiredMotion,
    PiecewisePolynomialTimeLaw,
    PolynomialTimeLaw,
    TimeLawBatch,
    cubic_time_law,
)
from rpr_plant.model import (
    ManipulatorParams,
    consistency_residual,
    inverse_kinematics,
    joint_accelerations,
    singularity_distance,
)

P = ManipulatorParams()
PATH = LinePath()
UNIT = np.array([math.cos(math.radians(200.0)), math.sin(math.radians(200.0)), 0.0])
"""The thesis line's direction in pose space [cos 200 deg, sin 200 deg, 0]."""
D = math.radians
ARC = ArcPath((0.60, 0.69), 0.30, D(50.0), D(300.0), D(300.0))
WAYPOINTS = WaypointPath(((0.80, 0.92, D(320.0)), (0.35, 0.92, D(307.0)), (-0.04, 0.69, D(293.0))))


@pytest.fixture(scope="module")
def plan():
    return plan_motion(P, PATH, "consistent", 1.0, ((0.62, 1.7),))


@pytest.fixture(scope="module")
def singular(plan):
    return plan.crossings[0]


# ---------------------------------------------------------------------------
# The singular point and the consistent sextic
# ---------------------------------------------------------------------------


def test_singular_point_matches_section_4_6(singular):
    assert round(singular.s, 4) == 0.6618
    assert singular.t == 0.62
    # Printed to 4 decimals: abs 5e-5 is half a unit of the last printed digit.
    np.testing.assert_allclose(
        singular.q, [1.5404, 0.8186, 2.4435, 0.8729, 5.5851], rtol=0, atol=5e-5
    )
    np.testing.assert_allclose(
        singular.qd, [1.9290, -0.6298, 1.6866, 0.8500, 0.0], rtol=0, atol=5e-5
    )
    # theta2 = theta3 - pi exactly (sigma = -1), to the bisection's resolution.
    assert singularity_distance(singular.q) < 1e-12
    assert math.cos(singular.q[4] - singular.q[2]) < 0.0


def test_consistency_residual_vanishes_at_planned_acceleration(singular):
    r = consistency_residual(P, singular.q, singular.qd, singular.qdd)
    # 1e-9 N.m: the residual is affine in a_P and is solved exactly; its terms
    # are O(1..10) N.m, so round-off is ~1e-14.
    assert abs(r) < 1e-9, r
    # qdd is the platform acceleration a_P along the path, through (4.12).
    np.testing.assert_allclose(
        singular.qdd,
        joint_accelerations(P, singular.q, singular.qd, singular.a * UNIT),
        rtol=0,
        atol=1e-12,
    )
    assert singular.a == singular.a_required and singular.consistent
    # The printed acceleration leaves a clear residual (thesis-notes item 3).
    printed = joint_accelerations(P, singular.q, singular.qd, THESIS_CONSISTENT_ACCELERATION * UNIT)
    assert abs(consistency_residual(P, singular.q, singular.qd, printed)) > 1e-3


def test_computed_acceleration_differs_from_printed_by_1_to_2_percent(singular):
    dev = singular.a / THESIS_CONSISTENT_ACCELERATION - 1.0
    print(f"a_P(T_d) = {singular.a:.6f} m/s^2 (printed 10.5922; deviation {100 * dev:+.3f} %)")
    assert 0.01 < abs(dev) < 0.02


def test_printed_qdd_follows_from_printed_acceleration(singular):
    qdd = joint_accelerations(P, singular.q, singular.qd, 10.5922 * UNIT)
    # 5e-4: the printed values have 4 decimals and come from the 4-decimal q, qd.
    np.testing.assert_allclose(qdd, [14.9871, -0.8778, 7.2240, 7.7792, 0.0], rtol=0, atol=5e-4)


def test_sextic_with_printed_acceleration_reproduces_4_235(singular):
    law = polynomial_time_law(1.5, 1.0, [(0.62, singular.s, 1.7, 10.5922)])
    assert law.coefficients[:2] == (0.0, 0.0)
    np.testing.assert_allclose(law.coefficients[2:], THESIS_SEXTIC, rtol=0, atol=1e-3)


def test_consistent_sextic_meets_its_conditions(plan, singular):
    law = plan.law
    assert plan.kind == "polynomial" and len(law.coefficients) == 7
    np.testing.assert_allclose(law.evaluate(0.0)[:2], [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(law.evaluate(1.0)[:2], [1.5, 0.0], atol=1e-10)
    np.testing.assert_allclose(law.evaluate(0.62)[:3], [singular.s, 1.7, singular.a], atol=1e-10)


def test_cubic_reaches_singular_distance_at_0_461(singular):
    law = cubic_time_law(1.5, 1.0)
    lo, hi = 0.0, 1.0
    while hi - lo > 1e-12:  # s(t) is increasing on [0, T]
        mid = 0.5 * (lo + hi)
        if law.evaluate(mid)[0] < singular.s:
            lo = mid
        else:
            hi = mid
    assert round(lo, 3) == 0.461
    # What the planner reports of the cubic there: the same time, the law's own speed and
    # acceleration, (4.107) badly violated.
    (crossing,) = law_crossings(P, PATH, law)
    assert crossing.t == pytest.approx(lo, abs=1e-12) and crossing.s == singular.s
    np.testing.assert_allclose(law.evaluate(crossing.t)[1:3], [crossing.v, crossing.a], atol=1e-12)
    assert crossing.residual > 0.5 and not crossing.consistent
    assert crossing.a_required == pytest.approx(10.67, abs=0.01)


# ---------------------------------------------------------------------------
# Time laws
# ---------------------------------------------------------------------------


def _laws(plan):
    return {
        "cubic": cubic_time_law(1.5, 1.0),
        "consistent": plan.law,
        "thesis_sextic": PolynomialTimeLaw((0.0, 0.0, *THESIS_SEXTIC), 1.0),
        "local": plan_motion(P, ARC, "consistent", 1.0, AUTO).law,
    }


@pytest.mark.parametrize("name", ["cubic", "consistent", "thesis_sextic", "local"])
def test_time_law_derivatives_match_finite_differences(plan, name):
    law = _laws(plan)[name]
    h = 1e-4 if name == "local" else 1e-3
    for t in np.linspace(0.05, 0.95, 10):
        v = law.evaluate(t)
        for order in range(3):
            f = [law.evaluate(t + k * h)[order] for k in (-2, -1, 1, 2)]
            fd = (f[0] - 8 * f[1] + 8 * f[2] - f[3]) / (12 * h)  # 4th-order central difference
            # truncation h^4 |s^(order+5)| / 30 <= 1e-12 * 2e4 / 30 ~ 1e-9 for the
            # sextic (exact for the cubic); the local law's bumps (half-width 0.17 s,
            # |s^(7)| up to ~1e9) need h = 1e-4 for the same; round-off ~1e-16 * O(100) / h.
            assert fd == pytest.approx(v[order + 1], rel=0, abs=1e-7), (t, order)


@pytest.mark.parametrize("name", ["cubic", "consistent", "local"])
def test_time_law_boundary_conditions_and_hold(plan, name):
    law = _laws(plan)[name]
    length = ARC.length if name == "local" else 1.5
    s0 = law.evaluate(0.0)
    sT = law.evaluate(1.0)
    assert s0[0] == 0.0 and s0[1] == 0.0
    assert sT[0] == pytest.approx(length, abs=1e-10)
    assert sT[1] == pytest.approx(0.0, abs=1e-10)
    for t in (1.0 + 1e-9, 1.2, 5.0):
        after = law.evaluate(t)
        assert after[0] == pytest.approx(length, abs=1e-10)
        np.testing.assert_array_equal(after[1:], [0.0, 0.0, 0.0])


def test_cubic_coefficients():
    law = cubic_time_law(1.5, 1.0)
    assert law.coefficients == (0.0, 0.0, 4.5, -3.0)
    assert law.evaluate(0.5)[0] == pytest.approx(0.75)  # symmetric: half way at T/2


def test_time_law_batch_evaluates_as_its_laws(plan):
    laws = list(_laws(plan).values())
    batch = TimeLawBatch(laws)
    assert len(batch) == 4 and batch.duration == 1.0
    assert isinstance(laws[3], PiecewisePolynomialTimeLaw)
    for t in (-0.1, 0.0, 0.31, 0.62, 1.0, 1.2):
        got = batch.evaluate(t)
        for i, law in enumerate(laws):
            # the polynomials in one (4, 7) product, the cubic padded with zeros
            np.testing.assert_allclose(got[i], law.evaluate(t), rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="different durations"):
        TimeLawBatch([laws[0], cubic_time_law(1.5, 2.0)])


# ---------------------------------------------------------------------------
# DesiredMotion and plan_motion
# ---------------------------------------------------------------------------


def test_desired_motion_moves_along_200_deg_line_at_constant_theta3():
    motion = plan_motion(P, PATH, "cubic", 1.0).motion
    for t in np.linspace(0.0, 1.3, 14):
        x, xd, xdd, xddd = motion.evaluate(t)
        s = motion.law.evaluate(t)
        np.testing.assert_allclose(x[:2], np.array([0.800, 0.916]) + s[0] * UNIT[:2], atol=1e-14)
        assert x[2] == pytest.approx(math.radians(320.0), abs=1e-15)
        for k, v in enumerate((xd, xdd, xddd), start=1):
            np.testing.assert_allclose(v[:2], s[k] * UNIT[:2], rtol=0, atol=1e-13)
            assert v[2] == 0.0
    x_end = motion.evaluate(1.0)[0]
    np.testing.assert_allclose(x_end[:2], np.array([0.800, 0.916]) + 1.5 * UNIT[:2], atol=1e-12)


def test_desired_motion_custom_path_and_law():
    path = LinePath(x0=0.1, y0=0.2, direction=0.5, length=0.3, theta3=1.0)
    law = PolynomialTimeLaw((0.0, 1.0), 0.3)  # s = t, constant speed
    x, xd, xdd, _ = DesiredMotion(path, law).evaluate(0.1)
    np.testing.assert_allclose(
        x, [0.1 + 0.1 * math.cos(0.5), 0.2 + 0.1 * math.sin(0.5), 1.0], atol=1e-15
    )
    np.testing.assert_allclose(xd, [math.cos(0.5), math.sin(0.5), 0.0], atol=1e-15)
    np.testing.assert_array_equal(xdd, np.zeros(3))


def test_desired_motion_on_an_arc_is_the_circle_in_time():
    # s = t on the arc: P at angle start + t / R, speed 1, centripetal acceleration 1 / R.
    law = PolynomialTimeLaw((0.0, 1.0), 1.0)
    x, xd, xdd, xddd = DesiredMotion(ARC, law).evaluate(0.4)
    phi = ARC.start + 0.4 / ARC.radius
    radial = np.array([math.cos(phi), math.sin(phi)])
    np.testing.assert_allclose(x[:2], np.array(ARC.center) + ARC.radius * radial, atol=1e-15)
    np.testing.assert_allclose(xd[:2], [-radial[1], radial[0]], atol=1e-15)
    np.testing.assert_allclose(xdd[:2], -radial / ARC.radius, atol=1e-14)
    np.testing.assert_allclose(xddd[:2], -np.array([-radial[1], radial[0]]) / 0.09, atol=1e-13)
    assert x[2] == ARC.theta3 and xd[2] == xdd[2] == xddd[2] == 0.0


def test_plan_motion_time_laws():
    assert plan_motion(P, PATH, "cubic", 1.0).law == cubic_time_law(1.5, 1.0)
    assert plan_motion(P, PATH, "thesis_sextic", 1.0).law.coefficients == (
        0.0,
        0.0,
        *THESIS_SEXTIC,
    )
    # Lists of pairs are taken as tuples: the same cached plan.
    assert plan_motion(P, PATH, "consistent", 1.0, [[0.62, 1.7]]) is plan_motion(
        P, PATH, "consistent", 1.0, ((0.62, 1.7),)
    )


@pytest.mark.parametrize(
    ("path", "trajectory", "message"),
    [
        (PATH, "quintic", "trajectory='quintic' is not one of consistent"),
        # The printed sextic ends at s = 1.5 m: it belongs to the thesis' line.
        (ARC, "thesis_sextic", "does not fit the path: the time law ends at s = 1.5 m"),
    ],
)
def test_plan_motion_rejects_what_does_not_fit(path, trajectory, message):
    with pytest.raises(ValueError, match=None) as error:
        plan_motion(P, path, trajectory, 1.0)
    assert message in str(error.value)


@pytest.mark.parametrize("t_d", [0.0, 1.0, -0.1, 1.5])
def test_consistent_plan_rejects_t_d_outside_duration(t_d):
    with pytest.raises(ValueError, match=r"t=.* s must lie in \(0, 1\.0\) s"):
        plan_motion(P, PATH, "consistent", 1.0, ((t_d, 1.7),))


def test_a_path_that_misses_the_singularity_gets_the_cubic():
    short = LinePath(length=0.3)  # stops well before L_d = 0.66 m
    # Check the path really stays away: sin(theta3 - theta2) keeps its sign
    # and the distance stays above 20 deg everywhere on a fine grid.
    values = []
    for s in np.linspace(0.0, short.length, 601):
        q, _ = inverse_kinematics(P, short.pose(s))
        values.append(math.sin(q[4] - q[2]))
        assert singularity_distance(q) > math.radians(20.0)
    assert max(values) < 0.0
    plan = plan_motion(P, short, "consistent", 1.0, ())
    assert plan.crossings == () and plan.kind == "polynomial" and plan.consistent
    # The degree-3 polynomial through rest at both ends: the cubic (solved, so to round-off).
    np.testing.assert_allclose(
        plan.law.coefficients, cubic_time_law(0.3, 1.0).coefficients, rtol=1e-14, atol=0
    )


# ---------------------------------------------------------------------------
# N motions side by side (the batched offline engine)
# ---------------------------------------------------------------------------


def test_stacked_motions_evaluate_as_their_runs(plan):
    other = LinePath(x0=0.7, y0=0.95, direction=math.radians(190.0), theta3=5.5)
    motions = [
        plan.motion,
        plan_motion(P, PATH, "cubic", 1.0).motion,  # 4 coefficients: padded to the sextic's 7
        plan_motion(P, other, "thesis_sextic", 1.0).motion,
        plan_motion(P, ARC, "consistent", 1.0).motion,  # a piecewise law
        plan_motion(P, WAYPOINTS, "consistent", 1.0).motion,
        plan_motion(P, ARC, "cubic", 1.0).motion,  # the arc again: one evaluation for both
    ]
    batch = DesiredMotion.stack(motions)
    assert isinstance(batch.path, PathBatch) and len(batch.path) == 6
    assert isinstance(batch.law, TimeLawBatch) and len(batch.law) == 6
    for t in (-0.1, 0.0, 0.31, 0.62, 1.0, 1.2):
        got = batch.evaluate(t)
        for i, motion in enumerate(motions):
            for g, want in zip(got, motion.evaluate(t)):
                # the same evaluations, the polynomials with padded (zero) terms in one product
                np.testing.assert_allclose(g[i], want, rtol=0, atol=1e-12, err_msg=f"t={t}, {i}")
    with pytest.raises(ValueError, match="different durations"):
        DesiredMotion.stack([motions[0], plan_motion(P, PATH, "cubic", 2.0).motion])
    with pytest.raises(ValueError, match="one Path or more"):
        DesiredMotion.stack([])


def test_line_batch_is_read_only_and_validated():
    batch = LinePath.stack([PATH, LinePath(length=0.5)])
    np.testing.assert_array_equal(batch.length, [1.5, 0.5])
    with pytest.raises(ValueError, match="read-only"):
        batch.length[0] = 2.0
    fields = {f: np.array([getattr(PATH, f)] * 2) for f in ("x0", "y0", "direction", "theta3")}
    with pytest.raises(ValueError, match=r"length=0\.0 m of run 1 must be > 0"):
        LinePathBatch(**fields, length=np.array([1.0, 0.0]))
    with pytest.raises(ValueError, match=r"length has shape \(3,\)"):
        LinePathBatch(**fields, length=np.ones(3))
    with pytest.raises(ValueError, match="one LinePath or more"):
        LinePath.stack([])
