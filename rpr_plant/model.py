"""Kinematics and dynamics terms of the 2-RPR planar parallel manipulator.

The manipulator of Özdemir (2008), Chapter 4, is cut open at the revolute
joint D into a five-joint open tree with generalised coordinates

    q = [theta1, zeta1, theta2, zeta2, theta3]    [rad, m, rad, m, rad]

(legs AB and CD, platform angle theta3).  The actuated joints are theta1,
zeta1 and zeta2 with efforts T = [T1, F1, F2] [N.m, N, N].  Everything here
is pure numpy: SI units, radians, arrays of shape (5,) for joint vectors and
(3,) for the platform pose x = [x_P, y_P, theta3].

Every function also takes a leading batch axis -- q of shape (N, 5) gives
M of shape (N, 5, 5) -- and ``p`` may be a :class:`ManipulatorBatch` (N
parameter sets side by side, from :meth:`ManipulatorParams.stack`), so N runs
are evaluated by the same code at once (the batched offline engine).  The
equations are written on the components of the vectors; how one code serves
both is described in :mod:`rpr_plant.arrays`.

Gamma-dot and Gamma-ddot are assembled from the time derivatives of two
building blocks: the Jacobian of a prismatic leg tip ``zeta * exp(j theta)``
with respect to (theta, zeta) and the derivative of a rigid offset
``r * exp(j theta)`` with respect to theta.  The joint rates that realise a
platform motion (Eqs. 4.163 and 4.211) are solved beside Gamma, by its
block-triangular structure.

Parameters shared by the functions below (not repeated in each docstring):

p : Manipulator
    One parameter set (:class:`ManipulatorParams`) or N (:class:`ManipulatorBatch`).
q, qd, qdd : JointVector, shape (..., 5)
    Joint positions [rad, m, rad, m, rad], velocities and accelerations (per
    second, per second squared), as arrays or as their components
    (:func:`rpr_plant.arrays.components`).

Functions that return components (``*_terms``, ``*_entries``, ``*_rows``)
give floats for one state and arrays (...) for a batch.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, fields, replace
from typing import TypeAlias

import numpy as np

from rpr_plant.arrays import (
    Component,
    Components,
    Entries,
    any_true,
    arctan2,
    batch_shape,
    components,
    cos,
    entries_times,
    entry_matrix,
    fabs,
    fmod,
    hypot,
    minimum,
    rint,
    select,
    sin,
    stack_components,
)
from rpr_plant.ranges import MASS_SCALE

__all__ = [
    "ACTUATED_JOINTS",
    "HAND_FROM_URDF",
    "MODEL_ERROR_PARAMETERS",
    "PARAMETER_NAMES",
    "URDF_FROM_HAND",
    "Configuration",
    "JointVector",
    "Manipulator",
    "ManipulatorBatch",
    "ManipulatorParams",
    "actuation_matrix_transpose",
    "bias_dot_terms",
    "bias_terms",
    "bias_vector",
    "bias_vector_dot",
    "configuration",
    "consistency_residual",
    "constraint_jacobian",
    "constraint_jacobian_rows",
    "drive_determinant",
    "gamma",
    "gamma_ddot",
    "gamma_dot",
    "gamma_rate_product",
    "inverse_kinematics",
    "joint_accelerations",
    "joint_jerks",
    "loop_closure",
    "loop_closure_bias",
    "loop_closure_bias_terms",
    "mass_matrix",
    "mass_matrix_dot",
    "mass_matrix_dot_entries",
    "mass_matrix_entries",
    "open_tree_terms",
    "platform_pose",
    "platform_velocity",
    "potential_energy",
    "project_onto_loop_closure",
    "singular_row_coefficient",
    "singularity_distance",
    "singularity_sign",
    "solve_gamma",
    "solve_mass_matrix",
    "task_jacobian",
    "total_energy",
]

ACTUATED_JOINTS: tuple[int, ...] = (0, 1, 3)
"""Indices of theta1, zeta1 and zeta2 in ``q``: the rows of Z (Eq. 4.86)."""

URDF_FROM_HAND = np.array(
    [
        [1, 0, 0, 0, 0],
        [0, 1, 0, 0, 0],
        [-1, 0, 0, 0, 1],
        [0, 0, 1, 0, 0],
        [0, 0, 0, 1, 0],
    ],
    dtype=float,
)
"""The joints of config/mechanisms/2rpr (theta1, zeta1, theta3 - theta1, theta2, zeta2, URDF
order and values) from this model's q: q_urdf = URDF_FROM_HAND @ q (rates alike)."""
URDF_FROM_HAND.flags.writeable = False

HAND_FROM_URDF = np.linalg.inv(URDF_FROM_HAND)
"""This model's q from the joints of config/mechanisms/2rpr: the inverse of URDF_FROM_HAND."""
HAND_FROM_URDF.flags.writeable = False

JointVector: TypeAlias = np.ndarray | Sequence[float] | Components
"""A joint (or pose) vector (..., n): an array, a sequence of floats, or its components."""

MODEL_ERROR_PARAMETERS: tuple[str, ...] = (
    *(f"m{i}" for i in range(1, 6)),
    *(f"I{i}" for i in range(1, 6)),
    *(f"g{i}" for i in range(1, 6)),
)
"""The per-body quantities a parameter-error factor scales (:meth:`ManipulatorParams.with_factors`):
the masses m1..m5 [kg], the centroidal inertias I1..I5 [kg.m^2] and the mass-centre offsets
g1..g5 [m] of bodies 1..5 (Eqs. 4.34-4.38; the platform's offset angle beta is not scaled)."""

_POSITIVE = ("a", "b", "c", "m1", "m2", "m3", "m4", "m5")
_NON_NEGATIVE = ("I1", "I2", "I3", "I4", "I5", "g1", "g2", "g3", "g4", "g5", "gravity")


def _bound_violation(name: str, value: float) -> str | None:
    """Why ``value`` cannot be the parameter ``name`` ("must be > 0", ...), or None if it can."""
    if not math.isfinite(value):
        return "must be a finite number"
    if name in _POSITIVE and value <= 0.0:
        return "must be > 0"
    if name in _NON_NEGATIVE and value < 0.0:
        return "must be >= 0"
    return None


