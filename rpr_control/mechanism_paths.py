"""Paths against any mechanism: its configurations along them, the workspace, the crossings.

A path (:mod:`rpr_control.paths`) gives the pose (x, y, theta3) and its derivatives in the arc
length s; a mechanism (:class:`rpr_mechanism.Mechanism`) takes the task coordinates of its
description, two positions and optionally yaw (:func:`task_columns` picks them).  Along the
path the configurations are solved by continuation from the start, itself solved near the
description's ``home`` (:func:`initial_configuration`, :func:`solve_path`), so the working
and assembly modes of ``home`` are kept.  Against the mechanism: :func:`check_workspace`
refuses a path that leaves the workspace or reaches an inverse-kinematic (Type I)
singularity, :func:`find_crossings` finds where it crosses (or touches) the drive (Type II)
singularity, :func:`check_end_clearance` refuses a path that starts or ends within eps of
it, and :func:`consistent_acceleration` / :func:`crossing_state` are the planner's
consistency condition (Eq. 2.11) for the mechanism.

The same rules and tolerances as :mod:`rpr_control.paths` for the hand-derived 2-RPR; the
signed measure of |A| is :func:`rpr_mechanism.mechanism.signed_singularity_measure`
(sin(theta3 - theta2) for the 2-RPR).  Pure: numpy and the engine; SI units and radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from rpr_control.paths import Crossings, Path, locate_crossings, sample_grid
from rpr_mechanism import Mechanism
from rpr_mechanism.kinematics import KinematicsError, solve_along, solve_pose
from rpr_mechanism.mechanism import (
    bias,
    consistency_residual,
    gamma,
    joint_accelerations,
    mass_matrix,
    signed_singularity_measure,
    singular_combination,
    singularity_distance,
)

__all__ = [
    "START_CONDITION",
    "TYPE_ONE_RATIO",
    "check_end_clearance",
    "check_workspace",
    "consistent_acceleration",
    "crossing_state",
    "distance_unit",
    "find_crossings",
    "initial_configuration",
    "pose_text",
    "solve_path",
    "task_columns",
    "task_derivatives",
]

START_CONDITION = 1e-9
"""Smallest ratio of the smallest to the largest singular value of Gamma at the path's start
(the engine's test of ``home``, :func:`rpr_mechanism.load_mechanism`): below it the start is an
inverse-kinematic (Type I) singularity and det Gamma there no reference for the path's."""

TYPE_ONE_RATIO = 1e-6
"""|det Gamma| at a sample, relative to its value at the path's start, at or below which the
path is at an inverse-kinematic (Type I) singularity (:func:`check_workspace`)."""


def task_columns(mechanism: Mechanism) -> tuple[int, ...]:
    """The columns of a path pose (x, y, theta3) that are the mechanism's task, in task order.

    The task's two position coordinates (whatever their names: x, y or z) are the path's
    columns 0 and 1, in the task's order; yaw is column 2.
    """
    columns, position = [], 0
    for name in mechanism.task_names:
        if name == "yaw":
            columns.append(2)
        else:
            columns.append(position)
            position += 1
    return tuple(columns)


def task_derivatives(mechanism: Mechanism, path: Path, s: object) -> np.ndarray:
    """The task pose and its first three derivatives in s at s [m]: shape (..., 4, n)."""
    return path.derivatives(s)[..., list(task_columns(mechanism))]


def pose_text(mechanism: Mechanism, path: Path, s: float) -> str:
    """The task pose at s [m] as text for a message, e.g. ``(x, y) = (0.0000 m, 0.1300 m)``."""
    pose = task_derivatives(mechanism, path, s)[0]
    values = [
        f"{math.degrees(v):.2f} deg" if name == "yaw" else f"{v:.4f} m"
        for name, v in zip(mechanism.task_names, pose)
    ]
    return f"({', '.join(mechanism.task_names)}) = ({', '.join(values)})"


def initial_configuration(mechanism: Mechanism, path: Path) -> np.ndarray:
    """The configuration q (m,) of the path's first pose, solved near the mechanism's ``home``.

    Newton's method on phi(q) = 0, f(q) = x(0) (Eqs. 2.1, 2.3;
    :func:`rpr_mechanism.kinematics.solve_pose`): the loop is closed to its tolerance.

    Raises
    ------
    ValueError
        One sentence naming the pose, if it cannot be solved (out of reach of the mechanism
        in the modes of ``home``, or at a singularity).
    """
    try:
        q, _ = solve_pose(mechanism, task_derivatives(mechanism, path, 0.0)[0], mechanism.home)
    except (KinematicsError, np.linalg.LinAlgError):
        raise ValueError(
            f"the path's first pose, {pose_text(mechanism, path, 0.0)} at s = 0 m, cannot be "
            f"reached by the "
            f"mechanism {mechanism.name!r} from its home configuration (Newton's method does "
            "not converge there: out of reach, or at a singularity)"
        ) from None
    return q


def solve_path(mechanism: Mechanism, path: Path, s: object) -> np.ndarray:
    """The configurations at the samples s (S,) [m] of ``path``, shape (S, m).

    Each pose is solved from the configuration of the nearest sample of
    :func:`rpr_control.paths.sample_grid`, itself continued from
    :func:`initial_configuration` along the grid
    (:func:`rpr_mechanism.kinematics.solve_along`; cached per path and description), so the
    working and assembly modes of the start are kept.

    Raises
    ------
    ValueError
        If a pose cannot be solved (:func:`check_workspace` says where).
    """
    s = np.atleast_1d(np.asarray(s, dtype=float))
    q, _ = solve_pose(
        mechanism, task_derivatives(mechanism, path, s)[:, 0], _near(mechanism, path, s)
    )
    return q


@dataclass(frozen=True, eq=False)
class _Kinematics:
    """A mechanism as a key of its kinematics: its description (the object) and home.

    The models of one description (:meth:`rpr_mechanism.Mechanism.scaled` and the like share
    it) have the same configurations along a path, whatever their inertial parameters.
    """

    mechanism: Mechanism

    def __hash__(self) -> int:
        return hash((id(self.mechanism.description), self.mechanism.home.tobytes()))

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, _Kinematics)
            and other.mechanism.description is self.mechanism.description
            and np.array_equal(other.mechanism.home, self.mechanism.home)
        )


