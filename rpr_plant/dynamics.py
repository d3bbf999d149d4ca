"""Constrained forward dynamics of the 2-RPR manipulator and its integrator.

Layering as in robotics-toolbox-python: :mod:`rpr_plant.model` gives the
terms, this module solves Eq. (4.101) for the accelerations and integrates
them with a fixed-step classical Runge-Kutta scheme.  Drift of the loop
closure is removed by an exact projection after every step
(:func:`rpr_plant.model.project_onto_loop_closure`), not by Baumgarte
stabilisation, so phi(q) stays at round-off level (about 1e-15 m).

Like the model, every function takes one state (q of shape (5,)) or a batch
(q of shape (N, 5)); see :mod:`rpr_plant.arrays`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rpr_plant.arrays import Component, Components, components, map_vectors, stack_components
from rpr_plant.model import (
    ACTUATED_JOINTS,
    JointVector,
    Manipulator,
    bias_terms,
    configuration,
    constraint_jacobian_rows,
    loop_closure_bias_terms,
    mass_matrix_entries,
    project_onto_loop_closure,
    solve_mass_matrix,
)

__all__ = [
    "DEFAULT_STEP",
    "forward_dynamics",
    "generalised_efforts",
    "rk4",
    "rk4_step",
    "state_derivative",
]

DEFAULT_STEP = 1e-3
"""Integration step of the thesis' simulations [s]."""


def generalised_efforts(efforts: JointVector) -> np.ndarray:
    """Z^T T of Eq. (4.83): the actuator efforts placed on their joints.

    Parameters
    ----------
    efforts : JointVector, shape (..., 3) [N.m, N, N]
        T = [T1, F1, F2].

    Returns
    -------
    ndarray, shape (..., 5) [N.m, N, N.m, N, N.m]
        Zero on the unactuated joints theta2 and theta3.
    """
    efforts = np.asarray(efforts, dtype=float)
    zt = np.zeros(efforts.shape[:-1] + (5,))
    zt[..., list(ACTUATED_JOINTS)] = efforts
    return zt


def forward_dynamics(
    p: Manipulator, q: JointVector, qd: JointVector, efforts: JointVector
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (4.101) with the acceleration-level loop closure: accelerations and multipliers.

    Solves

        [ M        -Gamma^G^T ] [ qdd    ]   [ Z^T T - B            ]
        [ Gamma^G   0         ] [ lambda ] = [ -Gamma-dot^G qd       ]

    by its structure rather than as a dense 7x7 system: with a = M^-1 (Z^T T - B)
    and W = M^-1 Gamma^G^T (both from :func:`~rpr_plant.model.solve_mass_matrix`,
    the three right sides solved together: :func:`~rpr_plant.arrays.map_vectors`),
    the loop closure gives the 2x2 system (Gamma^G W) lambda = -Gamma-dot^G qd - Gamma^G a
    (the Schur complement, positive definite away from constraint
    singularities), and qdd = a + W lambda.

    Parameters
    ----------
    p : Manipulator
        The plant's parameters (one set, or N).
    q, qd : JointVector, shape (..., 5)
        Joint positions [rad, m, rad, m, rad] and velocities [rad/s, m/s, ...].
    efforts : JointVector, shape (..., 3) [N.m, N, N]
        Actuator efforts T = [T1, F1, F2].

    Returns
    -------
    qdd : ndarray, shape (..., 5) [rad/s^2, m/s^2, rad/s^2, m/s^2, rad/s^2]
    lam : ndarray, shape (..., 2) [N]
        The Lagrange multipliers of the loop closure.
    """
    q, qd = configuration(p, q), components(qd)  # split once for the four model terms
    solve = solve_mass_matrix(mass_matrix_entries(p, q))
    g1, g2 = constraint_jacobian_rows(p, q)
    bias = bias_terms(p, q, qd)
    closure_x, closure_y = loop_closure_bias_terms(p, q, qd)
    applied: Components = [0.0] * 5  # Z^T T, Eq. (4.83)
    for joint, effort in zip(ACTUATED_JOINTS, components(efforts)):
        applied[joint] = effort

    def solved(r: Components) -> Components:
        """M^-1 r, then the products of the two rows of Gamma^G with it."""
        x = solve(r)
        return [*x, _dot(g1, x), _dot(g2, x)]

    (*a, g1a, g2a), (*w1, s11, _), (*w2, s12, s22) = map_vectors(
        solved, [zt - b for zt, b in zip(applied, bias)], g1, g2
    )
    r1, r2 = -closure_x - g1a, -closure_y - g2a
    det = s11 * s22 - s12 * s12
    lam1, lam2 = (r1 * s22 - r2 * s12) / det, (s11 * r2 - s12 * r1) / det
    return (
        stack_components(*(ai + wi1 * lam1 + wi2 * lam2 for ai, wi1, wi2 in zip(a, w1, w2))),
        stack_components(lam1, lam2),
    )


def _dot(u: Components, v: Components) -> Component:
    """sum_i u_i v_i of two five-component vectors."""
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2] + u[3] * v[3] + u[4] * v[4]


def rk4(
    f: Callable[[float, np.ndarray], np.ndarray], t: float, y: np.ndarray, dt: float
) -> np.ndarray:
    """One classical fourth-order Runge-Kutta step of y' = f(t, y) from t to t + dt [s].

    Parameters
    ----------
    f : callable
        The right side f(t, y), returning an array shaped like y.
    t : float
        Start of the step [s].
    y : ndarray, shape (..., n)
        The state at t.
    dt : float
        Step [s].

    Returns
    -------
    ndarray, shape (..., n)
        The state at t + dt.
    """
    k1 = f(t, y)
    k2 = f(t + 0.5 * dt, y + 0.5 * dt * k1)
    k3 = f(t + 0.5 * dt, y + 0.5 * dt * k2)
    k4 = f(t + dt, y + dt * k3)
    return y + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def state_derivative(p: Manipulator, y: np.ndarray, efforts: JointVector) -> np.ndarray:
    """d/dt [q, qd] under the efforts T (..., 3) [N.m, N, N], by Eq. (4.101).

    Parameters
    ----------
    y : ndarray, shape (..., 10)
        The state [q, qd].

    Returns
    -------
    ndarray, shape (..., 10)
        [qd, qdd].
    """
    qdd, _ = forward_dynamics(p, y[..., 0:5], y[..., 5:10], efforts)
    return np.concatenate((y[..., 5:10], qdd), axis=-1)


def rk4_step(
    p: Manipulator,
    q: JointVector,
    qd: JointVector,
    efforts: JointVector,
    dt: float = DEFAULT_STEP,
) -> tuple[np.ndarray, np.ndarray]:
    """Advance (q, qd) by one RK4 step of ``dt`` [s] with the efforts T (..., 3) held.

    The result is projected onto the loop closure.

    Returns
    -------
    q, qd : ndarray, shape (..., 5) each
    """
    efforts = np.asarray(efforts, dtype=float)
    y = rk4(
        lambda _t, yy: state_derivative(p, yy, efforts), 0.0, np.concatenate((q, qd), axis=-1), dt
    )
    return project_onto_loop_closure(p, y[..., 0:5], y[..., 5:10])