@dataclass(frozen=True)
class ManipulatorParams:
    """Geometry and inertia of the 2-RPR manipulator (defaults: Section 4.6).

    Lengths in m, angles in rad, masses in kg, centroidal inertias in kg.m^2,
    gravity in m/s^2 (acting along -y).  ``g1..g5`` and ``beta`` locate the
    mass centres as in Eqs. (4.34)-(4.38).  Invalid values raise ValueError
    naming the parameter: every value must be a finite number, a, b, c and
    the masses > 0, the inertias, g1..g5 and gravity >= 0.
    """

    a: float = 1.0
    b: float = 0.4
    c: float = 0.2
    alpha: float = 0.0
    m1: float = 2.0
    m2: float = 1.5
    m3: float = 2.0
    m4: float = 1.5
    m5: float = 1.0
    I1: float = 0.05
    I2: float = 0.03
    I3: float = 0.05
    I4: float = 0.03
    I5: float = 0.02
    g1: float = 0.15
    g2: float = 0.15
    g3: float = 0.15
    g4: float = 0.15
    g5: float = 0.15
    beta: float = 0.0
    gravity: float = 9.81

    def __post_init__(self) -> None:
        for name in PARAMETER_NAMES:
            value = getattr(self, name)
            if not isinstance(value, (int, float)):
                raise ValueError(f"manipulator parameter {name}={value!r} must be a finite number")
            reason = _bound_violation(name, value)
            if reason is not None:
                raise ValueError(f"manipulator parameter {name}={value!r} {reason}")

    def scaled(self, mass_scale: float) -> ManipulatorParams:
        """Copy with every mass and inertia multiplied by ``mass_scale``.

        ``scaled(0.95)`` is the controller model of the modelling-error
        scenarios 5-12 (masses and inertias 5 % smaller): the uniform case of
        :meth:`with_factors`, with the factor ``mass_scale`` on m1..m5 and
        I1..I5 and 1 on the centre offsets.  ValueError unless ``mass_scale``
        is in :data:`rpr_plant.ranges.MASS_SCALE`, (0, 10).
        """
        MASS_SCALE.check("mass_scale", mass_scale)
        return self.with_factors((mass_scale,) * 10 + (1.0,) * 5)

    def with_factors(self, factors: Sequence[float]) -> ManipulatorParams:
        """Copy with each of :data:`MODEL_ERROR_PARAMETERS` multiplied by its own factor.

        ``factors``: one finite factor > 0 per name of
        :data:`MODEL_ERROR_PARAMETERS` (15: m1..m5, I1..I5, g1..g5), in that
        order; ValueError naming the value otherwise.  The geometry (a, b, c,
        alpha, beta) and gravity are kept.
        """
        values = tuple(factors)
        if len(values) != len(MODEL_ERROR_PARAMETERS):
            raise ValueError(
                f"model factors {values!r} must be {len(MODEL_ERROR_PARAMETERS)} values, one per "
                f"{', '.join(MODEL_ERROR_PARAMETERS)}"
            )
        for name, factor in zip(MODEL_ERROR_PARAMETERS, values):
            if not (isinstance(factor, (int, float)) and math.isfinite(factor) and factor > 0.0):
                raise ValueError(f"model factor for {name}={factor!r} must be a finite number > 0")
        return replace(
            self, **{n: getattr(self, n) * f for n, f in zip(MODEL_ERROR_PARAMETERS, values)}
        )

    @staticmethod
    def unit(name: str) -> str:
        """The unit of the parameter ``name``: m, rad, kg, kg.m^2 or m/s^2."""
        if name in ("alpha", "beta"):
            return "rad"
        if name == "gravity":
            return "m/s^2"
        return {"m": "kg", "I": "kg.m^2"}.get(name[0], "m")

    def to_dict(self) -> dict[str, float]:
        """The parameters as a plain ``{name: value}`` dictionary."""
        return {k: float(v) for k, v in asdict(self).items()}

    @classmethod
    def stack(cls, params: Sequence[ManipulatorParams]) -> ManipulatorBatch:
        """N validated parameter sets side by side: a :class:`ManipulatorBatch` of N runs."""
        if not params or not all(isinstance(p, ManipulatorParams) for p in params):
            raise ValueError("a manipulator batch stacks one ManipulatorParams or more")
        return ManipulatorBatch(
            **{name: np.array([getattr(p, name) for p in params]) for name in PARAMETER_NAMES}
        )

    def take(self, rows: np.ndarray) -> ManipulatorParams:
        """The parameters of the runs ``rows`` of a batch: one set serves every run, so itself.

        The counterpart of :meth:`ManipulatorBatch.take`, so that the law selects
        the runs of either in the same way.
        """
        return self

    @classmethod
    def from_dict(cls, values: dict[str, float]) -> ManipulatorParams:
        """Build from a dictionary; unknown keys are an error naming the key."""
        known = set(PARAMETER_NAMES)
        unknown = sorted(set(values) - known)
        if unknown:
            accepted = ", ".join(sorted(known))
            raise ValueError(f"unknown manipulator parameter {unknown[0]!r}; accepted: {accepted}")
        return cls(**{k: float(v) if isinstance(v, int) else v for k, v in values.items()})


PARAMETER_NAMES: tuple[str, ...] = tuple(f.name for f in fields(ManipulatorParams))
"""The names of the manipulator parameters, in the order of :class:`ManipulatorParams`."""


