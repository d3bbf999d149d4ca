"""Kinematics and dynamics terms of the 2-RPR planar parallel manipulator.

The manipulator of Özdemir (2008), Chapter 4, is cut open at the revolute
joint D into a five-joint open tree with generalised coordinates

    q = [theta1, zeta1, theta2, zeta2, theta3]    [rad, m, rad, m, rad]

(legs AB and CD, platform angle theta3).  The actuated joints are theta1,
zeta1 and zeta2 with efforts T = [T1, F1, F2] [N.m, N, N].  Everything here
is pure numpy: SI units, radians, arrays of shape (5,) for joint vectors and
(3,) for the platform pose x = [x_P, y_P, theta3].

Every function also takes a leading batch axis -- q of shape (N, 5) gives
M of shape (N, 5, 5) -- and the fields of :class:`ManipulatorParams` may be
arrays of shape (N,) (see :meth:`ManipulatorParams.stack`), so N runs are
evaluated by the same code at once (the batched offline engine).

Gamma-dot and Gamma-ddot are assembled from the time derivatives of two
building blocks: the Jacobian of a prismatic leg tip ``zeta * exp(j theta)``
with respect to (theta, zeta) and the derivative of a rigid offset
``r * exp(j theta)`` with respect to theta.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

ACTUATED_JOINTS: tuple[int, ...] = (0, 1, 3)
"""Indices of theta1, zeta1 and zeta2 in ``q``: the rows of Z (Eq. 4.86)."""


@dataclass(frozen=True)
class ManipulatorParams:
    """Geometry and inertia of the 2-RPR manipulator (defaults: Section 4.6).

    Lengths in m, angles in rad, masses in kg, centroidal inertias in kg.m^2,
    gravity in m/s^2 (acting along -y).  ``g1..g5`` and ``beta`` locate the
    mass centres as in Eqs. (4.34)-(4.38).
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
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(
                    f"manipulator parameter {f.name}={value!r} must be a finite number"
                )
        for name in ("a", "b", "c", "m1", "m2", "m3", "m4", "m5"):
            if getattr(self, name) <= 0.0:
                raise ValueError(
                    f"manipulator parameter {name}={getattr(self, name)!r} must be > 0"
                )
        for name in ("I1", "I2", "I3", "I4", "I5", "g1", "g2", "g3", "g4", "g5", "gravity"):
            if getattr(self, name) < 0.0:
                raise ValueError(
                    f"manipulator parameter {name}={getattr(self, name)!r} must be >= 0"
                )

    def scaled(self, mass_scale: float) -> ManipulatorParams:
        """Copy with every mass and inertia multiplied by ``mass_scale``.

        ``scaled(0.95)`` is the controller model of the modelling-error
        scenarios 5-12 (masses and inertias 5 % smaller).
        """
        if not (isinstance(mass_scale, (int, float)) and 0.0 < mass_scale < 10.0):
            raise ValueError(f"mass_scale={mass_scale!r} must be in (0, 10)")
        names = [f"m{i}" for i in range(1, 6)] + [f"I{i}" for i in range(1, 6)]
        return replace(self, **{n: getattr(self, n) * mass_scale for n in names})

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
    def stack(cls, params: Sequence[ManipulatorParams]) -> ManipulatorParams:
        """One parameter set whose fields are arrays (N,): N validated sets side by side."""
        batch = object.__new__(cls)
        for f in fields(cls):
            object.__setattr__(batch, f.name, np.array([getattr(p, f.name) for p in params]))
        return batch

    def take(self, rows: np.ndarray) -> ManipulatorParams:
        """The runs ``rows`` (index or mask) of a stacked set; scalar fields are shared."""
        batch = object.__new__(type(self))
        for f in fields(self):
            value = getattr(self, f.name)
            object.__setattr__(batch, f.name, value[rows] if np.ndim(value) else value)
        return batch

    @classmethod
    def from_dict(cls, values: dict[str, float]) -> ManipulatorParams:
        """Build from a dictionary; unknown keys are an error naming the key."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(
                f"unknown manipulator parameter {unknown[0]!r}; accepted: {', '.join(sorted(known))}"
            )
        return cls(**{k: float(v) if isinstance(v, int) else v for k, v in values.items()})


# ---------------------------------------------------------------------------
# Array helpers (a leading batch axis is optional everywhere)
# ---------------------------------------------------------------------------


def sin(x: object) -> object:
    """Sin of a float (math, fast for single runs) or of an array (numpy)."""
    return math.sin(x) if isinstance(x, float) else np.sin(x)


def cos(x: object) -> object:
    """Cos of a float (math, fast for single runs) or of an array (numpy)."""
    return math.cos(x) if isinstance(x, float) else np.cos(x)


def _parts(x: np.ndarray | list) -> list:
    """The components of x (..., n) along its last axis: floats for a single vector, else arrays.

    A list of components is returned as it is, so a caller that needs the
    components several times splits once and passes the list on.
    """
    if isinstance(x, list):
        return x
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        return x.tolist()
    return [x[..., i] for i in range(x.shape[-1])]


def _shape(*values: object) -> tuple[int, ...]:
    """The batch shape of some scalars or arrays (the arrays of one call share theirs)."""
    shape: tuple[int, ...] = ()
    for v in values:
        if not isinstance(v, float):
            vs = getattr(v, "shape", ())
            if len(vs) > len(shape):
                shape = vs
    return shape


def _pack(*columns: object) -> np.ndarray:
    """Stack scalars or batch arrays (...,) as the last axis: shape (..., len(columns))."""
    shape = _shape(*columns)
    if not shape:
        return np.array(columns, dtype=float)
    out = np.empty(shape + (len(columns),))
    for i, c in enumerate(columns):
        out[..., i] = c
    return out


def _matrix(
    shape: tuple[int, ...], rows: int, cols: int, entries: dict[tuple[int, int], object]
) -> np.ndarray:
    """A (..., rows, cols) matrix of zeros with the given entries."""
    if not shape:
        grid = [[0.0] * cols for _ in range(rows)]
        for (i, j), value in entries.items():
            grid[i][j] = value
        return np.array(grid)
    out = np.zeros(shape + (rows, cols))
    for (i, j), value in entries.items():
        out[..., i, j] = value
    return out


def matvec(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A x for a (..., m, n) and x (..., n): shape (..., m)."""
    return np.matvec(a, x)


