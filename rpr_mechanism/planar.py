"""The planar reduction of an open tree: every frame's pose as a function of the joint values.

A planar mechanism moves in a plane with unit normal n: every revolute axis is parallel to n
and every prismatic axis lies in the plane, whatever the joint values.  With an in-plane basis
(e1, e2) such that e1 x e2 = n, a rotation by delta about n acts on in-plane components as the
2-D rotation Rot(delta), so each link L has, for joint values q,

    angle:     delta_L(q) = sum of sigma_j q_j over the revolute joints j from the root to L
    position:  p_L(q) = sum over those joints of Rot(delta_parent(j)) (w_j + a_j q_j)
               (a_j q_j for prismatic joints only)

with constants read from the URDF at q = 0: w_j the joint's origin in its parent frame, a_j a
prismatic axis, sigma_j = +-1 the direction of a revolute axis along n (all as in-plane
components).  The out-of-plane offset of each frame along n is constant.  This module finds n,
the basis and those constants, and refuses a description that is not planar.  The symbolic
equations are built from it by :mod:`rpr_mechanism.derivation`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rpr_mechanism.description import Description, rotation_rpy
from rpr_mechanism.errors import DescriptionError

__all__ = ["PlanarBody", "PlanarFrame", "PlanarJoint", "PlanarTree", "planar_tree"]

PLANAR_TOLERANCE = 1e-9
"""|sin| of the angle by which an axis may miss the plane (or its normal) [1]."""


@dataclass(frozen=True)
class PlanarJoint:
    """A moving joint in the plane: its index in q, kind, parent frame, constants (see module)."""

    index: int
    name: str
    prismatic: bool
    parent: str
    child: str
    offset: np.ndarray
    axis: np.ndarray
    sign: float


@dataclass(frozen=True)
class PlanarFrame:
    """A link's frame: the joints from the root to it, its offset along n, its angle at q = 0.

    The angle is that of its x axis (or its y axis if x is along n) in the plane [rad].

    ``path`` lists (joint, fixed offset) steps: a moving joint's index with its origin offset
    (from the parent frame, in-plane, q = 0 orientation), or -1 for a fixed joint.
    """

    name: str
    path: tuple[tuple[int, np.ndarray, np.ndarray, float, bool], ...]
    normal_offset: float
    angle0: float
    rotation0: np.ndarray


@dataclass(frozen=True)
class PlanarBody:
    """A link with mass: its mass, centre and moment of inertia about n.

    mass [kg]; centre: in-plane, from the link's origin, in its q = 0 orientation [m];
    inertia: about the normal through the centre [kg m^2].
    """

    link: str
    mass: float
    centre: np.ndarray
    inertia: float


@dataclass(frozen=True)
class PlanarTree:
    """The description reduced to the plane (see the module docstring)."""

    description: Description
    normal: np.ndarray
    basis: np.ndarray
    joints: tuple[PlanarJoint, ...]
    frames: dict[str, PlanarFrame]
    bodies: tuple[PlanarBody, ...]

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The open tree's joints, in the order of q."""
        return tuple(j.name for j in self.joints)


def _in_plane_angle(rotation: np.ndarray, basis: np.ndarray, normal: np.ndarray) -> float:
    axis = rotation[:, 0] if abs(rotation[:, 0] @ normal) < 0.5 else rotation[:, 1]
    u, v = basis @ axis
    return float(np.arctan2(v, u))


def _plane(description: Description, rotations: dict[str, np.ndarray]) -> np.ndarray:
    for joint in description.joints:
        if joint.type in ("revolute", "continuous"):
            normal = rotations[joint.child] @ joint.axis
            return normal * np.sign(normal[np.argmax(np.abs(normal))])
    raise DescriptionError(
        f"{description.directory / 'robot.urdf'}: has no revolute joint, so no plane of motion"
        " can be found (a planar mechanism turns about the plane's normal)"
    )