@dataclass(frozen=True, eq=False)
class ManipulatorBatch:
    """N parameter sets side by side: every field of :class:`ManipulatorParams` as an array (N,).

    Accepted wherever a :class:`ManipulatorParams` is: the model's functions
    then evaluate run i with the parameters ``field[i]`` (states (N, ...)).
    Usually built by :meth:`ManipulatorParams.stack` from validated sets; a
    direct construction is validated in the same way (every field a finite
    array of one shape (N,), N >= 1, within the ranges of
    :class:`ManipulatorParams`; ValueError naming the parameter and the run
    otherwise).  The arrays are read only.
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    alpha: np.ndarray
    m1: np.ndarray
    m2: np.ndarray
    m3: np.ndarray
    m4: np.ndarray
    m5: np.ndarray
    I1: np.ndarray
    I2: np.ndarray
    I3: np.ndarray
    I4: np.ndarray
    I5: np.ndarray
    g1: np.ndarray
    g2: np.ndarray
    g3: np.ndarray
    g4: np.ndarray
    g5: np.ndarray
    beta: np.ndarray
    gravity: np.ndarray

    def __post_init__(self) -> None:
        table = _parameter_table(self)
        accepted = np.isfinite(table)
        accepted[_POSITIVE_ROWS] &= table[_POSITIVE_ROWS] > 0.0
        accepted[_NON_NEGATIVE_ROWS] &= table[_NON_NEGATIVE_ROWS] >= 0.0
        if not accepted.all():
            row, run = (int(i[0]) for i in np.nonzero(~accepted))
            name, value = PARAMETER_NAMES[row], float(table[row, run])
            raise ValueError(
                f"manipulator batch parameter {name}={value!r} of run {run} "
                f"{_bound_violation(name, value)}"
            )
        table.flags.writeable = False
        for name, column in zip(PARAMETER_NAMES, table):
            object.__setattr__(self, name, column)

    def __len__(self) -> int:
        """N, the number of runs."""
        return self.a.shape[0]

    def take(self, rows: np.ndarray) -> ManipulatorBatch:
        """The runs ``rows`` (indices or a boolean mask (N,)) as a batch of their own."""
        return ManipulatorBatch(**{name: getattr(self, name)[rows] for name in PARAMETER_NAMES})


_POSITIVE_ROWS = np.array([name in _POSITIVE for name in PARAMETER_NAMES])
_NON_NEGATIVE_ROWS = np.array([name in _NON_NEGATIVE for name in PARAMETER_NAMES])


def _parameter_table(batch: ManipulatorBatch) -> np.ndarray:
    """The fields of a batch as one new array (parameters, N); ValueError naming a bad field."""
    columns = [getattr(batch, name) for name in PARAMETER_NAMES]
    try:
        table = np.array(columns, dtype=float)
    except (TypeError, ValueError):
        table = None
    if table is not None and table.ndim == 2 and table.shape[1] > 0:
        return table
    size = None
    for name, column in zip(PARAMETER_NAMES, columns):
        try:
            shape = np.asarray(column, dtype=float).shape
        except (TypeError, ValueError):
            raise ValueError(
                f"manipulator batch parameter {name} must be an array of numbers"
            ) from None
        if len(shape) != 1 or shape[0] == 0 or size not in (None, shape[0]):
            break
        size = shape[0]
    raise ValueError(
        f"manipulator batch parameter {name} has shape {shape}: every parameter must be "
        f"an array of one shape (N,), N >= 1"
    )


Manipulator: TypeAlias = ManipulatorParams | ManipulatorBatch
"""What the model's functions take as ``p``: one parameter set, or N side by side."""


# ---------------------------------------------------------------------------
# A joint state's angles: each sine and cosine computed once
# ---------------------------------------------------------------------------

_OFFSET_ANGLES: dict[str, tuple[Callable[[Manipulator], Component], Callable]] = {
    "sa": (lambda p: p.alpha, sin),
    "ca": (lambda p: p.alpha, cos),
    "sb": (lambda p: p.beta, sin),
    "cb": (lambda p: p.beta, cos),
}
"""The sines and cosines of theta3 + an offset (alpha or beta): (the offset, sin or cos)."""


class Configuration(list):
    """The five components of a joint vector q, with the sines and cosines of its angles under p.

    Every function of this module takes one wherever it takes q.  The
    attributes ``s1, c1``, ``s2, c2``, ``s3, c3`` are the sine and cosine of
    theta1, theta2, theta3 and ``sd, cd`` of delta = theta1 - theta3 - beta
    (Eqs. 4.87-4.100), computed once at construction; ``sa, ca`` of theta3 +
    alpha (the point P, Eqs. 4.5-4.6) and ``sb, cb`` of theta3 + beta (the
    platform's mass centre, Eq. 4.38) are theta3's own when the offset is
    exactly zero, else computed the first time an equation reads them.  A
    caller that evaluates several terms of one state (the forward dynamics,
    the law) builds one Configuration (:func:`configuration`) and the terms
    share their trigonometry.  The components must not change after
    construction.
    """

    __slots__ = ("p", "s1", "c1", "s2", "c2", "s3", "c3", "sd", "cd", "sa", "ca", "sb", "cb")

    def __init__(self, p: Manipulator, q: Components) -> None:
        super().__init__(q)
        t1, _, t2, _, t3 = q
        delta = t1 - t3 - p.beta
        self.p = p
        self.s1, self.c1, self.s2, self.c2 = sin(t1), cos(t1), sin(t2), cos(t2)
        self.s3, self.c3, self.sd, self.cd = sin(t3), cos(t3), sin(delta), cos(delta)
        if not any_true(p.alpha != 0.0):
            self.sa, self.ca = self.s3, self.c3
        if not any_true(p.beta != 0.0):
            self.sb, self.cb = self.s3, self.c3

    def __getattr__(self, name: str) -> Component:
        """Compute ``sa``, ``ca``, ``sb`` or ``cb`` (Python calls this for an unset slot only)."""
        if name not in _OFFSET_ANGLES:
            raise AttributeError(name)
        offset, trig = _OFFSET_ANGLES[name]
        value = trig(self[4] + offset(self.p))
        setattr(self, name, value)
        return value


def configuration(p: Manipulator, q: JointVector) -> Configuration:
    """The joint vector q (..., 5) as a :class:`Configuration` under p (q if it is one for p)."""
    if isinstance(q, Configuration) and q.p is p:
        return q
    return Configuration(p, components(q))


# ---------------------------------------------------------------------------
# Jacobian building blocks (components: floats or arrays (...))
# ---------------------------------------------------------------------------


SinCos: TypeAlias = tuple[Component, Component]
"""(sin theta, cos theta) of an angle theta: what the building blocks below take for theta."""


def _polar_rate(
    r: Component, theta: SinCos, r_dot: Component, theta_dot: Component
) -> tuple[Component, Component]:
    """Velocity of the point r e^{j theta}, as (x, y)."""
    s, c = theta
    return r_dot * c - r * theta_dot * s, r_dot * s + r * theta_dot * c


def _rigid_rate(r: Component, theta: SinCos, theta_dot: Component) -> tuple[Component, Component]:
    """Velocity of the point r e^{j theta} of a rigid offset (r constant), as (x, y).

    :func:`_polar_rate` with r-dot = 0: r theta-dot j e^{j theta}.
    """
    s, c = theta
    return -r * theta_dot * s, r * theta_dot * c


