"""Tests of rpr_plant.model against an independent symbolic derivation.

The reference is derived here with sympy from first principles (Özdemir 2008,
Section 4.1): the mass-centre positions (4.34)-(4.38), the kinetic and
potential energies, Lagrange's equations, the corrected loop closure
(thesis-notes item 1) and the task equations (4.5)-(4.7).  None of the
closed forms (4.63)-(4.100) or (4.13)-(4.29) is copied; they are recomputed
by differentiation and the numerical implementation is compared with them at
random states, for the default parameters and for a non-default set with
alpha, beta != 0 (which would hide alpha/beta slips in the default case).
"""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest
import sympy as sp
from support import DEFAULT, OTHER, PARAM_SETS, consistent_states

from rpr_plant import arrays
from rpr_plant.arrays import batch_shape, components, stack_components
from rpr_plant.model import (
    ManipulatorBatch,
    ManipulatorParams,
    actuation_matrix_transpose,
    bias_vector,
    bias_vector_dot,
    consistency_residual,
    constraint_jacobian,
    drive_determinant,
    gamma,
    gamma_ddot,
    gamma_dot,
    inverse_kinematics,
    joint_accelerations,
    joint_jerks,
    loop_closure,
    mass_matrix,
    mass_matrix_dot,
    mass_matrix_entries,
    platform_pose,
    platform_velocity,
    potential_energy,
    project_onto_loop_closure,
    singularity_distance,
    singularity_sign,
    solve_mass_matrix,
    task_jacobian,
    total_energy,
)

# Absolute tolerance of the symbolic-vs-numeric comparisons.  The compared
# quantities are O(1..100) (masses ~1 kg, lengths ~1 m, rates ~N(0, 1),
# g = 9.81; the derivative terms are products of up to three rates), and both
# sides are evaluated in double precision along different but short
# operation sequences, so the expected discrepancy is a few ulp of O(100),
# i.e. ~1e-13.  1e-10 leaves three orders of magnitude of margin for
# round-off while still catching any real term error (those are >= 1e-3 here).
TOL = 1e-10

PARAM_NAMES = tuple(f.name for f in dataclasses.fields(ManipulatorParams))


N_STATES = 20
SEED = 20080601


# ---------------------------------------------------------------------------
# Independent symbolic derivation
# ---------------------------------------------------------------------------


