"""Kinematics and dynamics terms of the 2-RPR planar parallel manipulator.

The manipulator of Özdemir (2008), Chapter 4, is cut open at the revolute
joint D into a five-joint open tree with generalised coordinates

    q = [theta1, zeta1, theta2, zeta2, theta3]    [rad, m, rad, m, rad]

(legs AB and CD, platform angle theta3).  The actuated joints are theta1,
zeta1 and zeta2 with efforts T = [T1, F1, F2] [N.m, N, N].  Everything here
is pure numpy: SI units, radians, arrays of shape (5,) for joint vectors and
(3,) for the platform pose x = [x_P, y_P, theta3].

Gamma-dot and Gamma-ddot are assembled from the time derivatives of two
building blocks: the Jacobian of a prismatic leg tip ``zeta * exp(j theta)``
with respect to (theta, zeta) and the derivative of a rigid offset
``r * exp(j theta)`` with respect to theta.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

JOINT_NAMES: tuple[str, ...] = ("theta1", "zeta1", "theta2", "zeta2", "theta3")
"""Joint order of every joint vector (REP 103 units: rad and m)."""

ACTUATED_JOINTS: tuple[int, ...] = (0, 1, 3)
"""Indices of theta1, zeta1 and zeta2 in ``q``: the rows of Z (Eq. 4.86)."""

ACTUATED_JOINT_NAMES: tuple[str, ...] = tuple(JOINT_NAMES[i] for i in ACTUATED_JOINTS)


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
                raise ValueError(f"manipulator parameter {f.name}={value!r} must be a finite number")
        for name in ("a", "b", "c", "m1", "m2", "m3", "m4", "m5"):
            if getattr(self, name) <= 0.0:
                raise ValueError(
                    f"manipulator parameter {name}={getattr(self, name)!r} must be > 0")
        for name in ("I1", "I2", "I3", "I4", "I5", "g1", "g2", "g3", "g4", "g5", "gravity"):
            if getattr(self, name) < 0.0:
                raise ValueError(
                    f"manipulator parameter {name}={getattr(self, name)!r} must be >= 0")

    def scaled(self, mass_scale: float) -> "ManipulatorParams":
        """Copy with every mass and inertia multiplied by ``mass_scale``.

        ``scaled(0.95)`` is the controller model of the modelling-error
        scenarios 5-12 (masses and inertias 5 % smaller).
        """
        if not (isinstance(mass_scale, (int, float)) and 0.0 < mass_scale < 10.0):
            raise ValueError(f"mass_scale={mass_scale!r} must be in (0, 10)")
        names = [f"m{i}" for i in range(1, 6)] + [f"I{i}" for i in range(1, 6)]
        return replace(self, **{n: getattr(self, n) * mass_scale for n in names})

    def to_dict(self) -> dict[str, float]:
        """The parameters as a plain ``{name: value}`` dictionary."""
        return {k: float(v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, values: dict[str, float]) -> "ManipulatorParams":
        """Build from a dictionary; unknown keys are an error naming the key."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(
                f"unknown manipulator parameter {unknown[0]!r}; accepted: {', '.join(sorted(known))}")
        return cls(**{k: float(v) if isinstance(v, int) else v for k, v in values.items()})


# ---------------------------------------------------------------------------
# Jacobian building blocks
# ---------------------------------------------------------------------------

def _polar_rate(r: float, theta: float, r_dot: float, theta_dot: float) -> np.ndarray:
    """Velocity of the point r e^{j theta}: shape (2,)."""
    s, c = math.sin(theta), math.cos(theta)
    return np.array([r_dot * c - r * theta_dot * s, r_dot * s + r * theta_dot * c])


def _leg_jacobian_dot(theta: float, zeta: float, thd: float, zd: float) -> np.ndarray:
    """Time derivative of d(zeta e^{j theta}) / d(theta, zeta), the leg-tip Jacobian: shape (2, 2)."""
    s, c = math.sin(theta), math.cos(theta)
    return np.array([[-zd * s - zeta * thd * c, -thd * s],
                     [zd * c - zeta * thd * s, thd * c]])