def _leg_jacobian_dot(theta: SinCos, zeta: Component, thd: Component, zd: Component) -> Entries:
    """Entries of the rate of the leg-tip Jacobian d(zeta e^{j theta}) / d(theta, zeta)."""
    s, c = theta
    return {
        (0, 0): -zd * s - zeta * thd * c,
        (0, 1): -thd * s,
        (1, 0): zd * c - zeta * thd * s,
        (1, 1): thd * c,
    }


def _leg_jacobian_ddot(
    theta: SinCos,
    zeta: Component,
    thd: Component,
    zd: Component,
    thdd: Component,
    zdd: Component,
) -> Entries:
    """Entries of the second time derivative of the leg-tip Jacobian."""
    s, c = theta
    return {
        (0, 0): -zdd * s - 2.0 * zd * thd * c - zeta * thdd * c + zeta * thd * thd * s,
        (0, 1): -thdd * s - thd * thd * c,
        (1, 0): zdd * c - 2.0 * zd * thd * s - zeta * thdd * s - zeta * thd * thd * c,
        (1, 1): thdd * c - thd * thd * s,
    }


def _offset_column_dot(r: Component, theta: SinCos, thd: Component) -> tuple[Component, Component]:
    """Time derivative of d(r e^{j theta}) / d theta: two entries."""
    s, c = theta
    return -r * thd * c, -r * thd * s


def _offset_column_ddot(
    r: Component, theta: SinCos, thd: Component, thdd: Component
) -> tuple[Component, Component]:
    """Second time derivative of d(r e^{j theta}) / d theta: two entries."""
    s, c = theta
    return r * (-thdd * c + thd * thd * s), r * (-thdd * s - thd * thd * c)


def _assemble_gamma_rate(
    shape: tuple[int, ...],
    leg1: Entries,
    leg2: Entries,
    col_b: tuple[Component, Component],
    col_c: tuple[Component, Component],
) -> np.ndarray:
    """Place derivative blocks into the 5x5 layout of Eqs. (4.13) / (4.124): (..., 5, 5)."""
    entries: Entries = {}
    for (i, j), v in leg1.items():
        entries[i, j] = v
        entries[i + 2, j] = v
    for (i, j), v in leg2.items():
        entries[i, j + 2] = -v
    entries[0, 4], entries[1, 4] = col_b
    entries[2, 4], entries[3, 4] = col_c
    return entry_matrix(shape, 5, 5, entries)


def _centripetal(
    r: Component, theta: SinCos, r_dot: Component, theta_dot: Component
) -> tuple[Component, Component]:
    """Velocity-product part of d^2/dt^2 (r e^{j theta}), as (x, y).

    That is (2 r-dot theta-dot j - r theta-dot^2) e^{j theta}.
    """
    s, c = theta
    tangential, radial = 2.0 * r_dot * theta_dot, -r * theta_dot * theta_dot
    return radial * c - tangential * s, radial * s + tangential * c


def _rigid_centripetal(
    r: Component, theta: SinCos, theta_dot: Component
) -> tuple[Component, Component]:
    """Velocity-product part of d^2/dt^2 (r e^{j theta}) of a rigid offset (r constant), as (x, y).

    :func:`_centripetal` with r-dot = 0: -r theta-dot^2 e^{j theta}.
    """
    s, c = theta
    radial = -r * theta_dot * theta_dot
    return radial * c, radial * s


# ---------------------------------------------------------------------------
# Kinematics
# ---------------------------------------------------------------------------


def loop_closure(p: Manipulator, q: JointVector) -> np.ndarray:
    """Loop-closure equations (4.1)-(4.2), with (4.1) corrected to ``b cos(theta3)``.

    Returns
    -------
    phi : ndarray, shape (..., 2) [m]
        Zero on the manipulator's configuration space.
    """
    t1, z1, t2, z2, t3 = components(q)
    return stack_components(
        z1 * cos(t1) + p.b * cos(t3) - p.a - z2 * cos(t2),
        z1 * sin(t1) + p.b * sin(t3) - z2 * sin(t2),
    )


def platform_pose(p: Manipulator, q: JointVector) -> np.ndarray:
    """Task equations (4.5)-(4.7): the platform pose of the joint state q.

    Returns
    -------
    x : ndarray, shape (..., 3) [m, m, rad]
        [x_P, y_P, theta3].
    """
    q = configuration(p, q)
    _, z1, _, _, t3 = q
    s1, c1, sa, ca = q.s1, q.c1, q.sa, q.ca
    return stack_components(z1 * c1 + p.c * ca, z1 * s1 + p.c * sa, t3)


def constraint_jacobian_rows(p: Manipulator, q: JointVector) -> tuple[Components, Components]:
    """The two rows of Gamma^G = d phi / d q, Eq. (4.4), five components each [m or 1]."""
    q = configuration(p, q)
    _, z1, _, z2, _ = q
    s1, c1, s2, c2, s3, c3 = q.s1, q.c1, q.s2, q.c2, q.s3, q.c3
    return (
        [-z1 * s1, c1, z2 * s2, -c2, -p.b * s3],
        [z1 * c1, s1, -z2 * c2, -s2, p.b * c3],
    )


def constraint_jacobian(p: Manipulator, q: JointVector) -> np.ndarray:
    """Gamma^G of Eq. (4.4): d phi / d q, shape (..., 2, 5)."""
    (a0, a1, a2, a3, a4), (b0, b1, b2, b3, b4) = constraint_jacobian_rows(p, q)
    return entry_matrix(
        batch_shape(a0, a4),
        2,
        5,
        {
            (0, 0): a0,
            (0, 1): a1,
            (0, 2): a2,
            (0, 3): a3,
            (0, 4): a4,
            (1, 0): b0,
            (1, 1): b1,
            (1, 2): b2,
            (1, 3): b3,
            (1, 4): b4,
        },
    )


def task_jacobian(p: Manipulator, q: JointVector) -> np.ndarray:
    """Gamma^P of Eq. (4.9): d x / d q, shape (..., 3, 5)."""
    t1, z1, _, _, t3 = components(q)
    s1, c1 = sin(t1), cos(t1)
    ta = t3 + p.alpha
    return entry_matrix(
        batch_shape(t1, p.c),
        3,
        5,
        {
            (0, 0): -z1 * s1,
            (0, 1): c1,
            (0, 4): -p.c * sin(ta),
            (1, 0): z1 * c1,
            (1, 1): s1,
            (1, 4): p.c * cos(ta),
            (2, 4): 1.0,
        },
    )