# ---------------------------------------------------------------------------
# Jacobian building blocks
# ---------------------------------------------------------------------------


def _polar_rate(r: object, theta: object, r_dot: object, theta_dot: object) -> tuple:
    """Velocity of the point r e^{j theta}, as (x, y)."""
    s, c = sin(theta), cos(theta)
    return r_dot * c - r * theta_dot * s, r_dot * s + r * theta_dot * c


def _leg_jacobian_dot(theta: object, zeta: object, thd: object, zd: object) -> dict:
    """Entries of the time derivative of d(zeta e^{j theta}) / d(theta, zeta), the leg-tip Jacobian."""
    s, c = sin(theta), cos(theta)
    return {
        (0, 0): -zd * s - zeta * thd * c,
        (0, 1): -thd * s,
        (1, 0): zd * c - zeta * thd * s,
        (1, 1): thd * c,
    }


def _leg_jacobian_ddot(
    theta: object, zeta: object, thd: object, zd: object, thdd: object, zdd: object
) -> dict:
    """Entries of the second time derivative of the leg-tip Jacobian."""
    s, c = sin(theta), cos(theta)
    return {
        (0, 0): -zdd * s - 2.0 * zd * thd * c - zeta * thdd * c + zeta * thd * thd * s,
        (0, 1): -thdd * s - thd * thd * c,
        (1, 0): zdd * c - 2.0 * zd * thd * s - zeta * thdd * s - zeta * thd * thd * c,
        (1, 1): thdd * c - thd * thd * s,
    }


def _offset_column_dot(r: object, theta: object, thd: object) -> tuple:
    """Time derivative of d(r e^{j theta}) / d theta: two entries."""
    return -r * thd * cos(theta), -r * thd * sin(theta)


