"""Position-level kinematics of any mechanism: the pose of a task, and closing the loops.

Both solve Chapter 2's position equations by Newton's method from a nearby configuration,
which selects the working and assembly modes (the branch of every angle included):

- :func:`solve_pose`: phi(q) = 0 and f(q) = x (Eqs. 2.1, 2.3), with Gamma (Eq. 2.5) as the
  Jacobian; the rates from Gamma qd = [0; xd] (Eq. 2.5);
- :func:`solve_along`: the configurations of a sequence of poses (a sampled path), each
  continued from the one before, so that the modes chosen at the start are kept;
- :func:`project_onto_closure`: phi(q) = 0 and Gamma^G qd = 0 (Eqs. 2.1, 2.2) by moving the
  joints off the effector's branch only (the joints from the root to the effector, which alone
  fix the task pose, are kept with their rates), so that projecting a state never moves the
  effector.  This is what a simulator does after each integration step.

One state (m,) or a batch (..., m); the batch iterates until every state has converged.
"""

from __future__ import annotations

import numpy as np

from rpr_mechanism.mechanism import Mechanism, gamma, joint_velocities, loop_closure, task_pose

__all__ = ["KinematicsError", "project_onto_closure", "solve_along", "solve_pose"]

POSITION_TOLERANCE = 1e-13
"""max |residual| [m, rad] at which Newton's method stops."""

CONTINUATION_STEPS = 48
"""Poses solved one after the other by :func:`solve_along`; the rest from their interpolation."""

INTERPOLATION_SHARE = 0.5
"""Largest distance of a pose's solution from its interpolated guess, as a share of the largest
step between two consecutive continuation poses, beyond which :func:`solve_along` solves every
pose one after the other (the interpolation may have led Newton's method to another branch)."""

ITERATIONS = 30
"""Newton steps before a state that has not converged is an error."""


class KinematicsError(ValueError):
    """No configuration found: the pose is out of reach or at a singularity."""


def _newton(residual, jacobian, q: np.ndarray, columns: list[int], what: str) -> np.ndarray:
    q = np.array(q, dtype=float)
    for _ in range(ITERATIONS):
        r = residual(q)
        worst = np.max(np.abs(r), axis=-1)
        if np.all(worst < POSITION_TOLERANCE):
            return q
        step = np.linalg.solve(jacobian(q)[..., columns], r[..., None])[..., 0]
        q[..., columns] -= np.where((worst < POSITION_TOLERANCE)[..., None], 0.0, step)
        if not np.all(np.isfinite(q)):
            break
    raise KinematicsError(
        f"{what}: Newton's method did not converge (the pose is out of reach or at a singularity)"
    )


def solve_pose(
    mechanism: Mechanism, x: np.ndarray, near: np.ndarray, xd: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The configuration of the task pose x nearest ``near`` (Newton), and its rates.

    Parameters
    ----------
    x : ndarray, shape (..., n)
        Task coordinates [m, rad].
    near : ndarray, shape (..., m)
        A configuration in the wanted working and assembly modes.
    xd : ndarray, shape (..., n), optional
        Task rates (default: at rest).

    Returns
    -------
    q, qd : ndarray, shape (..., m)

    Raises
    ------
    KinematicsError
        If Newton's method does not converge.
    """
    x = np.asarray(x, dtype=float)
    start = np.broadcast_to(
        np.asarray(near, dtype=float), x.shape[:-1] + (len(mechanism.joint_names),)
    )

    def residual(q: np.ndarray) -> np.ndarray:
        return np.concatenate((loop_closure(mechanism, q), task_pose(mechanism, q) - x), axis=-1)

    q = _newton(
        residual,
        lambda q: gamma(mechanism, q),
        start,
        list(range(len(mechanism.joint_names))),
        "the task pose",
    )
    rates = np.zeros(x.shape) if xd is None else xd
    return q, joint_velocities(mechanism, q, rates)


def solve_along(
    mechanism: Mechanism, poses: np.ndarray, start: np.ndarray, rates: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The configurations of the poses (S, n), in order, continued from ``start`` (m,).

    At most :data:`CONTINUATION_STEPS` poses are solved one after the other, each from the
    previous solution; every pose is then solved at once from the joint-space interpolation
    of those, so the working and assembly modes of ``start`` are kept along a path whose
    samples are dense enough.  A solution farther from its guess than INTERPOLATION_SHARE of
    the largest continuation step makes every pose be solved one after the other instead.
    ``rates`` (S, n): the task rates (default: at rest).

    Returns q, qd (S, m); raises :class:`KinematicsError` if a pose cannot be solved.
    """
    poses = np.asarray(poses, dtype=float)
    count = len(poses)
    anchors = np.unique(
        np.linspace(0, count - 1, min(count, CONTINUATION_STEPS)).round().astype(int)
    )
    solved = _continued(mechanism, poses[anchors], start)
    guess = np.stack(
        [np.interp(np.arange(count), anchors, solved[:, j]) for j in range(solved.shape[1])],
        axis=-1,
    )
    q, qd = solve_pose(mechanism, poses, guess, rates)
    largest_step = np.max(np.abs(np.diff(solved, axis=0)), initial=0.0)
    if np.max(np.abs(q - guess)) <= INTERPOLATION_SHARE * largest_step:
        return q, qd
    return solve_pose(mechanism, poses, _continued(mechanism, poses, start), rates)


def _continued(mechanism: Mechanism, poses: np.ndarray, start: np.ndarray) -> np.ndarray:
    """The configurations of ``poses`` (S, n) solved one after the other from ``start``, (S, m).

    Each pose's Newton iteration starts from the previous solution moved along its tangent
    (the joint rates of the change of pose), which keeps the branch and saves iterations.
    """
    solved = []
    near, previous = np.asarray(start, dtype=float), None
    for pose in poses:
        if previous is not None:
            near = near + joint_velocities(mechanism, near, pose - previous)
        near, _ = solve_pose(mechanism, pose, near)
        solved.append(near)
        previous = pose
    return np.array(solved)


def project_onto_closure(
    mechanism: Mechanism, q: np.ndarray, qd: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(q, qd) made to satisfy phi = 0 and Gamma^G qd = 0, the effector's branch kept.

    Returns new arrays (..., m).  Raises :class:`KinematicsError` if the loop cannot be closed
    (the off-branch joints at a singularity of the closure).
    """
    on, off = mechanism.effector_branch
    k = len(mechanism.joint_names) - len(mechanism.task_names)
    q = _newton(
        lambda q: loop_closure(mechanism, q),
        lambda q: gamma(mechanism, q)[..., :k, :],
        q,
        list(off),
        "closing the loop",
    )
    qd = np.array(qd, dtype=float)
    closure = gamma(mechanism, q)[..., :k, :]
    rhs = -np.matvec(closure[..., :, list(on)], qd[..., list(on)])
    qd[..., list(off)] = np.linalg.solve(closure[..., :, list(off)], rhs[..., None])[..., 0]
    return q, qd
