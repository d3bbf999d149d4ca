"""Paths of the platform: the pose x(s) = [x_P, y_P, theta3] and its derivatives in s.

s is the arc length travelled by P [m], from 0 to the path's ``length`` L.
Three path types:

* :class:`LinePath` -- the straight line of Section 4.6 (Eq. 4.227), theta3 constant;
* :class:`ArcPath` -- a circular arc of P, theta3 constant or varying linearly in s;
* :class:`WaypointPath` -- a quintic spline (C4) through >= 2 poses, reparameterised
  by the arc length of P.

Every path gives ``derivatives(s)``: shape (..., 4, 3), the rows x, dx/ds,
d^2x/ds^2, d^3x/ds^3 [m, m, rad per m^k].  :func:`time_derivatives` turns
them and a time law s(t) into the desired pose and its first three time
derivatives.  Against a manipulator: :func:`check_workspace` rejects a path
beyond the manipulator's reach (:func:`max_leg_length`) or on which a leg
length reaches zero (|Gamma| = zeta1 zeta2 = 0, the inverse-kinematics
singularity), :func:`find_crossings` finds where the path crosses (or touches)
the drive singularity |A| = 0 (Eq. 4.104) and :func:`check_end_clearance`
rejects a path that starts or ends within eps of it.

numpy and the standard library only; lengths in m, angles in rad.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from functools import cached_property
from numbers import Real

import numpy as np

from rpr_plant.model import (
    ManipulatorParams,
    drive_determinant,
    inverse_kinematics,
    singularity_distance,
)

__all__ = [
    "PATH_TYPES",
    "ArcPath",
    "Crossings",
    "LinePath",
    "LinePathBatch",
    "Path",
    "PathBatch",
    "WaypointPath",
    "check_end_clearance",
    "check_workspace",
    "find_crossings",
    "locate_crossings",
    "max_leg_length",
    "sample_grid",
    "time_derivatives",
]

SAMPLE_STEP = 1e-3
"""Largest spacing [m] of the samples along a path (workspace check, crossing search)."""

MIN_SAMPLES = 1500
"""Fewest sample intervals along a path: the thesis line (L = 1.5 m) gets the 1 mm step."""

MAX_SAMPLES = 100_000
"""Most sample intervals along a path: a grid is never sized by the length alone.  Every line
or arc within the reach of :func:`max_leg_length` (at most 2 pi (10.2 m) = 64 m long for the
thesis' manipulator) gets the 1 mm step; a longer waypoint curve a coarser one."""

REACH_SAMPLES = 64
"""Intervals of the coarse grid on which the reach is checked before the path is sampled."""

REACH_FACTOR = 10.0
"""A leg may be at most this many times the manipulator's largest dimension max(a, b, c) long
(:func:`max_leg_length`): the model's legs have no stroke limit of their own."""

BISECTION_TOLERANCE = 1e-14
"""Width [m] to which a crossing or an extremum of |A| is bisected."""

TANGENCY_TOLERANCE = 1e-9
"""An extremum of |A| whose distance to the singularity (rad) is at most this is a tangency."""

WORKSPACE_RESOLUTION = 1e-9
"""Leg length [m] the workspace check certifies, and the narrowest interval [m] it refines
before it reports a leg reaching zero."""


def _finite(name: str, value: object, unit: str) -> float:
    """``value`` as a float, or one sentence saying it must be a finite number."""
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value):
        raise ValueError(f"{name}={value!r} {unit} must be a finite number")
    return float(value)


def _positive(name: str, value: object, unit: str) -> float:
    """``value`` as a float, or one sentence saying it must be finite and > 0."""
    value = _finite(name, value, unit)
    if not value > 0.0:
        raise ValueError(f"{name}={value!r} {unit} must be > 0")
    return value


class Path(abc.ABC):
    """A curve of the platform pose parameterised by the arc length s of P, 0 <= s <= length."""

    length: float

    @abc.abstractmethod
    def derivatives(self, s: object) -> np.ndarray:
        """Pose and its first three derivatives in s at s [m]: shape (..., 4, 3)."""

    @property
    @abc.abstractmethod
    def rotation_rate_bound(self) -> float:
        """An upper bound of |d theta3 / ds| over [0, length] [rad/m]."""

    def pose(self, s: object) -> np.ndarray:
        """Platform pose x(s) = [x_P, y_P, theta3], shape (..., 3) [m, m, rad]."""
        return self.derivatives(s)[..., 0, :]


class _Line:
    """The geometry of Eq. (4.227) from x0, y0, direction, theta3: numbers, or arrays (N,)."""

    x0: float | np.ndarray
    y0: float | np.ndarray
    direction: float | np.ndarray
    theta3: float | np.ndarray

    @cached_property
    def _unit(self) -> np.ndarray:
        d = np.asarray(self.direction, dtype=float)
        return np.stack((np.cos(d), np.sin(d), np.zeros_like(d)), axis=-1)

    @cached_property
    def _start(self) -> np.ndarray:
        return np.stack(np.broadcast_arrays(self.x0, self.y0, self.theta3), axis=-1)

    def pose(self, s: object) -> np.ndarray:
        """Platform pose x(s) = start + s [cos gamma, sin gamma, 0], shape (..., 3) [m, m, rad].

        For N lines the last axis of s runs over them.
        """
        return self._start + np.asarray(s)[..., None] * self._unit

    def derivatives(self, s: object) -> np.ndarray:
        """Pose, the unit direction, and two zero rows, shape (..., 4, 3)."""
        x = self.pose(s)
        out = np.zeros(x.shape[:-1] + (4, 3))
        out[..., 0, :] = x
        out[..., 1, :] = self._unit
        return out