def _basis(normal: np.ndarray) -> np.ndarray:
    """e1, e2 (rows) with e1 x e2 = n: e1 the root axis that lies most in the plane, projected."""
    axis = np.eye(3)[int(np.argmin(np.abs(normal)))]
    e1 = axis - (axis @ normal) * normal
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(normal, e1)])


def planar_tree(description: Description) -> PlanarTree:
    """Reduce ``description`` to the plane of its motion.

    Raises
    ------
    DescriptionError
        A revolute axis not parallel to the first one, or a prismatic axis not in the plane
        (a non-planar mechanism), in one sentence naming the joint.
    """
    urdf = description.directory / "robot.urdf"
    children: dict[str, list] = {}
    for joint in description.joints:
        children.setdefault(joint.parent, []).append(joint)
    rotations = {description.root: np.eye(3)}
    positions = {description.root: np.zeros(3)}
    order = [description.root]
    for link in order:
        for joint in children.get(link, []):
            rotations[joint.child] = rotations[link] @ rotation_rpy(joint.origin_rpy)
            positions[joint.child] = positions[link] + rotations[link] @ joint.origin_xyz
            order.append(joint.child)
    normal = _plane(description, rotations)
    basis = _basis(normal)
    index = {j.name: i for i, j in enumerate(description.moving_joints)}
    planar_joints = {}
    for joint in description.moving_joints:
        axis = rotations[joint.child] @ joint.axis
        if joint.type == "prismatic":
            if abs(axis @ normal) > PLANAR_TOLERANCE:
                raise DescriptionError(
                    f"{urdf}: prismatic joint {joint.name!r} moves out of the plane with normal "
                    f"{np.round(normal, 6).tolist()} (axis {np.round(axis, 6).tolist()} in the "
                    "root frame): only planar mechanisms are supported"
                )
            sign = 0.0
        else:
            if np.linalg.norm(np.cross(axis, normal)) > PLANAR_TOLERANCE:
                raise DescriptionError(
                    f"{urdf}: revolute joint {joint.name!r} turns about "
                    f"{np.round(axis, 6).tolist()} (root frame), not about the plane's normal "
                    f"{np.round(normal, 6).tolist()}: "
                    "only planar mechanisms are supported"
                )
            sign = float(np.sign(axis @ normal))
        planar_joints[joint.name] = PlanarJoint(
            index[joint.name],
            joint.name,
            joint.type == "prismatic",
            joint.parent,
            joint.child,
            basis @ (rotations[joint.parent] @ joint.origin_xyz),
            basis @ axis if joint.type == "prismatic" else np.zeros(2),
            sign,
        )
    parent_joint = {j.child: j for j in description.joints}
    frames = {}
    for link in order:
        steps = []
        name = link
        while name in parent_joint:
            joint = parent_joint[name]
            offset = basis @ (rotations[joint.parent] @ joint.origin_xyz)
            if joint.type == "fixed":
                steps.append((-1, offset, np.zeros(2), 0.0, False))
            else:
                pj = planar_joints[joint.name]
                steps.append((pj.index, offset, pj.axis, pj.sign, pj.prismatic))
            name = joint.parent
        frames[link] = PlanarFrame(
            link,
            tuple(reversed(steps)),
            float(normal @ positions[link]),
            _in_plane_angle(rotations[link], basis, normal),
            rotations[link],
        )
    bodies = []
    for link in description.links:
        inertial = description.links[link].inertial
        if inertial is None or inertial.mass == 0.0:
            continue
        rotation = rotations[link]
        centre = basis @ (rotation @ inertial.origin_xyz)
        frame_rotation = rotation @ rotation_rpy(inertial.origin_rpy)
        inertia = float(normal @ frame_rotation @ inertial.tensor @ frame_rotation.T @ normal)
        bodies.append(PlanarBody(link, inertial.mass, centre, inertia))
    return PlanarTree(
        description,
        normal,
        basis,
        tuple(planar_joints[j.name] for j in description.moving_joints),
        frames,
        tuple(bodies),
    )
