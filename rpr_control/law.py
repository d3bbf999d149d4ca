"""The switching inverse-dynamics control law of Özdemir (2008), Chapters 3-4.

Outside the neighbourhood |theta3 - theta2 - n pi| < eps of the drive
singularity the conventional computed-torque law (Eq. 4.171) is used; inside
it the law built on the modified equation (Eq. 4.224), which takes the
command jerk as well.  The thesis switches between them abruptly, and the
efforts jump there (Tables 7-8): the modified equation drops the terms in
the multipliers' rate (Eq. 4.108 -> 4.109), which vanish only at the
singularity itself, and the regular law's efforts grow as 1 / distance
where the measured motion is not exactly consistent.  With ``blend_width``
> 0 the efforts are instead blended over the band eps <= distance <= eps +
blend_width (:func:`blend_weight`, :data:`BLENDED`); ``blend_width = 0`` is
the thesis' hard switch, bit for bit.

Both laws are computed in their partitioned form: the joint accelerations
(Eq. 4.163) and jerks (Eq. 4.211) are obtained from the command acceleration
u and jerk u-dot, the Lagrange multipliers from the unactuated rows
(Eq. 4.159, resp. Eq. 4.183 with the modified row (4.109)), and the efforts
from the actuated rows (Eq. 4.157).  Substituting the first two steps into
the third gives exactly the closed forms (4.171) and (4.224); the tests
check that equivalence.

Pure numpy; the controller uses its own :class:`ManipulatorParams` (a copy,
possibly scaled), never the plant's.  Like the model, every function takes
one state (q (5,)) or N runs at once (q (N, 5), a :class:`ManipulatorBatch`,
stacked :class:`LawTerms` and :class:`DesiredMotion`); see
:mod:`rpr_plant.arrays` for how one implementation serves both.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from types import EllipsisType
from typing import TypeAlias

import numpy as np

from rpr_control.trajectory import DesiredMotion
from rpr_plant.arrays import (
    Component,
    Components,
    Entries,
    all_finite,
    any_true,
    as_column,
    components,
    entries_times,
    is_batch,
    logical_and,
    select,
    stack_components,
    take,
)
from rpr_plant.model import (
    ACTUATED_JOINTS,
    Configuration,
    JointVector,
    Manipulator,
    bias_dot_terms,
    bias_terms,
    configuration,
    constraint_jacobian_rows,
    gamma_dot,
    joint_accelerations,
    joint_jerks,
    mass_matrix_dot_entries,
    mass_matrix_entries,
    open_tree_terms,
    platform_pose,
    platform_velocity,
    singular_row_coefficient,
    singularity_distance,
)

__all__ = [
    "BLENDED",
    "CONTROLLER_TYPES",
    "MODIFIED",
    "REGULAR",
    "UNACTUATED_JOINTS",
    "ControlOutput",
    "ControllerSettings",
    "Gains",
    "LawTerms",
    "SampledController",
    "StateTerms",
    "binomial_gains",
    "blend_weight",
    "check_hand_effort_limits",
    "command_acceleration",
    "command_jerk",
    "in_neighbourhood",
    "modified_equation",
    "modified_law_efforts",
    "regular_law_efforts",
    "saturate",
    "solve_2x2",
    "switching_law",
    "switching_mode",
    "wrap_angle",
]

CONTROLLER_TYPES: tuple[str, ...] = ("PD", "PID")
REGULAR, MODIFIED, BLENDED = 0, 1, 2
"""The modes of the switching law: Eq. (4.171) alone, Eq. (4.224) alone, the two blended."""
UNACTUATED_JOINTS: tuple[int, ...] = (2, 4)
"""Indices of theta2 and theta3 in ``q``."""

Gains: TypeAlias = tuple[Component, Component, Component]
"""(C1, C2, C3) [1/s, 1/s^2, 1/s^3]: numbers for one run (or shared), arrays (N,) for N."""


def binomial_gains(omega0: float, controller_type: str) -> tuple[float, float, float]:
    """Binomial gains (C1, C2, C3) of Section 4.6 [1/s, 1/s^2, 1/s^3].

    PD: C1 = 2 w0, C2 = w0^2, C3 = 0; PID: C1 = 3 w0, C2 = 3 w0^2, C3 = w0^3.
    """
    if controller_type == "PD":
        return 2.0 * omega0, omega0**2, 0.0
    if controller_type == "PID":
        return 3.0 * omega0, 3.0 * omega0**2, omega0**3
    raise ValueError(
        f"controller_type={controller_type!r} is not one of {', '.join(CONTROLLER_TYPES)}"
    )


def _check_number(
    name: str, value: object, low: float, high: float, low_open: bool, high_open: bool, unit: str
) -> None:
    """Raise ValueError naming the value and the accepted range unless low <(=) value <(=) high."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if ok:
        ok = (value > low if low_open else value >= low) and (
            value < high if high_open else value <= high
        )
    if not ok:
        lb = "(" if low_open else "["
        rb = ")" if high_open else "]"
        accepted = f"{lb}{low:g}, {high:g}{rb} {unit}".rstrip()
        raise ValueError(f"{name}={value!r} is outside the accepted range {accepted}")