def _solved(mechanism: Mechanism, path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, dq/ds, grid): the configurations and their slopes on ``sample_grid(path)``, cached.

    ValueError naming the start's pose if it cannot be solved near ``home``; a later pose
    that cannot be solved raises KinematicsError (:func:`check_workspace` says where).
    """
    return _solved_grid(_Kinematics(mechanism), path)


@lru_cache(maxsize=64)
def _solved_grid(key: _Kinematics, path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_solved` for one kinematics (cached across the models of one description)."""
    mechanism = key.mechanism
    grid = sample_grid(path)
    d = task_derivatives(mechanism, path, grid)
    q, dq = solve_along(mechanism, d[:, 0], initial_configuration(mechanism, path), d[:, 1])
    for array in (q, dq, grid):
        array.flags.writeable = False
    return q, dq, grid


def _walk(mechanism: Mechanism, path: Path, grid: np.ndarray) -> tuple[np.ndarray, int | None]:
    """The configurations on ``grid`` solved one after the other, and the first that fails.

    Returns (q (K, m), None) or (the configurations before it, its index).
    """
    poses = task_derivatives(mechanism, path, grid)[:, 0]
    solved = [initial_configuration(mechanism, path)]
    for index in range(1, len(grid)):
        try:
            q, _ = solve_pose(mechanism, poses[index], solved[-1])
        except (KinematicsError, np.linalg.LinAlgError):
            return np.array(solved), index
        solved.append(q)
    return np.array(solved), None


