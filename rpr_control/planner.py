"""The consistent planner: a time law s(t) that meets Eq. (4.107) at every drive-singular crossing.

At a crossing of the drive singularity the desired motion must satisfy the
consistency condition (4.107), or the inverse dynamics is unbounded there.
Along a path x(s) (:mod:`rpr_control.paths`) with path speed v = ds/dt and
acceleration a = d^2s/dt^2 the desired acceleration is
x-ddot = x'(s) a + x''(s) v^2, the joint accelerations follow from Eq. (4.163)
and the residual of (4.107) is affine in a: it fixes a for a given speed.

:func:`plan_time_law` builds a time law on [0, T] that starts and ends at
rest, is C3 and monotone, and passes crossing i at (t_i, v_i) with the
required a_i, in one of two ways:

* ``polynomial`` -- one polynomial, c0 = c1 = 0, through s(T) = L, s'(T) = 0
  and (s, v, a) at each of the n crossings (degree 3n + 3): for n = 1 the
  sextic of Eqs. (4.225)-(4.234), for n = 0 the cubic -- taken when it is
  monotone and its (ill-conditioned, for n >= 2) system meets (4.107);
* ``local`` -- a base law through (t_i, s_i, v_i) (the minimum-jerk
  reference for ``auto``, else the least-snap septic spline) plus, at each
  crossing, a C3 bump of the acceleration confined to t_i +- w_i that adds
  a_i - base''(t_i) there and leaves s and s' at t_i unchanged; each w_i is
  as wide as the neighbours allow and narrowed until s' >= 0.

The crossing times and speeds are given, or (``auto``) those at which the
minimum-jerk reference s_ref = L (10 tau^3 - 15 tau^4 + 6 tau^5) passes
the crossings.  :func:`check_time_law` checks any polynomial or piecewise
polynomial time law for monotonicity and range.

numpy and the standard library only; times in s, lengths in m.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.polynomial import Polynomial

from rpr_control.paths import Crossings, Path, find_crossings, time_derivatives
from rpr_control.trajectory import PolynomialTimeLaw
from rpr_plant.model import (
    ManipulatorParams,
    consistency_residual,
    inverse_kinematics,
    joint_accelerations,
)

__all__ = [
    "AUTO",
    "ConsistentPlan",
    "CrossingPlan",
    "PiecewisePolynomialTimeLaw",
    "check_time_law",
    "consistent_acceleration",
    "crossing_state",
    "minimum_jerk_time_law",
    "plan_time_law",
    "polynomial_time_law",
    "reference_crossings",
]

AUTO = "auto"
"""``crossings=AUTO``: the planner chooses the crossing times and speeds."""

MONOTONE_TOLERANCE = 1e-9
"""s' may dip to -MONOTONE_TOLERANCE L / T [m/s] (round-off at the ends, where s' = 0)."""

CHECK_SAMPLES = 2000
"""Grid intervals on which s' is evaluated over [0, T], besides its critical points."""

BUMP = Polynomial([0.0, 0.0, 0.5]) * Polynomial([1.0, 0.0, -1.0]) ** 4
"""beta(x) = x^2 (1 - x^2)^4 / 2 on [-1, 1]: beta(0) = beta'(0) = 0, beta''(0) = 1, and beta
and its first three derivatives vanish at x = +-1 (the unique even polynomial of degree 10 so)."""

EDGE_MERGE = 1e-9
"""Piece edges closer than EDGE_MERGE T are one (beta and three derivatives are ~0 there)."""

ACCEPTED_RESIDUAL = 1e-10
"""Largest relative residual of (4.107) at a crossing with which the polynomial law is taken."""

ROOM = 0.99
"""A bump starts as wide as this fraction of its room: bumps never meet, nor reach 0 or T,
so no piece edge has to be merged (evaluating a bump past its edge would leave a jerk error)."""

NARROWING = 0.8
"""Factor by which a bump half-width w_i is narrowed while s' < 0 inside it."""

NARROWEST = 1e-3
"""Smallest bump half-width, as a fraction of the duration."""


