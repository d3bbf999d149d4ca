"""Tests of rpr_control.law: the switching inverse-dynamics law of Özdemir (2008).

The closed forms of Sections 4.3 and 4.4 (Eqs. 4.144-4.224) are typed here
from the thesis and assembled with numpy from the model's M, B, Gamma,
Gamma-dot and A^T only; they are compared with the law's partitioned
evaluation.  Then the physical meaning of the efforts is checked against the
plant (Eq. 3.19), the modified equation (4.109) and the boundedness claims
of Section 4.6, and finally the command generators, the settings and the
sampled controller.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from support import DEFAULT, PARAM_SETS

from rpr_control.law import (
    MODIFIED,
    REGULAR,
    ControllerSettings,
    SampledController,
    binomial_gains,
    check_hand_effort_limits,
    command_acceleration,
    command_jerk,
    modified_equation,
    modified_law_efforts,
    regular_law_efforts,
    saturate,
    switching_law,
    wrap_angle,
)
from rpr_control.paths import LinePath
from rpr_control.planner import plan_motion
from rpr_plant.dynamics import forward_dynamics
from rpr_plant.model import (
    actuation_matrix_transpose,
    bias_vector,
    gamma,
    gamma_ddot,
    gamma_dot,
    inverse_kinematics,
    joint_accelerations,
    joint_jerks,
    loop_closure,
    mass_matrix,
    platform_pose,
    platform_velocity,
    project_onto_loop_closure,
    singularity_distance,
)

SEED = 20080602
N_STATES = 25
DEG = math.pi / 180.0


# ---------------------------------------------------------------------------
# Random consistent states
# ---------------------------------------------------------------------------


def regular_states(p, n, seed, min_distance=5.0 * DEG):
    """N random (q, qd) on the loop closure with |theta3 - theta2 mod pi| > min_distance."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        q = rng.uniform(-math.pi, math.pi, 5)
        q[[1, 3]] = rng.uniform(0.5, 1.5, 2)
        qc, qdc = project_onto_loop_closure(p, q, rng.normal(size=5))
        if qc[3] > 0.3 and singularity_distance(qc) > min_distance:
            out.append((qc, qdc))
    return out


def near_singular_states(p, n, seed, base, half_width=2.0 * DEG):
    """N random (q, qd) on the loop closure with theta3 - theta2 within half_width of base.

    Built from the leg CD side: theta2, zeta2 and theta3 = theta2 + base + delta
    give D and B, hence theta1, zeta1; project_onto_loop_closure then makes the
    state exact (it keeps theta1, zeta1, theta3) and supplies theta2-dot, zeta2-dot.
    """
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        t2 = rng.uniform(-math.pi, math.pi)
        z2 = rng.uniform(0.5, 1.3)
        t3 = t2 + base + rng.uniform(-half_width, half_width)
        d = np.array([p.a + z2 * math.cos(t2), z2 * math.sin(t2)])
        bpt = d - p.b * np.array([math.cos(t3), math.sin(t3)])
        z1 = float(np.hypot(*bpt))
        if z1 < 0.4:
            continue
        t1 = math.atan2(bpt[1], bpt[0])
        q = np.array([t1, z1, t2, z2, t3])
        qc, qdc = project_onto_loop_closure(p, q, rng.normal(size=5))
        assert np.max(np.abs(loop_closure(p, qc))) < 1e-12
        assert abs(qc[2] - t2) < 1e-9 and abs(qc[3] - z2) < 1e-9
        assert singularity_distance(qc) <= half_width + 1e-12
        out.append((qc, qdc))
    return out


def _rel_err(got, want):
    """Max |got - want| / max |want| (norm-wise: entries near zero do not blow it up)."""
    want = np.asarray(want, dtype=float)
    return float(np.max(np.abs(np.asarray(got) - want)) / max(np.max(np.abs(want)), 1e-300))


# ---------------------------------------------------------------------------
# Closed forms typed from the thesis
# ---------------------------------------------------------------------------

PERM = [0, 1, 3, 2, 4]  # Eq. (4.144): rows 3 and 4 interchanged (0-based 2 <-> 3)


def thesis_partitions(p, q):
    """M-bar^a, M-bar^u (4.151-4.152) and Gamma-bar^Ga^T, Gamma-bar^Gu^T (4.155-4.156).

    From the model's M and A^T with rows 3 and 4 interchanged (4.145, 4.147);
    the constraint blocks are also compared with the printed entries.
    """
    t1, z1, t2, z2, t3 = q
    m = mass_matrix(p, q)
    mbar = m[PERM]
    # Structural zeros of (4.145).
    assert (
        mbar[2, [0, 1, 2, 4]].tolist() == [0.0] * 4 and mbar[3, [0, 1, 3, 4]].tolist() == [0.0] * 4
    )
    gbar = actuation_matrix_transpose(p, q)[:, 0:2][PERM]  # Gamma-bar^G^T, (4.147)
    ga_printed = np.array(
        [
            [-z1 * math.sin(t1), z1 * math.cos(t1)],
            [math.cos(t1), math.sin(t1)],
            [-math.cos(t2), -math.sin(t2)],
        ]
    )  # (4.155)
    gu_printed = np.array(
        [[z2 * math.sin(t2), -z2 * math.cos(t2)], [-p.b * math.sin(t3), p.b * math.cos(t3)]]
    )  # (4.156)
    np.testing.assert_allclose(gbar[:3], ga_printed, rtol=0, atol=1e-14)
    np.testing.assert_allclose(gbar[3:], gu_printed, rtol=0, atol=1e-14)
    return mbar[:3], mbar[3:], gbar[:3], gbar[3:]