def check_workspace(mechanism: Mechanism, path: Path) -> None:
    """Check that ``path`` stays in the mechanism's workspace, clear of Type I singularities.

    On :func:`rpr_control.paths.sample_grid` (1 mm at most): every pose is solved by
    continuation from :func:`initial_configuration` (the loop closed by Newton's method),
    and Gamma of Eq. (2.5) stays regular: regular at the start (START_CONDITION), then det
    Gamma keeps the sign it has at the start and
    stays above TYPE_ONE_RATIO times its value there.  That ratio is unitless (a change of
    the joints' or the task's units scales det Gamma by one constant all along) and cheap
    (one determinant per sample); a sign change between samples is a Type I singularity
    crossed between them, where the continuation would change working mode.

    Raises
    ------
    ValueError
        One sentence naming s [m] and the pose where the path leaves the workspace (no
        configuration closes the loop there) or reaches a Type I singularity.
    """
    singular_values = np.linalg.svd(
        gamma(mechanism, initial_configuration(mechanism, path)), compute_uv=False
    )
    condition = singular_values[-1] / singular_values[0]
    if not condition > START_CONDITION:
        raise ValueError(
            f"the path starts at an inverse-kinematic (Type I) singularity of the mechanism "
            f"{mechanism.name!r} (s = 0 m, pose {pose_text(mechanism, path, 0.0)}): Gamma is "
            f"singular there (the ratio of its extreme singular values, {condition:.3g}, is not "
            f"above {START_CONDITION:g}); start the path away from it"
        )
    try:
        q, _, grid = _solved(mechanism, path)
    except (KinematicsError, np.linalg.LinAlgError):
        grid = sample_grid(path)
        q, index = _walk(mechanism, path, grid)
        if index is not None:
            raise ValueError(
                f"the path leaves the workspace of the mechanism {mechanism.name!r} at s = "
                f"{grid[index]:.6f} m of {path.length:.6f} m, pose "
                f"{pose_text(mechanism, path, grid[index])}: no configuration closes the loop "
                "there (Newton's method does not converge from the previous sample's)"
            ) from None
    determinant = np.linalg.det(gamma(mechanism, q))
    ratio = determinant / determinant[0]
    bad = np.flatnonzero(~(ratio > TYPE_ONE_RATIO))
    if bad.size:
        k = int(bad[0])
        raise ValueError(
            f"the path reaches an inverse-kinematic (Type I) singularity of the mechanism "
            f"{mechanism.name!r} at s = {grid[k]:.6f} m of {path.length:.6f} m, pose "
            f"{pose_text(mechanism, path, grid[k])}: det Gamma falls to {ratio[k]:.3g} times its "
            f"value at the start (it must stay above {TYPE_ONE_RATIO:g} all along the path)"
        )


def distance_unit(mechanism: Mechanism) -> str:
    """The unit of the mechanism's singularity distance: ``rad``, or ``1`` (unitless)."""
    return "rad" if mechanism.description.singularity_angle is not None else "1"


def _distance_text(mechanism: Mechanism, distance: float) -> str:
    """A singularity distance as text: degrees, or the unitless measure."""
    if distance_unit(mechanism) == "rad":
        return f"{math.degrees(distance):.4g} deg"
    return f"{distance:.4g} (the unitless singularity measure)"


def check_end_clearance(mechanism: Mechanism, path: Path, eps: float) -> None:
    """Check that ``path`` starts and ends farther than ``eps`` from the drive singularity.

    The distance is the mechanism's (:func:`rpr_mechanism.mechanism.singularity_distance`):
    the angle of its ``singularity_angle`` [rad], else the unitless measure of A.  A motion
    at rest inside the neighbourhood where the modified law acts has no speed with which to
    cross (as :func:`rpr_control.paths.check_end_clearance`).

    Raises
    ------
    ValueError
        One sentence naming the end, its distance and eps (in degrees, or unitless).
    """
    q, _, grid = _solved(mechanism, path)
    for name, k in (("starts", 0), ("ends", -1)):
        distance = float(singularity_distance(mechanism, q[k]))
        if distance < eps:
            raise ValueError(
                f"the path {name} {_distance_text(mechanism, distance)} from the drive "
                f"singularity (at s = {grid[k]:.6g} m, pose {pose_text(mechanism, path, grid[k])}"
                f"), within eps = {_distance_text(mechanism, eps)}, where a motion at rest "
                "cannot cross it; start and end the path farther than eps from it"
            )


def _near(mechanism: Mechanism, path: Path, s: float | np.ndarray) -> np.ndarray:
    """The configuration of the solved sample nearest s [m], (m,) or (S, m): a Newton start."""
    q, _, grid = _solved(mechanism, path)
    return q[np.clip(np.rint(np.asarray(s) / (grid[1] - grid[0])).astype(int), 0, len(grid) - 1)]