def gamma(p: Manipulator, q: JointVector) -> np.ndarray:
    """Gamma of Eq. (4.11): Gamma^G stacked over Gamma^P, shape (..., 5, 5)."""
    return np.concatenate((constraint_jacobian(p, q), task_jacobian(p, q)), axis=-2)


def _loop_terms(
    p: Manipulator, q: JointVector, qd: JointVector
) -> tuple[Component, Component, Component, Component]:
    """(x, y) of leg 1's tip velocity-product acceleration, then (x, y) of Gamma-dot^G qd."""
    q = configuration(p, q)
    _, z1, _, z2, _ = q
    t1d, z1d, t2d, z2d, t3d = components(qd)
    leg1x, leg1y = _centripetal(z1, (q.s1, q.c1), z1d, t1d)
    bx, by = _rigid_centripetal(p.b, (q.s3, q.c3), t3d)
    leg2x, leg2y = _centripetal(z2, (q.s2, q.c2), z2d, t2d)
    return leg1x, leg1y, leg1x + bx - leg2x, leg1y + by - leg2y


def loop_closure_bias_terms(
    p: Manipulator, q: JointVector, qd: JointVector
) -> tuple[Component, Component]:
    """The two components of Gamma-dot^G qd (Eq. 4.12, rows 1-2) [m/s^2]."""
    return _loop_terms(p, q, qd)[2:4]


def loop_closure_bias(p: Manipulator, q: JointVector, qd: JointVector) -> np.ndarray:
    """Gamma-dot^G qd, the velocity-product part of d^2 phi / dt^2 (Eq. 4.12, rows 1-2).

    Returns
    -------
    ndarray, shape (..., 2) [m/s^2]
    """
    return stack_components(*loop_closure_bias_terms(p, q, qd))


def gamma_rate_product(p: Manipulator, q: JointVector, qd: JointVector) -> np.ndarray:
    """Gamma-dot qd of Eq. (4.12): the loop-closure rows, then the point P and theta3.

    Returns
    -------
    ndarray, shape (..., 5) [m/s^2, m/s^2, m/s^2, m/s^2, rad/s^2]
    """
    q, qd = configuration(p, q), components(qd)
    leg1x, leg1y, closure_x, closure_y = _loop_terms(p, q, qd)
    cx, cy = _rigid_centripetal(p.c, (q.sa, q.ca), qd[4])
    return stack_components(closure_x, closure_y, leg1x + cx, leg1y + cy, 0.0)


def solve_gamma(p: Manipulator, q: JointVector, rhs: JointVector) -> np.ndarray:
    """Gamma^-1 rhs by the block-triangular structure of Eq. (4.11).

    Row 5 gives theta3's rate, rows 3-4 leg 1 (a 2x2 block of determinant
    -zeta1), rows 1-2 leg 2 (determinant zeta2); |Gamma| = zeta1 zeta2.  The
    solver of Eqs. (4.163) and (4.211).

    Parameters
    ----------
    rhs : JointVector, shape (..., 5)
        A right side in the units of Gamma q-dot (or its time derivatives).

    Returns
    -------
    ndarray, shape (..., 5)
    """
    q = configuration(p, q)
    _, z1, _, z2, _ = q
    r0, r1, r2, r3, r4 = components(rhs)
    s1, c1, s2, c2, s3, c3 = q.s1, q.c1, q.s2, q.c2, q.s3, q.c3
    sa, ca = q.sa, q.ca
    vx = r2 + p.c * sa * r4
    vy = r3 - p.c * ca * r4
    wx = -(r0 - vx + p.b * s3 * r4)
    wy = -(r1 - vy - p.b * c3 * r4)
    return stack_components(
        (-s1 * vx + c1 * vy) / z1,
        c1 * vx + s1 * vy,
        (-s2 * wx + c2 * wy) / z2,
        c2 * wx + s2 * wy,
        r4,
    )


def gamma_dot(p: Manipulator, q: JointVector, qd: JointVector) -> np.ndarray:
    """Gamma-dot of Eqs. (4.13)-(4.29): the time derivative of Gamma, shape (..., 5, 5) [1/s]."""
    q = configuration(p, q)
    t1, z1, _, z2, _ = q
    t1d, z1d, t2d, z2d, t3d = components(qd)
    return _assemble_gamma_rate(
        batch_shape(t1, t1d, p.b),
        _leg_jacobian_dot((q.s1, q.c1), z1, t1d, z1d),
        _leg_jacobian_dot((q.s2, q.c2), z2, t2d, z2d),
        _offset_column_dot(p.b, (q.s3, q.c3), t3d),
        _offset_column_dot(p.c, (q.sa, q.ca), t3d),
    )


def gamma_ddot(p: Manipulator, q: JointVector, qd: JointVector, qdd: JointVector) -> np.ndarray:
    """Gamma-ddot of Eqs. (4.124)-(4.140): the second time derivative of Gamma, (..., 5, 5)."""
    q = configuration(p, q)
    t1, z1, _, z2, _ = q
    t1d, z1d, t2d, z2d, t3d = components(qd)
    t1dd, z1dd, t2dd, z2dd, t3dd = components(qdd)
    return _assemble_gamma_rate(
        batch_shape(t1, t1d, t1dd, p.b),
        _leg_jacobian_ddot((q.s1, q.c1), z1, t1d, z1d, t1dd, z1dd),
        _leg_jacobian_ddot((q.s2, q.c2), z2, t2d, z2d, t2dd, z2dd),
        _offset_column_ddot(p.b, (q.s3, q.c3), t3d, t3dd),
        _offset_column_ddot(p.c, (q.sa, q.ca), t3d, t3dd),
    )


def joint_accelerations(
    p: Manipulator, q: JointVector, qd: JointVector, xdd: JointVector
) -> np.ndarray:
    """Eq. (4.163): the joint accelerations that give the platform acceleration xdd.

    qdd = Gamma^-1 (-Gamma-dot qd + h-dot), h-dot = [0, 0, xdd]: the loop
    closure holds at the acceleration level and the pose accelerates as asked.

    Parameters
    ----------
    xdd : JointVector, shape (..., 3) [m/s^2, m/s^2, rad/s^2]
        Platform acceleration (the law's command u).

    Returns
    -------
    qdd : ndarray, shape (..., 5) [rad/s^2, m/s^2, rad/s^2, m/s^2, rad/s^2]
    """
    g0, g1, g2, g3, g4 = components(gamma_rate_product(p, q, qd))
    a0, a1, a2 = components(xdd)
    return solve_gamma(p, q, [-g0, -g1, a0 - g2, a1 - g3, a2 - g4])