def thesis_regular_efforts(p, q, qd, u):
    """Eq. (4.171): T = M-bar*^P u + B-bar*, assembled through (4.161)-(4.169)."""
    ma, mu, ga, gu = thesis_partitions(p, q)
    bbar = bias_vector(p, q, qd)[PERM]  # (4.146)
    ba, bu = bbar[:3], bbar[3:]  # (4.153), (4.154)
    gu_inv = np.linalg.inv(gu)
    m_prime = ma - ga @ gu_inv @ mu  # (4.161)
    b_prime = ba - ga @ gu_inv @ bu  # (4.162)
    g_inv = np.linalg.inv(gamma(p, q))
    m_star = m_prime @ g_inv  # (4.165)
    b_star = b_prime - m_prime @ g_inv @ gamma_dot(p, q, qd) @ qd  # (4.166)
    m_star_p = m_star[:, 2:5]  # (4.169)
    return m_star_p @ u + b_star  # (4.171)


def thesis_p_r(p, q, qd):
    """P (4.189), (4.191)-(4.206) and R (4.190), (4.207)-(4.210), typed from the thesis."""
    t1, z1, t2, z2, t3 = q
    t1d, z1d, t2d, z2d, t3d = qd
    b, c, al = p.b, p.c, p.alpha
    s1, c1, s2, c2, s3, c3 = (
        math.sin(t1),
        math.cos(t1),
        math.sin(t2),
        math.cos(t2),
        math.sin(t3),
        math.cos(t3),
    )
    P = np.zeros((5, 5))
    P[0] = [
        3 * (z1d * s1 + z1 * t1d * c1),
        3 * t1d * s1,
        -3 * (z2d * s2 + z2 * t2d * c2),
        -3 * t2d * s2,
        3 * b * t3d * c3,
    ]
    P[1] = [
        3 * (z1 * t1d * s1 - z1d * c1),
        -3 * t1d * c1,
        3 * (z2d * c2 - z2 * t2d * s2),
        3 * t2d * c2,
        3 * b * t3d * s3,
    ]
    P[2] = [3 * (z1d * s1 + z1 * t1d * c1), 3 * t1d * s1, 0, 0, 3 * c * t3d * math.cos(t3 + al)]
    P[3] = [3 * (z1 * t1d * s1 - z1d * c1), -3 * t1d * c1, 0, 0, 3 * c * t3d * math.sin(t3 + al)]
    R = np.array(
        [
            3 * t1d**2 * z1d * c1
            - z1 * t1d**3 * s1
            - 3 * z2d * t2d**2 * c2
            + z2 * t2d**3 * s2
            - b * t3d**3 * s3,
            3 * t1d**2 * z1d * s1
            + z1 * t1d**3 * c1
            - 3 * t2d**2 * z2d * s2
            - z2 * t2d**3 * c2
            + b * t3d**3 * c3,
            3 * t1d**2 * z1d * c1 - z1 * t1d**3 * s1 - c * t3d**3 * math.sin(t3 + al),
            3 * t1d**2 * z1d * s1 + z1 * t1d**3 * c1 + c * t3d**3 * math.cos(t3 + al),
            0.0,
        ]
    )
    return P, R


