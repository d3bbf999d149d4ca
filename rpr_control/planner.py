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
polynomial time law for monotonicity and range (:class:`TimeLawError`).

:func:`plan_motion` is what a scenario and the controller node call: the
consistent plan, or the thesis' cubic or printed sextic together with what
they do at each crossing (:func:`law_crossings`: the speed, the law's and
the required acceleration, the residual of (4.107)); a :class:`MotionPlan`
holds either.  Every time law is checked there before anything runs (the
scenario checks, ``rpr-sim``, ``rpr-plan``, ``rpr-run`` and the controller
node all plan through it): s(t) must stay within [0, L] and never decrease
on [0, T].  A law that fails is refused in one sentence naming the duration
and the durations that would work (:func:`working_durations`).

Every function that takes the model ``p`` takes the hand-derived 2-RPR's
:class:`~rpr_plant.model.ManipulatorParams` or any :class:`rpr_mechanism.Mechanism`
(:data:`Model`): the crossings and the consistency condition come from
:mod:`rpr_control.paths` and the hand-derived model for the first, from
:mod:`rpr_control.mechanism_paths` (Eq. 2.11) for the second, chosen in one place; the
rest is the same.

numpy, the standard library and the mechanism engine only; times in s, lengths in m.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.polynomial import Polynomial

from rpr_control import mechanism_paths, paths
from rpr_control.paths import Crossings, Path, time_derivatives
from rpr_control.trajectory import (
    THESIS_SEXTIC,
    TIME_LAWS,
    DesiredMotion,
    PiecewisePolynomialTimeLaw,
    PolynomialTimeLaw,
    TimeLaw,
    cubic_time_law,
)
from rpr_mechanism import Mechanism
from rpr_plant.model import (
    ManipulatorParams,
    consistency_residual,
    inverse_kinematics,
    joint_accelerations,
)
from rpr_plant.ranges import DURATION

