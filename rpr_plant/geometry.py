"""The mechanism's points and segments from the joint values, and the drive-singularity locus.

One implementation of the drawing geometry, shared by the markers
(:mod:`rpr_plant.markers`), the animation (``rpr_analysis.animate``) and the
tests.  Pure numpy, SI units, points in the base frame (x to the right of A
towards C, y up), every function taking a leading batch shape: q of shape
(..., 5) gives points of shape (..., 2), so a whole time series is one call.

The points are those of Özdemir (2008), Figure 2: A (leg 1's base, the
origin), C (leg 2's base, (a, 0)), B and D (the legs' tips, where the
platform is pinned), P (the platform point of the task equations).  Each leg
is drawn as a cylinder barrel pivoting about its base and a piston rod fixed
to its tip, both of the visual length :data:`CYLINDER_LENGTH` -- the two
moving bodies of a leg in the thesis' model (links 1, 2 and 3, 4, whose mass
centres sit at g1 from A and g2 from B, Eqs. 4.34-4.37).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rpr_plant.model import ManipulatorParams, platform_pose

__all__ = [
    "CYLINDER_LENGTH",
    "MechanismPoints",
    "mechanism_points",
    "platform_polygon_at_pose",
    "singularity_locus",
]

CYLINDER_LENGTH = 0.75
"""Visual length [m] of each leg's cylinder barrel and of each piston rod (not in the thesis).

The barrel runs from the leg's base, the rod back from the leg's tip, so the
rod's inner end is inside the barrel while CYLINDER_LENGTH <= zeta <=
2 CYLINDER_LENGTH: 0.75 m covers the thesis' motions (zeta1, zeta2 within
0.75-1.49 m in scenarios 1-12).
"""


def _unit(angle: np.ndarray) -> np.ndarray:
    """Unit vectors (cos angle, sin angle), shape (..., 2)."""
    return np.stack((np.cos(angle), np.sin(angle)), axis=-1)


@dataclass(frozen=True)
class MechanismPoints:
    """The mechanism at joint values q (..., 5); points (..., 2) [m], segments (..., 2, 2).

    A segment's rows are its start and end point.  ``cylinder1`` and
    ``piston1`` belong to leg 1 (A to B), ``cylinder2`` and ``piston2`` to leg
    2 (C to D).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    P: np.ndarray
    cylinder1: np.ndarray
    piston1: np.ndarray
    cylinder2: np.ndarray
    piston2: np.ndarray

    @property
    def platform(self) -> np.ndarray:
        """The platform polygon B, D, P: shape (..., 3, 2) [m]."""
        return np.stack((self.B, self.D, self.P), axis=-2)


def mechanism_points(
    p: ManipulatorParams, q: np.ndarray, cylinder_length: float = CYLINDER_LENGTH
) -> MechanismPoints:
    """The points and leg segments of the mechanism at q (..., 5) [rad, m, rad, m, rad].

    B = zeta1 e^{j theta1} and D = C + zeta2 e^{j theta2} are the legs' tips
    (the two sides of the loop closure, Eqs. 4.1-4.2, meet at D only on the
    loop); P is :func:`rpr_plant.model.platform_pose` (Eqs. 4.5-4.6), not
    recomputed.  Each cylinder runs from the base along the leg for
    ``cylinder_length`` [m], each piston from ``cylinder_length`` before the
    tip to the tip.
    """
    q = np.asarray(q, dtype=float)
    shape = q.shape[:-1] + (2,)
    leg1, leg2 = _unit(q[..., 0]), _unit(q[..., 2])
    a_point = np.zeros(shape)
    c_point = np.zeros(shape)
    c_point[..., 0] = p.a
    b_point = q[..., 1, None] * leg1
    d_point = c_point + q[..., 3, None] * leg2
    stroke1, stroke2 = cylinder_length * leg1, cylinder_length * leg2
    return MechanismPoints(
        A=a_point,
        B=b_point,
        C=c_point,
        D=d_point,
        P=platform_pose(p, q)[..., 0:2],
        cylinder1=np.stack((a_point, a_point + stroke1), axis=-2),
        piston1=np.stack((b_point - stroke1, b_point), axis=-2),
        cylinder2=np.stack((c_point, c_point + stroke2), axis=-2),
        piston2=np.stack((d_point - stroke2, d_point), axis=-2),
    )


def platform_polygon_at_pose(p: ManipulatorParams, x: np.ndarray) -> np.ndarray:
    """The platform polygon B, D, P at a pose x (..., 3) [m, m, rad]: shape (..., 3, 2) [m].

    Inverts Eqs. (4.5)-(4.6) for B = P - c e^{j(theta3 + alpha)}; D = B + b
    e^{j theta3} (the platform side of Eqs. 4.1-4.2).  Draws a desired pose,
    which has no joint values.
    """
    x = np.asarray(x, dtype=float)
    p_point = x[..., 0:2]
    b_point = p_point - np.asarray(p.c)[..., None] * _unit(x[..., 2] + p.alpha)
    d_point = b_point + np.asarray(p.b)[..., None] * _unit(x[..., 2])
    return np.stack((b_point, d_point, p_point), axis=-2)


def singularity_locus(p: ManipulatorParams, theta3: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The positions of P that are drive-singular at platform angle theta3 [rad]: a straight line.

    A drive singularity is theta3 - theta2 = n pi (|A| = b zeta2 sin(theta3 -
    theta2) = 0, Eq. 4.104): leg 2 is parallel to BD.  Then D - C = zeta2
    e^{j theta2} = s e^{j theta3} for a real s, and with D = B + b e^{j theta3}
    and P = B + c e^{j(theta3 + alpha)} (Eqs. 4.1-4.2, 4.5-4.6)

        P = C - b e^{j theta3} + c e^{j(theta3 + alpha)} + s e^{j theta3},  s real:

    the line through ``point`` = C - b e^{j theta3} + c e^{j(theta3 + alpha)}
    (where D = C) along ``direction`` = e^{j theta3}.  Every P on it except
    ``point`` itself (zeta2 = 0) is singular, with theta2 = theta3 for s > 0 and
    theta3 + pi for s < 0.  Returns (point, direction), each of shape (..., 2)
    ([m], unit vector).
    """
    theta3 = np.asarray(theta3, dtype=float)
    direction = _unit(theta3)
    point = (
        np.asarray(p.c)[..., None] * _unit(theta3 + p.alpha)
        - np.asarray(p.b)[..., None] * direction
    )
    point[..., 0] += p.a
    return point, direction