def thesis_modified_blocks(p, q, qd):
    """N-hat^u, M-hat^u, B-hat^u, Gamma-hat^Gu^T of (4.173)-(4.182), typed from the thesis.

    sigma = sign cos(theta3 - theta2) ((4.105): +1 at theta3 = theta2, -1 at
    theta3 - theta2 = pi).  The "h" in (4.107), (4.110), (4.111) is read as b.
    """
    t1, z1, t2, z2, t3 = q
    t1d, z1d, t2d, z2d, t3d = qd
    b, g = p.b, p.gravity
    sig = 1.0 if math.cos(t3 - t2) >= 0.0 else -1.0
    k, kd = sig * z2 / b, sig * z2d / b
    m = mass_matrix(p, q)
    bias = bias_vector(p, q, qd)
    m33, m51, m52, m55 = m[2, 2], m[4, 0], m[4, 1], m[4, 4]
    d = t1 - t3 - p.beta
    sd, cd = math.sin(d), math.cos(d)
    mg5 = p.m5 * p.g5
    # (4.113)-(4.116) and A^T_51, A^T_52 of (4.104)
    a31d = z2d * math.sin(t2) + z2 * t2d * math.cos(t2)
    a32d = -z2d * math.cos(t2) + z2 * t2d * math.sin(t2)
    a51d = -b * t3d * math.cos(t3)
    a52d = -b * t3d * math.sin(t3)
    a51, a52 = -b * math.sin(t3), b * math.cos(t3)
    h1 = a31d + k * a51d + kd * a51  # (4.110)
    h2 = a32d + k * a52d + kd * a52  # (4.111)
    # (4.117)-(4.120)
    m33d = 2 * p.m4 * z2d * (z2 - p.g4)
    m51d = p.m5 * z1d * p.g5 * cd - p.m5 * z1 * p.g5 * (t1d - t3d) * sd
    m52d = mg5 * (t1d - t3d) * cd
    m55d = 0.0
    n_hat = np.array([[k * m51, k * m52, m33, 0.0, k * m55], [0.0] * 5])  # (4.173)
    mh31 = k * m51d + kd * m51 + k * mg5 * (-2 * z1 * t1d * sd + 2 * z1d * cd)  # (4.177)
    mh32 = k * m52d + kd * m52 + 2 * k * mg5 * t1d * cd  # (4.178)
    mh33 = m33d + 2 * p.m4 * (z2 - p.g4) * z2d  # (4.179)
    mh34 = 2 * p.m4 * (z2 - p.g4) * t2d  # (4.180)
    mh35 = k * m55d + kd * m55  # (4.181)
    m_hat = np.array([[mh31, mh32, mh33, mh34, mh35], [m51, m52, 0.0, 0.0, m55]])  # (4.174)
    bh3 = (
        2 * p.m4 * t2d * z2d**2
        + p.m4 * g * z2d * math.cos(t2)
        - (p.m3 * p.g3 + p.m4 * (z2 - p.g4)) * g * t2d * math.sin(t2)
        + k
        * mg5
        * (
            -z1d * t1d**2 * sd
            - z1 * t1d**2 * (t1d - t3d) * cd
            - 2 * z1d * t1d * (t1d - t3d) * sd
            - g * t3d * math.sin(t3 + p.beta)
        )
        + kd * bias[4]
    )  # (4.182)
    b_hat = np.array([bh3, bias[4]])  # (4.175)
    g_hat = np.array([[h1, h2], [-b * math.sin(t3), b * math.cos(t3)]])  # (4.176)
    return n_hat, m_hat, b_hat, g_hat


def thesis_modified_efforts(p, q, qd, u, u_dot):
    """Eq. (4.224): T = N-hat*^P u-dot + M-hat*^P u + B-hat*, through (4.185)-(4.222)."""
    ma, _, ga, _ = thesis_partitions(p, q)
    ba = bias_vector(p, q, qd)[PERM][:3]
    n_hat, m_hat, b_hat, g_hat = thesis_modified_blocks(p, q, qd)
    gh_inv = np.linalg.inv(g_hat)
    n_prime = -ga @ gh_inv @ n_hat  # (4.185)
    m_prime = ma - ga @ gh_inv @ m_hat  # (4.186)
    b_prime = ba - ga @ gh_inv @ b_hat  # (4.187)
    P, R = thesis_p_r(p, q, qd)
    g_inv = np.linalg.inv(gamma(p, q))
    gdq = gamma_dot(p, q, qd) @ qd
    n_star = n_prime @ g_inv  # (4.214)
    m_star = (n_prime @ g_inv @ P + m_prime) @ g_inv  # (4.215)
    b_star = b_prime + n_prime @ g_inv @ (R - P @ g_inv @ gdq) - m_prime @ g_inv @ gdq  # (4.216)
    return n_star[:, 2:5] @ u_dot + m_star[:, 2:5] @ u + b_star  # (4.224)


# ---------------------------------------------------------------------------
# 1. Closed-form equivalence
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("p", PARAM_SETS)
def test_regular_law_equals_closed_form_4_171(p):
    rng = np.random.default_rng(SEED + 1)
    worst = 0.0
    for q, qd in regular_states(p, N_STATES, SEED):
        u = 5.0 * rng.normal(size=3)
        got = regular_law_efforts(p, q, qd, u)
        want = thesis_regular_efforts(p, q, qd, u)
        worst = max(worst, _rel_err(got, want))
    # 1e-9 relative (norm-wise): the two sides apply the same linear algebra in
    # a different order (explicit inverses vs solves) to O(1..100) terms with
    # condition numbers <= ~1/sin(5 deg) ~ 11; round-off is ~1e-14 relative.
    assert worst < 1e-9, worst


@pytest.mark.parametrize("p", PARAM_SETS)
@pytest.mark.parametrize("base", [math.pi, 0.0], ids=["theta3-theta2~pi", "theta3-theta2~0"])
def test_modified_law_equals_closed_form_4_224(p, base):
    rng = np.random.default_rng(SEED + 2)
    worst = 0.0
    for q, qd in near_singular_states(p, N_STATES, SEED + 3, base):
        u, u_dot = 5.0 * rng.normal(size=3), 20.0 * rng.normal(size=3)
        got = modified_law_efforts(p, q, qd, u, u_dot)
        want = thesis_modified_efforts(p, q, qd, u, u_dot)
        worst = max(worst, _rel_err(got, want))
    # 1e-8 relative (norm-wise): as above, but the chain is longer (five
    # inverses/products, Gamma-hat^Gu^T conditioned by the random H1, H2), so
    # one more decade of margin over the ~1e-13 observed round-off.
    assert worst < 1e-8, worst