@dataclass(frozen=True)
class ControllerSettings:
    """What the controller can be told (and re-told while running).

    ``omega0`` [rad/s] sets binomial gains unless all of ``c1`` [1/s], ``c2``
    [1/s^2] and ``c3`` [1/s^3] are given (c3 is used by PID only).
    ``singularity_eps`` [rad] is the half-width of the neighbourhood;
    ``blend_width`` [rad] the width of the band above it over which the
    efforts pass smoothly from the modified to the regular law (0: the
    thesis' hard switch; at most pi/2 - singularity_eps, so that the band
    ends within the distances there are); ``switching`` False keeps the
    regular law everywhere; ``saturate`` clips the efforts to
    +-``effort_limits``, one per actuated joint [N.m or N] (the hand-derived
    2-RPR's [T1 N.m, F1 N, F2 N]: :func:`check_hand_effort_limits`).  Invalid
    values raise ValueError with one sentence naming the value and the
    accepted range.
    """

    controller_type: str = "PD"
    omega0: float = 30.0
    c1: float | None = None
    c2: float | None = None
    c3: float | None = None
    singularity_eps: float = math.radians(0.5)
    blend_width: float = 0.0
    switching: bool = True
    saturate: bool = False
    effort_limits: tuple[float, ...] = (250.0, 300.0, 300.0)
    _law_terms: LawTerms = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.controller_type not in CONTROLLER_TYPES:
            raise ValueError(
                f"controller_type={self.controller_type!r} is not one of "
                f"{', '.join(CONTROLLER_TYPES)}"
            )
        _check_number("omega0", self.omega0, 0.0, 1e4, True, False, "rad/s")
        explicit = [g for g in (self.c1, self.c2, self.c3) if g is not None]
        if explicit and len(explicit) != 3:
            raise ValueError("explicit gains need all of c1, c2 and c3 (c3 may be 0 for PD)")
        for name, unit in (("c1", "1/s"), ("c2", "1/s^2"), ("c3", "1/s^3")):
            if getattr(self, name) is not None:
                _check_number(name, getattr(self, name), 0.0, 1e9, False, False, unit)
        _check_number("singularity_eps", self.singularity_eps, 0.0, math.pi / 2, True, True, "rad")
        widest = math.pi / 2 - self.singularity_eps
        _check_number(
            "blend_width",
            self.blend_width,
            0.0,
            widest,
            False,
            False,
            "rad (the upper bound is pi/2 - singularity_eps)",
        )
        if not isinstance(self.switching, bool) or not isinstance(self.saturate, bool):
            raise ValueError("switching and saturate must be booleans")
        limits = tuple(self.effort_limits)
        if not limits:
            raise ValueError("effort_limits=[] must have one value per actuated joint (>= 1)")
        for value in limits:
            _check_number("effort_limits entry", value, 0.0, 1e9, True, False, "N.m / N")
        object.__setattr__(self, "effort_limits", tuple(float(v) for v in limits))
        limits_array = np.array(self.effort_limits)
        limits_array.flags.writeable = False  # shared by every law_terms() call
        object.__setattr__(
            self,
            "_law_terms",
            LawTerms(
                self.gains(),
                self.singularity_eps,
                float(self.blend_width),
                self.switching,
                self.saturate,
                limits_array,
                self.controller_type == "PID",
            ),
        )

    def gains(self) -> tuple[float, float, float]:
        """(C1, C2, C3) in use: explicit if given, else binomial from omega0."""
        if self.c1 is not None:
            return (
                float(self.c1),
                float(self.c2),
                float(self.c3) if self.controller_type == "PID" else 0.0,
            )
        return binomial_gains(self.omega0, self.controller_type)

    def with_changes(self, **changes: object) -> ControllerSettings:
        """A validated copy with some fields changed (all-or-nothing)."""
        return replace(self, **changes)

    def law_terms(self) -> LawTerms:
        """What :func:`switching_law` needs, as plain numbers (built once, with the settings)."""
        return self._law_terms