def _derive() -> SimpleNamespace:
    """Derive every reference quantity symbolically and lambdify it.

    q, qd, qdd, qddd are plain symbols; d/dt is the chain-rule operator
    sum_i (df/dq_i qd_i + df/dqd_i qdd_i + df/dqdd_i qddd_i).  The parameters
    stay symbolic so that one derivation serves every parameter set.
    """
    q = sp.symbols("theta1 zeta1 theta2 zeta2 theta3", real=True)
    qd = sp.symbols("theta1_d zeta1_d theta2_d zeta2_d theta3_d", real=True)
    qdd = sp.symbols("theta1_dd zeta1_dd theta2_dd zeta2_dd theta3_dd", real=True)
    qddd = sp.symbols("theta1_ddd zeta1_ddd theta2_ddd zeta2_ddd theta3_ddd", real=True)
    par = sp.symbols(PARAM_NAMES, real=True)
    P = SimpleNamespace(**dict(zip(PARAM_NAMES, par)))
    t1, z1, t2, z2, t3 = q
    t1d, _, t2d, _, t3d = qd
    half = sp.Rational(1, 2)

    chain = list(zip(q + qd + qdd, qd + qdd + qddd))

    def ddt(expr):
        return sum((sp.diff(expr, x) * xd for x, xd in chain), sp.S.Zero)

    def ddt_mat(mat):
        return mat.applyfunc(ddt)

    def unit(angle):  # e^{j angle} as a Cartesian column
        return sp.Matrix([sp.cos(angle), sp.sin(angle)])

    # Mass-centre positions, Eqs. (4.34)-(4.38).
    r = [
        P.g1 * unit(t1),
        (z1 - P.g2) * unit(t1),
        P.g3 * unit(t2),
        (z2 - P.g4) * unit(t2),
        z1 * unit(t1) + P.g5 * unit(t3 + P.beta),
    ]
    masses = [P.m1, P.m2, P.m3, P.m4, P.m5]
    inertias = [P.I1, P.I2, P.I3, P.I4, P.I5]
    omegas = [t1d, t1d, t2d, t2d, t3d]
    v = [ddt_mat(ri) for ri in r]

    K = sum(
        (
            half * m * vi.dot(vi) + half * inertia * w**2
            for m, vi, inertia, w in zip(masses, v, inertias, omegas)
        ),
        sp.S.Zero,
    )
    U = P.gravity * sum((m * ri[1] for m, ri in zip(masses, r)), sp.S.Zero)
    L = K - U

    # Lagrange's equations: d/dt dL/dqd_i - dL/dq_i = M qdd + B.
    lhs = sp.Matrix([ddt(sp.diff(L, qd[i])) - sp.diff(L, q[i]) for i in range(5)])
    M = sp.hessian(K, qd)
    B = (lhs - M * sp.Matrix(qdd)).applyfunc(sp.expand)
    assert not (B.free_symbols & set(qdd)), "B must not depend on qdd"
    assert not (M.free_symbols & set(qd)), "M must not depend on qd"
    Mdot = ddt_mat(M)
    Bdot = ddt_mat(B)

    # Loop closure (4.1 corrected, 4.2) and task equations (4.5)-(4.7).
    phi = sp.Matrix(
        [
            z1 * sp.cos(t1) + P.b * sp.cos(t3) - P.a - z2 * sp.cos(t2),
            z1 * sp.sin(t1) + P.b * sp.sin(t3) - z2 * sp.sin(t2),
        ]
    )
    f = sp.Matrix(
        [
            z1 * sp.cos(t1) + P.c * sp.cos(t3 + P.alpha),
            z1 * sp.sin(t1) + P.c * sp.sin(t3 + P.alpha),
            t3,
        ]
    )
    G = sp.Matrix.vstack(phi, f).jacobian(sp.Matrix(q))
    Gd = ddt_mat(G)
    Gdd = ddt_mat(Gd)
    assert not (Gdd.free_symbols & set(qddd))

    # Z^T of Eq. (4.86), written out, and A^T = [Gamma^G^T  Z^T] (4.104).
    ZT = sp.Matrix([[1, 0, 0], [0, 1, 0], [0, 0, 0], [0, 0, 1], [0, 0, 0]])
    AT = sp.Matrix.hstack(G[0:2, :].T, ZT)

    args = (q, qd, qdd, par)
    exprs = dict(
        M=M,
        B=B,
        Mdot=Mdot,
        Bdot=Bdot,
        G=G,
        Gd=Gd,
        Gdd=Gdd,
        phi=phi,
        f=f,
        U=U,
        E=K + U,
        K=K,
        AT=AT,
        detAT=AT.det(),
    )
    funcs = {}
    for name, expr in exprs.items():
        fn = sp.lambdify(args, expr, modules="numpy", cse=True)
        funcs[name] = fn

    def evaluate(name, p, qv, qdv=None, qddv=None):
        zeros = np.zeros(5)
        pv = [getattr(p, n) for n in PARAM_NAMES]
        out = funcs[name](qv, zeros if qdv is None else qdv, zeros if qddv is None else qddv, pv)
        return np.array(out, dtype=float).squeeze()

    return SimpleNamespace(evaluate=evaluate)


@pytest.fixture(scope="module")
def ref() -> SimpleNamespace:
    """The symbolic reference, derived once per test session of this module."""
    return _derive()


@pytest.fixture(scope="module")
def states() -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """N_STATES random (q, qd, qdd): zeta in [0.5, 1.5], angles anywhere."""
    rng = np.random.default_rng(SEED)
    out = []
    for _ in range(N_STATES):
        q = rng.uniform(-3.0 * math.pi, 3.0 * math.pi, 5)
        q[[1, 3]] = rng.uniform(0.5, 1.5, 2)
        out.append((q, rng.normal(size=5), rng.normal(size=5)))
    return out


def _close(got, want, what):
    np.testing.assert_allclose(np.asarray(got, dtype=float), want, rtol=0.0, atol=TOL, err_msg=what)


# ---------------------------------------------------------------------------
# Symbolic vs numeric
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("p", PARAM_SETS)
def test_mass_matrix(ref, states, p):
    for q, _, _ in states:
        _close(mass_matrix(p, q), ref.evaluate("M", p, q), f"M at q={q}")


@pytest.mark.parametrize("p", PARAM_SETS)
def test_structured_mass_solve_inverts_the_mass_matrix(states, p):
    """solve_mass_matrix (used by the forward dynamics) against the matrix it inverts.

    M x = r to 1e-10 for the symbolic-vs-numeric tolerance's reasons (M is
    O(1) and well conditioned here), for one state and for all at once.
    """
    rng = np.random.default_rng(11)
    qs = np.array([q for q, _, _ in states])
    rs = rng.normal(size=qs.shape)
    for q, r in zip(qs, rs):
        x = solve_mass_matrix(mass_matrix_entries(p, q))(r.tolist())
        _close(mass_matrix(p, q) @ np.array(x), r, f"M M^-1 r at q={q}")
    batch = solve_mass_matrix(mass_matrix_entries(p, qs))([rs[:, i] for i in range(5)])
    _close(np.einsum("nij,jn->ni", mass_matrix(p, qs), np.array(batch)), rs, "batched M M^-1 r")