@pytest.mark.parametrize("p", PARAM_SETS)
def test_thesis_p_and_r_reproduce_jerk_relation_4_123(p):
    """P qdd + R (4.188) == -2 Gamma-dot qdd - Gamma-ddot qd (4.123) with the model's Gammas.

    This validates the P, R typed from (4.189)-(4.210) used above (and the
    printed entries: they agree with the model).
    """
    rng = np.random.default_rng(SEED + 4)
    for q, qd in regular_states(p, N_STATES, SEED + 5, min_distance=0.0):
        qdd = 5.0 * rng.normal(size=5)
        P, R = thesis_p_r(p, q, qd)
        lhs = P @ qdd + R
        rhs = -2.0 * gamma_dot(p, q, qd) @ qdd - gamma_ddot(p, q, qd, qdd) @ qd
        # 1e-11 absolute: O(10..100) products of three rates, a few ulp of round-off.
        np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-11)


@pytest.mark.parametrize("p", PARAM_SETS)
def test_thesis_modified_blocks_reproduce_modified_equation(p):
    """The typed (4.173)-(4.182) give, row by row, the same modified equation as the law's H, Psi.

    Row 1 of (4.172): H1 l1 + H2 l2 = N-hat_1 qddd + M-hat_1 qdd + B-hat_3 must
    equal Psi of modified_equation for any qdd, qddd; i.e. the printed M-hat
    entries agree with the model's B-dot (thesis-notes: they do).
    """
    rng = np.random.default_rng(SEED + 6)
    for q, qd in near_singular_states(p, N_STATES, SEED + 7, math.pi):
        qdd, qddd = 5.0 * rng.normal(size=5), 20.0 * rng.normal(size=5)
        n_hat, m_hat, b_hat, g_hat = thesis_modified_blocks(p, q, qd)
        h, psi = modified_equation(p, q, qd, qdd, qddd)
        # 1e-10 absolute on O(100..1000) sums: round-off only.
        np.testing.assert_allclose(g_hat[0], h, rtol=0, atol=1e-12)
        assert abs(n_hat[0] @ qddd + m_hat[0] @ qdd + b_hat[0] - psi) < 1e-10
        # Row 2 is row 5 of Eq. (4.102) unchanged.
        rows = mass_matrix(p, q) @ qdd + bias_vector(p, q, qd)
        assert abs(m_hat[1] @ qdd + b_hat[1] - rows[4]) < 1e-10


# ---------------------------------------------------------------------------
# 2. Eq. (3.19): the regular law linearises the plant
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("p", PARAM_SETS)
def test_regular_law_gives_commanded_platform_acceleration_3_19(p):
    rng = np.random.default_rng(SEED + 8)
    for q, qd in regular_states(p, N_STATES, SEED + 9):
        u = 5.0 * rng.normal(size=3)
        efforts = regular_law_efforts(p, q, qd, u)
        qdd, _ = forward_dynamics(p, q, qd, efforts)
        g, gd = gamma(p, q), gamma_dot(p, q, qd)
        xdd = g[2:5] @ qdd + gd[2:5] @ qd
        # 1e-8 absolute on u = O(1..10) m/s^2: law and plant solve differently
        # arranged linear systems with condition <= ~1/sin(5 deg); round-off is
        # ~1e-12, the margin still catches any term error (>= 1e-3).
        np.testing.assert_allclose(xdd, u, rtol=0, atol=1e-8)


# ---------------------------------------------------------------------------
# 3. The modified efforts satisfy rows 1, 2, 4, 5 of (4.102) and (4.109)
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("p", PARAM_SETS)
@pytest.mark.parametrize("base", [math.pi, 0.0], ids=["theta3-theta2~pi", "theta3-theta2~0"])
def test_modified_efforts_satisfy_rows_and_modified_equation(p, base):
    rng = np.random.default_rng(SEED + 10)
    for q, qd in near_singular_states(p, N_STATES, SEED + 11, base, half_width=0.5 * DEG):
        u, u_dot = 5.0 * rng.normal(size=3), 20.0 * rng.normal(size=3)
        efforts = modified_law_efforts(p, q, qd, u, u_dot)
        qdd = joint_accelerations(p, q, qd, u)
        qddd = joint_jerks(p, q, qd, qdd, u_dot)
        rows = mass_matrix(p, q) @ qdd + bias_vector(p, q, qd)
        at = actuation_matrix_transpose(p, q)
        # lambda from rows 1, 2, 4 (0-based 0, 1, 3), whose T part is the identity.
        act = [0, 1, 3]
        np.testing.assert_array_equal(at[act, 2:5], np.eye(3))
        lam, *_ = np.linalg.lstsq(at[act, 0:2], rows[act] - efforts, rcond=None)
        mu = np.concatenate((lam, efforts))
        scale = max(np.max(np.abs(rows)), np.max(np.abs(at * mu)))
        resid = at @ mu - rows
        # 1e-9 relative to the largest term of the rows: round-off is ~1e-14.
        assert np.max(np.abs(resid[[0, 1, 3, 4]])) < 1e-9 * scale, resid
        h, psi = modified_equation(p, q, qd, qdd, qddd)
        assert abs(h @ lam - psi) < 1e-9 * max(abs(psi), np.max(np.abs(h * lam))), (h @ lam, psi)
        # Row 3 of (4.102) is NOT imposed: it is replaced (its residual is free).
        # The qddd really follows from u-dot (Eq. 4.123):
        g, gd = gamma(p, q), gamma_dot(p, q, qd)
        lhs = g @ qddd + 2.0 * gd @ qdd + gamma_ddot(p, q, qd, qdd) @ qd
        np.testing.assert_allclose(lhs, np.concatenate((np.zeros(2), u_dot)), rtol=0, atol=1e-9)


