"""Tests of rpr_control.planner: consistent time laws through every drive-singular crossing.

References: the thesis' one-crossing planner (Section 4.6; the
coefficients the former ``plan_consistent`` gave for Table 1) for n = 1,
the cubic for n = 0, and for every law the conditions
themselves checked independently of the planner -- the residual of Eq.
(4.107) rebuilt from the model's rows (M qdd + B)_3 and (M qdd + B)_5 at the
state the law actually reaches, monotonicity on a dense grid, and the
pieces' derivatives at their shared knots from the law's own coefficients.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.polynomial import Polynomial
from support import DEFAULT

from rpr_control.paths import ArcPath, LinePath, WaypointPath, find_crossings
from rpr_control.planner import (
    AUTO,
    check_time_law,
    consistent_acceleration,
    minimum_jerk_time_law,
    plan_time_law,
    polynomial_time_law,
    reference_crossings,
)
from rpr_control.trajectory import (
    THESIS_SEXTIC,
    PiecewisePolynomialTimeLaw,
    PolynomialTimeLaw,
    cubic_time_law,
)
from rpr_plant.model import (
    inverse_kinematics,
    joint_accelerations,
    open_tree_terms,
    singular_row_coefficient,
)

D = math.radians
ARC = ArcPath((0.60, 0.69), 0.30, D(50.0), D(300.0), D(300.0))
WAYPOINTS = WaypointPath(
    (
        (0.80, 0.92, D(320.0)),
        (0.35, 0.92, D(307.0)),
        (-0.04, 0.69, D(293.0)),
        (-0.26, 0.30, D(280.0)),
    )
)
NO_CROSSING = ArcPath((0.80, 0.616), 0.30, D(90.0), D(-180.0), D(320.0), D(330.0))


def zigzag() -> WaypointPath:
    """Waypoints 6 cm either side of the singular locus in turn (theta3 = 320 deg): 3 crossings."""
    theta3 = D(320.0)
    normal = np.array([-math.sin(theta3), math.cos(theta3)])
    along = -np.array([math.cos(theta3), math.sin(theta3)])
    return WaypointPath(
        tuple(
            (*(np.array([DEFAULT.a, 0.0]) + lam * along + side * 0.06 * normal), theta3)
            for lam, side in ((0.5, 1.0), (0.7, -1.0), (0.9, 1.0), (1.1, -1.0))
        )
    )


CASES = [
    pytest.param(LinePath(), 1, id="thesis-line"),
    pytest.param(ARC, 2, id="arc"),
    pytest.param(WAYPOINTS, 1, id="waypoints"),
    pytest.param(NO_CROSSING, 0, id="no-crossing"),
    pytest.param(zigzag(), 3, id="zigzag"),
]


def relative_residual(path, law, t: float) -> float:
    """|(4.107)| at the state the law reaches at t, over |row 3| + |k row 5| (independent).

    x-dot = x' v, x-ddot = x' a + x'' v^2 from the path's derivatives in s.
    """
    s, v, a, _ = law.evaluate(t)
    x = path.derivatives(s)
    q, qd = inverse_kinematics(DEFAULT, x[0], x[1] * v)
    qdd = joint_accelerations(DEFAULT, q, qd, x[1] * a + x[2] * v**2)
    rows = open_tree_terms(DEFAULT, q, qd, qdd)
    k, _ = singular_row_coefficient(DEFAULT, q, qd)
    return abs(rows[2] + k * rows[4]) / (abs(rows[2]) + abs(k * rows[4]))


def piece_derivatives(law: PiecewisePolynomialTimeLaw, piece: int, t: float) -> np.ndarray:
    """S and three time derivatives of one piece at t, from its coefficients."""
    poly = Polynomial(law.coefficients[piece])
    x = (t - law.anchors[piece]) / law.scales[piece]
    return np.array([poly.deriv(m)(x) / law.scales[piece] ** m for m in range(4)])


# ---------------------------------------------------------------------------
# The thesis' case and the polynomial law
# ---------------------------------------------------------------------------


TABLE_1_LAWS = {
    1.0: (
        (0.0, 0.0, 21.272539836031648, -90.63453049698695, 152.01488790094882),
        (-108.21634365506314, 27.063446415069667),
        10.74877938441023,
    ),
    0.95: (
        (0.0, 0.0, 21.272539836031676, -90.63453049698713, 152.0148879009492),
        (-108.2163436550635, 27.063446415069794),
        10.748779384410216,
    ),
}
"""The consistent sextics of Table 1 (t_d = 0.62 s, v_d = 1.7 m/s) for the true model and the
controller's of scenarios 5-12 (masses 0.95), and a_P(T_d): what plan_consistent, the thesis'
one-crossing planner that plan_time_law replaced, gave (commit d895327), to the last bit on the
machine that recorded them.  LAPACK's solve is not bit-reproducible across CPUs (OpenBLAS picks
its kernels by CPU: another one differs by 3e-14 relative), so they are compared to 1e-12."""


@pytest.mark.parametrize("scale", [1.0, 0.95], ids=["model", "scaled-0.95"])
def test_table_1_coefficients_are_unchanged(scale):
    plan = plan_time_law(DEFAULT.scaled(scale), LinePath(), 1.0, [(0.62, 1.7)])
    assert plan.kind == "polynomial" and not plan.chosen and plan.trajectory == "consistent"
    low, high, a_p = TABLE_1_LAWS[scale]
    np.testing.assert_allclose(plan.law.coefficients, low + high, rtol=1e-12, atol=0)
    (crossing,) = plan.crossings
    assert (crossing.t, crossing.v) == (0.62, 1.7)
    np.testing.assert_allclose([crossing.s, crossing.a], [0.6618041289032811, a_p], rtol=1e-12)
    assert crossing.a_required == crossing.a and crossing.residual < 1e-12


@pytest.mark.parametrize(("t_d", "v_d"), [(0.62, 1.7), (0.6, 1.5), (0.65, 2.0)])
def test_one_condition_is_the_sextic_of_4_225_to_4_234(t_d, v_d):
    # The sextic with s(0) = s'(0) = 0, s(T) = L, s'(T) = 0 and (s, v, a) at T_d, written
    # out as Eqs. (4.225)-(4.234) do: c2..c6 from five equations in the powers of T and T_d.
    s_d = find_crossings(DEFAULT, LinePath()).s[0]
    plan = plan_time_law(DEFAULT, LinePath(), 1.0, [(t_d, v_d)])
    a_d = plan.crossings[0].a
    rows = [
        [1.0, 1.0, 1.0, 1.0, 1.0],
        [2.0, 3.0, 4.0, 5.0, 6.0],
        [t_d**k for k in range(2, 7)],
        [k * t_d ** (k - 1) for k in range(2, 7)],
        [k * (k - 1) * t_d ** (k - 2) for k in range(2, 7)],
    ]
    c = np.linalg.solve(np.array(rows), [1.5, 0.0, s_d, v_d, a_d])
    np.testing.assert_allclose(plan.law.coefficients[2:], c, rtol=1e-12, atol=0)


def test_no_condition_is_the_cubic():
    for length, duration in ((1.5, 1.0), (0.5, 2.0)):
        ours = polynomial_time_law(length, duration, []).coefficients
        np.testing.assert_allclose(
            ours, cubic_time_law(length, duration).coefficients, rtol=1e-14, atol=0
        )


def test_polynomial_meets_its_conditions():
    conditions = [(0.3, 0.4, 2.0, 5.0), (0.7, 1.2, 1.5, -4.0)]
    law = polynomial_time_law(1.5, 1.0, conditions)
    assert len(law.coefficients) == 3 * 2 + 4
    # Degree 9: the system's condition number is ~1e7, so ~1e-12 relative is met, 1e-10 asked;
    # a zero is met to the coefficients' size (~1e2) times that: 1e-10 absolute.
    for t, s, v, a in conditions:
        np.testing.assert_allclose(law.evaluate(t)[:3], [s, v, a], rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(law.evaluate(1.0)[:2], [1.5, 0.0], atol=1e-10)


# ---------------------------------------------------------------------------
# Every crossing of every path
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("duration", [1.0, 2.0])
@pytest.mark.parametrize(("path", "count"), CASES)
def test_auto_plan_is_consistent_monotone_c3_and_at_rest(path, count, duration):
    found = find_crossings(DEFAULT, path)
    assert len(found.s) == count
    plan = plan_time_law(DEFAULT, path, duration, AUTO)
    law, length = plan.law, path.length
    assert plan.chosen
    assert [(c.t, c.v) for c in plan.crossings] == reference_crossings(length, duration, found.s)
    for crossing in plan.crossings:
        # The requested state, the consistent acceleration, and (4.107) at the planned one:
        # 1e-9 relative is the bound; round-off leaves ~1e-14.
        np.testing.assert_allclose(
            law.evaluate(crossing.t)[:3], [crossing.s, crossing.v, crossing.a], rtol=1e-12
        )
        assert crossing.a == consistent_acceleration(DEFAULT, path, crossing.s, crossing.v)
        assert relative_residual(path, law, crossing.t) < 1e-9
        assert crossing.residual < 1e-9
    # At rest at both ends.
    np.testing.assert_allclose(law.evaluate(0.0)[:2], [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(law.evaluate(duration)[:2], [length, 0.0], atol=1e-12)
    # Monotone and within [0, L] on a grid independent of the check's.
    samples = np.array([law.evaluate(t) for t in np.linspace(0.0, duration, 7919)])
    assert samples[:, 1].min() >= -1e-12
    assert samples[:, 0].min() >= -1e-12 and samples[:, 0].max() <= length + 1e-12
    if isinstance(law, PiecewisePolynomialTimeLaw):
        assert plan.kind == "local" and len(plan.half_widths) == count
        # C3: s, s', s'', s''' agree across every knot (to 1e-9, the bound on jerk).
        for i, knot in enumerate(law.knots[1:-1]):
            np.testing.assert_allclose(
                piece_derivatives(law, i, knot), piece_derivatives(law, i + 1, knot), atol=1e-9
            )
    else:
        assert plan.kind == "polynomial"


def test_explicit_crossings_on_the_arc():
    pairs = [(0.33, 2.2), (0.7, 2.0)]
    plan = plan_time_law(DEFAULT, ARC, 1.0, pairs)
    assert not plan.chosen
    assert [(c.t, c.v) for c in plan.crossings] == pairs
    for crossing in plan.crossings:
        np.testing.assert_allclose(
            plan.law.evaluate(crossing.t)[:3], [crossing.s, crossing.v, crossing.a], rtol=1e-12
        )
        assert relative_residual(ARC, plan.law, crossing.t) < 1e-9
    check_time_law(plan.law, ARC.length)


def test_thesis_line_with_a_slow_two_second_motion_needs_the_local_law():
    # The sextic cannot pass the crossing with the consistent acceleration (about
    # 10.8 m/s^2, nearly independent of the speed) and stay monotone over 2 s.
    plan = plan_time_law(DEFAULT, LinePath(), 2.0, [(1.2, 1.0)])
    assert plan.kind == "local"
    with pytest.raises(ValueError, match="not monotone"):
        check_time_law(
            polynomial_time_law(1.5, 2.0, [(1.2, plan.crossings[0].s, 1.0, plan.crossings[0].a)]),
            1.5,
        )
    assert relative_residual(LinePath(), plan.law, 1.2) < 1e-9


def test_reference_crossings_are_on_the_minimum_jerk_law():
    law = minimum_jerk_time_law(1.5, 2.0)
    s = [0.1, 0.6618, 1.4]
    for target, (t, v) in zip(s, reference_crossings(1.5, 2.0, s)):
        np.testing.assert_allclose(law.evaluate(t)[:2], [target, v], rtol=0, atol=1e-13)


# ---------------------------------------------------------------------------
# The validator
# ---------------------------------------------------------------------------


def test_check_time_law_accepts_the_thesis_laws_and_a_piecewise_one():
    laws = [
        (cubic_time_law(1.5, 1.0), 1.5),
        (PolynomialTimeLaw((0.0, 0.0, *THESIS_SEXTIC), 1.0), 1.5),
        (minimum_jerk_time_law(0.3, 2.0), 0.3),
        (plan_time_law(DEFAULT, ARC, 1.0).law, ARC.length),
    ]
    for law, length in laws:
        # Independently of the validator: monotone and within [0, L] on a grid of 7919 points
        # (a prime, not the validator's), ending at L at rest, to round-off (1e-12).
        samples = np.array([law.evaluate(t) for t in np.linspace(0.0, law.duration, 7919)])
        assert samples[:, 1].min() >= -1e-12
        assert samples[:, 0].min() >= -1e-12 and samples[:, 0].max() <= length + 1e-12
        np.testing.assert_allclose(law.evaluate(law.duration)[:2], [length, 0.0], atol=1e-12)
        assert check_time_law(law, length) is None
        # ... and the same law is refused for a path 1 % longer (it ends short of it).
        with pytest.raises(ValueError, match="instead of L"):
            check_time_law(law, 1.01 * length)


def test_check_time_law_rejects_a_law_that_runs_backwards():
    # s = L (4.5 tau^3 - 3.5 tau^2): s' < 0 for tau < 7 / 13.5 = 0.5185, so s < 0 early on.
    law = PolynomialTimeLaw((0.0, 0.0, -3.5 * 1.5, 4.5 * 1.5), 1.0)
    with pytest.raises(ValueError) as error:
        check_time_law(law, 1.5, [0.62])
    message = str(error.value)
    assert "not monotone" in message
    assert "for t in [0.0005, 0.5185] s, between the start (t = 0.0000 s) and crossing 1" in message


def test_check_time_law_rejects_a_law_that_ends_elsewhere():
    with pytest.raises(ValueError, match=r"ends at s = 1\.4 m instead of L = 1\.5 m"):
        check_time_law(cubic_time_law(1.4, 1.0), 1.5)


# ---------------------------------------------------------------------------
# Bad requests
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("path", "crossings", "message"),
    [
        (LinePath(), [], "0 crossing(s) given, but the path crosses the drive singularity 1"),
        (ARC, [(0.3, 2.0)], "1 crossing(s) given, but the path crosses the drive singularity 2"),
        (NO_CROSSING, [(0.5, 1.0)], "crosses the drive singularity 0 time(s); give"),
        (ARC, [(0.7, 2.0), (0.3, 2.0)], "crossing 2 (s = 1.3104 m): t=0.3 s must be later than"),
        (ARC, [(0.3, 2.0), (0.3, 2.0)], "crossing 2 (s = 1.3104 m): t=0.3 s must be later than"),
        (LinePath(), [(1.0, 1.7)], "crossing 1 (s = 0.6618 m): t=1.0 s must lie in (0, 1.0) s"),
        (LinePath(), [(0.0, 1.7)], "t=0.0 s must lie in (0, 1.0) s"),
        (LinePath(), [(0.62, 0.0)], "crossing 1 (s = 0.6618 m): v=0.0 m/s must be > 0"),
        (LinePath(), [(0.62,)], "crossing 1 (s = 0.6618 m): (0.62,) must be a pair"),
        (LinePath(), [(0.62, "fast")], "v='fast' must be a number"),
        (LinePath(), "automatic", "crossings='automatic' must be 'auto' or a list"),
        (
            LinePath(),
            [(0.1, 5.0)],
            "not monotone: s' = -39.74 m/s at t = 0.3475 s and s' < 0 for t in [0.1255, 0.5705] "
            "s, between crossing 1 (t = 0.1000 s) and the end (t = 1.0000 s); stretches",
        ),
    ],
)
def test_bad_requests_are_one_sentence_naming_the_crossing(path, crossings, message):
    with pytest.raises(ValueError) as error:
        plan_time_law(DEFAULT, path, 1.0, crossings)
    assert message in str(error.value)
    assert "\n" not in str(error.value)


def test_tangent_path_cannot_be_planned():
    theta3 = D(320.0)
    normal = np.array([-math.sin(theta3), math.cos(theta3)])
    along = -np.array([math.cos(theta3), math.sin(theta3)])
    center = np.array([DEFAULT.a, 0.0]) + 0.9 * along + 0.3 * normal
    touch = math.atan2(-normal[1], -normal[0])
    arc = ArcPath(tuple(center), 0.3, touch - D(60.0), D(120.0), theta3)
    with pytest.raises(ValueError, match="touches the drive singularity without crossing it"):
        plan_time_law(DEFAULT, arc, 1.0, AUTO)


@pytest.mark.parametrize("sid", ["arc-two-crossings", "waypoints-rotating", "arc-no-crossing"])
def test_every_new_scenario_is_planned_consistent_monotone_and_c3(sid):
    """The scenarios of config/scenarios.yaml as the controller plans them (its model)."""
    from rpr_analysis.scenarios import load_scenario

    scenario = load_scenario(sid)
    plan = scenario.plan(scenario.controller_model(DEFAULT))
    law = plan.law
    for crossing in plan.crossings:
        assert relative_residual(scenario.path, law, crossing.t) < 1e-9  # rebuilt independently
    samples = np.array([law.evaluate(t) for t in np.linspace(0.0, scenario.duration, 7919)])
    assert samples[:, 1].min() >= -1e-12
    np.testing.assert_allclose(
        law.evaluate(scenario.duration)[:2], [scenario.path.length, 0.0], rtol=0, atol=1e-12
    )
    if isinstance(law, PiecewisePolynomialTimeLaw):
        for i, knot in enumerate(law.knots[1:-1]):
            np.testing.assert_allclose(
                piece_derivatives(law, i, knot), piece_derivatives(law, i + 1, knot), atol=1e-9
            )