def _leg_jacobian_ddot(theta: float, zeta: float, thd: float, zd: float,
                       thdd: float, zdd: float) -> np.ndarray:
    """Second time derivative of the leg-tip Jacobian: shape (2, 2)."""
    s, c = math.sin(theta), math.cos(theta)
    return np.array([
        [-zdd * s - 2.0 * zd * thd * c - zeta * thdd * c + zeta * thd * thd * s,
         -thdd * s - thd * thd * c],
        [zdd * c - 2.0 * zd * thd * s - zeta * thdd * s - zeta * thd * thd * c,
         thdd * c - thd * thd * s]])


def _offset_column_dot(r: float, theta: float, thd: float) -> np.ndarray:
    """Time derivative of d(r e^{j theta}) / d theta: shape (2,)."""
    return np.array([-r * thd * math.cos(theta), -r * thd * math.sin(theta)])


def _offset_column_ddot(r: float, theta: float, thd: float, thdd: float) -> np.ndarray:
    """Second time derivative of d(r e^{j theta}) / d theta: shape (2,)."""
    s, c = math.sin(theta), math.cos(theta)
    return np.array([r * (-thdd * c + thd * thd * s), r * (-thdd * s - thd * thd * c)])


def _assemble_gamma_rate(leg1: np.ndarray, leg2: np.ndarray, col_b: np.ndarray,
                         col_c: np.ndarray) -> np.ndarray:
    """Stack derivative blocks into the 5x5 layout of Eqs. (4.13) / (4.124)."""
    g = np.zeros((5, 5))
    g[0:2, 0:2] = leg1
    g[0:2, 2:4] = -leg2
    g[0:2, 4] = col_b
    g[2:4, 0:2] = leg1
    g[2:4, 4] = col_c
    return g


# ---------------------------------------------------------------------------
# Kinematics
# ---------------------------------------------------------------------------

def loop_closure(p: ManipulatorParams, q: np.ndarray) -> np.ndarray:
    """Eqs. (4.1)-(4.2), with (4.1) corrected to ``b cos(theta3)``: phi, shape (2,) [m]."""
    t1, z1, t2, z2, t3 = q
    return np.array([z1 * math.cos(t1) + p.b * math.cos(t3) - p.a - z2 * math.cos(t2),
                     z1 * math.sin(t1) + p.b * math.sin(t3) - z2 * math.sin(t2)])


def platform_pose(p: ManipulatorParams, q: np.ndarray) -> np.ndarray:
    """Task equations (4.5)-(4.7): x = [x_P, y_P, theta3], shape (3,) [m, m, rad]."""
    t1, z1, _, _, t3 = q
    return np.array([z1 * math.cos(t1) + p.c * math.cos(t3 + p.alpha),
                     z1 * math.sin(t1) + p.c * math.sin(t3 + p.alpha),
                     t3])


def constraint_jacobian(p: ManipulatorParams, q: np.ndarray) -> np.ndarray:
    """Gamma^G of Eq. (4.4): d phi / d q, shape (2, 5)."""
    t1, z1, t2, z2, t3 = q
    s1, c1, s2, c2 = math.sin(t1), math.cos(t1), math.sin(t2), math.cos(t2)
    return np.array([[-z1 * s1, c1, z2 * s2, -c2, -p.b * math.sin(t3)],
                     [z1 * c1, s1, -z2 * c2, -s2, p.b * math.cos(t3)]])


def task_jacobian(p: ManipulatorParams, q: np.ndarray) -> np.ndarray:
    """Gamma^P of Eq. (4.9): d f / d q, shape (3, 5)."""
    t1, z1, _, _, t3 = q
    s1, c1 = math.sin(t1), math.cos(t1)
    ta = t3 + p.alpha
    return np.array([[-z1 * s1, c1, 0.0, 0.0, -p.c * math.sin(ta)],
                     [z1 * c1, s1, 0.0, 0.0, p.c * math.cos(ta)],
                     [0.0, 0.0, 0.0, 0.0, 1.0]])


def gamma(p: ManipulatorParams, q: np.ndarray) -> np.ndarray:
    """Gamma of Eq. (4.11) (Gamma^G stacked over Gamma^P), shape (5, 5)."""
    return np.vstack((constraint_jacobian(p, q), task_jacobian(p, q)))