# ---------------------------------------------------------------------------
# 4. Blow-up on the inconsistent cubic, boundedness on the consistent sextic
# ---------------------------------------------------------------------------


def _ideal_state(p, motion, t):
    x_d, xd_d, xdd_d, xddd_d = motion.evaluate(t)
    q, qd = inverse_kinematics(p, x_d, xd_d)
    return q, qd, xdd_d, xddd_d


def _bisect(f, lo, hi, tol=1e-12):
    flo = f(lo)
    assert flo * f(hi) < 0.0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        fm = f(mid)
        if fm * flo > 0.0:
            lo, flo = mid, fm
        else:
            hi = mid
    return 0.5 * (lo + hi)


@pytest.fixture(scope="module")
def cubic():
    return plan_motion(DEFAULT, LinePath(), "cubic", 1.0).motion


@pytest.fixture(scope="module")
def consistent():
    return plan_motion(DEFAULT, LinePath(), "consistent", 1.0, ((0.62, 1.7),)).motion


def _singular_time(p, motion, lo, hi):
    def s(t):
        q, *_ = _ideal_state(p, motion, t)
        return math.sin(q[4] - q[2])

    return _bisect(s, lo, hi)


def test_regular_law_blows_up_on_inconsistent_cubic(cubic):
    p = DEFAULT
    t_s = _singular_time(p, cubic, 0.3, 0.6)
    assert abs(t_s - 0.461) < 5e-4  # Section 4.6: "reached when t = 0.461 s"

    def time_at(distance):
        return _bisect(
            lambda t: singularity_distance(_ideal_state(p, cubic, t)[0]) - distance, 0.0, t_s
        )

    peaks = []
    for distance in (5.0 * DEG, 0.05 * DEG):
        t = time_at(distance)
        q, qd, xdd_d, _ = _ideal_state(p, cubic, t)
        assert abs(singularity_distance(q) - distance) < 1e-9
        peaks.append(float(np.max(np.abs(regular_law_efforts(p, q, qd, xdd_d)))))
    print(
        f"cubic: t_s={t_s:.6f} s, max|T| at 5 deg {peaks[0]:.1f}, at 0.05 deg {peaks[1]:.1f}, "
        f"ratio {peaks[1] / peaks[0]:.1f}"
    )
    assert peaks[1] >= 10.0 * peaks[0]


def test_modified_law_bounded_through_singularity_on_consistent_sextic(consistent):
    p = DEFAULT
    t_s = _singular_time(p, consistent, 0.55, 0.7)
    assert abs(t_s - 0.62) < 1e-9  # the planner puts the singularity at T_d
    worst, inside = 0.0, 0
    for t in t_s + np.arange(-100, 101) * 1e-4:  # +-10 ms, 0.1 ms steps
        q, qd, xdd_d, xddd_d = _ideal_state(p, consistent, float(t))
        efforts = modified_law_efforts(p, q, qd, xdd_d, xddd_d)
        assert np.all(np.isfinite(efforts))
        worst = max(worst, float(np.max(np.abs(efforts))))
        inside += singularity_distance(q) < 0.5 * DEG
    print(
        f"sextic: max|T| over +-10 ms around T_d = {worst:.2f} ({inside} of 201 samples "
        f"inside the 0.5 deg neighbourhood)"
    )
    assert inside >= 50  # the grid does cover the neighbourhood (about +-5 ms of it)
    assert worst < 100.0


# ---------------------------------------------------------------------------
# 5. Command acceleration and command jerk
# ---------------------------------------------------------------------------


def test_command_acceleration_pd_and_pid_analytic():
    xdd_d = np.array([1.0, -2.0, 0.5])
    ed = np.array([0.1, 0.2, -0.3])
    e = np.array([0.01, -0.02, 0.03])
    ie = np.array([0.001, 0.002, -0.004])
    pd = binomial_gains(10.0, "PD")  # (20, 100, 0)
    np.testing.assert_allclose(
        command_acceleration(pd, xdd_d, ed, e, ie),
        xdd_d + 20.0 * ed + 100.0 * e,
        rtol=1e-15,
        atol=1e-15,
    )
    pid = binomial_gains(10.0, "PID")  # (30, 300, 1000)
    np.testing.assert_allclose(
        command_acceleration(pid, xdd_d, ed, e, ie),
        xdd_d + 30.0 * ed + 300.0 * e + 1000.0 * ie,
        rtol=1e-15,
        atol=1e-14,
    )
    u = command_acceleration(pid, xdd_d, ed, e, ie)
    xddd_d = np.array([3.0, 0.0, -1.0])
    np.testing.assert_allclose(
        command_jerk(pid, xddd_d, xdd_d, u, ed, e),
        xddd_d + 30.0 * (xdd_d - u) + 300.0 * ed + 1000.0 * e,
        rtol=1e-15,
        atol=1e-12,
    )
    # With zero errors, u = xdd_d and u-dot = xddd_d.
    z = np.zeros(3)
    np.testing.assert_array_equal(command_acceleration(pid, xdd_d, z, z, z), xdd_d)
    np.testing.assert_array_equal(command_jerk(pid, xddd_d, xdd_d, xdd_d, z, z), xddd_d)


