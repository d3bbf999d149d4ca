"""Desired motion of the platform and the consistent-trajectory planner.

The deployment motion of Section 4.6 moves P along a straight line at a
constant platform angle; the distance travelled s(t) follows a polynomial
time law.  Three time laws are provided:

* ``cubic`` -- s = 3 L t^2 / T^2 - 2 L t^3 / T^3, which violates the
  consistency condition at the singularity (Figures 8-14);
* ``consistent`` -- the sextic computed here from the model: the singular
  point on the path is located, the consistency condition (4.107) is solved
  for the acceleration a_P(T_d) there, and the sextic through s(T_d) = L_d,
  s'(T_d) = v_P(T_d), s''(T_d) = a_P(T_d) with rest at both ends is solved;
* ``thesis_sextic`` -- the printed coefficients of Eq. (4.235).

Times in s, lengths in m, angles in rad.  N desired motions are evaluated
side by side (the batched offline engine) through :meth:`DesiredMotion.stack`,
whose path is a :class:`StraightLinePathBatch`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from functools import cached_property, lru_cache

import numpy as np

from rpr_plant.arrays import Component
from rpr_plant.model import (
    ManipulatorParams,
    consistency_residual,
    inverse_kinematics,
    joint_accelerations,
)

__all__ = [
    "THESIS_CONSISTENT_ACCELERATION",
    "THESIS_SEXTIC",
    "TIME_LAWS",
    "DesiredMotion",
    "PolynomialTimeLaw",
    "SingularPoint",
    "StraightLinePath",
    "StraightLinePathBatch",
    "cubic_time_law",
    "deployment_motion",
    "find_singular_distance",
    "plan_consistent",
    "sextic_time_law",
]

TIME_LAWS: tuple[str, ...] = ("consistent", "thesis_sextic", "cubic")

THESIS_SEXTIC: tuple[float, ...] = (20.7303, -87.8009, 146.5637, -103.6459, 25.6528)
"""Coefficients c2..c6 of Eq. (4.235) [m/s^k]."""

THESIS_CONSISTENT_ACCELERATION = 10.5922
"""a_P(T_d) printed in Section 4.6 [m/s^2]."""


def _read_only(a: np.ndarray) -> np.ndarray:
    """``a``, made read only: a cached value that callers share."""
    a.flags.writeable = False
    return a


class _StraightLine:
    """The geometry of Eq. (4.227) from x0, y0, direction, theta3: numbers, or arrays (N,)."""

    x0: Component
    y0: Component
    direction: Component
    theta3: Component

    @cached_property
    def _unit(self) -> np.ndarray:
        d = np.asarray(self.direction, dtype=float)
        return _read_only(np.stack((np.cos(d), np.sin(d), np.zeros_like(d)), axis=-1))

    @cached_property
    def _start(self) -> np.ndarray:
        return _read_only(np.stack(np.broadcast_arrays(self.x0, self.y0, self.theta3), axis=-1))

    def unit(self) -> np.ndarray:
        """Unit direction of the motion in pose space, [cos gamma, sin gamma, 0].

        Returns
        -------
        ndarray, shape (3,) for one path, (N, 3) for N; read only
        """
        return self._unit

    def pose(self, s: Component) -> np.ndarray:
        """Platform pose x at the distance s along the path.

        Parameters
        ----------
        s : float or ndarray (...) [m]
            Distance from the start; for N paths, the last axis runs over the paths.

        Returns
        -------
        ndarray, shape (..., 3) [m, m, rad]
        """
        return self._start + np.asarray(s)[..., None] * self._unit


@dataclass(frozen=True)
class StraightLinePath(_StraightLine):
    """Eq. (4.227): P moves from (x0, y0) along direction gamma by s, theta3 constant.

    Lengths in m, angles in rad; ``length`` is L (s runs from 0 to L) and
    must be > 0 (ValueError otherwise).
    """

    x0: float = 0.800
    y0: float = 0.916
    direction: float = math.radians(200.0)
    length: float = 1.5
    theta3: float = math.radians(320.0)

    def __post_init__(self) -> None:
        if not self.length > 0.0:
            raise ValueError(f"path length={self.length!r} m must be > 0")

    @classmethod
    def stack(cls, paths: Sequence[StraightLinePath]) -> StraightLinePathBatch:
        """N validated paths side by side: a :class:`StraightLinePathBatch` of N."""
        if not paths or not all(isinstance(p, StraightLinePath) for p in paths):
            raise ValueError("a path batch stacks one StraightLinePath or more")
        return StraightLinePathBatch(
            **{f.name: np.array([getattr(p, f.name) for p in paths]) for f in fields(cls)}
        )


@dataclass(frozen=True, eq=False)
class StraightLinePathBatch(_StraightLine):
    """N straight-line paths side by side: the fields of :class:`StraightLinePath` as arrays (N,).

    Usually built by :meth:`StraightLinePath.stack`; a direct construction
    is validated in the same way (arrays of one shape (N,), N >= 1, every
    length > 0; ValueError naming the field otherwise).  The arrays are read
    only.
    """

    x0: np.ndarray
    y0: np.ndarray
    direction: np.ndarray
    length: np.ndarray
    theta3: np.ndarray

    def __post_init__(self) -> None:
        size = None
        for f in fields(self):
            column = np.array(getattr(self, f.name), dtype=float)
            if column.ndim != 1 or column.size == 0 or size not in (None, column.size):
                raise ValueError(
                    f"path batch field {f.name} has shape {column.shape}: every field must be "
                    f"an array of one shape (N,), N >= 1"
                )
            size = column.size
            column.flags.writeable = False
            object.__setattr__(self, f.name, column)
        rejected = np.flatnonzero(~(self.length > 0.0))
        if rejected.size:
            run = int(rejected[0])
            raise ValueError(f"path length={float(self.length[run])!r} m of run {run} must be > 0")

    def __len__(self) -> int:
        """N, the number of paths."""
        return self.length.shape[0]


@dataclass(frozen=True)
class PolynomialTimeLaw:
    """s(t) = sum_k coefficients[k] t^k on [0, duration]; at rest at s(0) before, s(duration) after.

    ``coefficients`` are in ascending powers of t [m/s^k]: a tuple (K,) for
    one run, or an array (N, K) for N runs at once (:meth:`DesiredMotion.stack`);
    ``duration`` in s.
    """

    coefficients: tuple[float, ...] | np.ndarray
    duration: float

    @cached_property
    def _derivatives(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(c, factors, powers): d^j/dt^j t^k = factors[k, j] t^powers[k, j], shape (K, 4) each."""
        c = np.asarray(self.coefficients, dtype=float)
        k, order = np.meshgrid(np.arange(c.shape[-1]), np.arange(4), indexing="ij")
        factors = np.array([[float(math.perm(i, j)) for j in range(4)] for i in range(c.shape[-1])])
        return c, factors, np.maximum(k - order, 0).astype(float)

    def evaluate(self, t: float) -> np.ndarray:
        """S and its first three time derivatives at the time t [s].

        Returns
        -------
        ndarray, shape (4,) for one run, (N, 4) for N [m, m/s, m/s^2, m/s^3]
        """
        c, factors, powers = self._derivatives
        tc = min(max(t, 0.0), self.duration)
        out = c @ (factors * tc**powers)
        if t < 0.0 or t > self.duration:
            out[..., 1:] = 0.0
        return out