@pytest.mark.parametrize("p", PARAM_SETS)
def test_bias_vector(ref, states, p):
    for q, qd, _ in states:
        _close(bias_vector(p, q, qd), ref.evaluate("B", p, q, qd), f"B at q={q}, qd={qd}")


@pytest.mark.parametrize("p", PARAM_SETS)
def test_mass_matrix_dot(ref, states, p):
    for q, qd, _ in states:
        _close(
            mass_matrix_dot(p, q, qd), ref.evaluate("Mdot", p, q, qd), f"M-dot at q={q}, qd={qd}"
        )


@pytest.mark.parametrize("p", PARAM_SETS)
def test_bias_vector_dot(ref, states, p):
    for q, qd, qdd in states:
        _close(
            bias_vector_dot(p, q, qd, qdd),
            ref.evaluate("Bdot", p, q, qd, qdd),
            f"B-dot at q={q}, qd={qd}, qdd={qdd}",
        )


@pytest.mark.parametrize("p", PARAM_SETS)
def test_gamma_and_its_blocks(ref, states, p):
    for q, _, _ in states:
        g_ref = ref.evaluate("G", p, q)
        _close(gamma(p, q), g_ref, f"Gamma at q={q}")
        _close(constraint_jacobian(p, q), g_ref[0:2], f"Gamma^G at q={q}")
        _close(task_jacobian(p, q), g_ref[2:5], f"Gamma^P at q={q}")


@pytest.mark.parametrize("p", PARAM_SETS)
def test_gamma_dot(ref, states, p):
    for q, qd, _ in states:
        _close(gamma_dot(p, q, qd), ref.evaluate("Gd", p, q, qd), f"Gamma-dot at q={q}, qd={qd}")


@pytest.mark.parametrize("p", PARAM_SETS)
def test_gamma_ddot(ref, states, p):
    for q, qd, qdd in states:
        _close(
            gamma_ddot(p, q, qd, qdd),
            ref.evaluate("Gdd", p, q, qd, qdd),
            f"Gamma-ddot at q={q}, qd={qd}, qdd={qdd}",
        )


@pytest.mark.parametrize("p", PARAM_SETS)
def test_loop_closure_and_platform_pose(ref, states, p):
    for q, qd, _ in states:
        _close(loop_closure(p, q), ref.evaluate("phi", p, q), f"phi at q={q}")
        _close(platform_pose(p, q), ref.evaluate("f", p, q), f"x at q={q}")
        _close(
            platform_velocity(p, q, qd),
            ref.evaluate("G", p, q)[2:5] @ qd,
            f"x-dot at q={q}, qd={qd}",
        )


@pytest.mark.parametrize("p", PARAM_SETS)
def test_energies(ref, states, p):
    for q, qd, _ in states:
        _close(potential_energy(p, q), ref.evaluate("U", p, q), f"U at q={q}")
        _close(total_energy(p, q, qd), ref.evaluate("E", p, q, qd), f"E at q={q}, qd={qd}")


@pytest.mark.parametrize("p", PARAM_SETS)
def test_actuation_matrix_and_drive_determinant(ref, states, p):
    for q, _, _ in states:
        at = actuation_matrix_transpose(p, q)
        _close(at, ref.evaluate("AT", p, q), f"A^T at q={q}")
        det_ref = float(ref.evaluate("detAT", p, q))
        assert drive_determinant(p, q) == pytest.approx(det_ref, rel=0.0, abs=TOL)
        assert drive_determinant(p, q) == pytest.approx(np.linalg.det(at), rel=0.0, abs=TOL)


# ---------------------------------------------------------------------------
# Singularity measures
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "delta, distance, sign",
    [
        (math.pi + 0.01, 0.01, -1.0),
        (0.02, 0.02, 1.0),
        (2.0 * math.pi - 0.03, 0.03, 1.0),
        (-math.pi + 0.04, 0.04, -1.0),
        (-0.05, 0.05, 1.0),
        (3.0 * math.pi - 0.06, 0.06, -1.0),
        (math.pi / 2.0, math.pi / 2.0, None),  # midway: sign is round-off, not tested
        (math.pi / 2.0 - 0.01, math.pi / 2.0 - 0.01, 1.0),
        (math.pi / 2.0 + 0.01, math.pi / 2.0 - 0.01, -1.0),
    ],
)
@pytest.mark.parametrize("theta2", [0.0, 1.7, -4.0])
def test_singularity_distance_and_sign(delta, distance, sign, theta2):
    q = np.array([1.0, 1.2, theta2, 0.8, theta2 + delta])
    assert singularity_distance(q) == pytest.approx(distance, abs=1e-12)
    assert 0.0 <= singularity_distance(q) <= math.pi / 2.0
    if sign is not None:
        assert singularity_sign(q) == sign


