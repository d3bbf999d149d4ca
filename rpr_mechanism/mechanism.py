"""A mechanism built from its description, and Chapter 2's quantities as functions of it.

:func:`load_mechanism` reads a description directory, reduces it to the plane, loads (or
derives) its kernels and checks what needs the equations: the closure rows independent, A
square, the loop closing near ``home``.  The functions below take the :class:`Mechanism` first
(as Pinocchio's algorithms take their model) and serve one state -- q of shape (m,) -- and a
batch -- q (..., m) -- with the same code.  A mechanism carries its inertial parameters (4 per
body, :data:`rpr_mechanism.derivation.BODY_PARAMETERS`, bodies in URDF link order): the URDF's,
or a model error's (:meth:`Mechanism.scaled`, :meth:`Mechanism.with_factors`); N models side by
side (:meth:`Mechanism.stack`) carry parameters (N, P) and evaluate a batch of N states.

Shapes: m open-tree joints (``Mechanism.joint_names``, URDF order), n actuated joints = task
coordinates, k = m - n closure rows.  Units: SI, radians; a joint vector holds rad for revolute
and m for prismatic joints.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from rpr_mechanism.description import Description, load_description
from rpr_mechanism.errors import DescriptionError
from rpr_mechanism.kernels import Kernels, load_kernels
from rpr_mechanism.planar import PlanarTree, planar_tree

__all__ = [
    "CLOSURE_TOLERANCE",
    "ROW_TIE",
    "Mechanism",
    "actuation_matrix_transpose",
    "bias",
    "bias_dot",
    "consistency_residual",
    "consistent_path_acceleration",
    "forward_dynamics",
    "frame_positions",
    "gamma",
    "gamma_ddot_qd",
    "gamma_dot",
    "inverse_dynamics",
    "joint_accelerations",
    "joint_jerks",
    "joint_velocities",
    "load_mechanism",
    "loop_closure",
    "mass_matrix",
    "mass_matrix_dot",
    "modified_inverse_dynamics",
    "modified_law_efforts",
    "regular_law_efforts",
    "potential_energy",
    "singular_combination",
    "signed_singularity_measure",
    "singularity_distance",
    "solve_closure",
    "task_pose",
    "task_velocity",
    "total_energy",
]

ROW_TIE = 1e-9
"""Relative difference below which two rows of Eq. (2.9) are equally dependent (a tie)."""

CLOSURE_TOLERANCE = 1e-12
"""|phi| [m, rad] at which :func:`solve_closure` stops."""


@dataclass(frozen=True, eq=False)
class Mechanism:
    """A planar parallel mechanism: its description, plane, kernels and indices.

    ``actuated`` are the indices in q of ``name_mot`` (the rows of Z, Eq. 2.7, in the effort
    vector's order); ``unactuated`` the others, in q order; ``singular_row`` the index of the
    unactuated joint whose row the modified equation replaces when rows tie (Eq. 2.9);
    ``parameters`` the inertial parameters, (P,) for one model or (N, P) for N (the URDF's
    unless changed); ``home`` the closed configuration solved near the description's ``home``.
    """

    description: Description
    tree: PlanarTree
    kernels: Kernels
    actuated: tuple[int, ...]
    unactuated: tuple[int, ...]
    singular_row: int | None
    parameters: np.ndarray
    home: np.ndarray

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The open tree's joints, in the order of q (URDF order)."""
        return self.tree.joint_names

    @property
    def actuated_names(self) -> tuple[str, ...]:
        """The actuated joints, in the order of the effort vector (``name_mot``)."""
        return self.description.actuated

    @property
    def task_names(self) -> tuple[str, ...]:
        """The task coordinates (``task``)."""
        return self.description.task

    @property
    def name(self) -> str:
        """The robot's name in the URDF."""
        return self.description.name

    def joint_index(self, name: str) -> int:
        """The index in q of the joint ``name``."""
        return self.joint_names.index(name)

    @property
    def effector_branch(self) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """(on, off): indices in q of the joints from the root to the effector, and the others.

        The task pose depends on the first alone; the closure is solved for the others
        (:func:`rpr_mechanism.kinematics.project_onto_closure`).
        """
        frame = self.tree.frames[self.description.effector]
        on = tuple(sorted(step[0] for step in frame.path if step[0] >= 0))
        return on, tuple(i for i in range(len(self.joint_names)) if i not in on)

    @property
    def body_names(self) -> tuple[str, ...]:
        """The links with mass, in the order of the parameter vector (4 entries each)."""
        return tuple(body.link for body in self.tree.bodies)

    def with_parameters(self, parameters: np.ndarray) -> Mechanism:
        """The same mechanism with other inertial parameters, (P,) or (N, P)."""
        parameters = np.asarray(parameters, dtype=float)
        if parameters.shape[-1] != self.parameters.shape[-1]:
            raise ValueError(
                f"{parameters.shape[-1]} inertial parameters given, "
                f"{self.parameters.shape[-1]} expected (4 per body)"
            )
        return replace(self, parameters=parameters)

    def scaled(self, mass_scale: float) -> Mechanism:
        """Every mass and moment of inertia times ``mass_scale`` (the centres kept)."""
        return self.with_factors({"mass": mass_scale, "inertia": mass_scale})

    def with_factors(
        self, factors: dict[str, float], bodies: tuple[str, ...] | None = None
    ) -> Mechanism:
        """Parameters times factors by kind (``mass``, ``centre``, ``inertia``), on ``bodies``.

        ``centre`` scales both components of a body's centre; ``bodies`` defaults to all.
        """
        table = np.array(self.parameters, copy=True).reshape(self.parameters.shape[:-1] + (-1, 4))
        rows = [self.body_names.index(b) for b in (self.body_names if bodies is None else bodies)]
        columns = {"mass": [0], "centre": [1, 2], "inertia": [3]}
        for kind, factor in factors.items():
            if kind not in columns:
                raise ValueError(f"unknown parameter kind {kind!r}; known: mass, centre, inertia")
            table[(Ellipsis, *np.ix_(rows, columns[kind]))] *= factor
        return replace(self, parameters=table.reshape(self.parameters.shape))

    @staticmethod
    def stack(mechanisms: list[Mechanism]) -> Mechanism:
        """N models of one mechanism side by side: parameters (N, P)."""
        first = mechanisms[0]
        if any(m.description.digest != first.description.digest for m in mechanisms):
            raise ValueError("only models of one mechanism can be stacked")
        return replace(first, parameters=np.stack([m.parameters for m in mechanisms]))

    def take(self, rows: np.ndarray) -> Mechanism:
        """The models ``rows`` of a stack (parameters (N, P))."""
        return replace(self, parameters=self.parameters[rows])


def _kernel(
    mechanism: Mechanism, name: str, *vectors: np.ndarray, inertial: bool = False
) -> np.ndarray:
    """The generated kernel ``name`` at the vectors (and the inertial parameters if asked)."""
    arrays = [np.asarray(v, dtype=float) for v in vectors]
    if inertial:
        arrays.append(mechanism.parameters)
    return mechanism.kernels.evaluate(name, *arrays)


def loop_closure(mechanism: Mechanism, q: np.ndarray) -> np.ndarray:
    """phi(q) of Eq. (2.1), p_B - p_A per loop (and the angle of a '6d' loop) [m, rad], (..., k)."""
    return _kernel(mechanism, "closure", q)


def task_pose(mechanism: Mechanism, q: np.ndarray) -> np.ndarray:
    """f(q) of Eq. (2.3): the task coordinates [m, rad], shape (..., n)."""
    return _kernel(mechanism, "task", q)


def gamma(mechanism: Mechanism, q: np.ndarray) -> np.ndarray:
    """Gamma = [Gamma^G; Gamma^P] of Eq. (2.5), shape (..., m, m)."""
    return _kernel(mechanism, "gamma", q)


def gamma_dot(mechanism: Mechanism, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Gamma-dot of Eq. (2.6) [1/s], shape (..., m, m)."""
    return _kernel(mechanism, "gamma_dot", q, qd)


def gamma_ddot_qd(
    mechanism: Mechanism, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
) -> np.ndarray:
    """Gamma-ddot qd of Eq. (2.14), shape (..., m)."""
    return _kernel(mechanism, "gamma_ddot_qd", q, qd, qdd)


def mass_matrix(
    mechanism: Mechanism,
    q: np.ndarray,
) -> np.ndarray:
    """M(q) of Eq. (2.7), the open tree's inertia matrix, shape (..., m, m)."""
    return _kernel(mechanism, "mass", q, inertial=True)


def mass_matrix_dot(
    mechanism: Mechanism,
    q: np.ndarray,
    qd: np.ndarray,
) -> np.ndarray:
    """M-dot of Eq. (2.12), shape (..., m, m)."""
    return _kernel(mechanism, "mass_dot", q, qd, inertial=True)


def bias(
    mechanism: Mechanism,
    q: np.ndarray,
    qd: np.ndarray,
) -> np.ndarray:
    """B(q, qd) of Eq. (2.7): Coriolis, centrifugal and gravity terms [N, N.m], shape (..., m)."""
    return _kernel(mechanism, "bias", q, qd, inertial=True)


def bias_dot(
    mechanism: Mechanism,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
) -> np.ndarray:
    """B-dot of Eq. (2.12) [N/s, N.m/s], shape (..., m)."""
    return _kernel(mechanism, "bias_dot", q, qd, qdd, inertial=True)


def potential_energy(
    mechanism: Mechanism,
    q: np.ndarray,
) -> np.ndarray:
    """U(q) of the bodies in gravity [J], shape (...)."""
    return _kernel(mechanism, "potential", q, inertial=True)[..., 0]


def total_energy(
    mechanism: Mechanism,
    q: np.ndarray,
    qd: np.ndarray,
) -> np.ndarray:
    """qd^T M qd / 2 + U [J], shape (...)."""
    qd = np.asarray(qd, dtype=float)
    kinetic = 0.5 * np.vecdot(qd, np.matvec(mass_matrix(mechanism, q), qd))
    return kinetic + potential_energy(mechanism, q)


def frame_positions(mechanism: Mechanism, q: np.ndarray) -> np.ndarray:
    """The origins of the link frames (URDF order) in the root frame [m], shape (..., L, 3)."""
    return _kernel(mechanism, "frame_positions", q)


def _solve(matrix: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    return np.linalg.solve(matrix, rhs[..., None])[..., 0]


def _lift(mechanism: Mechanism, task_vector: np.ndarray) -> np.ndarray:
    """h-type vector [0; x] (..., m) of Eq. (2.5) from a task vector (..., n)."""
    task_vector = np.asarray(task_vector, dtype=float)
    k = len(mechanism.joint_names) - len(mechanism.task_names)
    return np.concatenate((np.zeros(task_vector.shape[:-1] + (k,)), task_vector), axis=-1)


def task_velocity(mechanism: Mechanism, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """x-dot = Gamma^P qd of Eq. (2.4) [m/s, rad/s], shape (..., n)."""
    k = len(mechanism.joint_names) - len(mechanism.task_names)
    return np.matvec(gamma(mechanism, q)[..., k:, :], np.asarray(qd, dtype=float))


def joint_velocities(mechanism: Mechanism, q: np.ndarray, task_velocity: np.ndarray) -> np.ndarray:
    """Eq. (2.5): qd = Gamma^-1 [0; x-dot], the rates of a task velocity (..., n), shape (..., m).

    ``task_velocity`` [m/s, rad/s]; the rates [rad/s or m/s] keep the loop closed
    (Gamma^G qd = 0).
    """
    return _solve(gamma(mechanism, q), _lift(mechanism, task_velocity))


def joint_accelerations(
    mechanism: Mechanism, q: np.ndarray, qd: np.ndarray, xdd: np.ndarray
) -> np.ndarray:
    """Eq. (3.11): qdd = Gamma^-1 (-Gamma-dot qd + h-dot), h-dot = [0; xdd], shape (..., m)."""
    qd = np.asarray(qd, dtype=float)
    rhs = _lift(mechanism, xdd) - np.matvec(gamma_dot(mechanism, q, qd), qd)
    return _solve(gamma(mechanism, q), rhs)


def joint_jerks(
    mechanism: Mechanism, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, xddd: np.ndarray
) -> np.ndarray:
    """Eq. (2.14): qddd = Gamma^-1 (-2 Gamma-dot qdd - Gamma-ddot qd + h-ddot), shape (..., m)."""
    qdd = np.asarray(qdd, dtype=float)
    rhs = (
        _lift(mechanism, xddd)
        - 2.0 * np.matvec(gamma_dot(mechanism, q, qd), qdd)
        - gamma_ddot_qd(mechanism, q, qd, qdd)
    )
    return _solve(gamma(mechanism, q), rhs)


def actuation_matrix_transpose(mechanism: Mechanism, q: np.ndarray) -> np.ndarray:
    """A^T = [Gamma^G^T  Z^T] of Eq. (2.8), shape (..., m, m): columns lambda (k), then T (n)."""
    g = gamma(mechanism, q)
    k = len(mechanism.joint_names) - len(mechanism.task_names)
    z = np.zeros(g.shape[:-2] + (len(mechanism.actuated), g.shape[-1]))
    z[..., np.arange(len(mechanism.actuated)), list(mechanism.actuated)] = 1.0
    return np.concatenate((g[..., :k, :], z), axis=-2).swapaxes(-1, -2)


def inverse_dynamics(
    mechanism: Mechanism,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (2.8): A^T mu = M qdd + B solved for mu = [lambda; T].

    Returns
    -------
    lam : ndarray, shape (..., k)
        The loop closures' multipliers [N, N.m].
    efforts : ndarray, shape (..., n)
        The actuator efforts T in ``name_mot`` order [N.m or N].
    """
    qdd = np.asarray(qdd, dtype=float)
    rhs = np.matvec(mass_matrix(mechanism, q), qdd) + bias(mechanism, q, qd)
    mu = _solve(actuation_matrix_transpose(mechanism, q), rhs)
    k = mu.shape[-1] - len(mechanism.actuated)
    return mu[..., :k], mu[..., k:]


def forward_dynamics(
    mechanism: Mechanism,
    q: np.ndarray,
    qd: np.ndarray,
    efforts: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (2.7) with the acceleration-level closure Gamma^G qdd = -Gamma-dot^G qd.

    Solves [[M, -Gamma^G^T], [Gamma^G, 0]] [qdd; lambda] = [Z^T T - B; -Gamma-dot^G qd].

    Returns
    -------
    qdd : ndarray, shape (..., m)
    lam : ndarray, shape (..., k)
    """
    q, qd, efforts = (np.asarray(v, dtype=float) for v in (q, qd, efforts))
    m = len(mechanism.joint_names)
    k = m - len(mechanism.task_names)
    g = gamma(mechanism, q)[..., :k, :]
    closure_bias = np.matvec(gamma_dot(mechanism, q, qd)[..., :k, :], qd)
    mass = mass_matrix(mechanism, q)
    batch = np.broadcast_shapes(mass.shape[:-2], efforts.shape[:-1])
    system = np.zeros(batch + (m + k, m + k))
    system[..., :m, :m] = mass
    system[..., :m, m:] = -g.swapaxes(-1, -2)
    system[..., m:, :m] = g
    applied = np.zeros(batch + (m,))
    applied[..., list(mechanism.actuated)] = efforts
    rhs = np.concatenate(
        (applied - bias(mechanism, q, qd), -closure_bias * np.ones(batch + (k,))), axis=-1
    )
    solution = _solve(system, rhs)
    return solution[..., :m], solution[..., m:]


def singular_combination(
    mechanism: Mechanism, q: np.ndarray, qd: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The combination of Eq. (2.9) and its rate: c (..., m) with c^T A^T = 0 at a singularity.

    The dependent rows of A^T at a drive singularity are rows of its unactuated joints (the
    actuated rows hold the identity of Z^T).  With G the unactuated rows of Gamma^G^T and D the
    diagonal of their norms, w = D^-1 v, v the unit eigenvector of (D^-1 G)(D^-1 G)^T of the
    smallest eigenvalue; c = w / w_s (c_s = 1, c_p = -alpha_p of Eq. 2.9), s the row of the
    largest |v_s|; among rows within :data:`ROW_TIE` of it, the description's
    ``singular_row``, else the first in q order.  For two
    unactuated rows this is alpha = sign(r_s . r_p) |r_s| / |r_p|, the 2-RPR's
    -sigma zeta2 / b of Eq. (4.105); it equals the exact coefficients of Eq. (2.9) at the
    singularity and is smooth near it.  c-dot follows from the eigenvector's rate.

    Returns
    -------
    c, c_dot : ndarray, shape (..., m) [1, 1/s]
    s : ndarray of int, shape (...)
        The index in q of the replaced row.
    """
    q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
    rows = list(mechanism.unactuated)
    unit, unit_dot, norms, norm_rates = _unit_passive_rows(mechanism, q, qd)
    gram = unit @ unit.swapaxes(-1, -2)
    gram_dot = unit_dot @ unit.swapaxes(-1, -2)
    gram_dot = gram_dot + gram_dot.swapaxes(-1, -2)
    values, vectors = np.linalg.eigh(gram)
    v = vectors[..., :, 0]
    # v-dot = -(S - lambda I)^+ S-dot v over the other eigenvectors (a simple smallest eigenvalue).
    others = vectors[..., :, 1:]
    gaps = values[..., 1:] - values[..., :1]
    coefficients = np.vecdot(others.swapaxes(-1, -2), np.matvec(gram_dot, v)[..., None, :]) / gaps
    v_dot = -np.matvec(others, coefficients)
    magnitude = np.abs(v)
    # Rows within ROW_TIE of the largest tie (two passive rows always do): the description's
    # singular_row among them, else the first in q order -- never rounding.
    tied = magnitude >= (1.0 - ROW_TIE) * np.max(magnitude, axis=-1, keepdims=True)
    choice = np.argmax(tied, axis=-1)
    if mechanism.singular_row is not None:
        preferred = rows.index(mechanism.singular_row)
        choice = np.where(tied[..., preferred], preferred, choice)
    w = v / norms
    w_dot = v_dot / norms - v * norm_rates / norms**2
    ws = np.take_along_axis(w, choice[..., None], axis=-1)
    ws_dot = np.take_along_axis(w_dot, choice[..., None], axis=-1)
    c_rows = w / ws
    c_rows_dot = (w_dot * ws - w * ws_dot) / ws**2
    shape = q.shape
    c, c_dot = np.zeros(shape), np.zeros(shape)
    c[..., rows], c_dot[..., rows] = c_rows, c_rows_dot
    return c, c_dot, np.asarray(rows)[choice]


def consistency_residual(
    mechanism: Mechanism,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
) -> np.ndarray:
    """Eq. (2.11): c^T (M qdd + B), which must vanish at a drive singularity [N.m or N], (...)."""
    c, _, _ = singular_combination(mechanism, q, qd)
    rows = np.matvec(mass_matrix(mechanism, q), np.asarray(qdd, dtype=float)) + bias(
        mechanism, q, qd
    )
    return np.vecdot(c, rows)


def consistent_path_acceleration(
    mechanism: Mechanism,
    q: np.ndarray,
    tangent: np.ndarray,
    curvature: np.ndarray,
    speed: float | np.ndarray,
) -> np.ndarray:
    """The path acceleration a [m/s^2] with which Eq. (2.11) holds at q on a path x(s).

    The task moves along the path with speed v = ds/dt and acceleration a = d2s/dt2:
    x-dot = x'(s) v, x-ddot = x'(s) a + x''(s) v^2 (``tangent`` x', ``curvature`` x'', (..., n)).
    The residual of (2.11) is affine in a, r0 + r1 a; r1 is taken at rest (x-ddot = x'
    against 0), where nothing cancels (at speed it would be the difference of two terms of
    size v^2).  Returns a = -r0 / r1, shape (...).
    """
    q, tangent, curvature = (np.asarray(v, dtype=float) for v in (q, tangent, curvature))
    speed = np.asarray(speed, dtype=float)
    k = len(mechanism.joint_names) - len(mechanism.task_names)
    h = np.concatenate((np.zeros(tangent.shape[:-1] + (k,)), tangent * speed[..., None]), axis=-1)
    qd = _solve(gamma(mechanism, q), h)
    rest = np.zeros_like(qd)

    def residual(rates: np.ndarray, xdd: np.ndarray) -> np.ndarray:
        return consistency_residual(
            mechanism, q, rates, joint_accelerations(mechanism, q, rates, xdd)
        )

    r0 = residual(qd, curvature * speed[..., None] ** 2)
    r1 = residual(rest, tangent) - residual(rest, np.zeros_like(tangent))
    return -r0 / r1


def modified_inverse_dynamics(
    mechanism: Mechanism,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    qddd: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (2.15): D^T mu = S, the modified equation (2.13) replacing row s of Eq. (2.8).

    Row s of D^T is c^T A-dot^T + c-dot^T A^T (Eq. 2.16), of S
    c^T (M qddd + M-dot qdd + B-dot) + c-dot^T (M qdd + B) (Eq. 2.17), with c of
    :func:`singular_combination`.

    Returns
    -------
    lam : ndarray, shape (..., k)
    efforts : ndarray, shape (..., n) [N.m or N]
    """
    q, qd, qdd, qddd = (np.asarray(v, dtype=float) for v in (q, qd, qdd, qddd))
    k = len(mechanism.joint_names) - len(mechanism.task_names)
    c, c_dot, s = singular_combination(mechanism, q, qd)
    a_t = actuation_matrix_transpose(mechanism, q)
    a_t_dot = np.zeros_like(a_t)
    a_t_dot[..., :k] = gamma_dot(mechanism, q, qd)[..., :k, :].swapaxes(-1, -2)
    mass = mass_matrix(mechanism, q)
    rows = np.matvec(mass, qdd) + bias(mechanism, q, qd)
    rates = (
        np.matvec(mass, qddd)
        + np.matvec(mass_matrix_dot(mechanism, q, qd), qdd)
        + bias_dot(mechanism, q, qd, qdd)
    )
    d_t = np.array(a_t, copy=True) * np.ones(rows.shape[:-1] + (1, 1))
    replaced = np.matvec(a_t_dot.swapaxes(-1, -2), c) + np.matvec(a_t.swapaxes(-1, -2), c_dot)
    s_vector = np.array(rows, copy=True)
    index = s[..., None]
    np.put_along_axis(d_t, index[..., None], replaced[..., None, :], axis=-2)
    np.put_along_axis(
        s_vector, index, (np.vecdot(c, rates) + np.vecdot(c_dot, rows))[..., None], axis=-1
    )
    mu = _solve(d_t, s_vector)
    return mu[..., :k], mu[..., k:]


def regular_law_efforts(
    mechanism: Mechanism, q: np.ndarray, qd: np.ndarray, u: np.ndarray
) -> np.ndarray:
    """Eq. (3.18): T = M*^P u + B*, the efforts that give the task acceleration u.

    Evaluated as Eq. (3.11) (qdd of u) and Eq. (2.8) solved for mu.  u (..., n) [m/s^2,
    rad/s^2]; returns T (..., n) in ``name_mot`` order.
    """
    qdd = joint_accelerations(mechanism, q, qd, u)
    return inverse_dynamics(mechanism, q, qd, qdd)[1]


def modified_law_efforts(
    mechanism: Mechanism, q: np.ndarray, qd: np.ndarray, u: np.ndarray, u_dot: np.ndarray
) -> np.ndarray:
    """Eq. (3.41): T = N*^P u-dot + M*^P u + B*, the efforts near the singularity.

    Evaluated as Eqs. (3.11) and (2.14) (qdd and qddd of u and u-dot) and Eq. (2.15) solved
    for mu.  u, u_dot (..., n); returns T (..., n) in ``name_mot`` order.
    """
    qdd = joint_accelerations(mechanism, q, qd, u)
    qddd = joint_jerks(mechanism, q, qd, qdd, u_dot)
    return modified_inverse_dynamics(mechanism, q, qd, qdd, qddd)[1]


def _unit_passive_rows(
    mechanism: Mechanism, q: np.ndarray, qd: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """D^-1 G and its rate (..., k, k), the norms D and their rates (..., k).

    G: the passive rows of Gamma^G^T; D^-1 G scales them to unit length.
    """
    k = len(mechanism.joint_names) - len(mechanism.task_names)
    rows = list(mechanism.unactuated)
    g = gamma(mechanism, q)[..., :k, :].swapaxes(-1, -2)[..., rows, :]
    g_dot = gamma_dot(mechanism, q, qd)[..., :k, :].swapaxes(-1, -2)[..., rows, :]
    norms = np.linalg.norm(g, axis=-1)
    norm_rates = np.vecdot(g, g_dot) / norms
    unit = g / norms[..., None]
    unit_dot = g_dot / norms[..., None] - g * (norm_rates / norms**2)[..., None]
    return unit, unit_dot, norms, norm_rates


def _adjugate(matrix: np.ndarray) -> np.ndarray:
    """adj(M) (..., k, k) by cofactors: smooth through det M = 0, where M^-1 is not."""
    k = matrix.shape[-1]
    if k == 1:
        return np.ones_like(matrix)
    cofactors = np.empty_like(matrix)
    for i in range(k):
        for j in range(k):
            minor = np.delete(np.delete(matrix, i, axis=-2), j, axis=-1)
            cofactors[..., i, j] = (-1.0) ** (i + j) * np.linalg.det(minor)
    return cofactors.swapaxes(-1, -2)


def signed_singularity_measure(
    mechanism: Mechanism, q: np.ndarray, qd: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """det(D^-1 G) and its rate: a signed, unitless measure of |A| (Eq. 2.8) [1, 1/s], (...).

    G are the passive rows of Gamma^G^T, D their norms; |A| = +-det G, so the measure
    changes sign exactly where the path crosses a drive singularity and its magnitude does
    not depend on the joints' units (for the 2-RPR it is sin(theta3 - theta2), Eq. 4.104).
    Its rate along qd is tr(adj(D^-1 G) d/dt(D^-1 G)) (Jacobi's formula); with qd = dq/ds it
    is the slope along a path's arc length s [1/m].
    """
    unit, unit_dot, _, _ = _unit_passive_rows(
        mechanism, np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
    )
    rate = np.einsum("...ij,...ji->...", _adjugate(unit), unit_dot)
    return np.linalg.det(unit), rate


def singularity_distance(mechanism: Mechanism, q: np.ndarray) -> np.ndarray:
    """The distance to the drive singularity, shape (...).

    With the description's ``singularity_angle`` [[f1, f2], [f3, f4]]: the angle between the
    lines f1->f2 and f3->f4 folded to [0, pi/2] [rad] (zero when they are parallel).  Without
    it: the smallest singular value of the unactuated rows of Gamma^G^T, each scaled to unit
    length [1], which is zero exactly at a drive singularity and does not depend on the units
    of the joints.
    """
    q = np.asarray(q, dtype=float)
    lines = mechanism.description.singularity_angle
    if lines is not None:
        names = list(mechanism.description.links)
        points = frame_positions(mechanism, q)
        (a, b), (c, d) = ((names.index(f1), names.index(f2)) for f1, f2 in lines)
        u = points[..., b, :] - points[..., a, :]
        v = points[..., d, :] - points[..., c, :]
        cross = np.linalg.norm(np.cross(u, v), axis=-1)
        angle = np.arctan2(cross, np.vecdot(u, v))
        return np.minimum(angle, np.pi - angle)
    unit, _, _, _ = _unit_passive_rows(mechanism, q, np.zeros_like(q))
    return np.linalg.svd(unit, compute_uv=False)[..., -1]


def solve_closure(
    mechanism: Mechanism, q: np.ndarray, fixed: tuple[int, ...] = (), iterations: int = 50
) -> tuple[np.ndarray, float]:
    """Newton's method on phi(q) = 0 from q, the joints ``fixed`` kept; minimum-norm steps.

    Returns the closed q (m,) and the residual max |phi| reached [m, rad].
    """
    q = np.array(q, dtype=float)
    k = len(mechanism.joint_names) - len(mechanism.task_names)
    free = [i for i in range(len(q)) if i not in fixed]
    residual = float("inf")
    for _ in range(iterations):
        phi = loop_closure(mechanism, q)
        residual = float(np.max(np.abs(phi)))
        if residual < CLOSURE_TOLERANCE:
            break
        jacobian = gamma(mechanism, q)[:k, free]
        q[free] -= np.linalg.lstsq(jacobian, phi, rcond=None)[0]
    return q, residual


def load_mechanism(directory: str | Path) -> Mechanism:
    """The mechanism described in ``directory`` (robot.urdf + robot.yaml), checked.

    Raises
    ------
    DescriptionError
        Any check of :func:`rpr_mechanism.description.load_description` or
        :func:`rpr_mechanism.planar.planar_tree`; A not square (the actuators against the
        task); closure rows that stay dependent; a ``home`` from which the loop does not close
        (naming by how much); ``home`` at an inverse-kinematic singularity (|Gamma| = 0).
    """
    description = load_description(directory)
    where = description.directory / "robot.yaml"
    tree = planar_tree(description)
    names = tree.joint_names
    m, n = len(names), len(description.task)
    if len(description.actuated) != n:
        raise DescriptionError(
            f"{where}: name_mot lists {len(description.actuated)} actuated joints but the task has "
            f"{n} coordinates ({', '.join(description.task)}): A of Eq. (2.8) must be square"
        )
    home = np.array([description.home.get(name, 0.0) for name in names])
    on_branch = [step[0] for step in tree.frames[description.effector].path if step[0] >= 0]
    if len(on_branch) != n:
        raise DescriptionError(
            f"{where}: the effector {description.effector!r} is carried by {len(on_branch)} "
            f"joints from the root, not by as many as the task's {n} coordinates: name a frame "
            "on the branch that alone places the effector (the loops close the others)"
        )
    actuated = tuple(names.index(j) for j in description.actuated)
    unactuated = tuple(i for i in range(m) if i not in actuated)
    k = m - n
    shapes = {
        "closure": (k,),
        "task": (n,),
        "gamma": (m, m),
        "gamma_dot": (m, m),
        "gamma_ddot_qd": (m,),
        "mass": (m, m),
        "mass_dot": (m, m),
        "bias": (m,),
        "bias_dot": (m,),
        "potential": (1,),
        "frame_positions": (len(description.links), 3),
    }
    kernels = load_kernels(tree, home, shapes)
    parameters = np.array([[b.mass, *b.centre, b.inertia] for b in tree.bodies]).reshape(-1)
    singular_row = (
        None if description.singular_row is None else names.index(description.singular_row)
    )
    mechanism = Mechanism(
        description, tree, kernels, actuated, unactuated, singular_row, parameters, home
    )
    closed, residual = solve_closure(mechanism, home)
    if residual > 1e-9:
        start = float(np.max(np.abs(loop_closure(mechanism, home))))
        raise DescriptionError(
            f"{where}: the loop does not close near home (|phi| = {start:.4g} at home, "
            f"{residual:.4g} after Newton's method): give home values closer to an assembly"
        )
    rank = np.linalg.matrix_rank(gamma(mechanism, closed)[:k], tol=1e-9)
    if rank < k:
        raise DescriptionError(
            f"{where}: the closure rows stay dependent at home (rank {rank} of {k}): a loop is "
            "named twice or closes a joint that cannot move"
        )
    singular_values = np.linalg.svd(gamma(mechanism, closed), compute_uv=False)
    if singular_values[-1] < 1e-9 * singular_values[0]:
        raise DescriptionError(
            f"{where}: home is at an inverse-kinematic (Type I) singularity (|Gamma| = 0): the "
            "task coordinates do not determine the joints there; move home away from it"
        )
    return Mechanism(
        description, tree, kernels, actuated, unactuated, singular_row, parameters, closed
    )