@dataclass(frozen=True)
class PiecewisePolynomialTimeLaw:
    """s(t) = sum_k coefficients[i][k] x^k, x = (t - anchors[i]) / scales[i], on piece i.

    Piece i is [knots[i], knots[i + 1]], the knots running from 0 to the
    duration T [s]; per piece the anchor [s] and scale [s] of its variable
    (a piece is written about a point where its terms are small: its start,
    or the centre of the bump it belongs to) and its coefficients [m] in
    ascending powers.  At rest at s(0) before 0 and at s(T) after T, as
    :class:`rpr_control.trajectory.PolynomialTimeLaw`.
    """

    knots: tuple[float, ...]
    anchors: tuple[float, ...]
    scales: tuple[float, ...]
    coefficients: tuple[tuple[float, ...], ...]

    @property
    def duration(self) -> float:
        """T [s]."""
        return self.knots[-1]

    @cached_property
    def _derivative_coefficients(self) -> np.ndarray:
        """(pieces, 4, K): coefficients of d^m s / dt^m in powers of x."""
        c = np.array(self.coefficients, dtype=float)
        scales = np.array(self.scales)
        k = np.arange(c.shape[1])
        out = np.zeros((c.shape[0], 4, c.shape[1]))
        for m in range(4):
            factors = np.array([float(math.perm(j, m)) for j in k])
            out[:, m, : c.shape[1] - m] = (c * factors)[:, m:] / scales[:, None] ** m
        return out

    def evaluate(self, t: float) -> np.ndarray:
        """S and its first three time derivatives at t [s]: shape (4,) [m, m/s, m/s^2, m/s^3]."""
        tc = min(max(t, 0.0), self.duration)
        i = min(bisect.bisect_right(self.knots, tc) - 1, len(self.coefficients) - 1)
        x = (tc - self.anchors[i]) / self.scales[i]
        d = self._derivative_coefficients[i]
        out = d @ x ** np.arange(d.shape[1])
        if t < 0.0 or t > self.duration:
            out[1:] = 0.0
        return out


@dataclass(frozen=True)
class CrossingPlan:
    """The planned motion at one crossing of the drive singularity.

    ``s`` [m] where the path crosses, ``t`` [s] when, ``v`` [m/s] the path
    speed and ``a`` [m/s^2] the acceleration Eq. (4.107) requires there;
    ``q``, ``qd``, ``qdd`` (5,) the joint state of that motion [SI];
    ``residual`` the residual of (4.107) at the planned state (s, s', s''
    of the time law at t) relative to the size of its terms.
    """

    s: float
    t: float
    v: float
    a: float
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    residual: float


@dataclass(frozen=True)
class ConsistentPlan:
    """A consistent time law and its crossings.

    ``kind`` is ``"polynomial"`` or ``"local"`` (see the module docstring),
    ``chosen`` True when the planner chose the crossing times and speeds,
    ``half_widths`` [s] the bumps' w_i (empty for ``polynomial``).
    """

    law: PolynomialTimeLaw | PiecewisePolynomialTimeLaw
    crossings: tuple[CrossingPlan, ...]
    kind: str
    chosen: bool
    half_widths: tuple[float, ...]


# ---------------------------------------------------------------------------
# The consistency condition along a path
# ---------------------------------------------------------------------------