__all__ = [
    "AUTO",
    "CONSISTENT_RESIDUAL",
    "CrossingPlan",
    "Model",
    "MotionPlan",
    "TimeLawError",
    "check_time_law",
    "consistent_acceleration",
    "crossing_state",
    "find_crossings",
    "law_crossings",
    "minimum_jerk_time_law",
    "plan_motion",
    "plan_time_law",
    "polynomial_time_law",
    "reference_crossings",
    "working_durations",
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

CONSISTENT_RESIDUAL = 1e-9
"""Largest relative residual of (4.107) at a crossing of a consistent motion (issue 14's bound)."""

ROOM = 0.99
"""A bump starts as wide as this fraction of its room: bumps never meet, nor reach 0 or T,
so no piece edge has to be merged (evaluating a bump past its edge would leave a jerk error)."""

NARROWING = 0.8
"""Factor by which a bump half-width w_i is narrowed while s' < 0 inside it."""

NARROWEST = 1e-3
"""Smallest bump half-width, as a fraction of the duration."""

DURATION_FACTOR = math.sqrt(2.0)
"""Ratio of neighbouring durations tried by :func:`working_durations`: any interval of working
durations wider than this ratio is found."""

DURATION_TRIES = 24
"""Durations tried on each side before :func:`working_durations` gives up (a factor 4096)."""

DURATION_STEP = 2.0
"""Ratio by which :func:`working_durations` steps out to each end of the working interval."""

DURATION_BISECTIONS = 7
"""Bisections of each end of the working interval: its ends to DURATION_STEP^(1/128), 0.5 %."""


class TimeLawError(ValueError):
    """A time law that is not monotone or leaves [0, L] on [0, T]; the text says where."""


@dataclass(frozen=True)
class CrossingPlan:
    """The planned motion at one crossing of the drive singularity.

    ``s`` [m] where the path crosses, ``t`` [s] when, ``v`` [m/s] the path
    speed and ``a`` [m/s^2] the path acceleration there: for a consistent
    plan the one Eq. (4.107) requires, for a given time law (cubic,
    thesis_sextic) the law's own; ``a_required`` [m/s^2] the one (4.107)
    requires at the speed v; ``q``, ``qd``, ``qdd`` (5,) (a Mechanism's (m,)) the joint state of
    the motion (s, v, a) [SI]; ``residual`` the residual of (4.107) at the
    planned state (s, s', s'' of the time law at t) relative to the size of
    its terms.
    """

    s: float
    t: float
    v: float
    a: float
    a_required: float
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    residual: float

    @property
    def consistent(self) -> bool:
        """Whether the residual of (4.107) is at most CONSISTENT_RESIDUAL."""
        return self.residual <= CONSISTENT_RESIDUAL


@dataclass(frozen=True)
class MotionPlan:
    """A desired motion and what it does at each crossing of the drive singularity.

    ``trajectory`` one of :data:`~rpr_control.trajectory.TIME_LAWS`;
    ``motion`` the path and the time law; ``crossings`` one
    :class:`CrossingPlan` per crossing, in path order; ``kind``
    ``"polynomial"`` or ``"local"`` for a consistent law (see the module
    docstring), else the trajectory's name; ``chosen`` True when the planner
    chose the crossing times and speeds; ``half_widths`` [s] the bumps' w_i
    of a ``local`` law (empty otherwise).
    """

    trajectory: str
    motion: DesiredMotion
    crossings: tuple[CrossingPlan, ...]
    kind: str
    chosen: bool
    half_widths: tuple[float, ...]

    @property
    def law(self) -> TimeLaw:
        """The time law s(t)."""
        return self.motion.law

    @property
    def path(self) -> Path:
        """The path x(s)."""
        return self.motion.path

    @property
    def consistent(self) -> bool:
        """Whether (4.107) holds at every crossing (vacuously true without one)."""
        return all(c.consistent for c in self.crossings)


# ---------------------------------------------------------------------------
# The consistency condition along a path
# ---------------------------------------------------------------------------


def _residual_terms(
    p: ManipulatorParams, path: Path, s: float, v: float
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(q, qd, r0, r1): the residual of Eq. (4.107) at (s, v) is r0 + r1 a [N.m].

    x-ddot = x'(s) a + x''(s) v^2 (chain rule), qdd from Eq. (4.163).  The
    residual is affine in qdd and qdd in x-ddot, with slopes that do not
    depend on the speed, so r1 is taken at rest (x-ddot = x'(s) against 0):
    taken at speed it would be the difference of two terms of size v^2,
    which loses the digits of r1 (a relative 1e-5 at v = 3e5 m/s).
    """
    zero = time_derivatives(path, np.array([s, v, 0.0, 0.0]))
    q, qd = inverse_kinematics(p, zero[0], zero[1])
    r0 = consistency_residual(p, q, qd, joint_accelerations(p, q, qd, zero[2]))
    rest = np.zeros_like(qd)
    r_still, r_unit = (
        consistency_residual(p, q, rest, joint_accelerations(p, q, rest, xdd))
        for xdd in (np.zeros(3), path.derivatives(s)[1])
    )
    return q, qd, float(r0), float(r_unit - r_still)


def _hand_consistent_acceleration(p: ManipulatorParams, path: Path, s: float, v: float) -> float:
    """:func:`consistent_acceleration` of the hand-derived 2-RPR: a = -r0 / r1 (Section 4.6)."""
    _, _, r0, r1 = _residual_terms(p, path, s, v)
    return -r0 / r1


def _hand_crossing_state(
    p: ManipulatorParams, path: Path, s: float, v: float, a: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """:func:`crossing_state` of the hand-derived 2-RPR (qdd from Eq. 4.163) [N.m]."""
    q, qd, r0, r1 = _residual_terms(p, path, s, v)
    qdd = joint_accelerations(p, q, qd, time_derivatives(path, np.array([s, v, a, 0.0]))[2])
    scale = max(abs(r0), abs(r1 * a))
    return q, qd, qdd, abs(float(consistency_residual(p, q, qd, qdd))) / scale


Model = ManipulatorParams | Mechanism
"""What the planner plans with: the hand-derived 2-RPR's parameters, or any mechanism."""


@dataclass(frozen=True)
class _PathFunctions:
    """The crossings and the consistency condition of one kind of model along a path."""

    find_crossings: Callable[[Model, Path], Crossings]
    consistent_acceleration: Callable[[Model, Path, float, float], float]
    crossing_state: Callable[
        [Model, Path, float, float, float], tuple[np.ndarray, np.ndarray, np.ndarray, float]
    ]


_HAND = _PathFunctions(paths.find_crossings, _hand_consistent_acceleration, _hand_crossing_state)
_ENGINE = _PathFunctions(
    mechanism_paths.find_crossings,
    mechanism_paths.consistent_acceleration,
    mechanism_paths.crossing_state,
)


def _functions(p: Model) -> _PathFunctions:
    """The one dispatch on the model: the engine's functions for a Mechanism, else the hand's."""
    return _ENGINE if isinstance(p, Mechanism) else _HAND


def find_crossings(p: Model, path: Path) -> Crossings:
    """Where ``path`` crosses (or touches) the drive singularity of ``p``.

    :func:`rpr_control.paths.find_crossings` for the hand-derived 2-RPR,
    :func:`rpr_control.mechanism_paths.find_crossings` for a Mechanism.
    """
    return _functions(p).find_crossings(p, path)


def consistent_acceleration(p: Model, path: Path, s: float, v: float) -> float:
    """The path acceleration a [m/s^2] at which Eq. (4.107) holds at s [m] with speed v [m/s].

    The residual r0 + r1 a is affine in a, so a = -r0 / r1 (as in Section 4.6); for a
    Mechanism, Eq. (2.11) (:func:`rpr_control.mechanism_paths.consistent_acceleration`).
    """
    return _functions(p).consistent_acceleration(p, path, s, v)


def crossing_state(
    p: Model, path: Path, s: float, v: float, a: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(q, qd, qdd, relative residual) of the motion at s [m] with speed v and acceleration a.

    qdd from Eq. (4.163); the residual of Eq. (4.107), r0 + r1 a, divided by
    the size of its terms, max(|r0|, |r1 a|) [N.m].  For a Mechanism q, qd, qdd are (m,)
    in its joint order (:func:`rpr_control.mechanism_paths.crossing_state`).
    """
    return _functions(p).crossing_state(p, path, s, v, a)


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


def _pieces(law: TimeLaw) -> list[_Piece]:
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
    base: TimeLaw,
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
    law: TimeLaw,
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
    law: TimeLaw,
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
    TimeLawError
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
        raise TimeLawError(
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
                raise TimeLawError(
                    f"the time law leaves the path: s = {s:.6g} m at t = {t:.4f} s, outside "
                    f"[0, {length:.6g}] m"
                )
    s_end = float(law.evaluate(T)[0])
    if not abs(s_end - length) <= tolerance * T:
        raise TimeLawError(f"the time law ends at s = {s_end:.6g} m instead of L = {length:.6g} m")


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
    base: TimeLaw,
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


def _is_monotone(law: TimeLaw, length: float) -> bool:
    """Whether ``law`` passes :func:`check_time_law`."""
    try:
        check_time_law(law, length)
    except ValueError:
        return False
    return True


def _planned(
    p: Model,
    path: Path,
    law: TimeLaw,
    conditions: Sequence[tuple[float, float, float, float]],
) -> tuple[CrossingPlan, ...]:
    """The crossings' states, with the residual of (4.107) where ``law`` puts the motion."""
    plans = []
    for t, s, v, a in conditions:
        q, qd, qdd, _ = crossing_state(p, path, s, v, a)
        s_t, v_t, a_t, _ = (float(x) for x in law.evaluate(t))
        residual = crossing_state(p, path, s_t, v_t, a_t)[3]
        plans.append(CrossingPlan(s, t, v, a, a, q, qd, qdd, residual))
    return tuple(plans)


def plan_time_law(
    p: Model,
    path: Path,
    duration: float,
    crossings: object = AUTO,
    found: Crossings | None = None,
) -> MotionPlan:
    """The consistent time law on ``path`` over ``duration`` [s], at rest at both ends.

    ``crossings``: one (t [s], v [m/s]) per crossing of the drive singularity
    in path order, or :data:`AUTO` (:func:`reference_crossings`).
    ``found``: the path's crossings if already known
    (:func:`find_crossings`).  At each crossing a follows
    from Eq. (4.107) (:func:`consistent_acceleration`); the law is the
    ``polynomial`` one if it passes :func:`check_time_law` and meets (4.107)
    at every crossing to ACCEPTED_RESIDUAL (its system is ill-conditioned
    for several crossings: about 1e7 for two, 1e10 for three), else the
    ``local`` one (module docstring), which must pass the check.

    Raises
    ------
    ValueError
        One sentence: the path touches the singularity (a tangency), or a crossing is given
        wrongly (count, time order or range, speed).
    TimeLawError
        No monotone law was found (naming the stretch and the timing that would suit the speeds).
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
        motion = DesiredMotion(path, polynomial)
        return MotionPlan("consistent", motion, plans, "polynomial", chosen, ())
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
        raise TimeLawError(f"{error}; {hint}") from None
    plans = _planned(p, path, law, conditions)
    return MotionPlan("consistent", DesiredMotion(path, law), plans, "local", chosen, tuple(widths))


def _passing_time(law: TimeLaw, s: float) -> float:
    """The first t [s] at which the monotone ``law`` reaches s [m], bisected to round-off."""
    lo, hi = 0.0, law.duration
    while True:
        mid = 0.5 * (lo + hi)
        if not lo < mid < hi:
            return hi
        if law.evaluate(mid)[0] < s:
            lo = mid
        else:
            hi = mid


def law_crossings(
    p: Model, path: Path, law: TimeLaw, found: Crossings | None = None
) -> tuple[CrossingPlan, ...]:
    """What a given monotone time law does at each crossing of ``path`` (none planned).

    At each crossing s_i [m] of ``found`` (default :func:`find_crossings`):
    the time t_i [s] at which the law reaches it, the law's speed v and
    acceleration a there, the acceleration (4.107) requires at that speed,
    the joint state and the relative residual of (4.107) (:func:`crossing_state`).
    """
    found = find_crossings(p, path) if found is None else found
    out = []
    for s in found.s:
        t = _passing_time(law, s)
        _, v, a, _ = (float(x) for x in law.evaluate(t))
        q, qd, qdd, residual = crossing_state(p, path, s, v, a)
        required = consistent_acceleration(p, path, s, v)
        out.append(CrossingPlan(s, t, v, a, required, q, qd, qdd, residual))
    return tuple(out)


def _given_law(trajectory: str, path: Path, duration: float) -> TimeLaw:
    """The time law ``cubic`` or ``thesis_sextic`` (Section 4.6) over ``duration`` [s]."""
    if trajectory == "cubic":
        return cubic_time_law(path.length, duration)
    return PolynomialTimeLaw((0.0, 0.0, *THESIS_SEXTIC), duration)


@lru_cache(maxsize=128)
def _plan_motion(
    p: Model, path: Path, trajectory: str, duration: float, crossings: object
) -> MotionPlan:
    """:func:`plan_motion` with hashable arguments, cached: scenarios and runs share plans."""
    if trajectory not in TIME_LAWS:
        raise ValueError(f"trajectory={trajectory!r} is not one of {', '.join(TIME_LAWS)}")
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f"duration={duration!r} s must be > 0")
    if trajectory == "consistent":
        found = find_crossings(p, path)
        try:
            return plan_time_law(p, path, duration, crossings, found)
        except TimeLawError as error:
            earliest = 0.0 if crossings == AUTO or not crossings else max(t for t, _ in crossings)
            durations = _durations_that_work(
                lambda T: plan_time_law(p, path, T, crossings, found), duration, earliest
            )
            raise TimeLawError(f"{error}; {durations}") from None
    law = _given_law(trajectory, path, duration)
    try:
        check_time_law(law, path.length)
    except TimeLawError as error:
        if trajectory == "thesis_sextic":
            works = (
                "it is the law Eq. (4.235) prints for the thesis' 1.5 m line over 1 s, and keeps "
                "to a path only with duration 1.0 s and a length of 1.5 m"
            )
        else:
            works = _durations_that_work(
                lambda T: check_time_law(_given_law(trajectory, path, T), path.length), duration
            )
        raise TimeLawError(
            f"trajectory={trajectory!r} does not fit the path: {error}; {works}"
        ) from None
    motion = DesiredMotion(path, law)
    return MotionPlan(trajectory, motion, law_crossings(p, path, law), trajectory, False, ())


def working_durations(
    works: Callable[[float], object], duration: float, earliest: float = 0.0
) -> tuple[float, float] | None:
    """The interval of durations [s] nearest to ``duration`` for which ``works`` (T) succeeds.

    ``works`` raises ValueError for a duration that does not work; durations
    must exceed ``earliest`` [s] (the last crossing's time) and lie in
    :data:`rpr_plant.ranges.DURATION`.  Tried: ``duration`` times
    DURATION_FACTOR^(+-i), nearest first, DURATION_TRIES each way; from the
    first that works, each end stepped out by DURATION_STEP until one fails
    (DURATION_TRIES steps at most) and bisected DURATION_BISECTIONS times
    (in log T).  None if no duration tried works.
    """
    lowest, highest = max(earliest, DURATION.low), DURATION.high

    def ok(T: float) -> bool:
        if not lowest < T <= highest:
            return False
        try:
            works(T)
        except ValueError:
            return False
        return True

    tries = [duration * DURATION_FACTOR**k for i in range(1, DURATION_TRIES + 1) for k in (-i, i)]
    start = next((T for T in tries if ok(T)), None)
    if start is None:
        return None
    ends = []
    for factor in (1.0 / DURATION_STEP, DURATION_STEP):
        inside = start
        for _ in range(DURATION_TRIES):
            outside = inside * factor
            if not ok(outside):
                break
            inside = outside
        else:
            ends.append(inside)
            continue
        for _ in range(DURATION_BISECTIONS):
            middle = math.sqrt(inside * outside)
            inside, outside = (middle, outside) if ok(middle) else (inside, middle)
        ends.append(inside)
    return ends[0], ends[1]


def _durations_that_work(
    works: Callable[[float], object], duration: float, earliest: float = 0.0
) -> str:
    """What to say about the durations that would work instead of ``duration`` [s]."""
    found = working_durations(works, duration, earliest)
    if found is None:
        span = DURATION_FACTOR**DURATION_TRIES
        low, high = max(duration / span, earliest), duration * span
        return f"with duration={duration!r} s; no duration from {low:.3g} to {high:.3g} s works"
    low, high = found
    return (
        f"with duration={duration!r} s; durations from about {low:.3g} to {high:.3g} s keep the "
        "law monotone and on the path"
    )


def plan_motion(
    p: Model,
    path: Path,
    trajectory: str,
    duration: float,
    crossings: object = AUTO,
) -> MotionPlan:
    """The desired motion of one of :data:`~rpr_control.trajectory.TIME_LAWS` along ``path``.

    ``consistent``: :func:`plan_time_law` with ``crossings`` (one (t [s],
    v [m/s]) per crossing, or :data:`AUTO`); ``cubic`` and
    ``thesis_sextic``: the laws of Section 4.6 (the printed sextic is for
    the thesis' line, L = 1.5 m over 1 s), checked to stay on the path
    (:func:`check_time_law`), with what they do at the crossings
    (:func:`law_crossings`; ``crossings`` is not used).  ``duration`` [s].
    Plans are cached (``p``, ``path`` and ``crossings`` hashable; lists of
    pairs are taken as tuples; a Mechanism by identity: the scenarios keep one
    object per model, :meth:`rpr_analysis.scenarios.Scenario.controller_model`).

    Raises
    ------
    ValueError
        One sentence: an unknown trajectory, or a crossing request :func:`plan_time_law`
        refuses.
    TimeLawError
        One sentence: the law leaves [0, L] or is not monotone, at this duration, and the
        durations that would work (:func:`working_durations`).
    """
    if isinstance(crossings, list):
        crossings = tuple(tuple(c) if isinstance(c, list) else c for c in crossings)
    return _plan_motion(p, path, trajectory, duration, crossings)
