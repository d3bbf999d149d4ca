"""Tests of rpr_control.trajectory: the deployment motion and the consistent planner.

Numbers are those of Özdemir (2008), Section 4.6, and thesis-notes items 3
and 6 (the printed a_P(T_d) = 10.5922 m/s^2 does not satisfy (4.107) under
the printed model; the planner computes its own).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rpr_control.trajectory import (
    THESIS_CONSISTENT_ACCELERATION,
    THESIS_SEXTIC,
    DesiredMotion,
    PolynomialTimeLaw,
    StraightLinePath,
    StraightLinePathBatch,
    cubic_time_law,
    deployment_motion,
    find_singular_distance,
    plan_consistent,
    sextic_time_law,
)
from rpr_plant.model import (
    ManipulatorParams,
    consistency_residual,
    inverse_kinematics,
    joint_accelerations,
    singularity_distance,
)

P = ManipulatorParams()
PATH = StraightLinePath()


@pytest.fixture(scope="module")
def singular():
    return plan_consistent(P, PATH, 1.0, 0.62, 1.7)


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
        joint_accelerations(P, singular.q, singular.qd, singular.a_P * PATH.unit()),
        rtol=0,
        atol=1e-12,
    )
    # The printed acceleration leaves a clear residual (thesis-notes item 3).
    printed = joint_accelerations(
        P, singular.q, singular.qd, THESIS_CONSISTENT_ACCELERATION * PATH.unit()
    )
    assert abs(consistency_residual(P, singular.q, singular.qd, printed)) > 1e-3


def test_computed_acceleration_differs_from_printed_by_1_to_2_percent(singular):
    dev = singular.a_P / THESIS_CONSISTENT_ACCELERATION - 1.0
    print(f"a_P(T_d) = {singular.a_P:.6f} m/s^2 (printed 10.5922; deviation {100 * dev:+.3f} %)")
    assert 0.01 < abs(dev) < 0.02


def test_printed_qdd_follows_from_printed_acceleration(singular):
    qdd = joint_accelerations(P, singular.q, singular.qd, 10.5922 * PATH.unit())
    # 5e-4: the printed values have 4 decimals and come from the 4-decimal q, qd.
    np.testing.assert_allclose(qdd, [14.9871, -0.8778, 7.2240, 7.7792, 0.0], rtol=0, atol=5e-4)


def test_sextic_with_printed_acceleration_reproduces_4_235(singular):
    law = sextic_time_law(1.5, 1.0, 0.62, singular.s, 1.7, 10.5922)
    assert law.coefficients[:2] == (0.0, 0.0)
    np.testing.assert_allclose(law.coefficients[2:], THESIS_SEXTIC, rtol=0, atol=1e-3)


def test_consistent_sextic_meets_its_conditions(singular):
    law = PolynomialTimeLaw((0.0, 0.0, *singular.coefficients), 1.0)
    np.testing.assert_allclose(law.evaluate(0.0)[:2], [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(law.evaluate(1.0)[:2], [1.5, 0.0], atol=1e-10)
    np.testing.assert_allclose(law.evaluate(0.62)[:3], [singular.s, 1.7, singular.a_P], atol=1e-10)
    # deployment_motion("consistent") uses exactly this law.
    motion = deployment_motion(P, "consistent")
    assert motion.law.coefficients == law.coefficients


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


# ---------------------------------------------------------------------------
# PolynomialTimeLaw
# ---------------------------------------------------------------------------


def _laws(singular):
    return {
        "cubic": cubic_time_law(1.5, 1.0),
        "consistent": PolynomialTimeLaw((0.0, 0.0, *singular.coefficients), 1.0),
        "thesis_sextic": PolynomialTimeLaw((0.0, 0.0, *THESIS_SEXTIC), 1.0),
    }


@pytest.mark.parametrize("name", ["cubic", "consistent", "thesis_sextic"])
def test_time_law_derivatives_match_finite_differences(singular, name):
    law = _laws(singular)[name]
    h = 1e-3
    for t in np.linspace(0.05, 0.95, 10):
        v = law.evaluate(t)
        for order in range(3):
            f = [law.evaluate(t + k * h)[order] for k in (-2, -1, 1, 2)]
            fd = (f[0] - 8 * f[1] + 8 * f[2] - f[3]) / (12 * h)  # 4th-order central difference
            # truncation h^4 |s^(order+5)| / 30 <= 1e-12 * 2e4 / 30 ~ 1e-9 for the
            # sextic (exact for the cubic); round-off ~ 1e-16 * O(100) / h ~ 1e-11.
            assert fd == pytest.approx(v[order + 1], rel=0, abs=1e-7), (t, order)


@pytest.mark.parametrize("name", ["cubic", "consistent"])
def test_time_law_boundary_conditions_and_hold(singular, name):
    law = _laws(singular)[name]
    s0 = law.evaluate(0.0)
    sT = law.evaluate(1.0)
    assert s0[0] == 0.0 and s0[1] == 0.0
    assert sT[0] == pytest.approx(1.5, abs=1e-10)
    assert sT[1] == pytest.approx(0.0, abs=1e-10)
    for t in (1.0 + 1e-9, 1.2, 5.0):
        after = law.evaluate(t)
        assert after[0] == pytest.approx(1.5, abs=1e-10)
        np.testing.assert_array_equal(after[1:], [0.0, 0.0, 0.0])


def test_cubic_coefficients():
    law = cubic_time_law(1.5, 1.0)
    assert law.coefficients == (0.0, 0.0, 4.5, -3.0)
    assert law.evaluate(0.5)[0] == pytest.approx(0.75)  # symmetric: half way at T/2


# ---------------------------------------------------------------------------
# DesiredMotion and deployment_motion
# ---------------------------------------------------------------------------


def test_desired_motion_moves_along_200_deg_line_at_constant_theta3():
    motion = deployment_motion(P, "cubic")
    u = np.array([math.cos(math.radians(200.0)), math.sin(math.radians(200.0))])
    for t in np.linspace(0.0, 1.3, 14):
        x, xd, xdd, xddd = motion.evaluate(t)
        s = motion.law.evaluate(t)
        np.testing.assert_allclose(x[:2], np.array([0.800, 0.916]) + s[0] * u, rtol=0, atol=1e-14)
        assert x[2] == pytest.approx(math.radians(320.0), abs=1e-15)
        for k, v in enumerate((xd, xdd, xddd), start=1):
            np.testing.assert_allclose(v[:2], s[k] * u, rtol=0, atol=1e-13)
            assert v[2] == 0.0
    x_end = motion.evaluate(1.0)[0]
    np.testing.assert_allclose(x_end[:2], np.array([0.800, 0.916]) + 1.5 * u, atol=1e-12)


def test_desired_motion_custom_path_and_law():
    path = StraightLinePath(x0=0.1, y0=0.2, direction=0.5, length=0.3, theta3=1.0)
    law = PolynomialTimeLaw((0.0, 1.0), 0.3)  # s = t, constant speed
    x, xd, xdd, _ = DesiredMotion(path, law).evaluate(0.1)
    np.testing.assert_allclose(
        x, [0.1 + 0.1 * math.cos(0.5), 0.2 + 0.1 * math.sin(0.5), 1.0], atol=1e-15
    )
    np.testing.assert_allclose(xd, [math.cos(0.5), math.sin(0.5), 0.0], atol=1e-15)
    np.testing.assert_array_equal(xdd, np.zeros(3))


def test_deployment_motion_time_laws():
    assert deployment_motion(P, "cubic").law == cubic_time_law(1.5, 1.0)
    assert deployment_motion(P, "thesis_sextic").law.coefficients == (0.0, 0.0, *THESIS_SEXTIC)


def test_deployment_motion_rejects_unknown_time_law():
    with pytest.raises(ValueError, match="'quintic'"):
        deployment_motion(P, "quintic")


@pytest.mark.parametrize("t_d", [0.0, 1.0, -0.1, 1.5])
def test_plan_consistent_rejects_t_d_outside_duration(t_d):
    with pytest.raises(ValueError, match="t_d"):
        plan_consistent(P, PATH, 1.0, t_d, 1.7)


def test_path_rejects_non_positive_length():
    with pytest.raises(ValueError, match="length"):
        StraightLinePath(length=0.0)


def test_find_singular_distance_default_path(singular):
    assert find_singular_distance(P, PATH) == singular.s


def test_find_singular_distance_raises_when_path_misses_singularity():
    short = StraightLinePath(length=0.3)  # stops well before L_d = 0.66 m
    # Check the path really stays away: sin(theta3 - theta2) keeps its sign
    # and the distance stays above 20 deg everywhere on a fine grid.
    values = []
    for s in np.linspace(0.0, short.length, 601):
        q, _ = inverse_kinematics(P, short.pose(s))
        values.append(math.sin(q[4] - q[2]))
        assert singularity_distance(q) > math.radians(20.0)
    assert max(values) < 0.0
    with pytest.raises(ValueError, match="singularity"):
        find_singular_distance(P, short)


# ---------------------------------------------------------------------------
# N motions side by side (the batched offline engine)
# ---------------------------------------------------------------------------


def test_stacked_motions_evaluate_as_their_runs():
    other = StraightLinePath(x0=0.7, y0=0.95, direction=math.radians(190.0), theta3=5.5)
    motions = [
        deployment_motion(P, "consistent"),
        deployment_motion(P, "cubic"),  # 4 coefficients: padded to the sextic's 7
        deployment_motion(P, "thesis_sextic", other),
    ]
    batch = DesiredMotion.stack(motions)
    assert isinstance(batch.path, StraightLinePathBatch) and len(batch.path) == 3
    np.testing.assert_array_equal(batch.path.x0, [PATH.x0, PATH.x0, other.x0])
    for t in (-0.1, 0.0, 0.31, 0.62, 1.0, 1.2):
        got = batch.evaluate(t)
        for i, motion in enumerate(motions):
            for g, want in zip(got, motion.evaluate(t)):
                # the same polynomial, evaluated with one more (zero) term for the cubic
                np.testing.assert_allclose(g[i], want, rtol=0, atol=1e-12, err_msg=f"t={t}")
    with pytest.raises(ValueError, match="different durations"):
        DesiredMotion.stack([motions[0], deployment_motion(P, "cubic", duration=2.0)])


def test_path_batch_is_read_only_and_validated():
    batch = StraightLinePath.stack([PATH, StraightLinePath(length=0.5)])
    np.testing.assert_array_equal(batch.length, [1.5, 0.5])
    with pytest.raises(ValueError, match="read-only"):
        batch.length[0] = 2.0
    fields = {f: np.array([getattr(PATH, f)] * 2) for f in ("x0", "y0", "direction", "theta3")}
    with pytest.raises(ValueError, match=r"length=0\.0 m of run 1 must be > 0"):
        StraightLinePathBatch(**fields, length=np.array([1.0, 0.0]))
    with pytest.raises(ValueError, match=r"length has shape \(3,\)"):
        StraightLinePathBatch(**fields, length=np.ones(3))
    with pytest.raises(ValueError, match="one StraightLinePath or more"):
        StraightLinePath.stack([])