@dataclass(frozen=True)
class LawTerms:
    """The settings in the form the law uses: numbers for one run, arrays (N,) / (N, 3) for N.

    gains (C1, C2, C3) [1/s, 1/s^2, 1/s^3]; singularity_eps and blend_width
    [rad]; switching, saturate, integrating (PID) flags; effort_limits (n,) or
    (N, n), one per actuated joint (the hand-derived 2-RPR's [N.m, N, N]).
    Built by :meth:`ControllerSettings.law_terms` (validated there) or
    :meth:`stack`.
    """

    gains: Gains
    singularity_eps: Component
    blend_width: Component
    switching: bool | np.ndarray
    saturate: bool | np.ndarray
    effort_limits: np.ndarray
    integrating: bool | np.ndarray

    @classmethod
    def stack(cls, settings: Sequence[ControllerSettings]) -> LawTerms:
        """The settings of N runs side by side."""
        terms = [s.law_terms() for s in settings]
        return cls(
            tuple(np.array([t.gains[i] for t in terms]) for i in range(3)),
            np.array([t.singularity_eps for t in terms]),
            np.array([t.blend_width for t in terms]),
            np.array([t.switching for t in terms]),
            np.array([t.saturate for t in terms]),
            np.array([t.effort_limits for t in terms]),
            np.array([t.integrating for t in terms]),
        )


def check_hand_effort_limits(settings: ControllerSettings) -> ControllerSettings:
    """``settings`` if its effort_limits fit the hand-derived 2-RPR (3 values), else ValueError.

    :class:`ControllerSettings` takes one limit per actuated joint of any mechanism; the
    hand-derived model's callers (the scenarios' hand path, the controller node's
    parameters) need exactly [T1 N.m, F1 N, F2 N].
    """
    if len(settings.effort_limits) != 3:
        raise ValueError(
            f"effort_limits={list(settings.effort_limits)!r} must have 3 values "
            "[T1 N.m, F1 N, F2 N]"
        )
    return settings


def _per_run(gains: Gains) -> Gains:
    """Gains of N runs (N,) as (N, 1) so they scale pose vectors (N, 3); numbers unchanged."""
    return tuple(as_column(g) for g in gains)


def command_acceleration(
    gains: Gains,
    xdd_d: np.ndarray,
    velocity_error: np.ndarray,
    error: np.ndarray,
    integral_error: np.ndarray,
) -> np.ndarray:
    """Eq. (3.17) (PD) / Eq. (4.236) (PID): u = xdd_d + C1 e-dot + C2 e + C3 int e, shape (..., 3).

    e = x_d - x [m, m, rad]; u in [m/s^2, m/s^2, rad/s^2].
    """
    c1, c2, c3 = _per_run(gains)
    return xdd_d + c1 * velocity_error + c2 * error + c3 * integral_error


