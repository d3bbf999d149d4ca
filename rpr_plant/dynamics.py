"""Constrained forward dynamics of the 2-RPR manipulator and its integrator.

Layering as in robotics-toolbox-python: :mod:`rpr_plant.model` gives the
terms, this module solves Eq. (4.101) for the accelerations and integrates
them with a fixed-step classical Runge-Kutta scheme.  Drift of the loop
closure is removed by an exact projection after every step
(:func:`rpr_plant.model.project_onto_loop_closure`), not by Baumgarte
stabilisation, so phi(q) stays at round-off level (about 1e-15 m).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from rpr_plant.model import (
    ACTUATED_JOINTS,
    ManipulatorParams,
    bias_vector,
    constraint_jacobian,
    loop_closure_bias,
    mass_matrix,
    project_onto_loop_closure,
)

DEFAULT_STEP = 1e-3
"""Integration step of the thesis' simulations [s]."""


def generalised_efforts(efforts: np.ndarray) -> np.ndarray:
    """Z^T T of Eq. (4.83): actuator efforts (..., 3) placed on their joints, shape (..., 5)."""
    efforts = np.asarray(efforts, dtype=float)
    zt = np.zeros(efforts.shape[:-1] + (5,))
    zt[..., list(ACTUATED_JOINTS)] = efforts
    return zt


def forward_dynamics(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray,
                     efforts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (4.101) with the acceleration-level loop closure.

    Solves

        [ M        -Gamma^G^T ] [ qdd    ]   [ Z^T T - B            ]
        [ Gamma^G   0         ] [ lambda ] = [ -Gamma-dot^G qd       ]

    for the joint accelerations qdd (..., 5) [rad/s^2, m/s^2] and the Lagrange
    multipliers lambda (..., 2) [N] given efforts T = [T1, F1, F2] (..., 3).
    """
    gg = constraint_jacobian(p, q)
    kkt = np.zeros(gg.shape[:-2] + (7, 7))
    kkt[..., 0:5, 0:5] = mass_matrix(p, q)
    kkt[..., 0:5, 5:7] = -gg.mT
    kkt[..., 5:7, 0:5] = gg
    rhs = np.concatenate((generalised_efforts(efforts) - bias_vector(p, q, qd),
                          -loop_closure_bias(p, q, qd)), axis=-1)
    sol = np.linalg.solve(kkt, rhs) if rhs.ndim == 1 else np.linalg.solve(kkt, rhs[..., None])[..., 0]
    return sol[..., 0:5], sol[..., 5:7]


def rk4(f: Callable[[float, np.ndarray], np.ndarray], t: float, y: np.ndarray,
        dt: float) -> np.ndarray:
    """One classical fourth-order Runge-Kutta step of y' = f(t, y) from t to t + dt."""
    k1 = f(t, y)
    k2 = f(t + 0.5 * dt, y + 0.5 * dt * k1)
    k3 = f(t + 0.5 * dt, y + 0.5 * dt * k2)
    k4 = f(t + dt, y + dt * k3)
    return y + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def state_derivative(p: ManipulatorParams, y: np.ndarray, efforts: np.ndarray) -> np.ndarray:
    """d/dt [q, qd] under efforts T (..., 3): shape (..., 10)."""
    qdd, _ = forward_dynamics(p, y[..., 0:5], y[..., 5:10], efforts)
    return np.concatenate((y[..., 5:10], qdd), axis=-1)


def rk4_step(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray, efforts: np.ndarray,
             dt: float = DEFAULT_STEP) -> tuple[np.ndarray, np.ndarray]:
    """Advance (q, qd) by one RK4 step of ``dt`` [s] with the efforts T (..., 3) held.

    The result is projected onto the loop closure.  Returns (q, qd), shape (..., 5) each.
    """
    efforts = np.asarray(efforts, dtype=float)
    y = rk4(lambda _t, yy: state_derivative(p, yy, efforts), 0.0,
            np.concatenate((q, qd), axis=-1), dt)
    return project_onto_loop_closure(p, y[..., 0:5], y[..., 5:10])