def _poly_exp_derivs(coeffs, w, t, n):
    """Derivatives 0..n of (sum coeffs[k] t^k) e^{-w t} at t (d/dt: P -> P' - w P)."""
    poly = np.polynomial.Polynomial(coeffs)
    out = []
    for _ in range(n + 1):
        out.append(poly(t) * math.exp(-w * t))
        poly = poly.deriv() - w * poly
    return out


def _desired(t):
    """A smooth synthetic x_d(t) and its derivatives 0..3 (pose units)."""
    x = np.array([0.3 * math.sin(2 * t), 0.2 * math.cos(3 * t), 0.1 * t**3])
    xd = np.array([0.6 * math.cos(2 * t), -0.6 * math.sin(3 * t), 0.3 * t**2])
    xdd = np.array([-1.2 * math.sin(2 * t), -1.8 * math.cos(3 * t), 0.6 * t])
    xddd = np.array([-2.4 * math.cos(2 * t), 5.4 * math.sin(3 * t), 0.6])
    return x, xd, xdd, xddd


@pytest.mark.parametrize("controller_type", ["PD", "PID"])
def test_command_jerk_is_time_derivative_of_command_acceleration(controller_type):
    """Along a trajectory whose actual acceleration equals u, u-dot == d u / dt.

    With xdd == u the error obeys the closed-loop equation, whose solutions
    with binomial gains are poly(t) e^{-w0 t} (for PID this is the integral of
    the error, I = int e; e = I', e-dot = I'').  xdd = xdd_d - e-ddot is
    checked to equal u first, so the synthetic trajectory is what it claims.
    """
    w0 = 4.0
    gains = binomial_gains(w0, controller_type)
    coeffs = [[0.05, -0.2, 0.3], [-0.1, 0.4, 0.0], [0.02, 0.1, -0.5]]  # per component

    def signals(t):
        x_d, xd_d, xdd_d, xddd_d = _desired(t)
        if controller_type == "PID":
            d = [_poly_exp_derivs(c, w0, t, 3) for c in coeffs]  # I, e, e', e''
            ie, e, ed, edd = (np.array([di[k] for di in d]) for k in range(4))
        else:
            d = [_poly_exp_derivs(c[:2], w0, t, 2) for c in coeffs]  # e, e', e''
            e, ed, edd = (np.array([di[k] for di in d]) for k in range(3))
            ie = np.zeros(3)
        u = command_acceleration(gains, xdd_d, ed, e, ie)
        return u, xdd_d, xddd_d, ed, e, edd

    h = 1e-3
    for t in np.linspace(0.05, 1.5, 12):
        u, xdd_d, xddd_d, ed, e, edd = signals(t)
        # the construction: actual acceleration x-ddot = xdd_d - e-ddot equals u
        np.testing.assert_allclose(xdd_d - edd, u, rtol=0, atol=1e-12)
        up2, um2 = signals(t + 2 * h)[0], signals(t - 2 * h)[0]
        up1, um1 = signals(t + h)[0], signals(t - h)[0]
        du_num = (-up2 + 8 * up1 - 8 * um1 + um2) / (12 * h)  # 4th-order central difference
        # 1e-7 absolute: the truncation error of the stencil is h^4 |u^(5)| / 30
        # ~ 1e-12 * O(1e3) here, and the round-off ~ 1e-16 / h ~ 1e-13.
        np.testing.assert_allclose(
            command_jerk(gains, xddd_d, xdd_d, u, ed, e), du_num, rtol=0, atol=1e-7
        )


# ---------------------------------------------------------------------------
# 6. Gains and settings
# ---------------------------------------------------------------------------


def test_binomial_gains_values():
    assert binomial_gains(30.0, "PD") == (60.0, 900.0, 0.0)
    assert binomial_gains(30.0, "PID") == (90.0, 2700.0, 27000.0)
    assert binomial_gains(50.0, "PID") == (150.0, 7500.0, 125000.0)
    with pytest.raises(ValueError, match="'P'"):
        binomial_gains(30.0, "P")


def test_settings_defaults_and_gains():
    s = ControllerSettings()
    assert s.controller_type == "PD" and s.omega0 == 30.0
    assert s.singularity_eps == pytest.approx(math.radians(0.5))
    assert s.gains() == (60.0, 900.0, 0.0)
    assert ControllerSettings(controller_type="PID", omega0=50.0).gains() == (
        150.0,
        7500.0,
        125000.0,
    )
    assert s.effort_limits == (250.0, 300.0, 300.0)


