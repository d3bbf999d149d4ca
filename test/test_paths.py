"""Tests of rpr_control.paths: path types, the workspace check and the crossing search.

References are independent of the implementation: closed forms of the arc,
finite differences, the polyline length of the curve (Richardson-
extrapolated), the thesis' singular point (Section 4.6, s = 0.6618 m) and
the drive-singular locus in closed form -- with alpha = 0 and theta3 fixed,
|A| = 0 exactly when P lies on the line through C = (a, 0) of direction
theta3 (leg CD parallel to the platform BD, Eq. 4.104).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from support import DEFAULT, OTHER

from rpr_control.paths import (
    ArcPath,
    LinePath,
    PathBatch,
    WaypointPath,
    check_workspace,
    find_crossings,
    time_derivatives,
)
from rpr_control.trajectory import PolynomialTimeLaw
from rpr_plant.model import inverse_kinematics, singularity_distance

D = math.radians
ARC = ArcPath((0.60, 0.69), 0.30, D(50.0), D(300.0), D(300.0))
ROTATING_ARC = ArcPath((0.80, 0.616), 0.30, D(90.0), D(-180.0), D(320.0), D(330.0))
WAYPOINTS = WaypointPath(
    (
        (0.80, 0.92, D(320.0)),
        (0.35, 0.92, D(307.0)),
        (-0.04, 0.69, D(293.0)),
        (-0.26, 0.30, D(280.0)),
    )
)
PATHS = [
    pytest.param(LinePath(), id="line"),
    pytest.param(ARC, id="arc"),
    pytest.param(ROTATING_ARC, id="rotating-arc"),
    pytest.param(WAYPOINTS, id="waypoints"),
]


def locus(theta3: float) -> tuple[np.ndarray, np.ndarray]:
    """A point of the drive-singular locus of P for a fixed theta3 (alpha = 0) and its normal."""
    return np.array([DEFAULT.a, 0.0]), np.array([-math.sin(theta3), math.cos(theta3)])


# ---------------------------------------------------------------------------
# Path types
# ---------------------------------------------------------------------------


def test_line_pose_is_eq_4_227_and_its_batch_the_same_lines():
    s = np.linspace(0.0, 1.5, 301)
    lines = [LinePath(), LinePath(0.1, -0.2, D(35.0), 0.7, D(10.0))]
    for line in lines:
        unit = np.array([math.cos(line.direction), math.sin(line.direction), 0.0])
        start = np.array([line.x0, line.y0, line.theta3])
        np.testing.assert_allclose(line.pose(s), start + s[:, None] * unit, rtol=0, atol=1e-15)
        d = line.derivatives(s)
        np.testing.assert_array_equal(d[..., 0, :], line.pose(s))
        np.testing.assert_allclose(d[..., 1, :], np.broadcast_to(unit, s.shape + (3,)), atol=1e-16)
        assert not np.any(d[..., 2:, :])
    # Side by side (s of shape (..., N)): each row is its line's.
    batch = LinePath.stack(lines)
    both = np.stack((s, s[::-1]), axis=-1)
    got = batch.derivatives(both)
    for i, line in enumerate(lines):
        np.testing.assert_allclose(got[:, i], line.derivatives(both[:, i]), rtol=0, atol=1e-15)


def test_path_batch_evaluates_each_path_at_its_own_s():
    paths = [LinePath(), ARC, WAYPOINTS, LinePath(length=0.5), ARC]
    batch = PathBatch(paths)
    assert len(batch) == 5
    s = np.array([[0.1, 0.2, 0.3, 0.4, 0.5], [1.0, 1.1, 1.2, 0.45, 0.0]])
    got = batch.derivatives(s)
    assert got.shape == (2, 5, 4, 3)
    for i, path in enumerate(paths):
        np.testing.assert_allclose(got[:, i], path.derivatives(s[:, i]), rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match="one Path or more"):
        PathBatch([LinePath(), "arc"])


@pytest.mark.parametrize("path", PATHS)
def test_derivatives_match_finite_differences(path):
    # Central differences of order h^2 at h = 1e-4 m, Richardson-extrapolated to h^4:
    # the error left is ~h^4 |x^(7)| plus round-off ~1e-16 / h, well below 1e-7.
    s = np.linspace(0.05, path.length - 0.05, 23)
    h = 1e-4
    for order in range(3):

        def fd(step):
            up, down = path.derivatives(s + step), path.derivatives(s - step)
            return (up[:, order] - down[:, order]) / (2.0 * step)

        estimate = (4.0 * fd(h / 2) - fd(h)) / 3.0
        np.testing.assert_allclose(estimate, path.derivatives(s)[:, order + 1], rtol=0, atol=1e-6)


@pytest.mark.parametrize("path", PATHS)
def test_s_is_the_arc_length_of_p(path):
    d = path.derivatives(np.linspace(0.0, path.length, 401))
    np.testing.assert_allclose(np.hypot(d[:, 1, 0], d[:, 1, 1]), 1.0, rtol=0, atol=1e-12)
    # d/ds |P'|^2 = 2 P'.P'' = 0 for a unit-speed curve.
    np.testing.assert_allclose(np.sum(d[:, 1, :2] * d[:, 2, :2], axis=1), 0.0, atol=1e-10)


def test_arc_closed_forms():
    for arc in (ARC, ROTATING_ARC, ArcPath((0.1, -0.3), 0.7, D(-20.0), D(-75.0), 1.0, -0.5)):
        s = np.linspace(0.0, arc.length, 50)
        sign = math.copysign(1.0, arc.sweep)
        phi = arc.start + sign * s / arc.radius
        z = (arc.center[0] + 1j * arc.center[1]) + arc.radius * np.exp(1j * phi)
        end = arc.theta3 if arc.theta3_end is None else arc.theta3_end
        d = arc.derivatives(s)
        np.testing.assert_allclose(d[:, 0, 0] + 1j * d[:, 0, 1], z, rtol=0, atol=1e-15)
        np.testing.assert_allclose(
            d[:, 0, 2], arc.theta3 + (end - arc.theta3) * s / arc.length, atol=1e-15
        )
        # d/ds e^{j phi} = j sign / R e^{j phi}, and so on.
        rate = 1j * sign / arc.radius
        for order in (1, 2, 3):
            expected = arc.radius * rate**order * np.exp(1j * phi)
            np.testing.assert_allclose(
                d[:, order, 0] + 1j * d[:, order, 1], expected, rtol=0, atol=1e-14
            )
        assert arc.length == pytest.approx(arc.radius * abs(arc.sweep), rel=1e-15)
        np.testing.assert_allclose(d[:, 1, 2], (end - arc.theta3) / arc.length, atol=1e-15)
        assert not np.any(d[:, 2:, 2])
        assert arc.rotation_rate_bound == pytest.approx(abs(end - arc.theta3) / arc.length)


def test_waypoint_curve_passes_through_its_points():
    for point, s in zip(WAYPOINTS.points, WAYPOINTS.waypoint_s):
        np.testing.assert_allclose(WAYPOINTS.pose(s), point, rtol=0, atol=1e-12)
    assert WAYPOINTS.waypoint_s[0] == 0.0
    assert WAYPOINTS.waypoint_s[-1] == WAYPOINTS.length


def test_waypoint_arc_length_against_polyline_quadrature():
    # The polyline through N + 1 points of the curve falls short of its length by
    # ~L kappa^2 h^2 / 24, h = L / N; Richardson over N and 2N removes that term.
    # If s were not the arc length, P(L) would still be the last waypoint and the
    # polyline would measure the true length, not L.
    for path in (WAYPOINTS, WaypointPath(((0.0, 0.0, 0.0), (0.3, 0.5, 1.0), (0.9, 0.1, 0.0)))):

        def polyline(n):
            xy = path.pose(np.linspace(0.0, path.length, n + 1))[:, :2]
            return float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))

        extrapolated = (4.0 * polyline(8000) - polyline(4000)) / 3.0
        assert extrapolated == pytest.approx(path.length, rel=0, abs=1e-10)


def test_waypoint_curve_is_c4_across_its_waypoints():
    # The quintic spline is C4 in u and u(s) is C4, so x''' is continuous at a
    # waypoint: across +-delta it changes by ~2 delta |x''''|, not by a jump.
    delta = 1e-7
    for s in WAYPOINTS.waypoint_s[1:-1]:
        left, right = WAYPOINTS.derivatives(s - delta), WAYPOINTS.derivatives(s + delta)
        np.testing.assert_allclose(left, right, rtol=0, atol=1e-4)


def test_two_waypoints_give_the_straight_segment():
    start, end = (0.8, 0.916, D(320.0)), (0.2, 0.5, D(300.0))
    path = WaypointPath((start, end))
    length = math.hypot(end[0] - start[0], end[1] - start[1])
    direction = math.atan2(end[1] - start[1], end[0] - start[0])
    line = LinePath(start[0], start[1], direction, length, start[2])
    assert path.length == pytest.approx(length, rel=1e-14)
    s = np.linspace(0.0, length, 41)
    d = path.derivatives(s)
    np.testing.assert_allclose(d[:, 0, :2], line.pose(s)[:, :2], rtol=0, atol=1e-14)
    np.testing.assert_allclose(d[:, 0, 2], start[2] + (end[2] - start[2]) * s / length, atol=1e-14)
    np.testing.assert_allclose(d[:, 1, :2], line.derivatives(s)[:, 1, :2], atol=1e-14)
    np.testing.assert_allclose(d[:, 2:], 0.0, atol=1e-12)


def test_waypoint_curve_starts_and_ends_straight():
    # End conditions f'' = 0 in u: zero curvature and no angular acceleration at the ends.
    d = WAYPOINTS.derivatives(np.array([0.0, WAYPOINTS.length]))
    np.testing.assert_allclose(d[:, 2], 0.0, atol=1e-12)


def test_rotation_rate_bound_holds():
    rate = np.abs(WAYPOINTS.derivatives(np.linspace(0.0, WAYPOINTS.length, 4001))[:, 1, 2])
    assert rate.max() <= WAYPOINTS.rotation_rate_bound
    # A bound, but not a loose one (the Taylor bounds over 64 panels per segment).
    assert WAYPOINTS.rotation_rate_bound < 1.1 * rate.max()


def test_time_derivatives_chain_rule():
    # Central differences in t at h = 1e-4 s: error ~h^2 / 6 of the next derivative,
    # ~1e-7 relative here (the jerk of the cubic law over the arc's curvature).
    law = PolynomialTimeLaw((0.0, 0.0, 3.0 * 1.2, -2.0 * 1.2), 1.0)
    h = 1e-4
    for path in (ARC, WAYPOINTS):
        for t in (0.2, 0.5, 0.8):
            jets = [time_derivatives(path, law.evaluate(t + k * h)) for k in (-1, 0, 1)]
            for order in range(3):
                fd = (jets[2][order] - jets[0][order]) / (2.0 * h)
                np.testing.assert_allclose(fd, jets[1][order + 1], rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: LinePath(length=0.0), "line length=0.0 m must be > 0"),
        (lambda: LinePath(x0=math.nan), "line x0=nan m must be a finite number"),
        (lambda: ArcPath((0.0, 0.0), -0.3, 0.0, 1.0, 0.0), "arc radius=-0.3 m must be > 0"),
        (lambda: ArcPath((0.0, 0.0), 0.3, 0.0, 0.0, 0.0), "arc sweep=0.0 rad must be nonzero"),
        (lambda: ArcPath((0.0, 0.0), 0.3, 0.0, 7.0, 0.0), "within [-2 pi, 2 pi]"),
        (lambda: ArcPath((0.0,), 0.3, 0.0, 1.0, 0.0), "arc center=(0.0,) must be two numbers"),
        (lambda: ArcPath((0.0, 0.0), 0.3, 0.0, 1.0, 0.0, "x"), "arc theta3_end='x' rad"),
        (lambda: WaypointPath(((0.0, 0.0, 0.0),)), "must list at least two poses"),
        (lambda: WaypointPath(((0.0, 0.0, 0.0), (1.0, 0.0))), "waypoint 1=(1.0, 0.0) must be"),
        (
            lambda: WaypointPath(((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))),
            "waypoints 0 and 1 are at the same position",
        ),
        (lambda: WaypointPath(((0.0, 0.0, 0.0), (1.0, math.inf, 0.0))), "waypoint 1=inf"),
        # Back and forth along a line: the spline is even about the middle waypoint, so
        # dP/du = 0 there exactly.
        (
            lambda: WaypointPath(((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 0.0))),
            "has a cusp near s = 1.0",
        ),
    ],
)
def test_path_parameters_are_validated(build, message):
    with pytest.raises(ValueError, match=None) as error:
        build()
    assert message in str(error.value)
    assert "\n" not in str(error.value)


# ---------------------------------------------------------------------------
# Workspace
# ---------------------------------------------------------------------------


def leg_lengths(p, path, s: np.ndarray) -> np.ndarray:
    """zeta1 = |B - A| and zeta2 = |D - C| along the path, shape (N, 2), from the pose alone.

    A = (0, 0), B = P - c e^{j(theta3 + alpha)}, C = (a, 0), D = B + b e^{j theta3}.
    """
    x = path.pose(s)
    b_point = x[:, 0] + 1j * x[:, 1] - p.c * np.exp(1j * (x[:, 2] + p.alpha))
    d_point = b_point + p.b * np.exp(1j * x[:, 2])
    return np.stack((np.abs(b_point), np.abs(d_point - p.a)), axis=-1)


@pytest.mark.parametrize("path", PATHS)
def test_example_paths_are_in_the_workspace(path):
    # Accepted (returns None) with the legs, sampled every ~0.1 mm independently, well above
    # zero; and refused once the smallest accepted leg length is raised 1 % above their
    # shortest, so the acceptance is the legs' doing, not a check that never looks.
    shortest = leg_lengths(DEFAULT, path, np.linspace(0.0, path.length, 15001)).min()
    assert shortest > 0.05
    assert check_workspace(DEFAULT, path) is None
    with pytest.raises(ValueError, match=r"leg \d length zeta\d falls to"):
        check_workspace(DEFAULT, path, min_leg=1.01 * shortest)


@pytest.mark.parametrize("p", [DEFAULT, OTHER], ids=["default", "other"])
@pytest.mark.parametrize("leg", [1, 2])
def test_path_through_a_leg_base_is_rejected_where_it_happens(p, leg):
    # Leg 1 vanishes when B = A: P = c e^{j(theta3 + alpha)}; leg 2 when D = C:
    # P = (a, 0) - b e^{j theta3} + c e^{j(theta3 + alpha)}.  A line through that point.
    theta3 = D(320.0)
    tip = p.c * np.exp(1j * (theta3 + p.alpha))
    target = tip if leg == 1 else p.a - p.b * np.exp(1j * theta3) + tip
    direction, hit = D(200.0), 0.4321
    start = target - hit * np.exp(1j * direction)
    path = LinePath(start.real, start.imag, direction, 1.0, theta3)
    with pytest.raises(ValueError) as error:
        check_workspace(p, path)
    message = str(error.value)
    assert f"leg {leg} length zeta{leg} falls to" in message
    where = float(message.split("at s = ")[1].split(" m")[0])
    assert where == pytest.approx(hit, abs=1e-6)  # printed to 1e-6 m; found to 1e-9 m


def test_near_miss_is_accepted_and_a_rotating_path_is_checked_with_its_rate():
    # 1e-4 m from leg 1's zero: well inside today's 1 mm sampling, certified by the bound.
    theta3 = D(320.0)
    target = DEFAULT.c * np.exp(1j * theta3) + 1e-4j * np.exp(1j * D(200.0))
    start = target - 0.5 * np.exp(1j * D(200.0))
    check_workspace(DEFAULT, LinePath(start.real, start.imag, D(200.0), 1.0, theta3))
    # P circles A at radius c while the platform turns the other way: B = c (e^{j phi} -
    # e^{j theta3}) = 0 where phi = theta3, half-way; found although theta3 moves.
    arc = ArcPath((0.0, 0.0), DEFAULT.c, D(0.0), D(90.0), D(90.0), D(0.0))
    with pytest.raises(ValueError, match="leg 1 length zeta1 falls to") as error:
        check_workspace(DEFAULT, arc)
    where = float(str(error.value).split("at s = ")[1].split(" m")[0])
    assert where == pytest.approx(arc.length / 2.0, abs=1e-6)  # printed to 1e-6 m; found to 1e-9 m


# ---------------------------------------------------------------------------
# Crossings
# ---------------------------------------------------------------------------


def test_thesis_line_crosses_once_at_0_6618():
    found = find_crossings(DEFAULT, LinePath())
    assert len(found.s) == 1 and found.tangencies == ()
    assert round(found.s[0], 4) == 0.6618
    # The one-crossing search this replaced (find_singular_distance, bisection of
    # sin(theta3 - theta2) to 1e-14 m) found 0.6618041289032811 m.
    assert abs(found.s[0] - 0.6618041289032811) <= 1e-12


def arc_crossings(arc: ArcPath) -> list[float]:
    """The s where the arc (constant theta3) meets the singular locus line, in closed form."""
    point, normal = locus(arc.theta3)
    center = np.array(arc.center)
    offset = float(normal @ (center - point))
    # normal . (center + R e^{j phi} - point) = 0: cos(phi - angle(normal)) = -offset / R.
    base, spread = math.atan2(normal[1], normal[0]), math.acos(-offset / arc.radius)
    out = []
    for phi in (base + spread, base - spread):
        turned = math.copysign(1.0, arc.sweep) * (phi - arc.start) % (2.0 * math.pi)
        if arc.radius * turned <= arc.length:
            out.append(arc.radius * turned)
    return sorted(out)


def test_arc_built_to_cross_twice_gives_both():
    expected = arc_crossings(ARC)
    assert len(expected) == 2
    found = find_crossings(DEFAULT, ARC)
    assert found.tangencies == ()
    np.testing.assert_allclose(found.s, expected, rtol=0, atol=1e-9)
    # Another, clockwise and larger.
    arc = ArcPath((0.50, 0.50), 0.40, D(60.0), D(-300.0), D(320.0))
    expected = arc_crossings(arc)
    assert len(expected) == 2
    np.testing.assert_allclose(find_crossings(DEFAULT, arc).s, expected, rtol=0, atol=1e-9)


def test_tangent_arc_is_reported_as_a_tangency():
    # Centre at distance R from the locus line: the arc touches it once.
    theta3 = D(320.0)
    point, normal = locus(theta3)
    radius = 0.3
    along = -np.array([math.cos(theta3), math.sin(theta3)])
    center = point + 0.9 * along + radius * normal
    touch = math.atan2(-normal[1], -normal[0])
    arc = ArcPath(tuple(center), radius, touch - D(60.0), D(120.0), theta3)
    check_workspace(DEFAULT, arc)
    found = find_crossings(DEFAULT, arc)
    assert found.s == ()
    assert len(found.tangencies) == 1
    assert found.tangencies[0] == pytest.approx(radius * D(60.0), abs=1e-6)
    # Moved 1 mm off the locus: neither crossing nor touching.
    away = ArcPath(tuple(center + 1e-3 * normal), radius, touch - D(60.0), D(120.0), theta3)
    assert find_crossings(DEFAULT, away) == type(found)(s=(), tangencies=())
    # Moved 1 mm across: two crossings 2 sqrt(2 R 1e-3) apart.
    across = ArcPath(tuple(center - 1e-3 * normal), radius, touch - D(60.0), D(120.0), theta3)
    found = find_crossings(DEFAULT, across)
    np.testing.assert_allclose(found.s, arc_crossings(across), rtol=0, atol=1e-9)


def test_waypoint_crossing_is_on_the_singularity():
    found = find_crossings(DEFAULT, WAYPOINTS)
    assert len(found.s) == 1 and found.tangencies == ()
    s = found.s[0]
    q, _ = inverse_kinematics(DEFAULT, WAYPOINTS.pose(np.array([s - 1e-9, s, s + 1e-9])))
    # |A| changes sign within +-1e-9 m of the crossing and vanishes at it to its slope times
    # the bisection width: theta3 - theta2 moves ~1 rad per m here.
    sign = np.sign(np.sin(q[:, 4] - q[:, 2]))
    assert sign[0] == -sign[2]
    assert singularity_distance(q[1]) < 1e-12


def test_paths_that_never_cross():
    assert find_crossings(DEFAULT, ROTATING_ARC) == type(find_crossings(DEFAULT, ARC))((), ())
    assert find_crossings(DEFAULT, LinePath(length=0.5)).s == ()


def test_three_crossings_of_a_zigzag():
    # Waypoints alternating 6 cm either side of the locus line: three crossings.
    theta3 = D(320.0)
    point, normal = locus(theta3)
    along = -np.array([math.cos(theta3), math.sin(theta3)])
    points = tuple(
        (*(point + lam * along + side * 0.06 * normal), theta3)
        for lam, side in ((0.5, 1.0), (0.7, -1.0), (0.9, 1.0), (1.1, -1.0))
    )
    path = WaypointPath(points)
    check_workspace(DEFAULT, path)
    found = find_crossings(DEFAULT, path)
    assert len(found.s) == 3 and found.tangencies == ()
    # On the locus line to the crossing accuracy: P's distance from it ~ 1e-14 m.
    xy = path.pose(np.array(found.s))[:, :2]
    np.testing.assert_allclose((xy - point) @ normal, 0.0, atol=1e-12)
