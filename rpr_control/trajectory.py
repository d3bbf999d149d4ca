"""Desired motion of the platform: a path x(s) and a time law s(t).

A :class:`DesiredMotion` pairs a path of :mod:`rpr_control.paths` (the
straight line of Section 4.6, an arc, a waypoint curve) with a time law
s(t) over [0, T], at rest before and after; its pose and first three time
derivatives follow by the chain rule (:func:`rpr_control.paths.time_derivatives`).
Time laws:

* :class:`PolynomialTimeLaw` -- one polynomial: the inconsistent cubic
  :func:`cubic_time_law` (Figures 8-14), the printed sextic of Eq. (4.235)
  (:data:`THESIS_SEXTIC`), and the planner's polynomial laws;
* :class:`PiecewisePolynomialTimeLaw` -- pieces joined at knots, the
  planner's ``local`` laws.

The consistent planner, which chooses the time law from the model, is
:mod:`rpr_control.planner`.  N desired motions are evaluated side by side
(the batched offline engine) through :meth:`DesiredMotion.stack`: the lines
and the polynomial laws among them as one vectorised evaluation
(:class:`~rpr_control.paths.PathBatch`, :class:`TimeLawBatch`).

numpy and the standard library only; times in s, lengths in m, angles in rad.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import TypeAlias

import numpy as np

from rpr_control.paths import Path, PathBatch, time_derivatives

__all__ = [
    "THESIS_CONSISTENT_ACCELERATION",
    "THESIS_SEXTIC",
    "TIME_LAWS",
    "DesiredMotion",
    "PiecewisePolynomialTimeLaw",
    "PolynomialTimeLaw",
    "TimeLaw",
    "TimeLawBatch",
    "cubic_time_law",
]

TIME_LAWS: tuple[str, ...] = ("consistent", "thesis_sextic", "cubic")

THESIS_SEXTIC: tuple[float, ...] = (20.7303, -87.8009, 146.5637, -103.6459, 25.6528)
"""Coefficients c2..c6 of Eq. (4.235) [m/s^k]."""

THESIS_CONSISTENT_ACCELERATION = 10.5922
"""a_P(T_d) printed in Section 4.6 [m/s^2]."""


@dataclass(frozen=True)
class PolynomialTimeLaw:
    """s(t) = sum_k coefficients[k] t^k on [0, duration]; at rest at s(0) before, s(duration) after.

    ``coefficients`` are in ascending powers of t [m/s^k]: a tuple (K,) for
    one run, or an array (N, K) for N runs at once (:class:`TimeLawBatch`);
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


@dataclass(frozen=True)
class PiecewisePolynomialTimeLaw:
    """s(t) = sum_k coefficients[i][k] x^k, x = (t - anchors[i]) / scales[i], on piece i.

    Piece i is [knots[i], knots[i + 1]], the knots running from 0 to the
    duration T [s]; per piece the anchor [s] and scale [s] of its variable
    (a piece is written about a point where its terms are small: its start,
    or the centre of the bump it belongs to) and its coefficients [m] in
    ascending powers.  At rest at s(0) before 0 and at s(T) after T, as
    :class:`PolynomialTimeLaw`.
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


TimeLaw: TypeAlias = PolynomialTimeLaw | PiecewisePolynomialTimeLaw
"""A time law s(t) of one run: :meth:`evaluate` (t) gives [s, s', s'', s'''] (4,)."""


class TimeLawBatch:
    """N time laws of one duration side by side: :meth:`evaluate` (t) gives (N, 4).

    The polynomial laws are evaluated together, as one
    :class:`PolynomialTimeLaw` of coefficients (M, K) (shorter polynomials
    padded with zeros), each piecewise law on its own.  ValueError for an
    empty sequence or laws of different durations.
    """

    def __init__(self, laws: Sequence[TimeLaw]) -> None:
        durations = {law.duration for law in laws}
        if len(durations) != 1:
            raise ValueError(
                f"time laws of different durations {sorted(durations)} cannot be stacked"
            )
        self.laws = tuple(laws)
        self.duration = durations.pop()
        rows = [i for i, law in enumerate(self.laws) if isinstance(law, PolynomialTimeLaw)]
        order = max((len(self.laws[i].coefficients) for i in rows), default=0)
        self._polynomial = (
            np.array(rows, dtype=int),
            PolynomialTimeLaw(
                np.array(
                    [
                        list(self.laws[i].coefficients)
                        + [0.0] * (order - len(self.laws[i].coefficients))
                        for i in rows
                    ]
                ),
                self.duration,
            ),
        )
        self._piecewise = tuple(
            (i, law) for i, law in enumerate(self.laws) if not isinstance(law, PolynomialTimeLaw)
        )

    def __len__(self) -> int:
        """N, the number of laws."""
        return len(self.laws)

    def evaluate(self, t: float) -> np.ndarray:
        """S and its first three time derivatives of each law at t [s]: shape (N, 4)."""
        rows, polynomial = self._polynomial
        out = np.empty((len(self.laws), 4))
        if rows.size:
            out[rows] = polynomial.evaluate(t)
        for i, law in self._piecewise:
            out[i] = law.evaluate(t)
        return out


def cubic_time_law(length: float, duration: float) -> PolynomialTimeLaw:
    """The inconsistent cubic s = 3 L t^2 / T^2 - 2 L t^3 / T^3 of Section 4.6 (L [m], T [s])."""
    return PolynomialTimeLaw(
        (0.0, 0.0, 3.0 * length / duration**2, -2.0 * length / duration**3), duration
    )


@dataclass(frozen=True)
class DesiredMotion:
    """A path with a time law: desired pose and its first three derivatives.

    One motion (a :class:`~rpr_control.paths.Path`, a :data:`TimeLaw`) or N
    side by side (a :class:`~rpr_control.paths.PathBatch` and a
    :class:`TimeLawBatch`; see :meth:`stack`).
    """

    path: Path | PathBatch
    law: TimeLaw | TimeLawBatch

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The desired pose x_d and its first three time derivatives at the time t [s].

        Returns
        -------
        x_d, xd_d, xdd_d, xddd_d : ndarray, shape (3,) for one motion, (N, 3) for N
            [m, m, rad] and per second, second squared, second cubed.
        """
        x = time_derivatives(self.path, self.law.evaluate(t))
        return x[..., 0, :], x[..., 1, :], x[..., 2, :], x[..., 3, :]

    @classmethod
    def stack(cls, motions: Sequence[DesiredMotion]) -> DesiredMotion:
        """N motions side by side: :meth:`evaluate` then gives arrays (N, 3).

        Any paths and time laws; the time laws must share their duration
        (ValueError otherwise).
        """
        return cls(PathBatch([m.path for m in motions]), TimeLawBatch([m.law for m in motions]))