def _offset_column_ddot(r: object, theta: object, thd: object, thdd: object) -> tuple:
    """Second time derivative of d(r e^{j theta}) / d theta: two entries."""
    s, c = sin(theta), cos(theta)
    return r * (-thdd * c + thd * thd * s), r * (-thdd * s - thd * thd * c)


def _assemble_gamma_rate(
    shape: tuple[int, ...], leg1: dict, leg2: dict, col_b: tuple, col_c: tuple
) -> np.ndarray:
    """Place derivative blocks into the 5x5 layout of Eqs. (4.13) / (4.124): (..., 5, 5)."""
    entries: dict[tuple[int, int], object] = {}
    for (i, j), v in leg1.items():
        entries[i, j] = v
        entries[i + 2, j] = v
    for (i, j), v in leg2.items():
        entries[i, j + 2] = -v
    entries[0, 4], entries[1, 4] = col_b
    entries[2, 4], entries[3, 4] = col_c
    return _matrix(shape, 5, 5, entries)


# ---------------------------------------------------------------------------
# Kinematics
# ---------------------------------------------------------------------------


def loop_closure(p: ManipulatorParams, q: np.ndarray) -> np.ndarray:
    """Eqs. (4.1)-(4.2), with (4.1) corrected to ``b cos(theta3)``: phi, shape (..., 2) [m]."""
    t1, z1, t2, z2, t3 = _parts(q)
    return _pack(
        z1 * cos(t1) + p.b * cos(t3) - p.a - z2 * cos(t2),
        z1 * sin(t1) + p.b * sin(t3) - z2 * sin(t2),
    )


def platform_pose(p: ManipulatorParams, q: np.ndarray) -> np.ndarray:
    """Task equations (4.5)-(4.7): x = [x_P, y_P, theta3], shape (..., 3) [m, m, rad]."""
    t1, z1, _, _, t3 = _parts(q)
    return _pack(z1 * cos(t1) + p.c * cos(t3 + p.alpha), z1 * sin(t1) + p.c * sin(t3 + p.alpha), t3)


def constraint_jacobian_rows(p: ManipulatorParams, q: np.ndarray) -> tuple[list, list]:
    """The two rows of Gamma^G, Eq. (4.4), as five components each (floats or arrays (...))."""
    t1, z1, t2, z2, t3 = _parts(q)
    s1, c1, s2, c2 = sin(t1), cos(t1), sin(t2), cos(t2)
    return (
        [-z1 * s1, c1, z2 * s2, -c2, -p.b * sin(t3)],
        [z1 * c1, s1, -z2 * c2, -s2, p.b * cos(t3)],
    )