@pytest.mark.parametrize(
    "kwargs, names",
    [
        (dict(singularity_eps=0.0), ["singularity_eps", "0.0"]),
        (dict(singularity_eps=-0.01), ["singularity_eps", "-0.01"]),
        (dict(singularity_eps=math.pi / 2), ["singularity_eps", repr(math.pi / 2)]),
        (dict(singularity_eps=2.0), ["singularity_eps", "2.0"]),
        (dict(blend_width=-0.01), ["blend_width", "-0.01", "[0, 1.56207] rad"]),
        (dict(blend_width=float("nan")), ["blend_width", "nan"]),
        (dict(blend_width=float("inf")), ["blend_width", "inf"]),
        (dict(blend_width=math.pi / 2), ["blend_width", "pi/2 - singularity_eps"]),
        (
            dict(singularity_eps=0.5, blend_width=1.1),
            ["blend_width", "1.1", "[0, 1.0708] rad", "pi/2 - singularity_eps"],
        ),
        (dict(blend_width="wide"), ["blend_width", "'wide'"]),
        (dict(omega0=-5.0), ["omega0", "-5.0"]),
        (dict(omega0=0.0), ["omega0", "0.0"]),
        (dict(omega0="abc"), ["omega0", "'abc'"]),
        (dict(omega0=float("nan")), ["omega0", "nan"]),
        (dict(c1=float("nan"), c2=1.0, c3=0.0), ["c1", "nan"]),
        (dict(c1=1.0, c2=float("nan"), c3=0.0), ["c2", "nan"]),
        (dict(c1=1.0, c2=2.0, c3=-3.0), ["c3", "-3.0"]),
        (dict(effort_limits=()), ["effort_limits", "[]", "one value per actuated joint"]),
        (dict(effort_limits=(250.0, -300.0, 300.0)), ["effort_limits", "-300.0"]),
        (dict(effort_limits=(250.0, 300.0, 0.0)), ["effort_limits", "0.0"]),
        (dict(controller_type="PIDD"), ["controller_type", "'PIDD'"]),
        (dict(controller_type="pd"), ["controller_type", "'pd'"]),
        (dict(c1=10.0), ["c1", "c2", "c3"]),
        (dict(c1=10.0, c2=20.0), ["c1", "c2", "c3"]),
        (dict(c3=1.0), ["c1", "c2", "c3"]),
    ],
)
def test_settings_invalid_values_raise_naming_them(kwargs, names):
    with pytest.raises(ValueError) as info:
        ControllerSettings(**kwargs)
    msg = str(info.value)
    for name in names:
        assert name in msg, (name, msg)


def test_settings_accept_a_band_up_to_pi_over_2():
    assert ControllerSettings().blend_width == 0.0  # the thesis' hard switch by default
    widest = ControllerSettings(singularity_eps=0.5, blend_width=math.pi / 2 - 0.5)
    assert widest.law_terms().blend_width == math.pi / 2 - 0.5
    assert ControllerSettings(blend_width=0).law_terms().blend_width == 0.0


def test_settings_explicit_gains_override_binomial():
    pid = ControllerSettings(controller_type="PID", omega0=30.0, c1=1.0, c2=2.0, c3=3.0)
    assert pid.gains() == (1.0, 2.0, 3.0)
    pd = ControllerSettings(controller_type="PD", omega0=30.0, c1=1.0, c2=2.0, c3=3.0)
    assert pd.gains() == (1.0, 2.0, 0.0)  # c3 is used by PID only
    zero = ControllerSettings(c1=0.0, c2=0.0, c3=0.0)
    assert zero.gains() == (0.0, 0.0, 0.0)


def test_settings_with_changes_validates_and_copies():
    s = ControllerSettings()
    t = s.with_changes(omega0=50.0, controller_type="PID")
    assert t.gains() == (150.0, 7500.0, 125000.0)
    assert s.omega0 == 30.0 and s.controller_type == "PD"  # original untouched
    with pytest.raises(ValueError, match="omega0"):
        s.with_changes(omega0=-1.0)
    with pytest.raises(ValueError, match="singularity_eps"):
        s.with_changes(singularity_eps=0.0)
    with pytest.raises(ValueError, match="effort_limits"):
        s.with_changes(effort_limits=())
    assert s.with_changes(effort_limits=(1.0, 2.0)).effort_limits == (1.0, 2.0)  # a five-bar's
    with pytest.raises(ValueError, match=r"effort_limits=\[1.0, 2.0\] must have 3 values"):
        check_hand_effort_limits(s.with_changes(effort_limits=(1.0, 2.0)))
    assert check_hand_effort_limits(s) is s


# ---------------------------------------------------------------------------
# 7. Saturation, switching and the sampled controller
# ---------------------------------------------------------------------------


def test_saturate_clips_and_reports():
    clipped, limited = saturate(np.array([300.0, -10.0, -400.0]), (250.0, 300.0, 300.0))
    np.testing.assert_array_equal(clipped, [250.0, -10.0, -300.0])
    np.testing.assert_array_equal(limited, [True, False, True])
    assert limited.dtype == bool
    clipped, limited = saturate(np.array([250.0, -300.0, 0.0]), (250.0, 300.0, 300.0))
    np.testing.assert_array_equal(clipped, [250.0, -300.0, 0.0])  # at the limit: not limited
    assert not limited.any()


def test_wrap_angle_number_and_array_agree():
    # switching_law wraps one run's angle error as a float, N runs' as an array: the same numbers.
    angles = np.concatenate((np.linspace(-20.0, 20.0, 4001), [0.0, math.pi, -math.pi, 3 * math.pi]))
    wrapped = wrap_angle(angles)
    assert np.all(np.abs(wrapped) <= math.pi)
    np.testing.assert_allclose(np.exp(1j * wrapped), np.exp(1j * angles), rtol=0, atol=1e-13)
    np.testing.assert_array_equal([wrap_angle(float(a)) for a in angles], wrapped)