def command_jerk(
    gains: Gains,
    xddd_d: np.ndarray,
    xdd_d: np.ndarray,
    u: np.ndarray,
    velocity_error: np.ndarray,
    error: np.ndarray,
) -> np.ndarray:
    """Time derivative of Eq. (3.17) / (4.236), shape (..., 3) [m/s^3, m/s^3, rad/s^3].

    u-dot = xddd_d + C1 (xdd_d - xdd) + C2 e-dot + C3 e, with the unmeasured
    actual acceleration xdd replaced by the command u (Eq. 3.19 holds up to the switch).
    """
    c1, c2, c3 = _per_run(gains)
    return xddd_d + c1 * (xdd_d - u) + c2 * velocity_error + c3 * error


def solve_2x2(
    a00: Component, a01: Component, a10: Component, a11: Component, b0: Component, b1: Component
) -> tuple[Component, Component]:
    """(x0, x1) = a^-1 b of the 2x2 system [[a00, a01], [a10, a11]] x = [b0, b1] by Cramer's rule.

    Entries are floats (one system) or arrays (...) (a batch).

    Raises
    ------
    numpy.linalg.LinAlgError
        If a is singular: a zero determinant or a solution that overflows (a
        determinant of ~1e-308 exactly at a drive singularity).
    """
    det = a00 * a11 - a01 * a10
    if any_true(det == 0.0):
        raise np.linalg.LinAlgError("singular 2x2 system (exactly at a drive singularity)")
    x0, x1 = (a11 * b0 - a01 * b1) / det, (a00 * b1 - a10 * b0) / det
    if not all_finite(x0 + x1):  # finite only if both are
        raise np.linalg.LinAlgError("2x2 system too close to singular: the solution is not finite")
    return x0, x1


def _actuator_efforts(
    gg: tuple[Components, Components], rows: Components, lam: tuple[Component, Component]
) -> np.ndarray:
    """Eq. (4.157): T = M^a qdd + B^a - Gamma^Ga^T lambda, shape (..., 3).

    rows: the five components of M qdd + B; gg: the two rows of Gamma^G (five components each).
    """
    return stack_components(
        *(rows[j] - gg[0][j] * lam[0] - gg[1][j] * lam[1] for j in ACTUATED_JOINTS)
    )


def regular_law_efforts(
    p: Manipulator, q: JointVector, qd: JointVector, u: JointVector
) -> np.ndarray:
    """Eq. (4.171): T = M*^P u + B*, the conventional computed-torque efforts.

    Evaluated as Eqs. (4.163), (4.159), (4.157).  Unbounded as
    theta3 - theta2 approaches a multiple of pi unless the motion is consistent.

    Parameters
    ----------
    p : Manipulator
        The controller's model (one set, or N).
    q, qd : JointVector, shape (..., 5)
        Measured joint positions [rad, m, rad, m, rad] and velocities.
    u : JointVector, shape (..., 3) [m/s^2, m/s^2, rad/s^2]
        Command acceleration of the platform (:func:`command_acceleration`).

    Returns
    -------
    ndarray, shape (..., 3) [N.m, N, N]
        T = [T1, F1, F2].

    Raises
    ------
    numpy.linalg.LinAlgError
        Exactly at a drive singularity (the unactuated rows are singular).
    """
    q, qd = configuration(p, q), components(qd)  # split once for the model terms below
    qdd = joint_accelerations(p, q, qd, u)
    rows = open_tree_terms(p, q, qd, qdd)
    gg = constraint_jacobian_rows(p, q)
    j, k = UNACTUATED_JOINTS
    return _actuator_efforts(
        gg, rows, solve_2x2(gg[0][j], gg[1][j], gg[0][k], gg[1][k], rows[j], rows[k])
    )