def cubic_time_law(length: float, duration: float) -> PolynomialTimeLaw:
    """The inconsistent cubic s = 3 L t^2 / T^2 - 2 L t^3 / T^3 of Section 4.6 (L [m], T [s])."""
    return PolynomialTimeLaw(
        (0.0, 0.0, 3.0 * length / duration**2, -2.0 * length / duration**3), duration
    )


def sextic_time_law(
    length: float, duration: float, t_d: float, s_d: float, v_d: float, a_d: float
) -> PolynomialTimeLaw:
    """The sextic with s(0) = s'(0) = 0, s(T) = L, s'(T) = 0 and s, s', s'' given at T_d.

    Eqs. (4.225)-(4.234): five linear conditions on c2..c6.

    Parameters
    ----------
    length, duration : float
        L [m] and T [s].
    t_d, s_d, v_d, a_d : float
        T_d [s] and s [m], s' [m/s], s'' [m/s^2] there.
    """
    rows, rhs = [], []
    for t, order, value in (
        (duration, 0, length),
        (duration, 1, 0.0),
        (t_d, 0, s_d),
        (t_d, 1, v_d),
        (t_d, 2, a_d),
    ):
        rows.append([math.perm(k, order) * t ** (k - order) for k in range(2, 7)])
        rhs.append(value)
    c = np.linalg.solve(np.array(rows), np.array(rhs))
    return PolynomialTimeLaw((0.0, 0.0, *(float(v) for v in c)), duration)


@dataclass(frozen=True)
class SingularPoint:
    """Where the path meets the drive singularity and the consistent state there.

    s [m], t = T_d [s], q (5,), qd (5,), qdd (5,) [SI], a_P [m/s^2],
    coefficients c2..c6 of the consistent sextic.
    """

    s: float
    t: float
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    a_P: float
    coefficients: tuple[float, ...]


def find_singular_distance(
    p: ManipulatorParams, path: StraightLinePath, samples: int = 1500
) -> float:
    """First s in [0, L] where sin(theta3 - theta2) changes sign along the path [m].

    The path is sampled at ``samples`` + 1 points, then the crossing is
    bisected to 1e-14 m.

    Raises
    ------
    ValueError
        If the path never meets a drive singularity.
    """

    def measure(s: Component) -> Component:
        q, _ = inverse_kinematics(p, path.pose(s))
        return np.sin(q[..., 4] - q[..., 2])

    grid = np.linspace(0.0, path.length, samples + 1)
    values = measure(grid)
    for i in np.flatnonzero(values[:-1] * values[1:] <= 0.0):
        lo, hi, flo = float(grid[i]), float(grid[i + 1]), float(values[i])
        if flo == 0.0:
            return lo
        while hi - lo > 1e-14:
            mid = 0.5 * (lo + hi)
            fmid = float(measure(mid))
            if fmid * flo > 0.0:
                lo, flo = mid, fmid
            else:
                hi = mid
        return 0.5 * (lo + hi)
    raise ValueError(
        "the path does not cross a drive singularity "
        "(theta3 - theta2 never reaches a multiple of pi)"
    )