def test_drive_determinant_vanishes_at_collinearity():
    q = np.array([0.3, 1.1, 1.2, 0.9, 1.2 + math.pi])
    assert abs(drive_determinant(DEFAULT, q)) < 1e-15
    assert abs(np.linalg.det(actuation_matrix_transpose(DEFAULT, q))) < 1e-14


# ---------------------------------------------------------------------------
# Inverse kinematics and projection
# ---------------------------------------------------------------------------


def _wrap(angle):
    """Angle difference mapped to (-pi, pi]."""
    return -((-np.asarray(angle) + math.pi) % (2.0 * math.pi) - math.pi)


@pytest.mark.parametrize("p", PARAM_SETS)
def test_inverse_kinematics_round_trip_from_joints(p):
    for q, qd in consistent_states(p, N_STATES, SEED + 1):
        x, xd = platform_pose(p, q), platform_velocity(p, q, qd)
        q_ik, qd_ik = inverse_kinematics(p, x, xd)
        np.testing.assert_allclose(
            _wrap(q_ik[[0, 2, 4]] - q[[0, 2, 4]]), 0.0, atol=1e-12, err_msg=f"angles, q={q}"
        )
        np.testing.assert_allclose(
            q_ik[[1, 3]], q[[1, 3]], rtol=0, atol=1e-12, err_msg=f"lengths, q={q}"
        )
        np.testing.assert_allclose(qd_ik, qd, rtol=0, atol=1e-12, err_msg=f"rates, q={q}")
        assert -math.pi < q_ik[0] <= math.pi and -math.pi < q_ik[2] <= math.pi
        assert q_ik[4] == x[2]