@dataclass(frozen=True)
class StateTerms:
    """The model terms of a state (q, qd) that the modified law needs more than once.

    gamma_dot: Gamma-dot (..., 5, 5) [1/s] (Eqs. 4.13-4.29); constraint_rows:
    the two rows of Gamma^G (Eq. 4.4), five components each; mass_entries: the
    nonzero entries of M (Eqs. 4.84-4.95); bias: the five components of B
    (Eqs. 4.96-4.100).  Components are floats for one state, arrays (...) for a batch.
    """

    gamma_dot: np.ndarray
    constraint_rows: tuple[Components, Components]
    mass_entries: Entries
    bias: Components

    @classmethod
    def of(cls, p: Manipulator, q: JointVector, qd: JointVector) -> StateTerms:
        """The terms of the state (q, qd) (..., 5) of the model p."""
        return cls(
            gamma_dot(p, q, qd),
            constraint_jacobian_rows(p, q),
            mass_matrix_entries(p, q),
            bias_terms(p, q, qd),
        )


def modified_equation(
    p: Manipulator,
    q: JointVector,
    qd: JointVector,
    qdd: JointVector,
    qddd: JointVector,
    terms: StateTerms | None = None,
    rows: Components | None = None,
) -> tuple[np.ndarray, Component]:
    """Eq. (4.109): coefficients [H1, H2] (Eqs. 4.110-4.111) and Psi (Eq. 4.112).

    The time derivative of row 3 + sigma zeta2/b row 5 of Eq. (4.102) with
    the lambda-dot terms dropped: H lambda = Psi.

    Parameters
    ----------
    qdd, qddd : JointVector, shape (..., 5)
        Joint accelerations and jerks.
    terms : StateTerms, optional
        The terms of (q, qd), if the caller has them already.
    rows : Components, optional
        The five components of M qdd + B, if the caller has them already.

    Returns
    -------
    H : ndarray, shape (..., 2) [m/s]
    Psi : float or ndarray (...) [N.m/s]
    """
    terms = StateTerms.of(p, q, qd) if terms is None else terms
    k, kd = singular_row_coefficient(p, q, qd)
    (g1, g2), m = terms.constraint_rows, terms.mass_entries
    gd1, gd2 = components(terms.gamma_dot[..., 0, :]), components(terms.gamma_dot[..., 1, :])
    h = stack_components(gd1[2] + k * gd1[4] + kd * g1[4], gd2[2] + k * gd2[4] + kd * g2[4])
    # d/dt (M qdd + B) = M qddd + M-dot qdd + B-dot, rows 3 and 5 with the rate of k.
    rates = entries_times(
        m,
        qddd,
        entries_times(mass_matrix_dot_entries(p, q, qd), qdd, bias_dot_terms(p, q, qd, qdd)),
    )
    rows = entries_times(m, qdd, terms.bias) if rows is None else rows
    return h, rates[2] + k * rates[4] + kd * rows[4]


