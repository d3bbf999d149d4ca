"""Tests of rpr_plant.geometry against the model's kinematics and analytic cases.

References: the model's loop closure (Eqs. 4.1-4.2) and task equations
(4.5)-(4.7) (rpr_plant.model), its inverse kinematics and singularity measure
for the locus, and plain trigonometry for the segments.  Tolerances: the
compared quantities are O(1) m or rad built by a handful of floating-point
operations on both sides, so they agree to a few ulp; 1e-12 leaves margin for
round-off and still catches any wrong term (those are >= 1e-3 here).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from support import PARAM_SETS, consistent_states

from rpr_plant.geometry import (
    CYLINDER_LENGTH,
    mechanism_points,
    platform_polygon_at_pose,
    singularity_locus,
)
from rpr_plant.model import (
    ManipulatorParams,
    inverse_kinematics,
    loop_closure,
    platform_pose,
    singularity_distance,
)

TOL = 1e-12


def random_q(n: int, seed: int) -> np.ndarray:
    """Joint values off the loop closure too: the points must follow q, closed or not."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(-3.0 * math.pi, 3.0 * math.pi, (n, 5))
    q[:, [1, 3]] = rng.uniform(0.3, 1.6, (n, 2))
    return q


def polar(angle: np.ndarray) -> np.ndarray:
    return np.stack((np.cos(angle), np.sin(angle)), axis=-1)


@pytest.mark.parametrize("p", PARAM_SETS)
def test_points_follow_the_model_kinematics(p: ManipulatorParams) -> None:
    q = random_q(200, seed=1)
    m = mechanism_points(p, q)
    assert m.A.shape == m.B.shape == m.C.shape == m.D.shape == m.P.shape == (200, 2)
    np.testing.assert_array_equal(m.A, 0.0)
    np.testing.assert_array_equal(m.C, np.broadcast_to([p.a, 0.0], (200, 2)))
    # P is the model's own task equations, bit for bit.
    np.testing.assert_array_equal(m.P, platform_pose(p, q)[:, 0:2])
    # The loop closure phi of Eqs. (4.1)-(4.2) is B + b e^{j theta3} - D.
    np.testing.assert_allclose(m.B + p.b * polar(q[:, 4]) - m.D, loop_closure(p, q), atol=TOL)
    # B is leg 1's tip, and P is c from B at theta3 + alpha (Eqs. 4.5-4.6).
    np.testing.assert_allclose(m.B, q[:, 1, None] * polar(q[:, 0]), atol=TOL)
    np.testing.assert_allclose(m.P - m.B, p.c * polar(q[:, 4] + p.alpha), atol=TOL)
    np.testing.assert_array_equal(m.platform, np.stack((m.B, m.D, m.P), axis=1))


def test_segments_are_the_legs_barrels_and_rods() -> None:
    p = ManipulatorParams()
    q = random_q(100, seed=2)
    m = mechanism_points(p, q)
    for cylinder, piston, base, tip, theta in (
        (m.cylinder1, m.piston1, m.A, m.B, q[:, 0]),
        (m.cylinder2, m.piston2, m.C, m.D, q[:, 2]),
    ):
        assert cylinder.shape == piston.shape == (100, 2, 2)
        np.testing.assert_array_equal(cylinder[:, 0], base)
        np.testing.assert_array_equal(piston[:, 1], tip)
        for segment in (cylinder, piston):
            along = segment[:, 1] - segment[:, 0]
            np.testing.assert_allclose(along, CYLINDER_LENGTH * polar(theta), atol=TOL)
    shorter = mechanism_points(p, q, cylinder_length=0.3)
    np.testing.assert_allclose(
        np.linalg.norm(shorter.piston2[:, 1] - shorter.piston2[:, 0], axis=-1), 0.3, atol=TOL
    )


@pytest.mark.parametrize("p", PARAM_SETS)
def test_a_series_is_one_call(p: ManipulatorParams) -> None:
    q = random_q(7, seed=3).reshape(7, 1, 5)
    batch = mechanism_points(p, q)
    assert batch.platform.shape == (7, 1, 3, 2)
    for k in range(7):
        single = mechanism_points(p, q[k, 0])
        assert single.piston1.shape == (2, 2)
        np.testing.assert_allclose(single.platform, batch.platform[k, 0], atol=TOL)
        np.testing.assert_allclose(single.cylinder2, batch.cylinder2[k, 0], atol=TOL)


@pytest.mark.parametrize("p", PARAM_SETS)
def test_platform_at_a_pose_is_the_platform_of_the_joints(p: ManipulatorParams) -> None:
    states = consistent_states(p, 50, seed=4)
    q = np.array([s[0] for s in states])
    np.testing.assert_allclose(
        platform_polygon_at_pose(p, platform_pose(p, q)),
        mechanism_points(p, q).platform,
        atol=TOL,
    )


@pytest.mark.parametrize("p", PARAM_SETS)
def test_singularity_locus_is_singular_and_only_it(p: ManipulatorParams) -> None:
    rng = np.random.default_rng(5)
    theta3 = rng.uniform(-2.0 * math.pi, 2.0 * math.pi, 40)
    point, direction = singularity_locus(p, theta3)
    assert point.shape == direction.shape == (40, 2)
    np.testing.assert_allclose(np.linalg.norm(direction, axis=-1), 1.0, atol=TOL)
    # s: the signed distance of D from C along the line, both signs (theta2 = theta3 or + pi).
    s = rng.choice([-1.0, 1.0], 40) * rng.uniform(0.2, 2.0, 40)
    on_line = point + s[:, None] * direction
    q, _ = inverse_kinematics(p, np.column_stack((on_line, theta3)))
    assert np.all(np.abs(q[:, 1]) > 0.05), "the samples must avoid leg 1's kinematic singularity"
    np.testing.assert_allclose(singularity_distance(q), 0.0, atol=TOL)
    # Off the line by delta (normal to it), D leaves it by delta too: the angle
    # between leg 2 and BD is then atan(|delta| / |s|).
    delta = rng.uniform(-0.05, 0.05, 40)
    normal = np.column_stack((-direction[:, 1], direction[:, 0]))
    q_off, _ = inverse_kinematics(p, np.column_stack((on_line + delta[:, None] * normal, theta3)))
    np.testing.assert_allclose(
        singularity_distance(q_off), np.arctan(np.abs(delta) / np.abs(s)), atol=TOL
    )


def test_singularity_locus_batch_and_single_agree() -> None:
    p = ManipulatorParams()
    theta3 = np.array([0.1, 5.5501])
    point, direction = singularity_locus(p, theta3)
    for k in range(2):
        single_point, single_direction = singularity_locus(p, float(theta3[k]))
        assert single_point.shape == (2,)
        np.testing.assert_allclose(single_point, point[k], atol=TOL)
        np.testing.assert_allclose(single_direction, direction[k], atol=TOL)