@dataclass(frozen=True)
class LinePath(_Line, Path):
    """Eq. (4.227): P moves from (x0, y0) along ``direction`` by s, theta3 constant.

    Lengths in m, angles in rad; ``length`` is L.  N lines side by side are a
    :class:`LinePathBatch` (:meth:`stack`).
    """

    x0: float = 0.800
    y0: float = 0.916
    direction: float = math.radians(200.0)
    length: float = 1.5
    theta3: float = math.radians(320.0)

    def __post_init__(self) -> None:
        for name in ("x0", "y0", "direction", "theta3"):
            unit = "m" if name in ("x0", "y0") else "rad"
            _finite(f"line {name}", getattr(self, name), unit)
        _positive("line length", self.length, "m")

    @property
    def rotation_rate_bound(self) -> float:
        """0: theta3 is constant along a line [rad/m]."""
        return 0.0

    @classmethod
    def stack(cls, lines: Sequence[LinePath]) -> LinePathBatch:
        """N validated lines side by side: a :class:`LinePathBatch` of N."""
        if not lines or not all(isinstance(line, LinePath) for line in lines):
            raise ValueError("a line batch stacks one LinePath or more")
        return LinePathBatch(
            **{f.name: np.array([getattr(line, f.name) for line in lines]) for f in fields(cls)}
        )


@dataclass(frozen=True, eq=False)
class LinePathBatch(_Line):
    """N straight lines side by side: the fields of :class:`LinePath` as arrays (N,).

    Usually built by :meth:`LinePath.stack`; a direct construction is
    validated in the same way (arrays of one shape (N,), N >= 1, every length
    > 0; ValueError naming the field otherwise).  The arrays are read only;
    ``pose`` and ``derivatives`` take s of shape (..., N).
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
                    f"line batch field {f.name} has shape {column.shape}: every field must be "
                    f"an array of one shape (N,), N >= 1"
                )
            size = column.size
            column.flags.writeable = False
            object.__setattr__(self, f.name, column)
        rejected = np.flatnonzero(~(self.length > 0.0))
        if rejected.size:
            run = int(rejected[0])
            raise ValueError(f"line length={float(self.length[run])!r} m of run {run} must be > 0")

    def __len__(self) -> int:
        """N, the number of lines."""
        return self.length.shape[0]


@dataclass(frozen=True)
class ArcPath(Path):
    """P on a circle: P(s) = center + radius e^{j phi}, phi = start + sign(sweep) s / radius.

    ``center`` (x, y) [m], ``radius`` [m], ``start`` [rad] the angle of the
    first point seen from the centre, ``sweep`` [rad] signed (> 0
    counter-clockwise, |sweep| <= 2 pi), ``theta3`` [rad] the platform angle
    at the start and ``theta3_end`` [rad] at the end (None: constant),
    linear in s in between.  ``length`` = radius |sweep|.
    """

    center: tuple[float, float]
    radius: float
    start: float
    sweep: float
    theta3: float
    theta3_end: float | None = None
    length: float = field(init=False)

    def __post_init__(self) -> None:
        if not isinstance(self.center, (Sequence, np.ndarray)) or len(self.center) != 2:
            raise ValueError(f"arc center={self.center!r} must be two numbers [x, y] in m")
        center = tuple(_finite("arc center", v, "m") for v in self.center)
        object.__setattr__(self, "center", center)
        _positive("arc radius", self.radius, "m")
        _finite("arc start", self.start, "rad")
        sweep = _finite("arc sweep", self.sweep, "rad")
        if sweep == 0.0 or abs(sweep) > 2.0 * math.pi:
            raise ValueError(f"arc sweep={sweep!r} rad must be nonzero and within [-2 pi, 2 pi]")
        _finite("arc theta3", self.theta3, "rad")
        if self.theta3_end is not None:
            _finite("arc theta3_end", self.theta3_end, "rad")
        length = float(self.radius) * abs(sweep)
        if not math.isfinite(length):
            raise ValueError(
                f"arc radius={self.radius!r} m sweeping {sweep!r} rad is not a finite length"
            )
        object.__setattr__(self, "length", length)

    @property
    def _rotation_rate(self) -> float:
        """The rate d theta3 / ds, constant [rad/m]."""
        end = self.theta3 if self.theta3_end is None else self.theta3_end
        return (end - self.theta3) / self.length

    @property
    def rotation_rate_bound(self) -> float:
        """|d theta3 / ds|, constant along the arc [rad/m]."""
        return abs(self._rotation_rate)

    def derivatives(self, s: object) -> np.ndarray:
        """Pose and its first three derivatives in s (closed form), shape (..., 4, 3)."""
        s = np.asarray(s, dtype=float)
        sign = math.copysign(1.0, self.sweep)
        phi = self.start + sign * s / self.radius
        c, sn = np.cos(phi), np.sin(phi)
        out = np.zeros(s.shape + (4, 3))
        out[..., 0, 0] = self.center[0] + self.radius * c
        out[..., 0, 1] = self.center[1] + self.radius * sn
        out[..., 0, 2] = self.theta3 + self._rotation_rate * s
        out[..., 1, 0] = -sign * sn
        out[..., 1, 1] = sign * c
        out[..., 1, 2] = self._rotation_rate
        out[..., 2, 0] = -c / self.radius
        out[..., 2, 1] = -sn / self.radius
        out[..., 3, 0] = sign * sn / self.radius**2
        out[..., 3, 1] = -sign * c / self.radius**2
        return out


# ---------------------------------------------------------------------------
# Waypoint curve
# ---------------------------------------------------------------------------

_DEGREE = 5
_FACTORS = np.array(
    [[float(math.perm(k, m)) for k in range(_DEGREE + 1)] for m in range(_DEGREE + 1)]
)
"""_FACTORS[m, k] = d^m/dtau^m tau^k / tau^(k - m) = k! / (k - m)!."""

_PANELS = 8
"""Quadrature panels per spline segment (arc-length table)."""

_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(16)

_BOUND_PANELS = 64
"""Panels per segment over which the speed and rotation-rate bounds are taken."""

_BOUND_REFINEMENTS = 12
"""Halvings of a panel allowed before a speed that cannot be bounded away from 0 is a cusp."""


def _tau_derivatives(coefficients: np.ndarray, tau: np.ndarray, order: int) -> np.ndarray:
    """d^order/dtau^order of sum_k coefficients[..., k, :] tau^k: shape (..., 3).

    ``coefficients`` (..., 6, 3) in ascending powers, ``tau`` (...).
    """
    powers = np.maximum(np.arange(_DEGREE + 1) - order, 0)
    basis = _FACTORS[order] * tau[..., None] ** powers
    return np.einsum("...k,...kc->...c", basis, coefficients)


def _quintic_spline(knots: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Coefficients (n, 6, 3) of the C4 quintic spline through ``values`` (n + 1, 3) at ``knots``.

    Segment i is sum_k c[i, k] tau^k with tau = (u - u_i) / h_i in [0, 1].
    End conditions: f'' = f'''' = 0 at both ends, which makes the spline
    the minimiser of the integral of |f'''|^2 among the C2 interpolants with
    f'' = 0 at the ends (unique, and linear for two points).
    """
    n = len(knots) - 1
    h = np.diff(knots)
    rows, rhs = [], []

    def row(entries: dict[tuple[int, int], float], value: np.ndarray | float) -> None:
        r = np.zeros(6 * n)
        for (segment, k), v in entries.items():
            r[6 * segment + k] += v
        rows.append(r)
        rhs.append(np.broadcast_to(value, (3,)))

    for i in range(n):
        row({(i, 0): 1.0}, values[i])
        row({(i, k): 1.0 for k in range(6)}, values[i + 1])
    for i in range(1, n):
        for m in range(1, 5):
            ratio = (h[i] / h[i - 1]) ** m
            entries = {(i - 1, k): ratio * _FACTORS[m, k] for k in range(m, 6)}
            entries[i, m] = -_FACTORS[m, m]
            row(entries, 0.0)
    for m in (2, 4):
        row({(0, m): 1.0}, 0.0)
        row({(n - 1, k): _FACTORS[m, k] for k in range(m, 6)}, 0.0)
    return np.linalg.solve(np.array(rows), np.array(rhs)).reshape(n, 6, 3)