def modified_law_efforts(
    p: Manipulator, q: JointVector, qd: JointVector, u: JointVector, u_dot: JointVector
) -> np.ndarray:
    """Eq. (4.224): T = N*^P u-dot + M*^P u + B*, the efforts near the singularity.

    Evaluated as Eqs. (4.163), (4.211), (4.183) (row 3 of Eq. 4.102 replaced
    by the modified equation (4.109), sigma = sign cos(theta3 - theta2)) and (4.157).

    Parameters
    ----------
    p : Manipulator
        The controller's model (one set, or N).
    q, qd : JointVector, shape (..., 5)
        Measured joint positions [rad, m, rad, m, rad] and velocities.
    u : JointVector, shape (..., 3) [m/s^2, m/s^2, rad/s^2]
        Command acceleration (:func:`command_acceleration`).
    u_dot : JointVector, shape (..., 3) [m/s^3, m/s^3, rad/s^3]
        Command jerk (:func:`command_jerk`).

    Returns
    -------
    ndarray, shape (..., 3) [N.m, N, N]
        T = [T1, F1, F2].

    Raises
    ------
    numpy.linalg.LinAlgError
        If the modified system is singular (H of Eq. 4.109 parallel to row 5).
    """
    joints, rates = configuration(p, q), components(qd)  # split once for the model terms below
    terms = StateTerms.of(p, joints, rates)
    qdd = joint_accelerations(p, joints, rates, u)
    qddd = joint_jerks(p, joints, qd, qdd, u_dot, terms.gamma_dot)
    accelerations = components(qdd)
    rows = entries_times(terms.mass_entries, accelerations, terms.bias)
    h, psi = modified_equation(p, joints, rates, accelerations, qddd, terms, rows)
    gg = terms.constraint_rows
    lam = solve_2x2(*components(h), gg[0][4], gg[1][4], psi, rows[4])
    return _actuator_efforts(gg, rows, lam)


def in_neighbourhood(distance: Component, eps: Component) -> bool | np.ndarray:
    """Switching criterion: singularity_distance below eps [rad] selects the modified law.

    distance is |theta3 - theta2 - n pi| [rad] (a number, or an array for N runs).
    """
    return distance < eps


def blend_weight(distance: Component, eps: Component, width: Component) -> Component:
    """The modified law's weight w in the efforts w T_mod + (1 - w) T_reg, in [0, 1].

    w = 1 for distance < eps (the modified law alone), w = 0 for distance >=
    eps + width (the regular law alone), and between them the cubic
    w = (1 - s)^2 (1 + 2 s), s = (distance - eps) / width: w and dw/d(distance)
    are continuous at both edges of the band (w' = 0 there), so the
    efforts are C1 in the distance.  The cubic is the polynomial of lowest
    degree that is; its peak slope is 1.5 / width (the C2 quintic's is
    1.875 / width, and the efforts' steps grow with it).  width = 0 gives
    the hard switch: w = 1 below eps, 0 from eps on.

    Parameters
    ----------
    distance : float or ndarray (N,)
        singularity_distance [rad].
    eps, width : float or ndarray (N,)
        Half-width of the neighbourhood and width of the band [rad].

    Returns
    -------
    float or ndarray (N,)
    """
    if not is_batch(distance):  # one run: plain arithmetic, no division for width = 0
        if distance >= eps + width:
            return 0.0
        if distance < eps:
            return 1.0
        s = (distance - eps) / width
        return (1.0 - s) ** 2 * (1.0 + 2.0 * s)
    band = np.where(width > 0.0, width, 1.0)  # width = 0: s only selects 0 or 1 below
    s = np.clip((distance - eps) / band, 0.0, 1.0)
    cubic = (1.0 - s) ** 2 * (1.0 + 2.0 * s)
    return np.where(distance >= eps + width, 0.0, np.where(distance < eps, 1.0, cubic))


def switching_mode(
    switching: bool | np.ndarray, distance: Component, eps: Component, width: Component
) -> int | np.ndarray:
    """REGULAR, MODIFIED or BLENDED: which law runs at singularity_distance ``distance`` [rad].

    MODIFIED below eps (the neighbourhood), BLENDED in the band eps <=
    distance < eps + width, REGULAR beyond it or with switching off.
    """
    modified = logical_and(switching, in_neighbourhood(distance, eps))
    blended = logical_and(switching, logical_and(distance >= eps, distance < eps + width))
    return select(modified, MODIFIED, select(blended, BLENDED, REGULAR))


def saturate(efforts: np.ndarray, limits: JointVector) -> tuple[np.ndarray, np.ndarray]:
    """Clip the efforts (..., 3) [N.m, N, N] to +-limits (3,) or (..., 3).

    Returns
    -------
    clipped : ndarray, shape (..., 3) [N.m, N, N]
    limited : ndarray of bool, shape (..., 3)
        Which actuators were clipped.
    """
    lim = np.asarray(limits, dtype=float)
    limited = np.abs(efforts) > lim
    return np.minimum(np.maximum(efforts, -lim), lim), limited