def test_law_terms_are_built_once():
    settings = ControllerSettings(controller_type="PID", saturate=True)
    terms = settings.law_terms()
    assert settings.law_terms() is terms
    assert (terms.gains, terms.integrating, terms.saturate) == (settings.gains(), True, True)
    assert not terms.effort_limits.flags.writeable  # shared, so read only
    assert settings.with_changes(saturate=False).law_terms().saturate is False


def _time_at_distance(p, motion, distance, lo, hi):
    return _bisect(lambda t: singularity_distance(_ideal_state(p, motion, t)[0]) - distance, lo, hi)


def test_switching_law_chooses_mode(consistent):
    p = DEFAULT
    eps = 0.5 * DEG
    settings = ControllerSettings(singularity_eps=eps)
    for distance, expected in ((0.3 * DEG, MODIFIED), (0.7 * DEG, REGULAR), (5.0 * DEG, REGULAR)):
        t = _time_at_distance(p, consistent, distance, 0.5, 0.62)
        q, qd, xdd_d, xddd_d = _ideal_state(p, consistent, t)
        out = switching_law(settings, p, consistent, t, q, qd, np.zeros(3))
        assert out.mode == expected, (distance, out.mode)
        assert out.distance == pytest.approx(distance, abs=1e-9)
        # ideal state: errors vanish, so u = xdd_d and u-dot = xddd_d
        assert np.max(np.abs(out.error)) < 1e-9 and np.max(np.abs(out.velocity_error)) < 1e-9
        u = command_acceleration(
            settings.gains(), xdd_d, out.velocity_error, out.error, np.zeros(3)
        )
        if expected == MODIFIED:
            u_dot = command_jerk(settings.gains(), xddd_d, xdd_d, u, out.velocity_error, out.error)
            want = modified_law_efforts(p, q, qd, u, u_dot)
        else:
            want = regular_law_efforts(p, q, qd, u)
        np.testing.assert_allclose(out.efforts, want, rtol=1e-12, atol=1e-10)
        np.testing.assert_array_equal(out.demanded, out.efforts)
        assert not out.limited.any()
        # switching disabled: regular everywhere
        off = switching_law(
            settings.with_changes(switching=False), p, consistent, t, q, qd, np.zeros(3)
        )
        assert off.mode == REGULAR
        np.testing.assert_allclose(
            off.efforts, regular_law_efforts(p, q, qd, u), rtol=1e-12, atol=1e-10
        )
    # The same state (0.3 deg) with a narrower neighbourhood is outside it.
    t = _time_at_distance(p, consistent, 0.3 * DEG, 0.5, 0.62)
    q, qd, *_ = _ideal_state(p, consistent, t)
    narrow = settings.with_changes(singularity_eps=0.2 * DEG)
    assert switching_law(narrow, p, consistent, t, q, qd, np.zeros(3)).mode == REGULAR


def test_switching_law_saturates_when_enabled(consistent):
    p = DEFAULT
    settings = ControllerSettings(saturate=True, effort_limits=(1.0, 1.0, 1.0))
    q, qd, *_ = _ideal_state(p, consistent, 0.3)
    out = switching_law(settings, p, consistent, 0.3, q, qd, np.zeros(3))
    clipped, limited = saturate(out.demanded, (1.0, 1.0, 1.0))
    np.testing.assert_array_equal(out.efforts, clipped)
    np.testing.assert_array_equal(out.limited, limited)
    assert limited.any()  # the demanded efforts at t = 0.3 s exceed 1 N.m / 1 N


@pytest.mark.parametrize("controller_type", ["PD", "PID"])
def test_sampled_controller_integral(consistent, controller_type):
    p = DEFAULT
    dt = 1e-3
    ctrl = SampledController(
        ControllerSettings(controller_type=controller_type), p, consistent, dt=dt
    )
    q0, qd0 = project_onto_loop_closure(
        p, np.array([1.0439, 1.1960, 1.7023, 0.7729, 5.5501]), np.zeros(5)
    )  # thesis initial pose
    expected = np.zeros(3)
    gains = ctrl.settings.gains()
    for k in range(5):
        t = k * dt
        integral_before = ctrl.integral_error.copy()
        np.testing.assert_allclose(integral_before, expected, rtol=0, atol=1e-15)
        out = ctrl.step(t, q0, qd0)
        x_d, xd_d, xdd_d, _ = consistent.evaluate(t)
        e = x_d - platform_pose(p, q0)
        e[2] = math.remainder(e[2], 2 * math.pi)
        np.testing.assert_allclose(out.error, e, rtol=0, atol=1e-15)
        ed = xd_d - platform_velocity(p, q0, qd0)
        # the law used the integral accumulated over the previous samples
        u = command_acceleration(gains, xdd_d, ed, e, integral_before)
        np.testing.assert_allclose(
            out.efforts, regular_law_efforts(p, q0, qd0, u), rtol=1e-12, atol=1e-9
        )
        if controller_type == "PID":
            expected = expected + e * dt  # rectangle rule
    if controller_type == "PID":
        assert np.max(np.abs(ctrl.integral_error)) > 0.0
        np.testing.assert_allclose(ctrl.integral_error, expected, rtol=1e-14, atol=1e-17)
    else:
        np.testing.assert_array_equal(ctrl.integral_error, np.zeros(3))