def joint_jerks(
    p: Manipulator,
    q: JointVector,
    qd: JointVector,
    qdd: np.ndarray,
    xddd: np.ndarray,
    gd: np.ndarray | None = None,
) -> np.ndarray:
    """Eq. (4.211): the joint jerks that give the platform jerk xddd.

    qddd = Gamma^-1 (-2 Gamma-dot qdd - Gamma-ddot qd + h-ddot), h-ddot = [0, 0, xddd]
    (the time derivative of Eq. 4.163, Eq. 4.123).

    Parameters
    ----------
    qdd : ndarray, shape (..., 5)
        Joint accelerations, e.g. of :func:`joint_accelerations`.
    xddd : ndarray, shape (..., 3) [m/s^3, m/s^3, rad/s^3]
        Platform jerk (the law's command u-dot).
    gd : ndarray, shape (..., 5, 5), optional
        Gamma-dot at (q, qd), if the caller has it already.

    Returns
    -------
    qddd : ndarray, shape (..., 5) [rad/s^3, m/s^3, ...]
    """
    gd = gamma_dot(p, q, qd) if gd is None else gd
    rhs = -2.0 * np.matvec(gd, qdd) - np.matvec(gamma_ddot(p, q, qd, qdd), qd)
    rhs[..., 2:5] += xddd
    return solve_gamma(p, q, rhs)


def platform_velocity(p: Manipulator, q: JointVector, qd: JointVector) -> np.ndarray:
    """Eq. (4.8): x-dot = Gamma^P q-dot.

    Evaluated as the velocity of leg 1's tip plus that of the offset c from it to P.

    Returns
    -------
    ndarray, shape (..., 3) [m/s, m/s, rad/s]
    """
    q = configuration(p, q)
    t1d, z1d, _, _, t3d = components(qd)
    leg_x, leg_y = _polar_rate(q[1], (q.s1, q.c1), z1d, t1d)
    offset_x, offset_y = _rigid_rate(p.c, (q.sa, q.ca), t3d)
    return stack_components(leg_x + offset_x, leg_y + offset_y, t3d)


def singularity_distance(q: JointVector) -> Component:
    """Switching measure: distance of theta3 - theta2 to the nearest multiple of pi.

    Zero exactly at a drive singularity, where |A| = b zeta2 sin(theta3 - theta2)
    vanishes (Eq. 4.104).

    Returns
    -------
    float or ndarray (...) [rad]
        In [0, pi/2].
    """
    _, _, t2, _, t3 = components(q)
    r = fabs(fmod(t3 - t2, math.pi))
    return minimum(r, math.pi - r)


def singularity_sign(q: JointVector) -> Component:
    """Sigma of Eq. (4.105): +1 near theta3 = theta2, -1 near theta3 - theta2 = pi; shape (...)."""
    _, _, t2, _, t3 = components(q)
    return select(cos(t3 - t2) >= 0.0, 1.0, -1.0)


def drive_determinant(p: Manipulator, q: JointVector) -> np.ndarray:
    """|A| = b zeta2 sin(theta3 - theta2) of Eq. (4.104) [m^2], shape (...)."""
    q = np.asarray(q, dtype=float)
    return p.b * q[..., 3] * sin(q[..., 4] - q[..., 2])


def _leg_to_point(
    px: Component, py: Component, vx: Component, vy: Component, theta_near: Component | None
) -> tuple[Component, Component, Component, Component]:
    """Leg angle and length reaching the point (px, py) from its base, and their rates.

    Returns (theta, zeta, theta_dot, zeta_dot).  ``theta_near`` picks the
    2*pi branch of theta closest to a previous value (None: atan2's branch).
    """
    zeta = hypot(px, py)
    if any_true(zeta <= 0.0):
        raise ValueError("leg length would be zero: the pose is a kinematic singularity")
    theta = arctan2(py, px)
    if theta_near is not None:
        theta = theta + 2.0 * math.pi * rint((theta_near - theta) / (2.0 * math.pi))
    s, c = py / zeta, px / zeta
    return theta, zeta, (-s * vx + c * vy) / zeta, c * vx + s * vy


def _close_loop(
    p: Manipulator,
    t1: Component,
    z1: Component,
    t3: Component,
    t1d: Component,
    z1d: Component,
    t3d: Component,
    theta2_near: Component | None,
) -> tuple[np.ndarray, np.ndarray]:
    """Solve theta2, zeta2 (and rates) from the loop closure given leg 1 and the platform."""
    (s1, c1), (s3, c3) = (sin(t1), cos(t1)), (sin(t3), cos(t3))
    dx = z1 * c1 + p.b * c3 - p.a
    dy = z1 * s1 + p.b * s3
    leg1_x, leg1_y = _polar_rate(z1, (s1, c1), z1d, t1d)
    tip_x, tip_y = _rigid_rate(p.b, (s3, c3), t3d)
    t2, z2, t2d, z2d = _leg_to_point(dx, dy, leg1_x + tip_x, leg1_y + tip_y, theta2_near)
    return stack_components(t1, z1, t2, z2, t3), stack_components(t1d, z1d, t2d, z2d, t3d)


def project_onto_loop_closure(
    p: Manipulator, q: JointVector, qd: JointVector
) -> tuple[np.ndarray, np.ndarray]:
    """Make (q, qd) satisfy phi = 0 (Eqs. 4.1-4.2) and Gamma^G qd = 0 exactly.

    Keeps theta1, zeta1, theta3 and their rates (the platform pose and
    velocity depend on them alone) and solves theta2, zeta2 and their rates in
    closed form; theta2 stays on the 2*pi branch of the given value.

    Returns
    -------
    q, qd : ndarray, shape (..., 5) each (new arrays)

    Raises
    ------
    ValueError
        If leg 2 would have zero length (a kinematic singularity).
    """
    t1, z1, t2, _, t3 = components(q)
    t1d, z1d, _, _, t3d = components(qd)
    return _close_loop(p, t1, z1, t3, t1d, z1d, t3d, t2)