def wrap_angle(angle: Component) -> Component:
    """Angle wrapped to [-pi, pi] [rad] (a number or an array).

    (angle + pi) mod 2 pi - pi: ``%`` is Python's remainder for a float, np.remainder for an array.
    """
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@dataclass
class ControlOutput:
    """One evaluation of the switching law (for N runs: arrays with a leading axis N).

    efforts (..., 3): applied (saturated if enabled) [T1, F1, F2] [N.m, N, N];
    demanded (..., 3): before saturation; limited (..., 3): which actuators
    were clipped; mode: REGULAR, MODIFIED or BLENDED; distance: singularity_distance
    [rad]; error = x_d - x and velocity_error (..., 3) [m, m, rad] and per
    second; x_d (..., 3): desired pose.
    """

    efforts: np.ndarray
    demanded: np.ndarray
    limited: np.ndarray
    mode: int | np.ndarray
    distance: Component
    error: np.ndarray
    velocity_error: np.ndarray
    x_d: np.ndarray


def _switched_efforts(
    model: Manipulator,
    q: np.ndarray,
    qd: np.ndarray,
    joints: Configuration,
    u: np.ndarray,
    weight: Component,
    gains: Gains,
    xddd_d: np.ndarray,
    xdd_d: np.ndarray,
    velocity_error: np.ndarray,
    error: np.ndarray,
) -> np.ndarray:
    """The efforts w T_mod + (1 - w) T_reg of Eqs. (4.224) and (4.171), w = ``weight``: (..., 3).

    Each law is evaluated only for the runs that need it: w = 1 gives
    Eq. (4.224)'s efforts and w = 0 Eq. (4.171)'s exactly (the hard switch),
    0 < w < 1 (the band of :func:`blend_weight`) evaluates both.  ``joints``
    is q as a :class:`~rpr_plant.model.Configuration` of the model, for the
    evaluations of every run.
    """

    def modified_efforts(rows: np.ndarray | EllipsisType) -> np.ndarray:
        """Eq. (4.224) for the runs ``rows`` (a mask; ``...``: all of them)."""
        p, g, rows_q = model, gains, joints
        if rows is not ...:
            p, g, rows_q = model.take(rows), tuple(take(c, rows) for c in gains), q[rows]
        u_dot = command_jerk(
            g, xddd_d[rows], xdd_d[rows], u[rows], velocity_error[rows], error[rows]
        )
        return modified_law_efforts(p, rows_q, qd[rows], u[rows], u_dot)

    if not is_batch(weight):  # one run
        if weight == 0.0:
            return regular_law_efforts(model, joints, qd, u)
        modified = modified_efforts(...)
        if weight == 1.0:
            return modified
        return weight * modified + (1.0 - weight) * regular_law_efforts(model, joints, qd, u)
    uses_modified = weight > 0.0
    if not uses_modified.any():  # a batch's usual step: every run away from the singularity
        return regular_law_efforts(model, joints, qd, u)
    demanded = np.zeros(u.shape)  # zeros: the blend below reads every row it selects from
    uses_regular = weight < 1.0
    if uses_regular.any():
        demanded[uses_regular] = regular_law_efforts(
            model.take(uses_regular), q[uses_regular], qd[uses_regular], u[uses_regular]
        )
    w = weight[uses_modified][:, None]
    modified = modified_efforts(uses_modified)
    demanded[uses_modified] = np.where(
        w == 1.0, modified, w * modified + (1.0 - w) * demanded[uses_modified]
    )
    return demanded