def constraint_jacobian(p: ManipulatorParams, q: np.ndarray) -> np.ndarray:
    """Gamma^G of Eq. (4.4): d phi / d q, shape (..., 2, 5)."""
    (a0, a1, a2, a3, a4), (b0, b1, b2, b3, b4) = constraint_jacobian_rows(p, q)
    return _matrix(
        _shape(a0, a4),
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


def task_jacobian(p: ManipulatorParams, q: np.ndarray) -> np.ndarray:
    """Gamma^P of Eq. (4.9): d f / d q, shape (..., 3, 5)."""
    t1, z1, _, _, t3 = _parts(q)
    s1, c1 = sin(t1), cos(t1)
    ta = t3 + p.alpha
    return _matrix(
        _shape(t1, p.c),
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


def gamma(p: ManipulatorParams, q: np.ndarray) -> np.ndarray:
    """Gamma of Eq. (4.11) (Gamma^G stacked over Gamma^P), shape (..., 5, 5)."""
    return np.concatenate((constraint_jacobian(p, q), task_jacobian(p, q)), axis=-2)


def _centripetal(r: object, theta: object, r_dot: object, theta_dot: object) -> tuple:
    """Velocity-product part of d^2/dt^2 (r e^{j theta}): (2 r-dot theta-dot j - r theta-dot^2) e^{j theta}, as (x, y)."""
    s, c = sin(theta), cos(theta)
    tangential, radial = 2.0 * r_dot * theta_dot, -r * theta_dot * theta_dot
    return radial * c - tangential * s, radial * s + tangential * c


def _loop_terms(p: ManipulatorParams, q: np.ndarray | list, qd: np.ndarray | list) -> tuple:
    """(x, y) of leg 1's tip velocity-product acceleration, then (x, y) of Gamma-dot^G qd."""
    t1, z1, t2, z2, t3 = _parts(q)
    t1d, z1d, t2d, z2d, t3d = _parts(qd)
    leg1x, leg1y = _centripetal(z1, t1, z1d, t1d)
    bx, by = _centripetal(p.b, t3, 0.0, t3d)
    leg2x, leg2y = _centripetal(z2, t2, z2d, t2d)
    return leg1x, leg1y, leg1x + bx - leg2x, leg1y + by - leg2y


def loop_closure_bias_terms(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray) -> tuple:
    """The two components of Gamma-dot^G qd (Eq. 4.12, rows 1-2) [m/s^2]: floats or arrays (...)."""
    return _loop_terms(p, q, qd)[2:4]


def loop_closure_bias(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Gamma-dot^G qd: the velocity-product part of d^2 phi / dt^2 (Eq. 4.12, rows 1-2), shape (..., 2) [m/s^2]."""
    return _pack(*loop_closure_bias_terms(p, q, qd))


def gamma_rate_product(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Gamma-dot qd of Eq. (4.12): loop-closure rows, then the platform point P and theta3, shape (..., 5)."""
    q, qd = _parts(q), _parts(qd)
    leg1x, leg1y, closure_x, closure_y = _loop_terms(p, q, qd)
    cx, cy = _centripetal(p.c, q[4] + p.alpha, 0.0, qd[4])
    return _pack(closure_x, closure_y, leg1x + cx, leg1y + cy, 0.0)


def solve_gamma(p: ManipulatorParams, q: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Gamma^-1 rhs (Eqs. 4.163, 4.211) by the block-triangular structure of Eq. (4.11), shape (..., 5).

    Row 5 gives theta3's rate, rows 3-4 leg 1 (a 2x2 block of determinant
    -zeta1), rows 1-2 leg 2 (determinant zeta2); |Gamma| = zeta1 zeta2.
    """
    t1, z1, t2, z2, t3 = _parts(q)
    r0, r1, r2, r3, r4 = _parts(rhs)
    s1, c1, s2, c2 = sin(t1), cos(t1), sin(t2), cos(t2)
    ta = t3 + p.alpha
    vx = r2 + p.c * sin(ta) * r4
    vy = r3 - p.c * cos(ta) * r4
    wx = -(r0 - vx + p.b * sin(t3) * r4)
    wy = -(r1 - vy - p.b * cos(t3) * r4)
    return _pack(
        (-s1 * vx + c1 * vy) / z1,
        c1 * vx + s1 * vy,
        (-s2 * wx + c2 * wy) / z2,
        c2 * wx + s2 * wy,
        r4,
    )


def gamma_dot(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Gamma-dot of Eqs. (4.13)-(4.29), shape (..., 5, 5) [1/s-scaled entries]."""
    t1, z1, t2, z2, t3 = _parts(q)
    t1d, z1d, t2d, z2d, t3d = _parts(qd)
    return _assemble_gamma_rate(
        _shape(t1, t1d, p.b),
        _leg_jacobian_dot(t1, z1, t1d, z1d),
        _leg_jacobian_dot(t2, z2, t2d, z2d),
        _offset_column_dot(p.b, t3, t3d),
        _offset_column_dot(p.c, t3 + p.alpha, t3d),
    )


def gamma_ddot(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Gamma-ddot of Eqs. (4.124)-(4.140), shape (..., 5, 5)."""
    t1, z1, t2, z2, t3 = _parts(q)
    t1d, z1d, t2d, z2d, t3d = _parts(qd)
    t1dd, z1dd, t2dd, z2dd, t3dd = _parts(qdd)
    return _assemble_gamma_rate(
        _shape(t1, t1d, t1dd, p.b),
        _leg_jacobian_ddot(t1, z1, t1d, z1d, t1dd, z1dd),
        _leg_jacobian_ddot(t2, z2, t2d, z2d, t2dd, z2dd),
        _offset_column_ddot(p.b, t3, t3d, t3dd),
        _offset_column_ddot(p.c, t3 + p.alpha, t3d, t3dd),
    )


def platform_velocity(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Eq. (4.8): x-dot = Gamma^P q-dot, shape (..., 3) [m/s, m/s, rad/s].

    Evaluated as the velocity of leg 1's tip plus that of the offset c from it to P.
    """
    t1, z1, _, _, t3 = _parts(q)
    t1d, z1d, _, _, t3d = _parts(qd)
    leg_x, leg_y = _polar_rate(z1, t1, z1d, t1d)
    offset_x, offset_y = _polar_rate(p.c, t3 + p.alpha, 0.0, t3d)
    return _pack(leg_x + offset_x, leg_y + offset_y, t3d)


def singularity_distance(q: np.ndarray) -> np.ndarray:
    """Switching measure: distance of theta3 - theta2 to the nearest multiple of pi [rad], shape (...).

    Zero exactly at a drive singularity, where |A| = b zeta2 sin(theta3 - theta2)
    vanishes (Eq. 4.104); always in [0, pi/2].
    """
    _, _, t2, _, t3 = _parts(q)
    if isinstance(t2, float):
        r = abs(math.fmod(t3 - t2, math.pi))
        return min(r, math.pi - r)
    r = np.abs(np.fmod(t3 - t2, math.pi))
    return np.minimum(r, math.pi - r)


def singularity_sign(q: np.ndarray) -> np.ndarray:
    """Sigma of Eq. (4.105): +1 near theta3 = theta2, -1 near theta3 - theta2 = pi; shape (...)."""
    _, _, t2, _, t3 = _parts(q)
    if isinstance(t2, float):
        return 1.0 if math.cos(t3 - t2) >= 0.0 else -1.0
    return np.where(np.cos(t3 - t2) >= 0.0, 1.0, -1.0)


def drive_determinant(p: ManipulatorParams, q: np.ndarray) -> np.ndarray:
    """|A| = b zeta2 sin(theta3 - theta2) of Eq. (4.104) [m^2], shape (...)."""
    q = np.asarray(q, dtype=float)
    return p.b * q[..., 3] * sin(q[..., 4] - q[..., 2])


def _leg_to_point(
    px: object, py: object, vx: object, vy: object, theta_near: object | None
) -> tuple:
    """Leg angle and length reaching the point (px, py) from its base, and their rates.

    Returns (theta, zeta, theta_dot, zeta_dot).  ``theta_near`` picks the
    2*pi branch of theta closest to a previous value (None: atan2's branch).
    """
    single = isinstance(px, float) and isinstance(py, float)
    zeta = math.hypot(px, py) if single else np.hypot(px, py)
    if np.any(zeta <= 0.0):
        raise ValueError("leg length would be zero: the pose is a kinematic singularity")
    theta = math.atan2(py, px) if single else np.arctan2(py, px)
    if theta_near is not None:
        turns = (theta_near - theta) / (2.0 * math.pi)
        theta = theta + 2.0 * math.pi * (round(turns) if single else np.round(turns))
    s, c = py / zeta, px / zeta
    return theta, zeta, (-s * vx + c * vy) / zeta, c * vx + s * vy


def _close_loop(
    p: ManipulatorParams,
    t1: object,
    z1: object,
    t3: object,
    t1d: object,
    z1d: object,
    t3d: object,
    theta2_near: object | None,
) -> tuple[np.ndarray, np.ndarray]:
    """Solve theta2, zeta2 (and rates) from the loop closure given leg 1 and the platform."""
    dx = z1 * cos(t1) + p.b * cos(t3) - p.a
    dy = z1 * sin(t1) + p.b * sin(t3)
    leg1_x, leg1_y = _polar_rate(z1, t1, z1d, t1d)
    tip_x, tip_y = _polar_rate(p.b, t3, 0.0, t3d)
    t2, z2, t2d, z2d = _leg_to_point(dx, dy, leg1_x + tip_x, leg1_y + tip_y, theta2_near)
    return _pack(t1, z1, t2, z2, t3), _pack(t1d, z1d, t2d, z2d, t3d)


def project_onto_loop_closure(
    p: ManipulatorParams, q: np.ndarray, qd: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Make (q, qd) satisfy phi = 0 and Gamma^G qd = 0 exactly.

    Keeps theta1, zeta1, theta3 and their rates (the platform pose and
    velocity depend on them alone) and solves theta2, zeta2 and their rates in
    closed form; theta2 stays on the 2*pi branch of the given value.
    Returns new arrays of shape (..., 5).
    """
    t1, z1, t2, _, t3 = _parts(q)
    t1d, z1d, _, _, t3d = _parts(qd)
    return _close_loop(p, t1, z1, t3, t1d, z1d, t3d, t2)


def inverse_kinematics(
    p: ManipulatorParams, x: np.ndarray, xd: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form inverse kinematics: pose x (..., 3) [m, m, rad] and rate xd (..., 3) to (q, qd).

    Inverts Eqs. (4.5)-(4.7) for leg 1, then closes the loop (4.1)-(4.2) for
    leg 2; the rates solve Gamma qd = [0, 0, xd] (Eq. 4.10).  theta1 and
    theta2 are returned in (-pi, pi].
    """
    xp, yp, t3 = _parts(x)
    xdp, ydp, t3d = _parts(np.zeros(np.shape(x)) if xd is None else xd)
    ta = t3 + p.alpha
    offset_x, offset_y = _polar_rate(p.c, ta, 0.0, t3d)
    t1, z1, t1d, z1d = _leg_to_point(
        xp - p.c * cos(ta), yp - p.c * sin(ta), xdp - offset_x, ydp - offset_y, None
    )
    return _close_loop(p, t1, z1, t3, t1d, z1d, t3d, None)


# ---------------------------------------------------------------------------
# Dynamics terms
# ---------------------------------------------------------------------------


def mass_matrix_entries(p: ManipulatorParams, q: np.ndarray) -> dict[tuple[int, int], object]:
    """The nonzero entries of M, Eqs. (4.84), (4.87)-(4.95), keyed (row, column): floats or arrays (...).

    theta2 and zeta2 (rows 3, 4) are decoupled; theta1 and zeta1 couple only
    with theta3 (entries (1, 5) and (2, 5)), since M_12 = 0.
    """
    t1, z1, _, z2, t3 = _parts(q)
    d = t1 - t3 - p.beta
    m15 = p.m5 * z1 * p.g5 * cos(d)
    m25 = p.m5 * p.g5 * sin(d)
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


def mass_matrix(p: ManipulatorParams, q: np.ndarray) -> np.ndarray:
    """Generalised inertia matrix M of Eqs. (4.84), (4.87)-(4.95): shape (..., 5, 5) [kg, kg.m, kg.m^2]."""
    entries = mass_matrix_entries(p, q)
    return _matrix(_shape(*entries.values()), 5, 5, entries)


def solve_mass_matrix(entries: dict[tuple[int, int], object]) -> Callable[[Sequence[object]], list]:
    """M^-1 r by the structure of M (see :func:`mass_matrix_entries`); returns the solver r -> M^-1 r.

    Rows 3 and 4 are diagonal.  Rows 1, 2 and 5 form [[M11, 0, M15], [0, M22,
    M25], [M15, M25, M55]]: eliminating theta1 and zeta1 leaves theta3 with the
    Schur complement M55 - M15^2 / M11 - M25^2 / M22 (positive, since M is).
    r and the result are the five components (floats or arrays (...)).
    """
    m11, m15, m22, m25 = entries[0, 0], entries[0, 4], entries[1, 1], entries[1, 4]
    c1, c2 = m15 / m11, m25 / m22
    schur = entries[4, 4] - c1 * m15 - c2 * m25
    m33, m44 = entries[2, 2], entries[3, 3]

    def solve(r: Sequence[object]) -> list:
        x5 = (r[4] - c1 * r[0] - c2 * r[1]) / schur
        return [(r[0] - m15 * x5) / m11, (r[1] - m25 * x5) / m22, r[2] / m33, r[3] / m44, x5]

    return solve


def mass_matrix_dot_entries(
    p: ManipulatorParams, q: np.ndarray, qd: np.ndarray
) -> dict[tuple[int, int], object]:
    """The nonzero entries of M-dot (Eqs. 4.117-4.120 and the leg-1 terms), keyed (row, column)."""
    t1, z1, _, z2, t3 = _parts(q)
    t1d, z1d, _, z2d, t3d = _parts(qd)
    d = t1 - t3 - p.beta
    dd = t1d - t3d
    m15 = p.m5 * p.g5 * (z1d * cos(d) - z1 * dd * sin(d))
    m25 = p.m5 * p.g5 * dd * cos(d)
    return {
        (0, 0): 2.0 * (p.m2 * (z1 - p.g2) + p.m5 * z1) * z1d,
        (2, 2): 2.0 * p.m4 * (z2 - p.g4) * z2d,
        (0, 4): m15,
        (4, 0): m15,
        (1, 4): m25,
        (4, 1): m25,
    }


def mass_matrix_dot(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Time derivative of M (Eqs. 4.117-4.120 and the leg-1 terms): shape (..., 5, 5)."""
    entries = mass_matrix_dot_entries(p, q, qd)
    return _matrix(_shape(*entries.values()), 5, 5, entries)


def bias_terms(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray) -> tuple:
    """The five components of B, Eqs. (4.96)-(4.100) [N.m, N]: floats or arrays (...)."""
    t1, z1, t2, z2, t3 = _parts(q)
    t1d, z1d, t2d, z2d, t3d = _parts(qd)
    g = p.gravity
    d = t1 - t3 - p.beta
    sd, cd = sin(d), cos(d)
    k1 = p.m2 * (z1 - p.g2) + p.m5 * z1
    k2 = p.m3 * p.g3 + p.m4 * (z2 - p.g4)
    mg5 = p.m5 * p.g5
    return (
        2.0 * k1 * t1d * z1d + mg5 * z1 * t3d**2 * sd + (p.m1 * p.g1 + k1) * g * cos(t1),
        -k1 * t1d**2 - mg5 * t3d**2 * cd + (p.m2 + p.m5) * g * sin(t1),
        2.0 * p.m4 * (z2 - p.g4) * t2d * z2d + k2 * g * cos(t2),
        -p.m4 * ((z2 - p.g4) * t2d**2 - g * sin(t2)),
        mg5 * (-z1 * t1d**2 * sd + 2.0 * z1d * t1d * cd + g * cos(t3 + p.beta)),
    )


def bias_vector(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Coriolis, centrifugal and gravity terms B of Eqs. (4.96)-(4.100): shape (..., 5) [N.m, N]."""
    return _pack(*bias_terms(p, q, qd))


def bias_dot_terms(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> tuple:
    """The five components of B-dot along a motion (Eqs. 4.121-4.122 and rows 1, 2, 4): floats or arrays."""
    t1, z1, t2, z2, t3 = _parts(q)
    t1d, z1d, t2d, z2d, t3d = _parts(qd)
    t1dd, z1dd, t2dd, z2dd, t3dd = _parts(qdd)
    g = p.gravity
    d = t1 - t3 - p.beta
    dd = t1d - t3d
    sd, cd = sin(d), cos(d)
    k1 = p.m2 * (z1 - p.g2) + p.m5 * z1
    k1d = (p.m2 + p.m5) * z1d
    k2 = p.m3 * p.g3 + p.m4 * (z2 - p.g4)
    mg5 = p.m5 * p.g5
    return (
        2.0 * k1d * t1d * z1d
        + 2.0 * k1 * (t1dd * z1d + t1d * z1dd)
        + mg5 * (z1d * t3d**2 * sd + 2.0 * z1 * t3d * t3dd * sd + z1 * t3d**2 * cd * dd)
        + k1d * g * cos(t1)
        - (p.m1 * p.g1 + k1) * g * sin(t1) * t1d,
        -k1d * t1d**2
        - 2.0 * k1 * t1d * t1dd
        - mg5 * (2.0 * t3d * t3dd * cd - t3d**2 * sd * dd)
        + (p.m2 + p.m5) * g * cos(t1) * t1d,
        2.0 * p.m4 * z2d**2 * t2d
        + 2.0 * p.m4 * (z2 - p.g4) * (t2dd * z2d + t2d * z2dd)
        + p.m4 * g * z2d * cos(t2)
        - k2 * g * sin(t2) * t2d,
        -p.m4 * (z2d * t2d**2 + 2.0 * (z2 - p.g4) * t2d * t2dd - g * cos(t2) * t2d),
        mg5
        * (
            (-2.0 * z1 * t1d * sd + 2.0 * z1d * cd) * t1dd
            + 2.0 * t1d * z1dd * cd
            - z1d * t1d**2 * sd
            - z1 * t1d**2 * dd * cd
            - 2.0 * z1d * t1d * dd * sd
            - g * t3d * sin(t3 + p.beta)
        ),
    )


def bias_vector_dot(
    p: ManipulatorParams, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
) -> np.ndarray:
    """Time derivative of B along a motion (Eqs. 4.121-4.122 and rows 1, 2, 4): shape (..., 5)."""
    return _pack(*bias_dot_terms(p, q, qd, qdd))


def actuation_matrix_transpose(p: ManipulatorParams, q: np.ndarray) -> np.ndarray:
    """A^T = [Gamma^G^T  Z^T] of Eq. (4.104): shape (..., 5, 5), mu = [lambda1, lambda2, T1, F1, F2]."""
    gg = constraint_jacobian(p, q)
    at = np.zeros(gg.shape[:-2] + (5, 5))
    at[..., :, 0:2] = gg.mT
    for k, joint in enumerate(ACTUATED_JOINTS):
        at[..., joint, 2 + k] = 1.0
    return at


def potential_energy(p: ManipulatorParams, q: np.ndarray) -> np.ndarray:
    """U of Eq. (4.61), datum at joint A [J], shape (...)."""
    t1, z1, t2, z2, t3 = _parts(q)
    return p.gravity * (
        p.m1 * p.g1 * sin(t1)
        + p.m2 * (z1 - p.g2) * sin(t1)
        + p.m3 * p.g3 * sin(t2)
        + p.m4 * (z2 - p.g4) * sin(t2)
        + p.m5 * (z1 * sin(t1) + p.g5 * sin(t3 + p.beta))
    )


def total_energy(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """K + U with K = qd^T M qd / 2 (Eq. 4.54) [J], shape (...)."""
    qd = np.asarray(qd, dtype=float)
    return 0.5 * np.vecdot(qd, matvec(mass_matrix(p, q), qd)) + potential_energy(p, q)


def singular_row_coefficient(
    p: ManipulatorParams, q: np.ndarray, qd: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """K = sigma zeta2 / b of Eq. (4.105) and its rate k-dot = sigma zeta2-dot / b, shape (...) each.

    At a drive singularity row 3 of A^T equals -k times row 5; the
    consistency condition and the modified equation combine rows 3 and 5 of
    Eq. (4.102) with this coefficient.
    """
    sigma = singularity_sign(q)
    return sigma * _parts(q)[3] / p.b, sigma * _parts(qd)[3] / p.b


def entries_times(
    entries: dict[tuple[int, int], object], x: np.ndarray | list, base: Sequence[object]
) -> list:
    """The components of base + A x, for a matrix A given by its nonzero entries (floats or arrays)."""
    rows = list(base)
    x = _parts(x)
    for (i, j), a in entries.items():
        rows[i] = rows[i] + a * x[j]
    return rows


def open_tree_terms(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> list:
    """The five components of M qdd + B, the right side of Eq. (4.102) [N.m, N]: floats or arrays (...)."""
    return entries_times(mass_matrix_entries(p, q), qdd, bias_terms(p, q, qd))


def consistency_residual(
    p: ManipulatorParams, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
) -> np.ndarray:
    """Left side of the consistency condition, Eq. (4.107) [N.m], shape (...).

    (M qdd + B)_3 + sigma zeta2 / b (M qdd + B)_5, which must vanish at a
    drive singularity for the inverse dynamics to stay bounded.
    """
    k, _ = singular_row_coefficient(p, q, qd)
    rows = open_tree_terms(p, q, qd, qdd)
    return rows[2] + k * rows[4]