def inverse_kinematics(
    p: Manipulator, x: JointVector, xd: JointVector | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form inverse kinematics: the joint state of a platform pose and rate.

    Inverts Eqs. (4.5)-(4.7) for leg 1, then closes the loop (4.1)-(4.2) for
    leg 2; the rates solve Gamma qd = [0, 0, xd] (Eq. 4.10).

    Parameters
    ----------
    x : JointVector, shape (..., 3) [m, m, rad]
        Platform pose [x_P, y_P, theta3].
    xd : JointVector, shape (..., 3) [m/s, m/s, rad/s], optional
        Its rate (default: at rest).

    Returns
    -------
    q, qd : ndarray, shape (..., 5) each
        theta1 and theta2 in (-pi, pi].

    Raises
    ------
    ValueError
        If a leg would have zero length (a kinematic singularity).
    """
    xp, yp, t3 = components(x)
    xdp, ydp, t3d = components(np.zeros(np.shape(x)) if xd is None else xd)
    ta = t3 + p.alpha
    sa, ca = sin(ta), cos(ta)
    offset_x, offset_y = _rigid_rate(p.c, (sa, ca), t3d)
    t1, z1, t1d, z1d = _leg_to_point(
        xp - p.c * ca, yp - p.c * sa, xdp - offset_x, ydp - offset_y, None
    )
    return _close_loop(p, t1, z1, t3, t1d, z1d, t3d, None)


# ---------------------------------------------------------------------------
# Dynamics terms
# ---------------------------------------------------------------------------


def mass_matrix_entries(p: Manipulator, q: JointVector) -> Entries:
    """The nonzero entries of M, Eqs. (4.84), (4.87)-(4.95) [kg, kg.m, kg.m^2].

    theta2 and zeta2 (rows 3, 4) are decoupled; theta1 and zeta1 couple only
    with theta3 (entries (1, 5) and (2, 5)), since M_12 = 0.
    """
    q = configuration(p, q)
    _, z1, _, z2, _ = q
    sd, cd = q.sd, q.cd
    m15 = p.m5 * z1 * p.g5 * cd
    m25 = p.m5 * p.g5 * sd
    return {
        (0, 0): p.m1 * p.g1**2 + p.I1 + p.I2 + p.m2 * (z1 - p.g2) ** 2 + p.m5 * z1**2,
        (0, 4): m15,
        (4, 0): m15,
        (1, 1): p.m2 + p.m5,
        (1, 4): m25,
        (4, 1): m25,
        (2, 2): p.m3 * p.g3**2 + p.I3 + p.I4 + p.m4 * (z2 - p.g4) ** 2,
        (3, 3): p.m4,
        (4, 4): p.m5 * p.g5**2 + p.I5,
    }


def mass_matrix(p: Manipulator, q: JointVector) -> np.ndarray:
    """Generalised inertia matrix M of Eqs. (4.84), (4.87)-(4.95).

    Returns
    -------
    ndarray, shape (..., 5, 5) [kg, kg.m, kg.m^2]
    """
    entries = mass_matrix_entries(p, q)
    return entry_matrix(batch_shape(*entries.values()), 5, 5, entries)


def solve_mass_matrix(entries: Entries) -> Callable[[Sequence[Component]], Components]:
    """M^-1 r by the structure of M (see :func:`mass_matrix_entries`).

    Rows 3 and 4 are diagonal.  Rows 1, 2 and 5 form [[M11, 0, M15], [0, M22,
    M25], [M15, M25, M55]]: eliminating theta1 and zeta1 leaves theta3 with the
    Schur complement M55 - M15^2 / M11 - M25^2 / M22 (positive, since M is).

    Returns
    -------
    callable
        The solver r -> M^-1 r on five components (floats or arrays (...)).
    """
    m11, m15, m22, m25 = entries[0, 0], entries[0, 4], entries[1, 1], entries[1, 4]
    c1, c2 = m15 / m11, m25 / m22
    schur = entries[4, 4] - c1 * m15 - c2 * m25
    m33, m44 = entries[2, 2], entries[3, 3]

    def solve(r: Sequence[Component]) -> Components:
        x5 = (r[4] - c1 * r[0] - c2 * r[1]) / schur
        return [(r[0] - m15 * x5) / m11, (r[1] - m25 * x5) / m22, r[2] / m33, r[3] / m44, x5]

    return solve


def mass_matrix_dot_entries(p: Manipulator, q: JointVector, qd: JointVector) -> Entries:
    """The nonzero entries of M-dot (Eqs. 4.117-4.120 and the leg-1 terms) [kg/s, ...]."""
    q = configuration(p, q)
    _, z1, _, z2, _ = q
    t1d, z1d, _, z2d, t3d = components(qd)
    sd, cd = q.sd, q.cd
    dd = t1d - t3d
    m15 = p.m5 * p.g5 * (z1d * cd - z1 * dd * sd)
    m25 = p.m5 * p.g5 * dd * cd
    return {
        (0, 0): 2.0 * (p.m2 * (z1 - p.g2) + p.m5 * z1) * z1d,
        (2, 2): 2.0 * p.m4 * (z2 - p.g4) * z2d,
        (0, 4): m15,
        (4, 0): m15,
        (1, 4): m25,
        (4, 1): m25,
    }


def mass_matrix_dot(p: Manipulator, q: JointVector, qd: JointVector) -> np.ndarray:
    """Time derivative of M (Eqs. 4.117-4.120 and the leg-1 terms): shape (..., 5, 5)."""
    entries = mass_matrix_dot_entries(p, q, qd)
    return entry_matrix(batch_shape(*entries.values()), 5, 5, entries)


def bias_terms(p: Manipulator, q: JointVector, qd: JointVector) -> Components:
    """The five components of B, Eqs. (4.96)-(4.100) [N.m, N, N.m, N, N.m]."""
    q = configuration(p, q)
    _, z1, _, z2, _ = q
    t1d, z1d, t2d, z2d, t3d = components(qd)
    g = p.gravity
    sd, cd, s1, c1, s2, c2 = q.sd, q.cd, q.s1, q.c1, q.s2, q.c2
    leg2 = z2 - p.g4
    k1 = p.m2 * (z1 - p.g2) + p.m5 * z1
    k2 = p.m3 * p.g3 + p.m4 * leg2
    mg5 = p.m5 * p.g5
    t1d2, t3d2 = t1d**2, t3d**2
    return [
        2.0 * k1 * t1d * z1d + mg5 * z1 * t3d2 * sd + (p.m1 * p.g1 + k1) * g * c1,
        -k1 * t1d2 - mg5 * t3d2 * cd + (p.m2 + p.m5) * g * s1,
        2.0 * p.m4 * leg2 * t2d * z2d + k2 * g * c2,
        -p.m4 * (leg2 * t2d**2 - g * s2),
        mg5 * (-z1 * t1d2 * sd + 2.0 * z1d * t1d * cd + g * q.cb),
    ]


def bias_vector(p: Manipulator, q: JointVector, qd: JointVector) -> np.ndarray:
    """Coriolis, centrifugal and gravity terms B of Eqs. (4.96)-(4.100).

    Returns
    -------
    ndarray, shape (..., 5) [N.m, N, N.m, N, N.m]
    """
    return stack_components(*bias_terms(p, q, qd))


def bias_dot_terms(p: Manipulator, q: JointVector, qd: JointVector, qdd: JointVector) -> Components:
    """The five components of B-dot along a motion (Eqs. 4.121-4.122, rows 1, 2, 4) [N.m/s, N/s]."""
    q = configuration(p, q)
    _, z1, _, z2, _ = q
    t1d, z1d, t2d, z2d, t3d = components(qd)
    t1dd, z1dd, t2dd, z2dd, t3dd = components(qdd)
    g = p.gravity
    dd = t1d - t3d
    sd, cd, s1, c1, s2, c2 = q.sd, q.cd, q.s1, q.c1, q.s2, q.c2
    k1 = p.m2 * (z1 - p.g2) + p.m5 * z1
    k1d = (p.m2 + p.m5) * z1d
    k2 = p.m3 * p.g3 + p.m4 * (z2 - p.g4)
    mg5 = p.m5 * p.g5
    return [
        2.0 * k1d * t1d * z1d
        + 2.0 * k1 * (t1dd * z1d + t1d * z1dd)
        + mg5 * (z1d * t3d**2 * sd + 2.0 * z1 * t3d * t3dd * sd + z1 * t3d**2 * cd * dd)
        + k1d * g * c1
        - (p.m1 * p.g1 + k1) * g * s1 * t1d,
        -k1d * t1d**2
        - 2.0 * k1 * t1d * t1dd
        - mg5 * (2.0 * t3d * t3dd * cd - t3d**2 * sd * dd)
        + (p.m2 + p.m5) * g * c1 * t1d,
        2.0 * p.m4 * z2d**2 * t2d
        + 2.0 * p.m4 * (z2 - p.g4) * (t2dd * z2d + t2d * z2dd)
        + p.m4 * g * z2d * c2
        - k2 * g * s2 * t2d,
        -p.m4 * (z2d * t2d**2 + 2.0 * (z2 - p.g4) * t2d * t2dd - g * c2 * t2d),
        mg5
        * (
            (-2.0 * z1 * t1d * sd + 2.0 * z1d * cd) * t1dd
            + 2.0 * t1d * z1dd * cd
            - z1d * t1d**2 * sd
            - z1 * t1d**2 * dd * cd
            - 2.0 * z1d * t1d * dd * sd
            - g * t3d * q.sb
        ),
    ]


def bias_vector_dot(
    p: Manipulator, q: JointVector, qd: JointVector, qdd: JointVector
) -> np.ndarray:
    """Time derivative of B along a motion (Eqs. 4.121-4.122 and rows 1, 2, 4): shape (..., 5)."""
    return stack_components(*bias_dot_terms(p, q, qd, qdd))


def actuation_matrix_transpose(p: Manipulator, q: JointVector) -> np.ndarray:
    """A^T = [Gamma^G^T  Z^T] of Eq. (4.104), for mu = [lambda1, lambda2, T1, F1, F2].

    Returns
    -------
    ndarray, shape (..., 5, 5)
    """
    gg = constraint_jacobian(p, q)
    at = np.zeros(gg.shape[:-2] + (5, 5))
    at[..., :, 0:2] = gg.mT
    for k, joint in enumerate(ACTUATED_JOINTS):
        at[..., joint, 2 + k] = 1.0
    return at


def potential_energy(p: Manipulator, q: JointVector) -> Component:
    """U of Eq. (4.61), datum at joint A [J], shape (...)."""
    t1, z1, t2, z2, t3 = components(q)
    return p.gravity * (
        p.m1 * p.g1 * sin(t1)
        + p.m2 * (z1 - p.g2) * sin(t1)
        + p.m3 * p.g3 * sin(t2)
        + p.m4 * (z2 - p.g4) * sin(t2)
        + p.m5 * (z1 * sin(t1) + p.g5 * sin(t3 + p.beta))
    )


def total_energy(p: Manipulator, q: JointVector, qd: JointVector) -> Component:
    """K + U with K = qd^T M qd / 2 (Eq. 4.54) [J], shape (...)."""
    qd = np.asarray(qd, dtype=float)
    return 0.5 * np.vecdot(qd, np.matvec(mass_matrix(p, q), qd)) + potential_energy(p, q)


def singular_row_coefficient(
    p: Manipulator, q: JointVector, qd: JointVector
) -> tuple[Component, Component]:
    """K = sigma zeta2 / b of Eq. (4.105) and its rate k-dot = sigma zeta2-dot / b [1, 1/s].

    At a drive singularity row 3 of A^T equals -k times row 5; the
    consistency condition and the modified equation combine rows 3 and 5 of
    Eq. (4.102) with this coefficient.  Shape (...) each.
    """
    sigma = singularity_sign(q)
    return sigma * components(q)[3] / p.b, sigma * components(qd)[3] / p.b


def open_tree_terms(
    p: Manipulator, q: JointVector, qd: JointVector, qdd: JointVector
) -> Components:
    """The five components of M qdd + B, the right side of Eq. (4.102) [N.m, N, N.m, N, N.m]."""
    return entries_times(mass_matrix_entries(p, q), qdd, bias_terms(p, q, qd))


def consistency_residual(
    p: Manipulator, q: JointVector, qd: JointVector, qdd: JointVector
) -> Component:
    """Left side of the consistency condition, Eq. (4.107) [N.m], shape (...).

    (M qdd + B)_3 + sigma zeta2 / b (M qdd + B)_5, which must vanish at a
    drive singularity for the inverse dynamics to stay bounded.
    """
    k, _ = singular_row_coefficient(p, q, qd)
    rows = open_tree_terms(p, q, qd, qdd)
    return rows[2] + k * rows[4]
