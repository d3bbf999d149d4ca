"""Invariants of rpr_plant.dynamics.

The constrained equations of motion, energy conservation and the
work-energy balance under RK4 with projection, and the order of the
Runge-Kutta scheme.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from support import DEFAULT, PARAM_SETS, consistent_states

from rpr_plant.dynamics import (
    DEFAULT_STEP,
    forward_dynamics,
    generalised_efforts,
    rk4,
    rk4_step,
    state_derivative,
)
from rpr_plant.model import (
    ManipulatorParams,
    actuation_matrix_transpose,
    bias_vector,
    constraint_jacobian,
    gamma_dot,
    inverse_kinematics,
    loop_closure,
    mass_matrix,
    potential_energy,
    project_onto_loop_closure,
    total_energy,
)

ACTUATED = [0, 1, 3]  # theta1, zeta1, zeta2 (Eq. 4.86), written out independently
TOL = 1e-10  # round-off on O(1..100) terms, as in test_model.py


# Thesis initial pose (Section 4.6); the platform pose depends on theta1,
# zeta1, theta3 only, and the projection makes theta2, zeta2 exact.
Q_THESIS = np.array([1.0439, 1.1960, 1.7023, 0.7729, 5.5501])


def _kinetic(p, q, qd):
    return 0.5 * float(qd @ mass_matrix(p, q) @ qd)


# ---------------------------------------------------------------------------
# Equations of motion
# ---------------------------------------------------------------------------


def test_generalised_efforts_is_z_transpose():
    np.testing.assert_array_equal(
        generalised_efforts(np.array([1.5, -2.0, 3.25])), [1.5, -2.0, 0.0, 3.25, 0.0]
    )


@pytest.mark.parametrize("p", PARAM_SETS)
def test_forward_dynamics_satisfies_constrained_equations(p):
    efforts = 5.0 * np.random.default_rng(12).normal(size=(20, 3))
    for (q, qd), T in zip(consistent_states(p, 20, 11), efforts):
        qdd, lam = forward_dynamics(p, q, qd, T)
        assert qdd.shape == (5,) and lam.shape == (2,)
        gg = constraint_jacobian(p, q)
        zt_t = np.zeros(5)
        zt_t[ACTUATED] = T
        # Eq. (4.101): M qdd + B = Z^T T + Gamma^G^T lambda.
        res = mass_matrix(p, q) @ qdd + bias_vector(p, q, qd) - zt_t - gg.T @ lam
        assert np.max(np.abs(res)) < TOL, res
        # Acceleration-level loop closure: Gamma^G qdd + Gamma-dot^G qd = 0.
        res2 = gg @ qdd + gamma_dot(p, q, qd)[0:2] @ qd
        assert np.max(np.abs(res2)) < TOL, res2
        # Inverse dynamics (4.102): A^T mu = M qdd + B gives back mu = [lambda, T].
        mu = np.linalg.solve(
            actuation_matrix_transpose(p, q), mass_matrix(p, q) @ qdd + bias_vector(p, q, qd)
        )
        np.testing.assert_allclose(mu, np.concatenate((lam, T)), rtol=0, atol=1e-8)
        # state_derivative packs [qd, qdd].
        y = np.concatenate((q, qd))
        np.testing.assert_allclose(
            state_derivative(p, y, T), np.concatenate((qd, qdd)), rtol=0, atol=1e-13
        )


def test_forward_dynamics_is_linear_in_efforts():
    p = DEFAULT
    q, qd = project_onto_loop_closure(p, Q_THESIS, np.array([1.0, 0.3, 0.0, 0.0, -1.0]))
    a0, l0 = forward_dynamics(p, q, qd, np.zeros(3))
    T1, T2 = np.array([1.0, -2.0, 0.5]), np.array([-0.3, 4.0, 2.0])
    a1, l1 = forward_dynamics(p, q, qd, T1)
    a2, l2 = forward_dynamics(p, q, qd, T2)
    a12, l12 = forward_dynamics(p, q, qd, T1 + T2)
    np.testing.assert_allclose(a12 - a0, (a1 - a0) + (a2 - a0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(l12 - l0, (l1 - l0) + (l2 - l0), rtol=0, atol=1e-12)


# ---------------------------------------------------------------------------
# Energy under RK4 + projection
# ---------------------------------------------------------------------------


def _simulate(p, q, qd, efforts, steps, dt=DEFAULT_STEP):
    """Run rk4_step; return E, K, actuated joints (arrays), min zeta, max |phi|, |Gamma^G qd|."""
    energies, kinetic, actuated = [], [], []
    zeta_min, phi_max, vel_max = min(q[1], q[3]), 0.0, 0.0
    energies.append(total_energy(p, q, qd))
    kinetic.append(_kinetic(p, q, qd))
    actuated.append(q[ACTUATED].copy())
    for _ in range(steps):
        q, qd = rk4_step(p, q, qd, efforts, dt)
        energies.append(total_energy(p, q, qd))
        kinetic.append(_kinetic(p, q, qd))
        actuated.append(q[ACTUATED].copy())
        zeta_min = min(zeta_min, q[1], q[3])
        phi_max = max(phi_max, float(np.max(np.abs(loop_closure(p, q)))))
        vel_max = max(vel_max, float(np.max(np.abs(constraint_jacobian(p, q) @ qd))))
    return (
        np.array(energies),
        np.array(kinetic),
        np.array(actuated),
        zeta_min,
        phi_max,
        vel_max,
        q,
        qd,
    )


# Zero gravity, zero efforts: the motion is free; the first one passes
# through a drive singularity (theta3 - theta2 -> pi), which the forward
# dynamics does not care about.  Both keep zeta >= 0.58 m for 2 s.
@pytest.mark.parametrize(
    "qd_leg1_platform",
    [
        pytest.param((1.0, 0.3, -1.0), id="through-drive-singularity"),
        pytest.param((-0.8, -0.2, 0.5), id="away-from-singularity"),
    ],
)
def test_energy_conserved_without_gravity(qd_leg1_platform):
    p = ManipulatorParams(gravity=0.0)
    t1d, z1d, t3d = qd_leg1_platform
    q, qd = project_onto_loop_closure(p, Q_THESIS, np.array([t1d, z1d, 0.0, 0.0, t3d]))
    E, _, _, zeta_min, phi_max, vel_max, _, _ = _simulate(p, q, qd, np.zeros(3), 2000)
    assert zeta_min > 0.5  # the test premise: far from kinematic singularities
    # Measured: relative drift ~3e-14 over 2 s (2000 steps of 1 ms).
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-8
    assert phi_max < 1e-9 and vel_max < 1e-9


def test_energy_conserved_with_gravity():
    """Free fall from below the bases (zeta only grows), 2 s, zero efforts.

    Starting above the bases instead (thesis pose), the mechanism falls
    through zeta -> 0 (a leg passing within ~1 mm of its base), where any
    fixed-step integrator loses accuracy; that is not a defect of the model.
    """
    p = DEFAULT
    q, qd = inverse_kinematics(p, np.array([0.5, -0.8, 5.55]), np.array([0.3, 0.2, 1.0]))
    E, K, _, zeta_min, phi_max, vel_max, _, _ = _simulate(p, q, qd, np.zeros(3), 2000)
    assert zeta_min > 0.5
    assert K[-1] > 100.0  # it really falls: ~20 m in 2 s, K grows from 2 J to ~760 J
    # Measured: max |E - E0| ~1e-11 J with |E0| = 32 J (datum at A), i.e. 4e-13
    # relative to |E0| and ~2e-14 relative to the final kinetic energy.
    assert np.max(np.abs(E - E[0])) / abs(E[0]) < 1e-8
    assert np.max(np.abs(E - E[0])) / np.max(K) < 1e-8
    assert phi_max < 1e-9 and vel_max < 1e-9


@pytest.mark.parametrize("efforts", [np.array([0.5, 1.0, -1.0]), np.array([-1.0, 2.0, 3.0])])
def test_work_energy_balance_with_constant_efforts(efforts):
    """Gravity 0, constant T: E(t) - E(0) = T . (q_act(t) - q_act(0)).

    The constraint forces do no work (Gamma^G qd = 0), so the work of the
    held efforts is exactly T times the actuated-joint displacement; it is
    checked for single steps and accumulated over 1 s.
    """
    p = ManipulatorParams(gravity=0.0)
    q, qd = inverse_kinematics(p, np.array([0.75, 0.9, 5.5501]), np.array([0.3, 0.2, 1.0]))
    E, _, qa, zeta_min, phi_max, _, _, _ = _simulate(p, q, qd, efforts, 1000)
    assert zeta_min > 0.5
    work = (qa - qa[0]) @ efforts
    assert abs(E[-1] - E[0]) > 0.1  # the efforts do a noticeable amount of work
    # Measured: ~2e-14 J accumulated, ~1e-16 J per step.
    assert np.max(np.abs((E - E[0]) - work)) < 1e-9
    per_step = np.diff(E) - np.diff(qa, axis=0) @ efforts
    assert np.max(np.abs(per_step)) < 1e-12
    assert phi_max < 1e-9


def test_potential_energy_only_changes_with_gravity():
    q, qd = project_onto_loop_closure(DEFAULT, Q_THESIS, np.array([1.0, 0.3, 0.0, 0.0, -1.0]))
    p0 = ManipulatorParams(gravity=0.0)
    assert potential_energy(p0, q) == 0.0
    assert total_energy(p0, q, qd) == pytest.approx(_kinetic(DEFAULT, q, qd), rel=1e-15)


# ---------------------------------------------------------------------------
# Runge-Kutta scheme
# ---------------------------------------------------------------------------


def _integrate(f, y0, t_end, n):
    dt, t, y = t_end / n, 0.0, np.asarray(y0, dtype=float)
    for _ in range(n):
        y = rk4(f, t, y, dt)
        t += dt
    return y


def test_rk4_exponential_decay_fourth_order():
    f = lambda _t, y: -y  # noqa: E731
    errors = []
    for n in (10, 20, 40):  # dt = 0.1, 0.05, 0.025 to t = 1
        y = _integrate(f, np.array([1.0]), 1.0, n)
        # On y' = -y one RK4 step multiplies y by the degree-4 Taylor
        # polynomial of e^{-h}, so the discrete solution is known exactly.
        h = 1.0 / n
        assert y[0] == pytest.approx((1.0 - h + h**2 / 2 - h**3 / 6 + h**4 / 24) ** n, rel=1e-14)
        errors.append(abs(y[0] - math.exp(-1.0)))
    # Global error ~ t e^{-t} dt^4 / 120 (leading term): 3.3e-7 at dt = 0.1.
    assert 2.5e-7 < errors[0] < 4e-7
    for coarse, fine in zip(errors, errors[1:]):
        assert 15.0 < coarse / fine < 17.0  # halving dt divides the error by 2^4


def test_rk4_time_argument_exact_for_cubic_rate():
    # y' = 4 t^3: RK4 reduces to Simpson's rule, exact for cubic integrands,
    # which needs the stage times t, t + dt/2, t + dt/2, t + dt.
    y = rk4(lambda t, _y: np.array([4.0 * t**3]), 0.7, np.array([0.7**4]), 0.5)
    assert y[0] == pytest.approx(1.2**4, rel=1e-14)


def test_rk4_step_fourth_order_on_the_manipulator():
    """Integrate 0.2 s with dt = 20, 10, 5 ms against a 0.5 ms reference."""
    p = DEFAULT
    q0, qd0 = project_onto_loop_closure(p, Q_THESIS, np.array([1.0, 0.3, 0.0, 0.0, -1.0]))
    T = np.array([2.0, 30.0, 10.0])

    def run(n):
        q, qd = q0, qd0
        for _ in range(n):
            q, qd = rk4_step(p, q, qd, T, 0.2 / n)
        return np.concatenate((q, qd))

    y_ref = run(400)
    errors = [np.max(np.abs(run(n) - y_ref)) for n in (10, 20, 40)]
    for coarse, fine in zip(errors, errors[1:]):
        assert 12.0 < coarse / fine < 20.0, errors


def test_rk4_step_defaults_and_output():
    p = DEFAULT
    q, qd = project_onto_loop_closure(p, Q_THESIS, np.array([1.0, 0.3, 0.0, 0.0, -1.0]))
    assert DEFAULT_STEP == 1e-3
    q1, qd1 = rk4_step(p, q, qd, [1.0, 2.0, 3.0])
    q2, qd2 = rk4_step(p, q, qd, np.array([1.0, 2.0, 3.0]), 1e-3)
    np.testing.assert_array_equal(q1, q2)
    np.testing.assert_array_equal(qd1, qd2)
    assert q1.shape == (5,) and qd1.shape == (5,)
    # Inputs are not modified in place.
    q_copy, qd_copy = q.copy(), qd.copy()
    rk4_step(p, q, qd, np.zeros(3))
    np.testing.assert_array_equal(q, q_copy)
    np.testing.assert_array_equal(qd, qd_copy)