def _taylor_norm_bound(
    coefficients: np.ndarray, center: np.ndarray, radius: np.ndarray, order: int, columns: slice
) -> tuple[np.ndarray, np.ndarray]:
    """|f(center)| and a bound of sup |f - f(center)| over |tau - center| <= radius.

    f = d^order/dtau^order of the segment polynomial restricted to ``columns``
    (a vector norm over them); shapes (...) from ``center`` (...) and
    ``coefficients`` (..., 6, 3).  The bound is sum_k |f^(k)(center)| r^k / k!.
    """
    value = np.linalg.norm(_tau_derivatives(coefficients, center, order)[..., columns], axis=-1)
    spread = np.zeros_like(value)
    for k in range(1, _DEGREE + 1 - order):
        term = _tau_derivatives(coefficients, center, order + k)[..., columns]
        spread = spread + np.linalg.norm(term, axis=-1) * radius**k / math.factorial(k)
    return value, spread


@dataclass(frozen=True)
class WaypointPath(Path):
    """A C4 quintic spline through the poses ``points`` [[x, y, theta3], ...] [m, m, rad].

    The spline is built in the chord-length parameter u (u_i = sum of the
    distances between consecutive positions; consecutive positions must be
    distinct), with f'' = f'''' = 0 at both ends (zero curvature there; two
    points give the straight segment with theta3 linear in s), for x_P, y_P
    and theta3 alike.  It is reparameterised by the arc length of P:
    s(u) = integral of |P'(u)| (Gauss-Legendre, 16 nodes on 8 panels per
    segment), u(s) by Newton's method, and the derivatives in s follow by the
    chain rule (du/ds = 1 / |P'(u)|).  A spline whose speed |P'(u)| cannot be
    bounded away from zero (a cusp) is rejected.
    """

    points: tuple[tuple[float, float, float], ...]
    length: float = field(init=False)

    def __post_init__(self) -> None:
        if not isinstance(self.points, (Sequence, np.ndarray)) or len(self.points) < 2:
            raise ValueError(
                f"waypoints points={self.points!r} must list at least two poses [x, y, theta3]"
            )
        points = []
        for i, point in enumerate(self.points):
            if not isinstance(point, (Sequence, np.ndarray)) or len(point) != 3:
                raise ValueError(
                    f"waypoint {i}={point!r} must be three numbers [x m, y m, theta3 rad]"
                )
            points.append(tuple(_finite(f"waypoint {i}", v, "(m, m, rad)") for v in point))
        xy = np.array(points)[:, :2]
        chords = np.hypot(*np.diff(xy, axis=0).T)
        if np.any(chords == 0.0):
            i = int(np.flatnonzero(chords == 0.0)[0])
            raise ValueError(
                f"waypoints {i} and {i + 1} are at the same position {points[i][:2]} m; "
                "consecutive positions must be distinct"
            )
        object.__setattr__(self, "points", tuple(points))
        object.__setattr__(self, "length", float(self._arc_table[-1, -1]))
        _ = self.rotation_rate_bound

    @property
    def waypoint_s(self) -> tuple[float, ...]:
        """The arc length s [m] at each waypoint (0 first, ``length`` last)."""
        return (*(float(v) for v in self._arc_table[:, 0]), self.length)

    @cached_property
    def _knots(self) -> np.ndarray:
        xy = np.array(self.points)[:, :2]
        return np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))))

    @cached_property
    def _coefficients(self) -> np.ndarray:
        return _quintic_spline(self._knots, np.array(self.points))

    def _speed(self, segment: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """|dP/dtau| on ``segment`` at ``tau`` [m per unit tau], shape (...)."""
        d = _tau_derivatives(self._coefficients[segment], tau, 1)
        return np.hypot(d[..., 0], d[..., 1])

    def _arc(self, segment: np.ndarray, tau0: np.ndarray, tau1: np.ndarray) -> np.ndarray:
        """Arc length of P between tau0 and tau1 on ``segment`` (16-node Gauss-Legendre) [m]."""
        half = 0.5 * (tau1 - tau0)
        nodes = 0.5 * (tau0 + tau1)[..., None] + half[..., None] * _NODES
        speed = self._speed(np.asarray(segment)[..., None], nodes)
        return half * (speed @ _WEIGHTS)

    @cached_property
    def _arc_table(self) -> np.ndarray:
        """Arc length from the start of the path at every panel boundary: shape (n, _PANELS + 1)."""
        n = len(self.points) - 1
        bounds = np.linspace(0.0, 1.0, _PANELS + 1)
        segment = np.repeat(np.arange(n)[:, None], _PANELS, axis=1)
        pieces = self._arc(segment, np.broadcast_to(bounds[:-1], segment.shape), bounds[1:])
        within = np.concatenate((np.zeros((n, 1)), np.cumsum(pieces, axis=1)), axis=1)
        offsets = np.concatenate(([0.0], np.cumsum(within[:, -1])[:-1]))
        return within + offsets[:, None]

    def _parameter(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(segment, tau) of the point at arc length s (Newton on s(tau) = s), shapes of s."""
        table = self._arc_table
        flat = table[:, :-1].ravel()
        panel = np.clip(np.searchsorted(flat, s, side="right") - 1, 0, flat.size - 1)
        segment, j = np.divmod(panel, _PANELS)
        s0, s1 = table[segment, j], table[segment, j + 1]
        lo, hi = j / _PANELS, (j + 1) / _PANELS
        tau = lo + (s - s0) / (s1 - s0) / _PANELS
        lo = np.where(panel == 0, -np.inf, lo)
        hi = np.where(panel == flat.size - 1, np.inf, hi)
        anchor = j / _PANELS
        for _ in range(50):
            step = (s0 + self._arc(segment, anchor, tau) - s) / self._speed(segment, tau)
            tau = np.clip(tau - step, lo, hi)
            if np.all(np.abs(step) <= 1e-12):
                break  # quadratic convergence: the step just taken leaves an error ~1e-24
        return segment, tau

    @cached_property
    def rotation_rate_bound(self) -> float:
        """An upper bound of |d theta3 / ds| = |d theta3 / dtau| / |dP / dtau| [rad/m].

        Taken over panels of each segment with Taylor bounds of the
        polynomials about the panel centres; a panel on which |dP/dtau| cannot
        be bounded away from zero is halved, up to _BOUND_REFINEMENTS times,
        then the spline is rejected as having a cusp.
        """
        n = len(self.points) - 1
        bound = 0.0
        for i in range(n):
            coefficients = self._coefficients[i]
            edges = np.linspace(0.0, 1.0, _BOUND_PANELS + 1)
            lower, upper = edges[:-1], edges[1:]
            for _ in range(_BOUND_REFINEMENTS + 1):
                center, radius = 0.5 * (lower + upper), 0.5 * (upper - lower)
                speed, speed_spread = _taylor_norm_bound(
                    coefficients, center, radius, 1, slice(0, 2)
                )
                rate, rate_spread = _taylor_norm_bound(coefficients, center, radius, 1, slice(2, 3))
                slow = speed - speed_spread <= 0.0
                if np.any(~slow):
                    ok = ~slow
                    bound = max(
                        bound,
                        float(np.max((rate[ok] + rate_spread[ok]) / (speed - speed_spread)[ok])),
                    )
                if not np.any(slow):
                    break
                mid = center[slow]
                lower = np.concatenate((lower[slow], mid))
                upper = np.concatenate((mid, upper[slow]))
            else:
                s = float(self._arc_table[i, 0] + self._arc(np.asarray(i), 0.0, lower[:1])[0])
                raise ValueError(
                    f"the curve through waypoints {i} and {i + 1} has a cusp near s = {s:.4f} m "
                    "(P stops there: |dP/du| = 0); move or add waypoints"
                )
        return bound

    def derivatives(self, s: object) -> np.ndarray:
        """Pose and its first three derivatives in s (chain rule via u(s)), shape (..., 4, 3)."""
        s = np.asarray(s, dtype=float)
        segment, tau = self._parameter(s)
        coefficients = self._coefficients[segment]
        d1, d2, d3 = (_tau_derivatives(coefficients, tau, m) for m in (1, 2, 3))
        speed = np.hypot(d1[..., 0], d1[..., 1])
        # sigma = |P'|, its first two derivatives in tau, then tau(s) to third order.
        dot12 = d1[..., 0] * d2[..., 0] + d1[..., 1] * d2[..., 1]
        sigma1 = dot12 / speed
        sigma2 = (
            d2[..., 0] ** 2 + d2[..., 1] ** 2 + d1[..., 0] * d3[..., 0] + d1[..., 1] * d3[..., 1]
        ) / speed - dot12**2 / speed**3
        t1 = 1.0 / speed
        t2 = -sigma1 / speed**3
        t3 = 3.0 * sigma1**2 / speed**5 - sigma2 / speed**4
        out = np.empty(s.shape + (4, 3))
        out[..., 0, :] = _tau_derivatives(coefficients, tau, 0)
        out[..., 1, :] = d1 * t1[..., None]
        out[..., 2, :] = d2 * (t1**2)[..., None] + d1 * t2[..., None]
        out[..., 3, :] = (
            d3 * (t1**3)[..., None] + 3.0 * d2 * (t1 * t2)[..., None] + d1 * t3[..., None]
        )
        return out


class PathBatch:
    """N paths side by side: :meth:`derivatives` of s (..., N) gives (..., N, 4, 3), path i at s_i.

    The lines among them are evaluated together (one :class:`LinePathBatch`);
    every other distinct path once, over the rows of the runs that share it.
    ValueError for an empty sequence or one that holds something else than paths.
    """

    def __init__(self, paths: Sequence[Path]) -> None:
        if not paths or not all(isinstance(path, Path) for path in paths):
            raise ValueError("a path batch stacks one Path or more")
        self.paths = tuple(paths)
        lines = [i for i, path in enumerate(self.paths) if isinstance(path, LinePath)]
        groups: list[tuple[np.ndarray, LinePathBatch | Path]] = []
        if lines:
            groups.append((np.array(lines), LinePath.stack([self.paths[i] for i in lines])))
        others: dict[Path, list[int]] = {}
        for i, path in enumerate(self.paths):
            if not isinstance(path, LinePath):
                others.setdefault(path, []).append(i)
        groups += [(np.array(rows), path) for path, rows in others.items()]
        self._groups = tuple(groups)

    def __len__(self) -> int:
        """N, the number of paths."""
        return len(self.paths)

    def derivatives(self, s: object) -> np.ndarray:
        """Pose and its first three derivatives in s of each path, shape (..., N, 4, 3).

        ``s`` (..., N) [m]: the last axis runs over the paths.
        """
        s = np.asarray(s, dtype=float)
        out = np.empty(s.shape + (4, 3))
        for rows, path in self._groups:
            out[..., rows, :, :] = path.derivatives(s[..., rows])
        return out


PATH_TYPES: dict[str, type[Path]] = {"line": LinePath, "arc": ArcPath, "waypoints": WaypointPath}
"""The path types by the name a scenario's ``path.type`` gives them."""


def time_derivatives(path: Path | PathBatch, s: np.ndarray) -> np.ndarray:
    """Desired pose and its first three time derivatives along ``path``: shape (..., 4, 3).

    ``s`` (..., 4) is the time law's [s, s', s'', s'''] [m, m/s, m/s^2,
    m/s^3]; for a :class:`PathBatch` of N, s is (N, 4) and the result
    (N, 4, 3).  With x', x'', x''' the derivatives in s (chain rule):
    x-dot = x' s', x-ddot = x' s'' + x'' s'^2, x-dddot = x' s''' + 3 x'' s' s'' + x''' s'^3.
    """
    s = np.asarray(s, dtype=float)
    d = path.derivatives(s[..., 0])
    v, a, j = (s[..., k, None] for k in (1, 2, 3))
    out = np.empty(d.shape)
    out[..., 0, :] = d[..., 0, :]
    out[..., 1, :] = d[..., 1, :] * v
    out[..., 2, :] = d[..., 1, :] * a + d[..., 2, :] * v**2
    out[..., 3, :] = d[..., 1, :] * j + 3.0 * d[..., 2, :] * v * a + d[..., 3, :] * v**3
    return out


# ---------------------------------------------------------------------------
# The path against a manipulator
# ---------------------------------------------------------------------------


def sample_grid(path: Path) -> np.ndarray:
    """Evenly spaced s [m] along ``path``: ceil(L / SAMPLE_STEP) intervals, within the bounds.

    At least MIN_SAMPLES and at most MAX_SAMPLES intervals.
    """
    intervals = math.ceil(min(max(path.length / SAMPLE_STEP, MIN_SAMPLES), MAX_SAMPLES))
    return np.linspace(0.0, path.length, intervals + 1)


def max_leg_length(p: ManipulatorParams) -> float:
    """The longest leg [m] a path may ask of ``p``: REACH_FACTOR max(a, b, c).

    The model's prismatic legs have no stroke limit; this bound stands for
    one, so that a path far outside any workspace of a manipulator of that
    size is refused before it is sampled.
    """
    return REACH_FACTOR * max(p.a, p.b, p.c)


def _leg_lengths(p: ManipulatorParams, path: Path, s: np.ndarray) -> np.ndarray:
    """zeta1 and zeta2 [m] at s (...) on ``path`` by inverse kinematics: shape (..., 2).

    A leg of length exactly zero (inverse kinematics refuses the pose) is
    identified from the pose WORKSPACE_RESOLUTION further on and given 0.
    """
    try:
        q, _ = inverse_kinematics(p, path.pose(s))
        return np.stack((q[..., 1], q[..., 3]), axis=-1)
    except ValueError:
        out = np.empty(np.shape(s) + (2,))
        for index in np.ndindex(np.shape(s)):
            try:
                q, _ = inverse_kinematics(p, path.pose(s[index]))
                out[index] = q[1], q[3]
            except ValueError:
                q, _ = inverse_kinematics(p, path.pose(s[index] + WORKSPACE_RESOLUTION))
                out[index] = (0.0, q[3]) if q[1] <= q[3] else (q[1], 0.0)
        return out


def _pose_text(x: np.ndarray) -> str:
    """A pose [x_P, y_P, theta3] as text for a message (theta3 in degrees)."""
    return f"(x_P, y_P, theta3) = ({x[0]:.4f} m, {x[1]:.4f} m, {math.degrees(x[2]):.2f} deg)"


def _shortest(p: ManipulatorParams, path: Path, leg: int, lo: float, hi: float) -> float:
    """The s in [lo, hi] [m] where leg ``leg`` (0 or 1) is shortest, by golden-section search.

    Narrowed to WORKSPACE_RESOLUTION; the leg length is taken to be unimodal on [lo, hi].
    """

    def length(s: float) -> float:
        return float(_leg_lengths(p, path, np.array([s]))[0, leg])

    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
    fc, fd = length(c), length(d)
    while hi - lo > WORKSPACE_RESOLUTION:
        if fc <= fd:
            hi, d, fd = d, c, fc
            c = hi - ratio * (hi - lo)
            fc = length(c)
        else:
            lo, c, fc = c, d, fd
            d = lo + ratio * (hi - lo)
            fd = length(d)
    return 0.5 * (lo + hi)


def check_workspace(
    p: ManipulatorParams, path: Path, min_leg: float = WORKSPACE_RESOLUTION
) -> None:
    """Check that both leg lengths stay above ``min_leg`` [m] and within reach along ``path``.

    Within reach: at most :func:`max_leg_length` on REACH_SAMPLES intervals,
    checked first (a path far outside the workspace is refused before it is
    sampled finely), then at the samples (the bound stands for a stroke, not
    a singularity: it is not certified between samples).

    A leg length of zero is the inverse-kinematics singularity |Gamma| =
    zeta1 zeta2 = 0.  The legs run from A = (0, 0) to B = P - c
    e^{j(theta3 + alpha)} and from C = (a, 0) to D = B + b e^{j theta3}; as
    |dP/ds| = 1, a leg length changes with s at most at the rate K = 1 +
    max(c, |b - c e^{j alpha}|) max |d theta3 / ds|, so on an interval of
    width h between samples of lengths z0 and z1 it stays above (z0 + z1 -
    K h) / 2.  The samples of :func:`sample_grid` are taken, and each interval
    where that bound is not above ``min_leg`` is halved until it is, or until
    a sample is not above it or the interval is narrower than
    WORKSPACE_RESOLUTION: the path comes too close to a leg's base there, and
    the message names the shortest length of that leg nearby (golden-section
    search about the shortest sample of the stretch below ``min_leg``).

    Raises
    ------
    ValueError
        One sentence naming s, the pose, the leg and its length where the path leaves the
        workspace (beyond the reach, or too close to a leg's base).
    """
    coarse = np.linspace(0.0, path.length, REACH_SAMPLES + 1)
    _check_reach(p, path, coarse, _leg_lengths(p, path, coarse))
    offset = abs(p.b - p.c * complex(math.cos(p.alpha), math.sin(p.alpha)))
    rate = 1.0 + max(p.c, offset) * path.rotation_rate_bound
    grid = sample_grid(path)
    z_grid = _leg_lengths(p, path, grid)
    _check_reach(p, path, grid, z_grid)
    lo, hi, z_lo, z_hi = grid[:-1], grid[1:], z_grid[:-1], z_grid[1:]
    while True:
        bound = 0.5 * (z_lo + z_hi - rate * (hi - lo)[:, None])
        open_ = np.any(bound <= min_leg, axis=1)
        if not np.any(open_):
            return
        lo, hi, z_lo, z_hi = lo[open_], hi[open_], z_lo[open_], z_hi[open_]
        short = np.any((z_lo <= min_leg) | (z_hi <= min_leg), axis=1)
        stuck = (hi - lo <= WORKSPACE_RESOLUTION) | short
        if np.any(stuck):
            i = int(np.flatnonzero(stuck)[0])
            leg = int(np.argmin(np.minimum(z_lo[i], z_hi[i])))
            near = lo[i] if z_lo[i, leg] <= z_hi[i, leg] else hi[i]
            _report_short_leg(p, path, grid, z_grid[:, leg], leg, near, min_leg)
        mid = 0.5 * (lo + hi)
        z_mid = _leg_lengths(p, path, mid)
        lo, hi = np.concatenate((lo, mid)), np.concatenate((mid, hi))
        z_lo, z_hi = np.concatenate((z_lo, z_mid)), np.concatenate((z_mid, z_hi))
        order = np.argsort(lo)
        lo, hi, z_lo, z_hi = lo[order], hi[order], z_lo[order], z_hi[order]


def _check_reach(p: ManipulatorParams, path: Path, s: np.ndarray, lengths: np.ndarray) -> None:
    """Raise the ValueError of :func:`check_workspace` if a leg at s (n,) [m] is too long.

    ``lengths`` (n, 2) [m]: zeta1 and zeta2 there; the first sample where one
    exceeds :func:`max_leg_length` (or is not a number) is named.
    """
    longest = max_leg_length(p)
    beyond = np.flatnonzero(~np.all(lengths <= longest, axis=1))
    if beyond.size:
        k = int(beyond[0])
        leg = int(np.argmax(np.where(np.isnan(lengths[k]), np.inf, lengths[k])))
        raise ValueError(
            f"the path goes out of the manipulator's reach: at s = {s[k]:.6g} m of its "
            f"{path.length:.6g} m, pose {_pose_text(path.pose(s[k]))}, leg {leg + 1} length "
            f"zeta{leg + 1} would be {lengths[k, leg]:.4g} m, more than the reach of {longest:g} m "
            f"({REACH_FACTOR:g} times the manipulator's largest dimension max(a, b, c) = "
            f"{longest / REACH_FACTOR:g} m, a bound that stands for the stroke its legs do not "
            "state)"
        )


def _report_short_leg(
    p: ManipulatorParams,
    path: Path,
    grid: np.ndarray,
    lengths: np.ndarray,
    leg: int,
    near: float,
    min_leg: float,
) -> None:
    """Raise the ValueError of :func:`check_workspace` for leg ``leg`` found too short near s.

    ``grid`` (n,) [m] and ``lengths`` (n,) [m]: the samples and that leg's
    length at them.  The shortest sample of the stretch of samples not above
    ``min_leg`` around ``near`` (or the nearest sample, if none is) is refined
    between its neighbours by :func:`_shortest`.
    """
    k = int(np.clip(np.searchsorted(grid, near), 1, grid.size - 1))
    k = k if abs(grid[k] - near) <= abs(grid[k - 1] - near) else k - 1
    below = lengths <= min_leg
    if below[k]:
        first, last = k, k
        while first > 0 and below[first - 1]:
            first -= 1
        while last < grid.size - 1 and below[last + 1]:
            last += 1
        k = first + int(np.argmin(lengths[first : last + 1]))
    s = _shortest(p, path, leg, float(grid[max(k - 1, 0)]), float(grid[min(k + 1, grid.size - 1)]))
    length = float(_leg_lengths(p, path, np.array([s]))[0, leg])
    raise ValueError(
        f"the path leaves the workspace at s = {s:.6f} m of {path.length:.6f} m, pose "
        f"{_pose_text(path.pose(s))}: leg {leg + 1} length zeta{leg + 1} falls to "
        f"{length:.2e} m (both leg lengths must stay above {min_leg:.3g} m all along the path)"
    )


@dataclass(frozen=True)
class Crossings:
    """Where a path meets the drive singularity |A| = 0 (Eq. 4.104), ascending s [m].

    ``s``: the crossings, where |A| changes sign.  ``tangencies``: where |A|
    touches zero (to TANGENCY_TOLERANCE in theta3 - theta2) without changing
    sign, including at either end of the path -- no time law through such a
    point is consistent in general.
    """

    s: tuple[float, ...]
    tangencies: tuple[float, ...]


def _determinant(p: ManipulatorParams, path: Path, s: object) -> tuple[np.ndarray, ...]:
    """|A| [m^2], d|A|/ds [m] and the distance to the singularity [rad] at s, shapes of s.

    |A| = b zeta2 sin(theta3 - theta2) (Eq. 4.104); its derivative in s,
    b (zeta2' sin(theta3 - theta2) + zeta2 cos(theta3 - theta2) (theta3' - theta2')),
    takes the joint rates dq/ds from inverse kinematics with the rate dx/ds.
    """
    d = path.derivatives(s)
    q, dq = inverse_kinematics(p, d[..., 0, :], d[..., 1, :])
    angle = q[..., 4] - q[..., 2]
    slope = p.b * (
        dq[..., 3] * np.sin(angle) + q[..., 3] * np.cos(angle) * (dq[..., 4] - dq[..., 2])
    )
    return drive_determinant(p, q), slope, singularity_distance(q)


def check_end_clearance(p: ManipulatorParams, path: Path, eps: float) -> None:
    """Check that ``path`` starts and ends farther than ``eps`` [rad] from the drive singularity.

    The distance is that of the switching law (theta3 - theta2 to the
    nearest multiple of pi, :func:`rpr_plant.model.singularity_distance`):
    a motion at rest inside the neighbourhood where the modified law acts
    has no speed with which to cross (a path that ends on the singularity
    only touches it) and starts or ends under the modified law.

    Raises
    ------
    ValueError
        One sentence naming the end, its distance and eps (in degrees).
    """
    for name, s in (("starts", 0.0), ("ends", path.length)):
        q, _ = inverse_kinematics(p, path.pose(s))
        distance = float(singularity_distance(q))
        if distance < eps:
            raise ValueError(
                f"the path {name} {math.degrees(distance):.4g} deg from the drive singularity "
                f"(at s = {s:.6g} m, pose {_pose_text(path.pose(s))}), within eps = "
                f"{math.degrees(eps):g} deg, where a motion at rest cannot cross it; start and "
                "end the path farther than eps from it"
            )


def _bisect(function: Callable[[float], float], lo: float, hi: float) -> float:
    """A sign change of ``function`` (float -> float) in [lo, hi], to BISECTION_TOLERANCE [m]."""
    flo = function(lo)
    while hi - lo > BISECTION_TOLERANCE:
        mid = 0.5 * (lo + hi)
        if not lo < mid < hi:
            break
        fmid = function(mid)
        if fmid * flo > 0.0:
            lo, flo = mid, fmid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def find_crossings(p: ManipulatorParams, path: Path) -> Crossings:
    """Every s in [0, L] where |A| = b zeta2 sin(theta3 - theta2) (Eq. 4.104) changes sign.

    |A| and its slope in s are sampled on :func:`sample_grid` (1 mm at
    most) and located by :func:`locate_crossings`, the distance to the
    singularity being theta3 - theta2 to the nearest multiple of pi [rad].
    """

    def value(s: float) -> float:
        q, _ = inverse_kinematics(p, path.pose(s))
        return float(drive_determinant(p, q))

    def measure(s: float) -> tuple[float, float, float]:
        return tuple(float(v) for v in _determinant(p, path, s))

    grid = sample_grid(path)
    return locate_crossings(grid, *_determinant(p, path, grid), value, measure)


def locate_crossings(
    grid: np.ndarray,
    f: np.ndarray,
    df: np.ndarray,
    distance: np.ndarray,
    value: Callable[[float], float],
    measure: Callable[[float], tuple[float, float, float]],
) -> Crossings:
    """The crossings and tangencies of a drive-singularity measure f sampled along a path.

    ``grid`` (K,) [m] the samples' s (:func:`sample_grid`), ``f``, ``df`` and ``distance``
    (K,) there: a signed measure of |A| (its sign changes are the crossings), its slope in s
    and the distance to the singularity (the unit of TANGENCY_TOLERANCE: rad, or the
    mechanism's unitless measure); ``value(s)`` f at one s, ``measure(s)`` (f, df, distance)
    at one s.  A sign change of f between two samples is bisected to BISECTION_TOLERANCE
    (the crossing is then accurate to about 1e-14 m, the bisection's width plus round-off
    over the slope).  A sign change of the slope is an extremum of f, bisected likewise:
    within TANGENCY_TOLERANCE of the singularity it is a tangency; beyond it and of the
    opposite sign to its samples it holds two crossings between them, both bisected.  Two
    crossings with the distance within the tolerance all the way between them are one
    tangency, and so is an end of the path within it (the path ends on the singularity
    without crossing it).  Features of f narrower than the sample step with no sign change
    of f or of its slope at the samples are not seen.
    """

    def slope(s: float) -> float:
        return measure(s)[1]

    crossings, extrema, tangencies = [], [], []
    for k in np.flatnonzero(f[:-1] * f[1:] < 0.0):
        crossings.append(_bisect(value, float(grid[k]), float(grid[k + 1])))
    for k in np.flatnonzero(f == 0.0):
        inside = 0 < k < len(grid) - 1
        (crossings if inside and f[k - 1] * f[k + 1] < 0.0 else tangencies).append(float(grid[k]))
    for k in (0, len(grid) - 1):
        if f[k] != 0.0 and distance[k] <= TANGENCY_TOLERANCE:
            tangencies.append(float(grid[k]))
    for k in np.flatnonzero(df[:-1] * df[1:] < 0.0):
        lo, hi = float(grid[k]), float(grid[k + 1])
        s_e = _bisect(slope, lo, hi)
        f_e, _, d_e = measure(s_e)
        extrema.append((s_e, d_e))
        if f[k] * f[k + 1] > 0.0 and d_e > TANGENCY_TOLERANCE and f_e * f[k] < 0.0:
            crossings += [_bisect(value, lo, s_e), _bisect(value, s_e, hi)]
        elif f[k] * f[k + 1] > 0.0 and d_e <= TANGENCY_TOLERANCE:
            tangencies.append(s_e)
    crossings.sort()
    kept = []
    for c in crossings:
        if kept and kept[-1] is not None:
            between = [d for s, d in zip(grid, distance) if kept[-1] < s < c]
            near = [(s, d) for s, d in extrema if kept[-1] < s < c]
            if near and max(between + [d for _, d in near]) <= TANGENCY_TOLERANCE:
                tangencies.append(min(near, key=lambda e: e[1])[0])
                kept[-1] = None
                continue
        kept.append(c)
    return Crossings(
        s=tuple(c for c in kept if c is not None), tangencies=tuple(sorted(tangencies))
    )