@pytest.mark.parametrize("p", PARAM_SETS)
def test_inverse_kinematics_then_forward(p):
    rng = np.random.default_rng(SEED + 2)
    checked = 0
    while checked < N_STATES:
        x = np.array(
            [
                rng.uniform(-0.5, 1.5),
                rng.uniform(0.2, 1.5),
                rng.uniform(-2.0 * math.pi, 2.0 * math.pi),
            ]
        )
        xd = rng.normal(size=3)
        q, qd = inverse_kinematics(p, x, xd)
        if min(q[1], q[3]) < 0.3:
            continue
        checked += 1
        np.testing.assert_allclose(platform_pose(p, q), x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(platform_velocity(p, q, qd), xd, rtol=0, atol=1e-12)
        assert np.max(np.abs(loop_closure(p, q))) < 1e-14
        assert np.max(np.abs(constraint_jacobian(p, q) @ qd)) < 1e-13
        # Without a rate the inverse kinematics returns a zero rate.
        q0, qd0 = inverse_kinematics(p, x)
        np.testing.assert_array_equal(q0, q)
        np.testing.assert_allclose(qd0, 0.0, atol=0)


@pytest.mark.parametrize("p", PARAM_SETS)
def test_project_onto_loop_closure(p):
    rng = np.random.default_rng(SEED + 3)
    checked = 0
    while checked < N_STATES:
        q = rng.uniform(-3.0 * math.pi, 3.0 * math.pi, 5)
        q[[1, 3]] = rng.uniform(0.5, 1.5, 2)
        qd = rng.normal(size=5)
        qc, qdc = project_onto_loop_closure(p, q, qd)
        if qc[3] < 0.3:
            continue
        checked += 1
        assert qc.shape == (5,) and qdc.shape == (5,)
        assert np.max(np.abs(loop_closure(p, qc))) < 1e-14, q
        assert np.max(np.abs(constraint_jacobian(p, qc) @ qdc)) < 1e-13, (q, qd)
        np.testing.assert_array_equal(qc[[0, 1, 4]], q[[0, 1, 4]])
        np.testing.assert_array_equal(qdc[[0, 1, 4]], qd[[0, 1, 4]])
        assert qc[3] > 0.0
        # theta2 lands on the 2*pi branch nearest to the given theta2 ...
        assert abs(qc[2] - q[2]) <= math.pi + 1e-12
        # ... so shifting the input by whole turns shifts the output with it,
        for k in (-2, 1, 3):
            shifted = qc.copy()
            shifted[2] += 2.0 * math.pi * k
            qs, qds = project_onto_loop_closure(p, shifted, qdc)
            assert qs[2] == pytest.approx(qc[2] + 2.0 * math.pi * k, abs=1e-12)
            np.testing.assert_allclose(qs[[0, 1, 3, 4]], qc[[0, 1, 3, 4]], rtol=0, atol=1e-14)
            np.testing.assert_allclose(qds, qdc, rtol=0, atol=1e-12)
        # ... and a consistent state is a fixed point.
        qf, qdf = project_onto_loop_closure(p, qc, qdc)
        np.testing.assert_allclose(qf, qc, rtol=0, atol=1e-14)
        np.testing.assert_allclose(qdf, qdc, rtol=0, atol=1e-13)


def test_thesis_initial_pose():
    """Section 4.6 joint values; see thesis-notes item 2 (x_P0 = 0.795 is a misprint)."""
    p = DEFAULT
    q = np.array([1.0439, 1.1960, 1.7023, 0.7729, 5.5501])
    # The printed values (4 decimals) close the loop to ~1e-4 m.
    assert np.max(np.abs(loop_closure(p, q))) < 1e-3
    qc, qdc = project_onto_loop_closure(p, q, np.zeros(5))
    assert np.max(np.abs(loop_closure(p, qc))) < 1e-14
    np.testing.assert_allclose(qdc, 0.0, atol=0)
    # The projection moves theta2, zeta2 by no more than the printed rounding.
    assert abs(qc[2] - q[2]) < 1e-3 and abs(qc[3] - q[3]) < 1e-3
    x = platform_pose(p, qc)
    # Measured: x_P = 0.75003 m, y_P = 0.89996 m, theta3 = 317.9976 deg, i.e.
    # the 3-decimal values hold to 5e-4 m (half a unit of the last digit).
    assert x[0] == pytest.approx(0.750, abs=5e-4)
    assert x[1] == pytest.approx(0.900, abs=5e-4)
    # theta3 is the joint value itself (Eq. 4.7), kept by the projection; 318 deg rounded to
    # 4 decimals in rad is within 5e-5 rad = 0.0029 deg of it (5.5501 rad = 317.9976 deg).
    assert x[2] == q[4]
    assert math.degrees(x[2]) == pytest.approx(318.0, abs=math.degrees(5e-5))
    assert abs(x[0] - 0.795) > 0.04  # not the printed x_P0


# ---------------------------------------------------------------------------
# ManipulatorParams
# ---------------------------------------------------------------------------

SECTION_4_6 = dict(
    a=1.0,
    b=0.4,
    c=0.2,
    alpha=0.0,
    m1=2.0,
    m2=1.5,
    m3=2.0,
    m4=1.5,
    m5=1.0,
    I1=0.05,
    I2=0.03,
    I3=0.05,
    I4=0.03,
    I5=0.02,
    g1=0.15,
    g2=0.15,
    g3=0.15,
    g4=0.15,
    g5=0.15,
    beta=0.0,
    gravity=9.81,
)


def test_params_defaults_are_section_4_6():
    assert DEFAULT.to_dict() == SECTION_4_6
    assert ManipulatorParams.from_dict(SECTION_4_6) == DEFAULT
    assert ManipulatorParams.from_dict({}) == DEFAULT


def test_params_scaled_changes_masses_and_inertias_only():
    for base in (DEFAULT, OTHER):
        s = base.scaled(0.95)
        for name in PARAM_NAMES:
            want = getattr(base, name)
            if name[0] in "mI" and name[1:].isdigit():
                want *= 0.95
            assert getattr(s, name) == pytest.approx(want, rel=1e-15, abs=0.0), name
        assert base.scaled(1.0) == base
    with pytest.raises(ValueError, match="mass_scale"):
        DEFAULT.scaled(0.0)
    with pytest.raises(ValueError, match="mass_scale"):
        DEFAULT.scaled(-1.0)


@pytest.mark.parametrize(
    "name, value",
    [
        ("m1", -1.0),
        ("m5", 0.0),
        ("a", -0.1),
        ("b", 0.0),
        ("I3", -0.01),
        ("g2", -0.15),
        ("gravity", -9.81),
        ("m2", float("nan")),
        ("alpha", float("nan")),
        ("c", float("inf")),
        ("beta", float("-inf")),
    ],
)
def test_params_invalid_values_raise_naming_the_parameter(name, value):
    with pytest.raises(ValueError, match=name):
        ManipulatorParams(**{name: value})
    with pytest.raises(ValueError, match=name):
        ManipulatorParams.from_dict({name: value})


def test_params_non_number_raises():
    with pytest.raises(ValueError, match="m3"):
        ManipulatorParams(m3="2.0")


def test_params_from_dict_unknown_key_raises_naming_it():
    with pytest.raises(ValueError, match="mass_6"):
        ManipulatorParams.from_dict({"m1": 2.0, "mass_6": 1.0})


def test_params_from_dict_accepts_ints_and_round_trips():
    p = ManipulatorParams.from_dict({"a": 2, "m5": 3})
    assert p.a == 2.0 and isinstance(p.a, float)
    assert p.m5 == 3.0 and isinstance(p.m5, float)
    assert ManipulatorParams.from_dict(OTHER.to_dict()) == OTHER


def test_loop_closure_bias_is_gamma_dot_times_qd() -> None:
    """Gamma-dot^G qd in closed form equals the (sympy-checked) Gamma-dot rows times qd."""
    from rpr_plant.model import gamma_dot, loop_closure_bias

    rng = np.random.default_rng(7)
    p = ManipulatorParams()
    for _ in range(20):
        q = np.concatenate(
            (
                rng.uniform(-3, 3, 1),
                rng.uniform(0.5, 1.5, 1),
                rng.uniform(-3, 3, 1),
                rng.uniform(0.5, 1.5, 1),
                rng.uniform(-3, 3, 1),
            )
        )
        qd = rng.normal(size=5)
        np.testing.assert_allclose(
            loop_closure_bias(p, q, qd), gamma_dot(p, q, qd)[0:2] @ qd, rtol=0, atol=1e-12
        )


def test_structured_gamma_solve_and_rate_product_match_the_matrices() -> None:
    """solve_gamma and gamma_rate_product equal the (sympy-checked) Gamma and Gamma-dot forms."""
    from rpr_plant.model import gamma, gamma_dot, gamma_rate_product, solve_gamma

    rng = np.random.default_rng(11)
    for p in (ManipulatorParams(), ManipulatorParams(alpha=0.3, beta=0.2, c=0.25)):
        for _ in range(20):
            q = np.concatenate(
                (
                    rng.uniform(-3, 3, 1),
                    rng.uniform(0.5, 1.5, 1),
                    rng.uniform(-3, 3, 1),
                    rng.uniform(0.5, 1.5, 1),
                    rng.uniform(-3, 3, 1),
                )
            )
            qd, rhs = rng.normal(size=5), rng.normal(size=5)
            # Gamma is well conditioned for zeta in [0.5, 1.5] (|Gamma| = zeta1 zeta2):
            # 1e-12 is round-off
            np.testing.assert_allclose(
                gamma(p, q) @ solve_gamma(p, q, rhs), rhs, rtol=0, atol=1e-12
            )
            np.testing.assert_allclose(
                gamma_rate_product(p, q, qd), gamma_dot(p, q, qd) @ qd, rtol=0, atol=1e-12
            )


# ---------------------------------------------------------------------------
# Joint rates of a platform motion (Eqs. 4.163, 4.211), beside Gamma
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("p", PARAM_SETS)
def test_joint_accelerations_and_jerks_realise_the_platform_motion(p):
    """Eq. (4.12) and its derivative (4.123), with the sympy-checked Gamma, Gamma-dot, Gamma-ddot.

    Gamma qdd + Gamma-dot qd = [0, 0, xdd] (4.163) and Gamma qddd + 2 Gamma-dot
    qdd + Gamma-ddot qd = [0, 0, xddd] (4.211), to 1e-11 on O(1..10) terms
    (Gamma is well conditioned for zeta in [0.5, 1.5]: round-off only).
    """
    rng = np.random.default_rng(SEED + 4)
    for q, qd in consistent_states(p, N_STATES, SEED + 5):
        xdd, xddd = rng.normal(size=3), 10.0 * rng.normal(size=3)
        g, gd = gamma(p, q), gamma_dot(p, q, qd)
        qdd = joint_accelerations(p, q, qd, xdd)
        want = np.concatenate((np.zeros(2), xdd))
        np.testing.assert_allclose(g @ qdd + gd @ qd, want, rtol=0, atol=1e-11)
        qddd = joint_jerks(p, q, qd, qdd, xddd)
        lhs = g @ qddd + 2.0 * gd @ qdd + gamma_ddot(p, q, qd, qdd) @ qd
        np.testing.assert_allclose(lhs, np.concatenate((np.zeros(2), xddd)), rtol=0, atol=1e-11)
        # Gamma-dot given by the caller is used as it is.
        np.testing.assert_array_equal(joint_jerks(p, q, qd, qdd, xddd, gd), qddd)


# ---------------------------------------------------------------------------
# One implementation for one state and for a batch (rpr_plant.arrays, ManipulatorBatch)
# ---------------------------------------------------------------------------

_BATCH_FUNCTIONS = {
    "loop_closure": lambda p, q, qd, qdd: loop_closure(p, q),
    "platform_pose": lambda p, q, qd, qdd: platform_pose(p, q),
    "platform_velocity": lambda p, q, qd, qdd: platform_velocity(p, q, qd),
    "gamma": lambda p, q, qd, qdd: gamma(p, q),
    "gamma_dot": lambda p, q, qd, qdd: gamma_dot(p, q, qd),
    "gamma_ddot": lambda p, q, qd, qdd: gamma_ddot(p, q, qd, qdd),
    "mass_matrix": lambda p, q, qd, qdd: mass_matrix(p, q),
    "mass_matrix_dot": lambda p, q, qd, qdd: mass_matrix_dot(p, q, qd),
    "bias_vector": lambda p, q, qd, qdd: bias_vector(p, q, qd),
    "bias_vector_dot": lambda p, q, qd, qdd: bias_vector_dot(p, q, qd, qdd),
    "actuation_matrix_transpose": lambda p, q, qd, qdd: actuation_matrix_transpose(p, q),
    "total_energy": lambda p, q, qd, qdd: total_energy(p, q, qd),
    "singularity_distance": lambda p, q, qd, qdd: singularity_distance(q),
    "singularity_sign": lambda p, q, qd, qdd: singularity_sign(q),
    "consistency_residual": lambda p, q, qd, qdd: consistency_residual(p, q, qd, qdd),
    "joint_accelerations": lambda p, q, qd, qdd: joint_accelerations(p, q, qd, qdd[..., 2:5]),
    "joint_jerks": lambda p, q, qd, qdd: joint_jerks(p, q, qd, qdd, qd[..., 0:3]),
    "inverse_kinematics": lambda p, q, qd, qdd: np.concatenate(
        inverse_kinematics(p, platform_pose(p, q), platform_velocity(p, q, qd)), axis=-1
    ),
    "project_onto_loop_closure": lambda p, q, qd, qdd: np.concatenate(
        project_onto_loop_closure(p, q, qd), axis=-1
    ),
}


@pytest.mark.parametrize("name", sorted(_BATCH_FUNCTIONS))
def test_a_batch_equals_its_runs_one_by_one(name):
    """Run i of a batch (states (N, 5), a ManipulatorBatch) equals the single-state call.

    The single state takes the math path, the batch numpy's: the two may round
    differently by an ulp, hence 1e-12 relative (norm-wise) and not equality.
    """
    fn = _BATCH_FUNCTIONS[name]
    params = [DEFAULT, OTHER, DEFAULT.scaled(0.95), OTHER.scaled(1.05)]
    states = consistent_states(DEFAULT, len(params), SEED + 6)
    rng = np.random.default_rng(SEED + 7)
    q = np.array([s[0] for s in states])
    qd = np.array([s[1] for s in states])
    qdd = rng.normal(size=q.shape)
    batch = ManipulatorParams.stack(params)
    got = fn(batch, q, qd, qdd)
    shared = fn(DEFAULT, q, qd, qdd)  # one parameter set for every run of the batch
    for i, p in enumerate(params):
        want = np.asarray(fn(p, q[i], qd[i], qdd[i]), dtype=float)
        scale = max(float(np.max(np.abs(want))), 1.0)
        np.testing.assert_allclose(got[i], want, rtol=0, atol=1e-12 * scale, err_msg=f"run {i}")
        if p is DEFAULT:
            np.testing.assert_allclose(shared[i], want, rtol=0, atol=1e-12 * scale)


def test_manipulator_batch_stacks_takes_and_validates():
    batch = ManipulatorParams.stack([DEFAULT, OTHER, DEFAULT])
    assert isinstance(batch, ManipulatorBatch) and len(batch) == 3
    for name in PARAM_NAMES:
        column = getattr(batch, name)
        assert column.shape == (3,) and column.dtype == np.float64
        assert column.tolist() == [getattr(p, name) for p in (DEFAULT, OTHER, DEFAULT)]
        with pytest.raises(ValueError, match="read-only"):
            column[0] = 1.0
    rows = batch.take(np.array([False, True, True]))
    assert isinstance(rows, ManipulatorBatch) and len(rows) == 2
    assert rows.alpha.tolist() == [OTHER.alpha, DEFAULT.alpha]
    assert batch.take(np.array([1])).m5.tolist() == [OTHER.m5]
    # One parameter set serves every run: taking runs of it gives itself.
    assert DEFAULT.take(np.array([True, False])) is DEFAULT
    with pytest.raises(ValueError, match="one ManipulatorParams or more"):
        ManipulatorParams.stack([])
    with pytest.raises(ValueError, match="one ManipulatorParams or more"):
        ManipulatorParams.stack([DEFAULT, {"a": 1.0}])


@pytest.mark.parametrize(
    "change, message",
    [
        ({"b": np.array([0.4, 0.0])}, r"parameter b=0\.0 of run 1 must be > 0"),
        ({"I3": np.array([-0.01, 0.05])}, r"parameter I3=-0\.01 of run 0 must be >= 0"),
        ({"alpha": np.array([0.0, np.nan])}, r"alpha=nan of run 1 must be a finite number"),
        ({"m1": np.array([2.0, 2.0, 2.0])}, r"m1 has shape \(3,\).*one shape \(N,\)"),
        ({"gravity": np.float64(9.81)}, r"gravity has shape \(\).*one shape \(N,\)"),
        ({"g5": np.array(["x", "y"])}, r"g5 must be an array of numbers"),
    ],
)
def test_manipulator_batch_rejects_what_a_parameter_set_would(change, message):
    columns = {name: np.full(2, getattr(DEFAULT, name)) for name in PARAM_NAMES}
    with pytest.raises(ValueError, match=message):
        ManipulatorBatch(**{**columns, **change})


def test_components_split_and_join_one_state_and_a_batch():
    q = np.array([0.1, 1.2, -0.3, 0.9, 2.5])
    parts = components(q)
    assert parts == q.tolist() and all(type(c) is float for c in parts)
    assert components(parts) is parts  # split once, pass the list on
    np.testing.assert_array_equal(stack_components(*parts), q)
    qs = np.stack((q, 2.0 * q))
    columns = components(qs)
    assert len(columns) == 5 and all(c.shape == (2,) for c in columns)
    np.testing.assert_array_equal(stack_components(*columns), qs)
    # A shared number among batch columns is broadcast.
    np.testing.assert_array_equal(stack_components(columns[0], 0.0), [[0.1, 0.0], [0.2, 0.0]])
    assert batch_shape(1.0, 2) == () and batch_shape(1.0, qs, columns[0]) == (2, 5)


def test_map_vectors_stacks_a_batch_into_one_call_with_the_same_values():
    """One state: fn per vector; a batch: one call on the stack, equal bit for bit to fn per vector.

    The rows of a batch are independent draws; fn mixes the components with a per-run array
    (as forward_dynamics' solve does with M's entries) and with a shared number.
    """
    rng = np.random.default_rng(7)
    scale = rng.uniform(0.5, 2.0, 4)
    calls = []

    def fn(v):
        calls.append(1)
        return [v[0] * scale + v[1], v[1] / scale - 3.0 * v[2], v[0] * v[2]]

    vectors = [[rng.normal(size=4), rng.normal(size=4), 0.5] for _ in range(3)]
    stacked = arrays.map_vectors(fn, *vectors)
    assert len(calls) == 1 and len(stacked) == 3
    for got, vector in zip(stacked, vectors):
        for g, want in zip(got, fn(vector)):
            np.testing.assert_array_equal(g, want)
    one_state = [[0.1, 0.2, 0.3], [1.0, -1.0, 2.0]]
    scale = 1.5
    assert arrays.map_vectors(fn, *one_state) == [fn(v) for v in one_state]


@pytest.mark.parametrize(
    "fn, args",
    [
        (arrays.sin, (0.7,)),
        (arrays.cos, (-2.1,)),
        (arrays.hypot, (0.3, -0.4)),
        (arrays.arctan2, (-0.4, -0.3)),
        (arrays.rint, (2.5,)),
        (arrays.rint, (-1.4999,)),
        (arrays.fmod, (-7.5, math.pi)),
        (arrays.fabs, (-3.25,)),
        (arrays.minimum, (0.25, -1.0)),
        (arrays.select, (True, 1.0, -1.0)),
        (arrays.select, (False, 1.0, -1.0)),
        (arrays.logical_and, (True, False)),
        (arrays.logical_and, (True, True)),
        (arrays.any_true, (False,)),
        (arrays.all_finite, (math.inf,)),
        (arrays.all_finite, (1.0,)),
    ],
)
def test_scalar_and_array_paths_of_the_elementwise_functions_agree(fn, args):
    """The math path (one state) and numpy's (a batch) give the same values."""
    scalar = fn(*args)
    assert not arrays.is_batch(scalar)
    batch = fn(*(np.array([a, a]) for a in args))
    if fn in (arrays.any_true, arrays.all_finite):  # a reduction: one flag for the batch
        assert batch == scalar
    else:
        assert arrays.is_batch(batch) and batch.shape == (2,)
        np.testing.assert_allclose(batch, [scalar, scalar], rtol=1e-15, atol=0)