def _centripetal(r: float, theta: float, r_dot: float, theta_dot: float) -> np.ndarray:
    """Velocity-product part of d^2/dt^2 (r e^{j theta}): (2 r-dot theta-dot j - r theta-dot^2) e^{j theta}, (2,)."""
    s, c = math.sin(theta), math.cos(theta)
    tangential, radial = 2.0 * r_dot * theta_dot, -r * theta_dot * theta_dot
    return np.array([radial * c - tangential * s, radial * s + tangential * c])


def loop_closure_bias(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Gamma-dot^G qd: the velocity-product part of d^2 phi / dt^2 (Eq. 4.12, rows 1-2), shape (2,) [m/s^2]."""
    t1, z1, t2, z2, t3 = q
    t1d, z1d, t2d, z2d, t3d = qd
    return _centripetal(z1, t1, z1d, t1d) + _centripetal(p.b, t3, 0.0, t3d) - _centripetal(z2, t2, z2d, t2d)


def gamma_rate_product(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Gamma-dot qd of Eq. (4.12): loop-closure rows, then the platform point P and theta3, shape (5,)."""
    t1, z1, _, _, t3 = q
    t1d, z1d, _, _, t3d = qd
    out = np.zeros(5)
    out[0:2] = loop_closure_bias(p, q, qd)
    out[2:4] = _centripetal(z1, t1, z1d, t1d) + _centripetal(p.c, t3 + p.alpha, 0.0, t3d)
    return out


def solve_gamma(p: ManipulatorParams, q: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Gamma^-1 rhs (Eqs. 4.163, 4.211) by the block-triangular structure of Eq. (4.11), shape (5,).

    Row 5 gives theta3's rate, rows 3-4 leg 1 (a 2x2 block of determinant
    -zeta1), rows 1-2 leg 2 (determinant zeta2); |Gamma| = zeta1 zeta2.
    """
    t1, z1, t2, z2, t3 = q
    x = np.empty(5)
    x[4] = rhs[4]
    s1, c1, s2, c2 = math.sin(t1), math.cos(t1), math.sin(t2), math.cos(t2)
    ta = t3 + p.alpha
    vx = rhs[2] + p.c * math.sin(ta) * x[4]
    vy = rhs[3] - p.c * math.cos(ta) * x[4]
    x[0] = (-s1 * vx + c1 * vy) / z1
    x[1] = c1 * vx + s1 * vy
    wx = -(rhs[0] - vx + p.b * math.sin(t3) * x[4])
    wy = -(rhs[1] - vy - p.b * math.cos(t3) * x[4])
    x[2] = (-s2 * wx + c2 * wy) / z2
    x[3] = c2 * wx + s2 * wy
    return x


def gamma_dot(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Gamma-dot of Eqs. (4.13)-(4.29), shape (5, 5) [1/s-scaled entries]."""
    t1, z1, t2, z2, t3 = q
    t1d, z1d, t2d, z2d, t3d = qd
    return _assemble_gamma_rate(_leg_jacobian_dot(t1, z1, t1d, z1d),
                                _leg_jacobian_dot(t2, z2, t2d, z2d),
                                _offset_column_dot(p.b, t3, t3d),
                                _offset_column_dot(p.c, t3 + p.alpha, t3d))


def gamma_ddot(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray,
               qdd: np.ndarray) -> np.ndarray:
    """Gamma-ddot of Eqs. (4.124)-(4.140), shape (5, 5)."""
    t1, z1, t2, z2, t3 = q
    t1d, z1d, t2d, z2d, t3d = qd
    t1dd, z1dd, t2dd, z2dd, t3dd = qdd
    return _assemble_gamma_rate(_leg_jacobian_ddot(t1, z1, t1d, z1d, t1dd, z1dd),
                                _leg_jacobian_ddot(t2, z2, t2d, z2d, t2dd, z2dd),
                                _offset_column_ddot(p.b, t3, t3d, t3dd),
                                _offset_column_ddot(p.c, t3 + p.alpha, t3d, t3dd))


def platform_velocity(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Eq. (4.8): x-dot = Gamma^P q-dot, shape (3,) [m/s, m/s, rad/s]."""
    return task_jacobian(p, q) @ qd


def singularity_distance(q: np.ndarray) -> float:
    """Switching measure: distance of theta3 - theta2 to the nearest multiple of pi [rad].

    Zero exactly at a drive singularity, where |A| = b zeta2 sin(theta3 - theta2)
    vanishes (Eq. 4.104); always in [0, pi/2].
    """
    r = math.fmod(q[4] - q[2], math.pi)
    r = abs(r)
    return min(r, math.pi - r)


def singularity_sign(q: np.ndarray) -> float:
    """sigma of Eq. (4.105): +1 near theta3 = theta2, -1 near theta3 - theta2 = pi."""
    return 1.0 if math.cos(q[4] - q[2]) >= 0.0 else -1.0


def drive_determinant(p: ManipulatorParams, q: np.ndarray) -> float:
    """|A| = b zeta2 sin(theta3 - theta2) of Eq. (4.104) [m^2]."""
    return p.b * q[3] * math.sin(q[4] - q[2])


def _leg_to_point(px: float, py: float, vx: float, vy: float,
                  theta_near: float | None) -> tuple[float, float, float, float]:
    """Leg angle and length reaching the point (px, py) from its base, and their rates.

    Returns (theta, zeta, theta_dot, zeta_dot).  ``theta_near`` picks the
    2*pi branch of theta closest to a previous value (None: atan2's branch).
    """
    zeta = math.hypot(px, py)
    if zeta <= 0.0:
        raise ValueError("leg length would be zero: the pose is a kinematic singularity")
    theta = math.atan2(py, px)
    if theta_near is not None:
        theta += 2.0 * math.pi * round((theta_near - theta) / (2.0 * math.pi))
    s, c = py / zeta, px / zeta
    return theta, zeta, (-s * vx + c * vy) / zeta, c * vx + s * vy


def _close_loop(p: ManipulatorParams, t1: float, z1: float, t3: float,
                t1d: float, z1d: float, t3d: float,
                theta2_near: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Solve theta2, zeta2 (and rates) from the loop closure given leg 1 and the platform."""
    dx = z1 * math.cos(t1) + p.b * math.cos(t3) - p.a
    dy = z1 * math.sin(t1) + p.b * math.sin(t3)
    leg1_rate = _polar_rate(z1, t1, z1d, t1d) + _polar_rate(p.b, t3, 0.0, t3d)
    t2, z2, t2d, z2d = _leg_to_point(dx, dy, leg1_rate[0], leg1_rate[1], theta2_near)
    return np.array([t1, z1, t2, z2, t3]), np.array([t1d, z1d, t2d, z2d, t3d])


def project_onto_loop_closure(p: ManipulatorParams, q: np.ndarray,
                              qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Make (q, qd) satisfy phi = 0 and Gamma^G qd = 0 exactly.

    Keeps theta1, zeta1, theta3 and their rates (the platform pose and
    velocity depend on them alone) and solves theta2, zeta2 and their rates in
    closed form; theta2 stays on the 2*pi branch of the given value.
    Returns new arrays of shape (5,).
    """
    return _close_loop(p, q[0], q[1], q[4], qd[0], qd[1], qd[4], q[2])


def inverse_kinematics(p: ManipulatorParams, x: np.ndarray,
                       xd: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form inverse kinematics: pose x (3,) [m, m, rad] and rate xd (3,) to (q, qd).

    Inverts Eqs. (4.5)-(4.7) for leg 1, then closes the loop (4.1)-(4.2) for
    leg 2; the rates solve Gamma qd = [0, 0, xd] (Eq. 4.10).  theta1 and
    theta2 are returned in (-pi, pi].
    """
    xd = np.zeros(3) if xd is None else np.asarray(xd, dtype=float)
    xp, yp, t3 = (float(v) for v in x)
    bx = xp - p.c * math.cos(t3 + p.alpha)
    by = yp - p.c * math.sin(t3 + p.alpha)
    vb = np.asarray(xd[0:2], dtype=float) - _polar_rate(p.c, t3 + p.alpha, 0.0, float(xd[2]))
    t1, z1, t1d, z1d = _leg_to_point(bx, by, vb[0], vb[1], None)
    return _close_loop(p, t1, z1, t3, t1d, z1d, float(xd[2]), None)


# ---------------------------------------------------------------------------
# Dynamics terms
# ---------------------------------------------------------------------------

def mass_matrix(p: ManipulatorParams, q: np.ndarray) -> np.ndarray:
    """Generalised inertia matrix M of Eqs. (4.84), (4.87)-(4.95): shape (5, 5) [kg, kg.m, kg.m^2]."""
    t1, z1, _, z2, t3 = q
    d = t1 - t3 - p.beta
    m15 = p.m5 * z1 * p.g5 * math.cos(d)
    m25 = p.m5 * p.g5 * math.sin(d)
    return np.array([
        [p.m1 * p.g1 ** 2 + p.I1 + p.I2 + p.m2 * (z1 - p.g2) ** 2 + p.m5 * z1 ** 2, 0.0, 0.0, 0.0, m15],
        [0.0, p.m2 + p.m5, 0.0, 0.0, m25],
        [0.0, 0.0, p.m3 * p.g3 ** 2 + p.I3 + p.I4 + p.m4 * (z2 - p.g4) ** 2, 0.0, 0.0],
        [0.0, 0.0, 0.0, p.m4, 0.0],
        [m15, m25, 0.0, 0.0, p.m5 * p.g5 ** 2 + p.I5]])


def mass_matrix_dot(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Time derivative of M (Eqs. 4.117-4.120 and the leg-1 terms): shape (5, 5)."""
    t1, z1, _, z2, t3 = q
    t1d, z1d, _, z2d, t3d = qd
    d = t1 - t3 - p.beta
    dd = t1d - t3d
    m15 = p.m5 * p.g5 * (z1d * math.cos(d) - z1 * dd * math.sin(d))
    m25 = p.m5 * p.g5 * dd * math.cos(d)
    md = np.zeros((5, 5))
    md[0, 0] = 2.0 * (p.m2 * (z1 - p.g2) + p.m5 * z1) * z1d
    md[2, 2] = 2.0 * p.m4 * (z2 - p.g4) * z2d
    md[0, 4] = md[4, 0] = m15
    md[1, 4] = md[4, 1] = m25
    return md


def bias_vector(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Coriolis, centrifugal and gravity terms B of Eqs. (4.96)-(4.100): shape (5,) [N.m, N]."""
    t1, z1, t2, z2, t3 = q
    t1d, z1d, t2d, z2d, t3d = qd
    g = p.gravity
    d = t1 - t3 - p.beta
    sd, cd = math.sin(d), math.cos(d)
    k1 = p.m2 * (z1 - p.g2) + p.m5 * z1
    k2 = p.m3 * p.g3 + p.m4 * (z2 - p.g4)
    mg5 = p.m5 * p.g5
    return np.array([
        2.0 * k1 * t1d * z1d + mg5 * z1 * t3d ** 2 * sd + (p.m1 * p.g1 + k1) * g * math.cos(t1),
        -k1 * t1d ** 2 - mg5 * t3d ** 2 * cd + (p.m2 + p.m5) * g * math.sin(t1),
        2.0 * p.m4 * (z2 - p.g4) * t2d * z2d + k2 * g * math.cos(t2),
        -p.m4 * ((z2 - p.g4) * t2d ** 2 - g * math.sin(t2)),
        mg5 * (-z1 * t1d ** 2 * sd + 2.0 * z1d * t1d * cd + g * math.cos(t3 + p.beta))])


def bias_vector_dot(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray,
                    qdd: np.ndarray) -> np.ndarray:
    """Time derivative of B along a motion (Eqs. 4.121-4.122 and rows 1, 2, 4): shape (5,)."""
    t1, z1, t2, z2, t3 = q
    t1d, z1d, t2d, z2d, t3d = qd
    t1dd, z1dd, t2dd, z2dd, t3dd = qdd
    g = p.gravity
    d = t1 - t3 - p.beta
    dd = t1d - t3d
    sd, cd = math.sin(d), math.cos(d)
    k1 = p.m2 * (z1 - p.g2) + p.m5 * z1
    k1d = (p.m2 + p.m5) * z1d
    k2 = p.m3 * p.g3 + p.m4 * (z2 - p.g4)
    mg5 = p.m5 * p.g5
    return np.array([
        2.0 * k1d * t1d * z1d + 2.0 * k1 * (t1dd * z1d + t1d * z1dd)
        + mg5 * (z1d * t3d ** 2 * sd + 2.0 * z1 * t3d * t3dd * sd + z1 * t3d ** 2 * cd * dd)
        + k1d * g * math.cos(t1) - (p.m1 * p.g1 + k1) * g * math.sin(t1) * t1d,
        -k1d * t1d ** 2 - 2.0 * k1 * t1d * t1dd
        - mg5 * (2.0 * t3d * t3dd * cd - t3d ** 2 * sd * dd)
        + (p.m2 + p.m5) * g * math.cos(t1) * t1d,
        2.0 * p.m4 * z2d ** 2 * t2d + 2.0 * p.m4 * (z2 - p.g4) * (t2dd * z2d + t2d * z2dd)
        + p.m4 * g * z2d * math.cos(t2) - k2 * g * math.sin(t2) * t2d,
        -p.m4 * (z2d * t2d ** 2 + 2.0 * (z2 - p.g4) * t2d * t2dd - g * math.cos(t2) * t2d),
        mg5 * ((-2.0 * z1 * t1d * sd + 2.0 * z1d * cd) * t1dd + 2.0 * t1d * z1dd * cd
               - z1d * t1d ** 2 * sd - z1 * t1d ** 2 * dd * cd - 2.0 * z1d * t1d * dd * sd
               - g * t3d * math.sin(t3 + p.beta))])


def actuation_matrix_transpose(p: ManipulatorParams, q: np.ndarray) -> np.ndarray:
    """A^T = [Gamma^G^T  Z^T] of Eq. (4.104): shape (5, 5), mu = [lambda1, lambda2, T1, F1, F2]."""
    at = np.zeros((5, 5))
    at[:, 0:2] = constraint_jacobian(p, q).T
    for k, joint in enumerate(ACTUATED_JOINTS):
        at[joint, 2 + k] = 1.0
    return at


def potential_energy(p: ManipulatorParams, q: np.ndarray) -> float:
    """U of Eq. (4.61), datum at joint A [J]."""
    t1, z1, t2, z2, t3 = q
    return p.gravity * (p.m1 * p.g1 * math.sin(t1) + p.m2 * (z1 - p.g2) * math.sin(t1)
                        + p.m3 * p.g3 * math.sin(t2) + p.m4 * (z2 - p.g4) * math.sin(t2)
                        + p.m5 * (z1 * math.sin(t1) + p.g5 * math.sin(t3 + p.beta)))


def total_energy(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray) -> float:
    """K + U with K = qd^T M qd / 2 (Eq. 4.54) [J]."""
    return 0.5 * float(qd @ mass_matrix(p, q) @ qd) + potential_energy(p, q)


def singular_row_coefficient(p: ManipulatorParams, q: np.ndarray,
                             qd: np.ndarray) -> tuple[float, float]:
    """k = sigma zeta2 / b of Eq. (4.105) and its rate k-dot = sigma zeta2-dot / b.

    At a drive singularity row 3 of A^T equals -k times row 5; the
    consistency condition and the modified equation combine rows 3 and 5 of
    Eq. (4.102) with this coefficient.
    """
    sigma = singularity_sign(q)
    return sigma * q[3] / p.b, sigma * qd[3] / p.b


def consistency_residual(p: ManipulatorParams, q: np.ndarray, qd: np.ndarray,
                         qdd: np.ndarray) -> float:
    """Left side of the consistency condition, Eq. (4.107) [N.m].

    (M qdd + B)_3 + sigma zeta2 / b (M qdd + B)_5, which must vanish at a
    drive singularity for the inverse dynamics to stay bounded.
    """
    k, _ = singular_row_coefficient(p, q, qd)
    rows = mass_matrix(p, q) @ qdd + bias_vector(p, q, qd)
    return float(rows[2] + k * rows[4])