def _applied_efforts(
    demanded: np.ndarray, saturating: bool | np.ndarray, limits: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(efforts, limited), shape (..., 3) each: :func:`saturate` for the runs with saturation on.

    The runs with saturation off apply the demanded efforts and report no
    actuator as limited.  ``saturating``: a bool for one run (or shared), an array (N,) for N.
    """
    if not is_batch(saturating):  # one flag for all: clip only if it is on
        if saturating:
            return saturate(demanded, limits)
        return demanded.copy(), np.zeros(demanded.shape, dtype=bool)
    clipped, limited = saturate(demanded, limits)
    on = saturating[..., None]
    return np.where(on, clipped, demanded), np.logical_and(on, limited)


def switching_law(
    settings: ControllerSettings | LawTerms,
    model: Manipulator,
    motion: DesiredMotion,
    t: float,
    q: np.ndarray,
    qd: np.ndarray,
    integral_error: np.ndarray,
) -> ControlOutput:
    """The switching inverse-dynamics controller (Section 3, Eqs. 4.171 / 4.224), blended or not.

    Parameters
    ----------
    settings : ControllerSettings or LawTerms
        For N runs, stacked terms (:meth:`LawTerms.stack`).
    model : Manipulator
        The controller's model: one set, or N (:meth:`ManipulatorParams.stack`).
    motion : DesiredMotion
        The desired motion: one, or N (:meth:`DesiredMotion.stack`).
    t : float
        Time of the measurement [s].
    q, qd : ndarray, shape (5,) or (N, 5)
        Measured joint positions [rad, m, rad, m, rad] and velocities.
    integral_error : ndarray, shape (3,) or (N, 3) [m.s, m.s, rad.s]
        Integral of the pose error (used by PID only).

    Returns
    -------
    ControlOutput
    """
    terms = settings if isinstance(settings, LawTerms) else settings.law_terms()
    x_d, xd_d, xdd_d, xddd_d = motion.evaluate(t)
    joints, rates = configuration(model, q), components(qd)  # split once for the terms below
    error = x_d - platform_pose(model, joints)
    error[..., 2] = wrap_angle(components(error)[2])  # a float for one run
    velocity_error = xd_d - platform_velocity(model, joints, rates)
    u = command_acceleration(terms.gains, xdd_d, velocity_error, error, integral_error)
    distance = singularity_distance(joints)
    eps, width = terms.singularity_eps, terms.blend_width
    mode = switching_mode(terms.switching, distance, eps, width)
    weight = select(terms.switching, blend_weight(distance, eps, width), 0.0)
    demanded = _switched_efforts(
        model, q, qd, joints, u, weight, terms.gains, xddd_d, xdd_d, velocity_error, error
    )
    efforts, limited = _applied_efforts(demanded, terms.saturate, terms.effort_limits)
    return ControlOutput(efforts, demanded, limited, mode, distance, error, velocity_error, x_d)


@dataclass
class SampledController:
    """The switching law run at a fixed sampling period, owning the PID integral.

    Each :meth:`step` evaluates the law at the sample, then advances the
    integral of the error by the rectangle rule (e_k dt).  This is what the
    controller node runs and what the offline engine runs with ``zoh``; for
    N runs at once give stacked settings (:class:`LawTerms`), model and
    motion and states (N, 5).
    """

    settings: ControllerSettings | LawTerms
    model: Manipulator
    motion: DesiredMotion
    dt: float = 1e-3
    integral_error: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def step(self, t: float, q: np.ndarray, qd: np.ndarray) -> ControlOutput:
        """Evaluate the law for the state (q, qd) (5,) or (N, 5) measured at t [s]."""
        terms = self.settings if isinstance(self.settings, LawTerms) else self.settings.law_terms()
        out = switching_law(terms, self.model, self.motion, t, q, qd, self.integral_error)
        if is_batch(terms.integrating):  # N runs: the PD ones add nothing
            self.integral_error = self.integral_error + np.where(
                terms.integrating[..., None], out.error * self.dt, 0.0
            )
        elif terms.integrating:  # one PID run
            self.integral_error = self.integral_error + out.error * self.dt
        return out