def _residual_terms(
    p: ManipulatorParams, path: Path, s: float, v: float
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(q, qd, r0, r1): the residual of Eq. (4.107) at (s, v) is r0 + r1 a [N.m].

    x-ddot = x'(s) a + x''(s) v^2 (chain rule), qdd from Eq. (4.163).
    """
    zero, unit = (time_derivatives(path, np.array([s, v, a, 0.0])) for a in (0.0, 1.0))
    q, qd = inverse_kinematics(p, zero[0], zero[1])
    r0 = consistency_residual(p, q, qd, joint_accelerations(p, q, qd, zero[2]))
    r1 = consistency_residual(p, q, qd, joint_accelerations(p, q, qd, unit[2])) - r0
    return q, qd, float(r0), float(r1)


def consistent_acceleration(p: ManipulatorParams, path: Path, s: float, v: float) -> float:
    """The path acceleration a [m/s^2] at which Eq. (4.107) holds at s [m] with speed v [m/s].

    The residual r0 + r1 a is affine in a, so a = -r0 / r1 (as in Section 4.6).
    """
    _, _, r0, r1 = _residual_terms(p, path, s, v)
    return -r0 / r1


def crossing_state(
    p: ManipulatorParams, path: Path, s: float, v: float, a: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(q, qd, qdd, relative residual) of the motion at s [m] with speed v and acceleration a.

    qdd from Eq. (4.163); the residual of Eq. (4.107), r0 + r1 a, divided by
    the size of its terms, max(|r0|, |r1 a|) [N.m].
    """
    q, qd, r0, r1 = _residual_terms(p, path, s, v)
    qdd = joint_accelerations(p, q, qd, time_derivatives(path, np.array([s, v, a, 0.0]))[2])
    scale = max(abs(r0), abs(r1 * a))
    return q, qd, qdd, abs(float(consistency_residual(p, q, qd, qdd))) / scale


# ---------------------------------------------------------------------------
# Time laws
# ---------------------------------------------------------------------------


def minimum_jerk_time_law(length: float, duration: float) -> PolynomialTimeLaw:
    """The rest-to-rest minimum-jerk law s = L (10 tau^3 - 15 tau^4 + 6 tau^5), tau = t / T."""
    c3, c4, c5 = (
        10.0 * length / duration**3,
        -15.0 * length / duration**4,
        6.0 * length / duration**5,
    )
    return PolynomialTimeLaw((0.0, 0.0, 0.0, c3, c4, c5), duration)


def reference_crossings(
    length: float, duration: float, s: Sequence[float]
) -> list[tuple[float, float]]:
    """(t, v) at which :func:`minimum_jerk_time_law` passes each s [m] (ascending, in (0, L)).

    tau = t / T is bisected to 1e-15 (s_ref is strictly increasing on (0, 1));
    v = s_ref'(t) = 30 L / T tau^2 (1 - tau)^2 [m/s].
    """
    out = []
    for target in s:
        lo, hi = 0.0, 1.0
        while hi - lo > 1e-15:
            mid = 0.5 * (lo + hi)
            if length * mid**3 * (10.0 - 15.0 * mid + 6.0 * mid**2) < target:
                lo = mid
            else:
                hi = mid
        tau = 0.5 * (lo + hi)
        out.append((tau * duration, 30.0 * length / duration * tau**2 * (1.0 - tau) ** 2))
    return out


def polynomial_time_law(
    length: float, duration: float, conditions: Sequence[tuple[float, float, float, float]]
) -> PolynomialTimeLaw:
    """The polynomial s(t), c0 = c1 = 0, with s(T) = L, s'(T) = 0 and (s, v, a) at each time.

    ``conditions``: (t, s, v, a) per crossing [s, m, m/s, m/s^2].  Degree
    3n + 3 for n crossings: the rows (T, s), (T, s'), then (t, s), (t, s'),
    (t, s'') per crossing -- for n = 1 exactly the system of Eqs.
    (4.225)-(4.234), for n = 0 the cubic 3 L t^2 / T^2 - 2 L t^3 / T^3.
    """
    degree = 3 * len(conditions) + 3
    rows, rhs = [], []
    targets = [(duration, 0, length), (duration, 1, 0.0)]
    for t, s, v, a in conditions:
        targets += [(t, 0, s), (t, 1, v), (t, 2, a)]
    for t, order, value in targets:
        rows.append([math.perm(k, order) * t ** (k - order) for k in range(2, degree + 1)])
        rhs.append(value)
    c = np.linalg.solve(np.array(rows), np.array(rhs))
    return PolynomialTimeLaw((0.0, 0.0, *(float(v) for v in c)), duration)


def _local_row(order: int, x: float, h: float, degree: int) -> np.ndarray:
    """d^order/dt^order of the powers x^k (k = 0..degree) of x = (t - t0) / h, at x."""
    return (
        np.array(
            [
                math.perm(k, order) * x ** (k - order) if k >= order else 0.0
                for k in range(degree + 1)
            ]
        )
        / h**order
    )


def _least_snap_law(
    length: float, duration: float, passes: Sequence[tuple[float, float, float]]
) -> PiecewisePolynomialTimeLaw:
    """The septic spline with least integral of (s'''')^2 through s(0) = s'(0) = 0, (t, s, v), L.

    ``passes``: (t, s, v) per crossing; pieces join at the crossings with s''
    and s''' continuous (s'''' and s''''' follow as natural conditions), at
    rest in position and speed at both ends.  Solved as one equality-
    constrained least-squares (KKT) system.
    """
    knots = [0.0, *(t for t, _, _ in passes), duration]
    h = np.diff(knots)
    pieces, width = len(h), 8
    rows, rhs = [], []

    def condition(piece: int, x: float, order: int, value: float, minus: int | None = None) -> None:
        r = np.zeros(pieces * width)
        r[piece * width : (piece + 1) * width] = _local_row(order, x, h[piece], width - 1)
        if minus is not None:
            r[minus * width : (minus + 1) * width] -= _local_row(order, 0.0, h[minus], width - 1)
        rows.append(r)
        rhs.append(value)

    condition(0, 0.0, 0, 0.0)
    condition(0, 0.0, 1, 0.0)
    condition(pieces - 1, 1.0, 0, length)
    condition(pieces - 1, 1.0, 1, 0.0)
    for i, (_, s, v) in enumerate(passes):
        for piece, x in ((i, 1.0), (i + 1, 0.0)):
            condition(piece, x, 0, s)
            condition(piece, x, 1, v)
        for order in (2, 3):
            condition(i, 1.0, order, 0.0, minus=i + 1)
    gram = np.zeros((pieces * width, pieces * width))
    k = np.arange(4, width)
    perms = np.array([float(math.perm(j, 4)) for j in k])
    unit = np.outer(perms, perms) / (k[:, None] + k[None, :] - 7)
    for i in range(pieces):
        block = slice(i * width + 4, (i + 1) * width)
        gram[block, block] = unit / h[i] ** 7
    a = np.array(rows)
    kkt = np.block([[2.0 * gram, a.T], [a, np.zeros((len(rows), len(rows)))]])
    solution = np.linalg.solve(kkt, np.concatenate((np.zeros(pieces * width), rhs)))
    c = solution[: pieces * width].reshape(pieces, width)
    return PiecewisePolynomialTimeLaw(
        tuple(knots),
        tuple(knots[:-1]),
        tuple(map(float, h)),
        tuple(tuple(map(float, r)) for r in c),
    )


@dataclass(frozen=True)
class _Piece:
    """One piece of a time law: s = poly(x), x = (t - anchor) / scale, for start <= t <= end."""

    start: float
    end: float
    anchor: float
    scale: float
    poly: Polynomial

    def variable(self, t: object) -> object:
        """X at t [s]."""
        return (np.asarray(t) - self.anchor) / self.scale


def _pieces(law: PolynomialTimeLaw | PiecewisePolynomialTimeLaw) -> list[_Piece]:
    """The pieces of ``law``; a polynomial law is one piece with x = t."""
    if isinstance(law, PolynomialTimeLaw):
        c = np.asarray(law.coefficients, dtype=float)
        return [_Piece(0.0, law.duration, 0.0, 1.0, Polynomial(c))]
    return [
        _Piece(t0, t1, anchor, scale, Polynomial(c))
        for t0, t1, anchor, scale, c in zip(
            law.knots[:-1], law.knots[1:], law.anchors, law.scales, law.coefficients
        )
    ]


def _with_bumps(
    base: PolynomialTimeLaw | PiecewisePolynomialTimeLaw,
    conditions: Sequence[tuple[float, float, float, float]],
    half_widths: Sequence[float],
) -> PiecewisePolynomialTimeLaw:
    """``base`` plus (a_i - base''(t_i)) w_i^2 beta((t - t_i) / w_i) on t_i +- w_i per crossing.

    ``conditions`` (t, s, v, a) per crossing, ``half_widths`` w_i [s].  The
    pieces are those of ``base`` split at every t_i and t_i +- w_i (edges
    closer than EDGE_MERGE T, as where two bumps meet, are one); a piece
    inside bump i is written in x = (t - t_i) / w_i, where the bump is
    beta's own coefficients and the base its Taylor expansion about t_i.
    """
    T = base.duration
    base_pieces = _pieces(base)
    starts = [piece.start for piece in base_pieces]
    bumps = [
        (t, w, a - float(base.evaluate(t)[2])) for (t, _, _, a), w in zip(conditions, half_widths)
    ]
    cuts = {*starts, *(c for t, w, _ in bumps for c in (t - w, t, t + w))}
    edges = [0.0]
    for e in sorted(cuts):
        if edges[-1] + EDGE_MERGE * T < e < T - EDGE_MERGE * T:
            edges.append(e)
    edges.append(T)
    anchors, scales, coefficients = [], [], []
    for t0, t1 in zip(edges[:-1], edges[1:]):
        middle = 0.5 * (t0 + t1)
        piece = base_pieces[bisect.bisect_right(starts, middle) - 1]
        inside = [(t, w, jump) for t, w, jump in bumps if abs(middle - t) < w]
        anchor, scale = (inside[0][0], inside[0][1]) if inside else (t0, t1 - t0)
        local = piece.poly(Polynomial([piece.variable(anchor), scale / piece.scale]))
        for _, w, jump in inside:
            local = local + jump * w**2 * BUMP
        anchors.append(anchor)
        scales.append(scale)
        coefficients.append(tuple(float(v) for v in local.coef))
    size = max(len(c) for c in coefficients)
    return PiecewisePolynomialTimeLaw(
        tuple(edges),
        tuple(anchors),
        tuple(scales),
        tuple(c + (0.0,) * (size - len(c)) for c in coefficients),
    )


def _speed_minimum(
    law: PolynomialTimeLaw | PiecewisePolynomialTimeLaw,
) -> tuple[float, float, np.ndarray, np.ndarray]:
    """(t, s'(t)) at the minimum of s' on [0, T], and the candidate t [s] with s' there [m/s].

    Candidates: the ends and the real roots of s'' of each piece, and
    CHECK_SAMPLES + 1 grid points over [0, T].
    """
    grid = np.linspace(0.0, law.duration, CHECK_SAMPLES + 1)
    times, speeds = [], []
    for piece in _pieces(law):
        speed = piece.poly.deriv() / piece.scale
        roots = speed.deriv().roots()
        real = roots.real[np.abs(roots.imag) <= 1e-9]
        lo, hi = piece.variable(piece.start), piece.variable(piece.end)
        inside = grid[(grid >= piece.start) & (grid <= piece.end)]
        x = np.concatenate((piece.variable(inside), real[(real > lo) & (real < hi)], [lo, hi]))
        times.append(piece.anchor + piece.scale * x)
        speeds.append(speed(x))
    times, speeds = np.concatenate(times), np.concatenate(speeds)
    i = int(np.argmin(speeds))
    return float(times[i]), float(speeds[i]), times, speeds


def check_time_law(
    law: PolynomialTimeLaw | PiecewisePolynomialTimeLaw,
    length: float,
    crossing_times: Sequence[float] = (),
) -> None:
    """Check that ``law`` is monotone and stays within [0, L] on [0, T].

    Monotone: s' >= -MONOTONE_TOLERANCE L / T at the critical points of s'
    (the real roots of s'') and on a grid of CHECK_SAMPLES intervals.
    Within [0, L]: s at both ends and at the real roots of s' in between,
    to the same tolerance times T.  ``crossing_times`` [s] name the stretch
    of a failure in the message.

    Raises
    ------
    ValueError
        One sentence: where s' < 0 (the times, and the crossings around them), or where s
        leaves [0, L].
    """
    T = law.duration
    tolerance = MONOTONE_TOLERANCE * length / T
    t_min, v_min, times, speeds = _speed_minimum(law)
    if v_min < -tolerance:
        negative = times[speeds < -tolerance]
        knots = [0.0, *crossing_times, T]
        k = min(bisect.bisect_right(knots, t_min) - 1, len(knots) - 2)
        names = ["the start", *(f"crossing {i + 1}" for i in range(len(crossing_times))), "the end"]
        raise ValueError(
            f"the time law is not monotone: s' = {v_min:.4g} m/s at t = {t_min:.4f} s and "
            f"s' < 0 for t in [{negative.min():.4f}, {negative.max():.4f}] s, between "
            f"{names[k]} (t = {knots[k]:.4f} s) and {names[k + 1]} (t = {knots[k + 1]:.4f} s)"
        )
    for piece in _pieces(law):
        roots = piece.poly.deriv().roots()
        real = roots.real[np.abs(roots.imag) <= 1e-9]
        lo, hi = piece.variable(piece.start), piece.variable(piece.end)
        for t in (piece.start, *(piece.anchor + piece.scale * real[(real > lo) & (real < hi)])):
            s = float(law.evaluate(float(t))[0])
            if not -tolerance * T <= s <= length + tolerance * T:
                raise ValueError(
                    f"the time law leaves the path: s = {s:.6g} m at t = {t:.4f} s, outside "
                    f"[0, {length:.6g}] m"
                )
    s_end = float(law.evaluate(T)[0])
    if not abs(s_end - length) <= tolerance * T:
        raise ValueError(f"the time law ends at s = {s_end:.6g} m instead of L = {length:.6g} m")


# ---------------------------------------------------------------------------
# The planner
# ---------------------------------------------------------------------------


def _coerce_crossings(
    crossings: object, found: Crossings, duration: float
) -> list[tuple[float, float]]:
    """``crossings`` [(t, v), ...] checked against the path's crossings and the duration."""
    n = len(found.s)
    if not isinstance(crossings, Sequence) or len(crossings) != n:
        count = len(crossings) if isinstance(crossings, Sequence) else crossings
        where = ", ".join(f"{s:.4f}" for s in found.s)
        raise ValueError(
            f"{count!r} crossing(s) given, but the path crosses the drive singularity {n} time(s)"
            + (f" (at s = {where} m)" if n else "")
            + "; give one (t, v) per crossing in path order, or auto"
        )
    out = []
    for i, pair in enumerate(crossings):
        name = f"crossing {i + 1} (s = {found.s[i]:.4f} m)"
        if not isinstance(pair, Sequence) or len(pair) != 2:
            raise ValueError(f"{name}: {pair!r} must be a pair (t s, v m/s)")
        t, v = pair
        for key, value in (("t", t), ("v", v)):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"{name}: {key}={value!r} must be a number")
        if not 0.0 < t < duration:
            raise ValueError(f"{name}: t={t!r} s must lie in (0, {duration}) s")
        if out and not t > out[-1][0]:
            raise ValueError(
                f"{name}: t={t!r} s must be later than crossing {i}'s t={out[-1][0]!r} s "
                "(crossings are listed in path order)"
            )
        if not (math.isfinite(v) and v > 0.0):
            raise ValueError(
                f"{name}: v={v!r} m/s must be > 0 (the platform passes through the singularity)"
            )
        out.append((float(t), float(v)))
    return out