def _state(mechanism: Mechanism, path: Path, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, dq/ds, the task derivatives (4, n)) at s [m], solved from the nearest sample."""
    d = task_derivatives(mechanism, path, s)
    q, dq = solve_pose(mechanism, d[0], _near(mechanism, path, s), d[1])
    return q, dq, d


def find_crossings(mechanism: Mechanism, path: Path) -> Crossings:
    """Every s in [0, L] where the signed measure of |A| changes sign, and the tangencies.

    The measure det(D^-1 G) of :func:`rpr_mechanism.mechanism.signed_singularity_measure`
    and its slope in s (with dq/ds from the path's tangent) on the configurations solved
    along :func:`rpr_control.paths.sample_grid`, located by
    :func:`rpr_control.paths.locate_crossings` (the same rules and tolerances as the
    2-RPR's; the tangency tolerance in the unit of the mechanism's singularity distance),
    each pose of a bisection solved from the nearest sample's configuration.
    """
    q, dq, grid = _solved(mechanism, path)
    f, df = signed_singularity_measure(mechanism, q, dq)
    distance = singularity_distance(mechanism, q)

    def value(s: float) -> float:
        q_s, _ = solve_pose(
            mechanism, task_derivatives(mechanism, path, s)[0], _near(mechanism, path, s)
        )
        return float(signed_singularity_measure(mechanism, q_s, np.zeros_like(q_s))[0])

    def measure(s: float) -> tuple[float, float, float]:
        q_s, dq_s, _ = _state(mechanism, path, s)
        f_s, df_s = signed_singularity_measure(mechanism, q_s, dq_s)
        return float(f_s), float(df_s), float(singularity_distance(mechanism, q_s))

    return locate_crossings(grid, f, df, distance, value, measure)


def _residual_terms(
    mechanism: Mechanism, path: Path, s: float, v: float
) -> tuple[np.ndarray, np.ndarray, float, float, np.ndarray]:
    """(q, qd, r0, r1, task derivatives): the residual of Eq. (2.11) at (s, v) is r0 + r1 a.

    x-ddot = x'(s) a + x''(s) v^2, qdd from Eq. (3.11).  r1 is taken at rest (x-ddot = x'
    against 0), as the planner does: at speed it would be the difference of two terms of
    size v^2, which loses its digits.
    """
    q, dq, d = _state(mechanism, path, s)
    qd = dq * v
    r0 = consistency_residual(mechanism, q, qd, joint_accelerations(mechanism, q, qd, d[2] * v**2))
    rest = np.zeros_like(qd)
    r_still, r_unit = (
        consistency_residual(mechanism, q, rest, joint_accelerations(mechanism, q, rest, xdd))
        for xdd in (np.zeros_like(d[1]), d[1])
    )
    return q, qd, float(r0), float(r_unit - r_still), d


def consistent_acceleration(mechanism: Mechanism, path: Path, s: float, v: float) -> float:
    """The path acceleration a [m/s^2] at which Eq. (2.11) holds at s [m] with speed v [m/s].

    The residual r0 + r1 a is affine in a, so a = -r0 / r1.
    """
    _, _, r0, r1, _ = _residual_terms(mechanism, path, s, v)
    return -r0 / r1


def crossing_state(
    mechanism: Mechanism, path: Path, s: float, v: float, a: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(q, qd, qdd (m,), relative residual) of the motion at s [m], speed v, acceleration a.

    qdd from Eq. (3.11) with x-ddot = x' a + x'' v^2; the residual of Eq. (2.11),
    c^T (M qdd + B) = r0 + r1 a, divided by the size of its terms: the largest of |r0|,
    |r1 a| (the planner's scale) and |c| (|M qdd| + |B|) [N.m or N].  The last keeps the
    ratio meaningful where symmetry makes every term of c^T (M qdd + B) vanish (the
    3-RPR turning through yaw 0 about its centre: r0 and a are round-off there).
    """
    q, qd, r0, r1, d = _residual_terms(mechanism, path, s, v)
    qdd = joint_accelerations(mechanism, q, qd, d[1] * a + d[2] * v**2)
    c, _, _ = singular_combination(mechanism, q, qd)
    inertial, bias_ = mass_matrix(mechanism, q) @ qdd, bias(mechanism, q, qd)
    size = np.linalg.norm(c) * (np.linalg.norm(inertial) + np.linalg.norm(bias_))
    scale = max(abs(r0), abs(r1 * a), float(size))
    return q, qd, qdd, abs(float(c @ (inertial + bias_))) / scale
