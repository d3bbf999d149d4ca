"""Components of joint and pose vectors: one implementation for one state and for a batch.

The model's equations are written on the components of their vectors -- theta1, zeta1, ...
of a joint vector q -- rather than on whole arrays, and every function of :mod:`rpr_plant.model`,
:mod:`rpr_plant.dynamics` and :mod:`rpr_control.law` serves a single state q (5,) and a batch
q (N, 5) with the same code.  The one mechanism that tells the two apart is the type of a
component (:data:`Component`):

* one state: :func:`components` splits a vector (n,) into n Python floats, and the equations
  run as plain Python / :mod:`math` arithmetic, several times faster than numpy on scalars;
* a batch: :func:`components` splits an array (..., n) into n arrays (...), and the same
  expressions broadcast.

Ordinary arithmetic works on both.  The few operations whose scalar and array forms differ
(``math.sin`` against ``np.sin``, ``a if c else b`` against ``np.where``, ...) are the functions
of this module, and no other module tests the type of a component.  They choose by one rule:

* a numeric function takes the :mod:`math` path for a float (one state's component) and
  numpy's for anything else -- the float test is the cheapest, and it runs tens of times per
  evaluation of the law;
* a function of flags (a bool for one run, a bool array for N) and :func:`is_batch` take
  numpy's path for an array.

:func:`stack_components` joins components back into an array (..., n).

Pure numpy; no units (the callers' own).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TypeAlias

import numpy as np

__all__ = [
    "Component",
    "Components",
    "Entries",
    "all_finite",
    "any_true",
    "arctan2",
    "as_column",
    "batch_shape",
    "components",
    "cos",
    "entries_times",
    "entry_matrix",
    "fabs",
    "fmod",
    "hypot",
    "is_batch",
    "logical_and",
    "map_vectors",
    "minimum",
    "rint",
    "select",
    "sin",
    "stack_components",
    "take",
]

Component: TypeAlias = float | np.ndarray
"""One component of a vector: a float for one state, an array of shape (...) for a batch."""

Components: TypeAlias = list[Component]
"""The n components of a vector (..., n), in order (see :func:`components`)."""

Entries: TypeAlias = dict[tuple[int, int], Component]
"""The nonzero entries of a matrix (..., m, n), keyed (row, column) (0-based)."""


def is_batch(value: object) -> bool:
    """True for a batch's components or flags (an array), False for one run's number or flag."""
    return isinstance(value, np.ndarray)


def components(x: np.ndarray | Sequence[float] | Components) -> Components:
    """The components of x (..., n) along its last axis: floats for a vector (n,), else arrays.

    A list is taken to be components already and is returned as it is, so a caller that
    needs the components of a vector several times splits it once and passes the list on.

    Parameters
    ----------
    x : array_like, shape (..., n), or list of n components

    Returns
    -------
    list of n floats (x of shape (n,)) or of n arrays of shape (...)
    """
    if isinstance(x, list):
        return x
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        return x.tolist()
    return [x[..., i] for i in range(x.shape[-1])]


def batch_shape(*values: Component) -> tuple[int, ...]:
    """The batch shape of some components: () for one state, else the longest array shape.

    The arrays of one call share their shape, or broadcast to the longest one.
    """
    shape: tuple[int, ...] = ()
    for v in values:
        if not isinstance(v, float):
            vs = getattr(v, "shape", ())
            if len(vs) > len(shape):
                shape = vs
    return shape


def stack_components(*columns: Component) -> np.ndarray:
    """Join components into the last axis of an array: shape (..., len(columns)).

    The inverse of :func:`components`: n floats give an array (n,), arrays (...) an array
    (..., n); shared floats among arrays are broadcast.
    """
    shape = batch_shape(*columns)
    if not shape:
        return np.array(columns, dtype=float)
    out = np.empty(shape + (len(columns),))
    for i, c in enumerate(columns):
        out[..., i] = c
    return out


def map_vectors(fn: Callable[[Components], Components], *vectors: Components) -> list[Components]:
    """``[fn(v) for v in vectors]`` for a function fn that is elementwise in v's components.

    One state: fn runs once per vector.  A batch: the vectors are stacked along a
    new first axis, component by component, and fn runs once on the stack (the same
    arithmetic on every element, in one numpy call where there were len(vectors));
    its components are split back per vector.  fn may combine the stacked components
    with arrays of the batch's shape (...), which broadcast against (len(vectors), ...).

    Parameters
    ----------
    fn : callable
        Components -> Components.
    vectors : lists of components, each of the same length
    """
    arrays = [c for v in vectors for c in v if isinstance(c, np.ndarray)]
    if not arrays:  # one state
        return [fn(v) for v in vectors]
    shape = (len(vectors),) + batch_shape(*arrays)
    out = fn([_stack(column, shape) for column in zip(*vectors)])
    return [[c[k] if isinstance(c, np.ndarray) else c for c in out] for k in range(len(vectors))]


def _stack(column: Sequence[Component], shape: tuple[int, ...]) -> np.ndarray:
    """Components (each of the batch shape, or broadcasting to it) as one array ``shape``."""
    try:
        stacked = np.array(column, dtype=float)
    except ValueError:  # ragged: a number among arrays
        stacked = None
    if stacked is not None and stacked.shape == shape:
        return stacked
    stacked = np.empty(shape)
    for i, c in enumerate(column):
        stacked[i] = c
    return stacked


def entry_matrix(shape: tuple[int, ...], rows: int, cols: int, entries: Entries) -> np.ndarray:
    """A matrix of zeros with the given entries, shape ``shape + (rows, cols)``.

    ``shape`` is the batch shape of the entries (:func:`batch_shape`; () for one state).
    """
    if not shape:
        grid = [[0.0] * cols for _ in range(rows)]
        for (i, j), value in entries.items():
            grid[i][j] = value
        return np.array(grid)
    out = np.zeros(shape + (rows, cols))
    for (i, j), value in entries.items():
        out[..., i, j] = value
    return out


def entries_times(
    entries: Entries, x: np.ndarray | Components, base: Sequence[Component]
) -> Components:
    """The components of ``base + A x`` for a matrix A given by its nonzero entries.

    Parameters
    ----------
    entries : Entries
        The nonzero entries of A (..., m, n).
    x : array_like (..., n) or its n components
    base : m components

    Returns
    -------
    list of m components
    """
    rows = list(base)
    x = components(x)
    for (i, j), a in entries.items():
        rows[i] = rows[i] + a * x[j]
    return rows


def as_column(value: Component) -> Component:
    """A per-run array (N,) as (N, 1), so that it scales the rows of an array (N, k).

    A number shared by every run is returned unchanged.
    """
    return value[..., None] if is_batch(value) else value


def take(value: Component, rows: np.ndarray) -> Component:
    """The runs ``rows`` (indices or a mask) of a per-run array; a shared number unchanged."""
    return value[rows] if is_batch(value) else value


# ---------------------------------------------------------------------------
# Elementwise functions whose scalar and array forms differ
# ---------------------------------------------------------------------------


def sin(x: Component) -> Component:
    """Sine [rad in]: :func:`math.sin` for one state, :func:`numpy.sin` for a batch."""
    return math.sin(x) if isinstance(x, float) else np.sin(x)


def cos(x: Component) -> Component:
    """Cosine [rad in]: :func:`math.cos` for one state, :func:`numpy.cos` for a batch."""
    return math.cos(x) if isinstance(x, float) else np.cos(x)


def hypot(x: Component, y: Component) -> Component:
    """sqrt(x^2 + y^2), elementwise."""
    if isinstance(x, float) and isinstance(y, float):
        return math.hypot(x, y)
    return np.hypot(x, y)


def arctan2(y: Component, x: Component) -> Component:
    """The angle of the point (x, y) in (-pi, pi] [rad], elementwise."""
    if isinstance(x, float) and isinstance(y, float):
        return math.atan2(y, x)
    return np.arctan2(y, x)


def rint(x: Component) -> Component:
    """The nearest integer, halves to even (a Python int for one state)."""
    return round(x) if isinstance(x, float) else np.round(x)


def fmod(x: Component, y: float) -> Component:
    """The remainder of x / y with the sign of x (C's fmod), elementwise."""
    return math.fmod(x, y) if isinstance(x, float) else np.fmod(x, y)


def fabs(x: Component) -> Component:
    """|x|, elementwise."""
    return abs(x) if isinstance(x, float) else np.abs(x)


def minimum(x: Component, y: Component) -> Component:
    """The smaller of x and y, elementwise."""
    if isinstance(x, float) and isinstance(y, float):
        return min(x, y)
    return np.minimum(x, y)


def select(condition: bool | np.ndarray, if_true: Component, if_false: Component) -> Component:
    """``if_true`` where ``condition`` holds, else ``if_false``, elementwise."""
    if isinstance(condition, np.ndarray):
        return np.where(condition, if_true, if_false)
    return if_true if condition else if_false


def logical_and(a: bool | np.ndarray, b: bool | np.ndarray) -> bool | np.ndarray:
    """The logical and of a and b, elementwise (a bool for one state)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.logical_and(a, b)
    return bool(a and b)


def any_true(mask: bool | np.ndarray) -> bool:
    """True if ``mask`` holds for one run at least."""
    return bool(np.any(mask)) if isinstance(mask, np.ndarray) else bool(mask)


def all_finite(x: Component) -> bool:
    """True if every element of x is finite (neither inf nor nan)."""
    return math.isfinite(x) if isinstance(x, float) else bool(np.all(np.isfinite(x)))