def _timing_hint(
    length: float, duration: float, s: Sequence[float], pairs: Sequence[tuple[float, float]]
) -> str:
    """What would suit the speeds: per stretch, the time that covers it at its mean end speed."""
    knots = [
        (0.0, 0.0, 0.0),
        *((t, si, v) for si, (t, v) in zip(s, pairs)),
        (duration, length, 0.0),
    ]
    parts = [
        f"{2.0 * (s1 - s0) / (v0 + v1):.3f} s (now {t1 - t0:.3f} s)"
        for (t0, s0, v0), (t1, s1, v1) in zip(knots[:-1], knots[1:])
    ]
    return (
        "stretches between the start, the crossings and the end timed near 2 ds / (v0 + v1), "
        f"i.e. {', '.join(parts)}, suit the speeds given, or use crossings auto"
    )


def _bump_widths(
    base: PolynomialTimeLaw | PiecewisePolynomialTimeLaw,
    length: float,
    conditions: Sequence[tuple[float, float, float, float]],
) -> tuple[PiecewisePolynomialTimeLaw, list[float]]:
    """The base law with bumps as wide as the neighbours allow, narrowed until s' >= 0.

    Start: w_i = ROOM times the distance to the nearer of the neighbouring
    crossings' midpoints and the ends.  While s' < 0 inside bump i,
    w_i *= NARROWING.
    """
    T = base.duration
    times = [0.0, *(t for t, _, _, _ in conditions), T]
    widths = []
    for i in range(1, len(times) - 1):
        before = times[i] - times[i - 1]
        after = times[i + 1] - times[i]
        room = min(
            before if i == 1 else 0.5 * before, after if i == len(times) - 2 else 0.5 * after
        )
        widths.append(ROOM * room)
    tolerance = MONOTONE_TOLERANCE * length / T
    while True:
        law = _with_bumps(base, conditions, widths)
        t_min, v_min, _, _ = _speed_minimum(law)
        if v_min >= -tolerance:
            return law, widths
        inside = [i for i, (t, *_) in enumerate(conditions) if abs(t_min - t) < widths[i]]
        if not inside or widths[inside[0]] * NARROWING < NARROWEST * T:
            return law, widths
        widths[inside[0]] *= NARROWING