@lru_cache(maxsize=64)
def plan_consistent(
    p: ManipulatorParams, path: StraightLinePath, duration: float, t_d: float, v_d: float
) -> SingularPoint:
    """Consistent-trajectory planner (Section 4.6).

    Finds L_d, the state at T_d [s] with the speed v_d [m/s] along the path,
    solves Eq. (4.12) together with the consistency condition (4.107) for
    a_P(T_d) (the residual is affine in a_P), and fits the sextic over the
    duration [s].

    Raises
    ------
    ValueError
        If t_d is not inside (0, duration), or the path never meets a drive singularity.
    """
    if not 0.0 < t_d < duration:
        raise ValueError(f"t_d={t_d!r} s must lie in (0, {duration}) s")
    s_d = find_singular_distance(p, path)
    unit = path.unit()
    q, qd = inverse_kinematics(p, path.pose(s_d), v_d * unit)
    r0 = consistency_residual(p, q, qd, joint_accelerations(p, q, qd, 0.0 * unit))
    r1 = consistency_residual(p, q, qd, joint_accelerations(p, q, qd, unit)) - r0
    a_p = -r0 / r1
    law = sextic_time_law(path.length, duration, t_d, s_d, v_d, a_p)
    return SingularPoint(
        s=s_d,
        t=t_d,
        q=q,
        qd=qd,
        qdd=joint_accelerations(p, q, qd, a_p * unit),
        a_P=a_p,
        coefficients=law.coefficients[2:],
    )


@dataclass(frozen=True)
class DesiredMotion:
    """A path with a time law: desired pose and its first three derivatives.

    One motion (a :class:`StraightLinePath`, coefficients (K,)) or N side by
    side (a :class:`StraightLinePathBatch`, coefficients (N, K); see :meth:`stack`).
    """

    path: StraightLinePath | StraightLinePathBatch
    law: PolynomialTimeLaw

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The desired pose x_d and its first three time derivatives at the time t [s].

        Returns
        -------
        x_d, xd_d, xdd_d, xddd_d : ndarray, shape (3,) for one motion, (N, 3) for N
            [m, m, rad] and per second, second squared, second cubed.
        """
        s = self.law.evaluate(t)
        rates = (
            s[..., 1:, None] * self.path.unit()[..., None, :]
        )  # (..., 3, 3): s', s'', s''' times the unit
        return self.path.pose(s[..., 0]), rates[..., 0, :], rates[..., 1, :], rates[..., 2, :]

    @classmethod
    def stack(cls, motions: Sequence[DesiredMotion]) -> DesiredMotion:
        """N motions side by side: :meth:`evaluate` then gives arrays (N, 3).

        The time laws must share their duration (ValueError otherwise);
        shorter polynomials are padded with zeros.
        """
        durations = {m.law.duration for m in motions}
        if len(durations) != 1:
            raise ValueError(
                f"motions of different durations {sorted(durations)} cannot be stacked"
            )
        order = max(len(m.law.coefficients) for m in motions)
        coefficients = np.array(
            [list(m.law.coefficients) + [0.0] * (order - len(m.law.coefficients)) for m in motions]
        )
        path = StraightLinePath.stack([m.path for m in motions])
        return cls(path, PolynomialTimeLaw(coefficients, durations.pop()))


def deployment_motion(
    p: ManipulatorParams,
    time_law: str,
    path: StraightLinePath | None = None,
    duration: float = 1.0,
    t_d: float = 0.62,
    v_d: float = 1.7,
) -> DesiredMotion:
    """The desired motion of Section 4.6 with one of :data:`TIME_LAWS`.

    ``duration`` [s]; ``t_d`` [s] and ``v_d`` [m/s] are used by
    ``consistent`` only.  ValueError for an unknown time law.
    """
    path = StraightLinePath() if path is None else path
    if time_law == "cubic":
        law = cubic_time_law(path.length, duration)
    elif time_law == "thesis_sextic":
        law = PolynomialTimeLaw((0.0, 0.0, *THESIS_SEXTIC), duration)
    elif time_law == "consistent":
        sp = plan_consistent(p, path, duration, t_d, v_d)
        law = PolynomialTimeLaw((0.0, 0.0, *sp.coefficients), duration)
    else:
        raise ValueError(f"trajectory={time_law!r} is not one of {', '.join(TIME_LAWS)}")
    return DesiredMotion(path, law)