def _is_monotone(law: PolynomialTimeLaw | PiecewisePolynomialTimeLaw, length: float) -> bool:
    """Whether ``law`` passes :func:`check_time_law`."""
    try:
        check_time_law(law, length)
    except ValueError:
        return False
    return True


def _planned(
    p: ManipulatorParams,
    path: Path,
    law: PolynomialTimeLaw | PiecewisePolynomialTimeLaw,
    conditions: Sequence[tuple[float, float, float, float]],
) -> tuple[CrossingPlan, ...]:
    """The crossings' states, with the residual of (4.107) where ``law`` puts the motion."""
    plans = []
    for t, s, v, a in conditions:
        q, qd, qdd, _ = crossing_state(p, path, s, v, a)
        s_t, v_t, a_t, _ = (float(x) for x in law.evaluate(t))
        residual = crossing_state(p, path, s_t, v_t, a_t)[3]
        plans.append(CrossingPlan(s=s, t=t, v=v, a=a, q=q, qd=qd, qdd=qdd, residual=residual))
    return tuple(plans)


def plan_time_law(
    p: ManipulatorParams,
    path: Path,
    duration: float,
    crossings: object = AUTO,
    found: Crossings | None = None,
) -> ConsistentPlan:
    """The consistent time law on ``path`` over ``duration`` [s], at rest at both ends.

    ``crossings``: one (t [s], v [m/s]) per crossing of the drive singularity
    in path order, or :data:`AUTO` (:func:`reference_crossings`).
    ``found``: the path's crossings if already known
    (:func:`rpr_control.paths.find_crossings`).  At each crossing a follows
    from Eq. (4.107) (:func:`consistent_acceleration`); the law is the
    ``polynomial`` one if it passes :func:`check_time_law` and meets (4.107)
    at every crossing to ACCEPTED_RESIDUAL (its system is ill-conditioned
    for several crossings: about 1e7 for two, 1e10 for three), else the
    ``local`` one (module docstring), which must pass the check.

    Raises
    ------
    ValueError
        One sentence: the path touches the singularity (a tangency), a crossing is given wrongly
        (count, time order or range, speed), or no monotone law was found (naming the stretch and
        the timing that would suit the speeds).
    """
    found = find_crossings(p, path) if found is None else found
    if found.tangencies:
        where = ", ".join(f"{s:.6f}" for s in found.tangencies)
        raise ValueError(
            f"the path touches the drive singularity without crossing it at s = {where} m, "
            "where no time law is consistent in general; move the path off it or through it"
        )
    chosen = isinstance(crossings, str) and crossings == AUTO
    if isinstance(crossings, str) and not chosen:
        raise ValueError(f"crossings={crossings!r} must be {AUTO!r} or a list of (t, v) pairs")
    pairs = (
        reference_crossings(path.length, duration, found.s)
        if chosen
        else _coerce_crossings(crossings, found, duration)
    )
    conditions = [
        (t, s, v, consistent_acceleration(p, path, s, v)) for s, (t, v) in zip(found.s, pairs)
    ]
    times = [t for t, _ in pairs]
    polynomial = polynomial_time_law(path.length, duration, conditions)
    plans = _planned(p, path, polynomial, conditions)
    if _is_monotone(polynomial, path.length) and all(
        c.residual <= ACCEPTED_RESIDUAL for c in plans
    ):
        return ConsistentPlan(polynomial, plans, "polynomial", chosen, ())
    base = (
        minimum_jerk_time_law(path.length, duration)
        if chosen
        else _least_snap_law(path.length, duration, [(t, s, v) for t, s, v, _ in conditions])
    )
    try:
        check_time_law(base, path.length, times)
        law, widths = _bump_widths(base, path.length, conditions)
        check_time_law(law, path.length, times)
    except ValueError as error:
        hint = _timing_hint(path.length, duration, found.s, pairs)
        raise ValueError(f"{error}; {hint}") from None
    return ConsistentPlan(law, _planned(p, path, law, conditions), "local", chosen, tuple(widths))
