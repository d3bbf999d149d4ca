"""The mechanism as visualization markers, described as plain data (no ROS import).

The plant's ``/platform/markers`` come from :func:`plant_markers`, the
controller's ``/controller/markers`` from :func:`desired_path_markers` and
:func:`desired_pose_markers`; :func:`rpr_plant.marker_messages.marker_array`
turns either list into a ``visualization_msgs/MarkerArray``.  The geometry is
:mod:`rpr_plant.geometry`'s, so the markers, the animation and the tests draw
the same mechanism.  Everything lies in the plane z = 0 of the base frame;
lengths in m, colours RGBA in [0, 1].

Namespaces and ids on ``/platform/markers``:

* ``legs`` -- 0, 1: leg 1's cylinder barrel and piston rod; 2, 3: leg 2's (CYLINDER);
* ``platform`` -- 0: the polygon B, D, P, closed (LINE_STRIP);
* ``joints`` -- 0-3: the revolute joints A, C, B, D (SPHERE);
* ``P`` -- 0: a SPHERE whose pose is the platform pose as ``/platform/pose`` publishes it;
* ``singularity`` -- 0: the platform drawn red, present exactly while the
  distance to the drive singularity is below eps (ADD; DELETE otherwise);
  1: that distance in degrees (TEXT_VIEW_FACING); 2: the drive-singularity
  locus of P for the current platform angle (LINE_LIST, one segment centred
  on P's projection onto it).

On ``/controller/markers``: ``desired_path`` 0 (LINE_STRIP through sampled
desired poses' P) and ``desired_pose`` 0 (the platform at the desired pose,
LINE_STRIP) and 1 (a SPHERE at the desired P).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rpr_plant.geometry import (
    CYLINDER_LENGTH,
    mechanism_points,
    platform_polygon_at_pose,
    singularity_locus,
)
from rpr_plant.model import ManipulatorParams, singularity_distance

__all__ = [
    "ACTIONS",
    "CONTROLLER_NAMESPACES",
    "DEFAULT_MARKERS_RATE",
    "MAX_MARKERS_RATE",
    "MARKER_TYPES",
    "PLANT_NAMESPACES",
    "SINGULAR_COLOUR",
    "MarkerDescription",
    "desired_path_markers",
    "desired_pose_markers",
    "marker_interval",
    "plant_markers",
    "yaw_quaternion",
]

MARKER_TYPES: tuple[str, ...] = (
    "LINE_LIST",
    "LINE_STRIP",
    "CYLINDER",
    "SPHERE",
    "TEXT_VIEW_FACING",
)
"""The visualization_msgs/Marker types used here (the names of Marker's constants)."""

ACTIONS: tuple[str, ...] = ("ADD", "DELETE")
"""The visualization_msgs/Marker actions used here."""

PLANT_NAMESPACES: tuple[str, ...] = ("legs", "platform", "joints", "P", "singularity")
"""The namespaces of ``/platform/markers``."""

CONTROLLER_NAMESPACES: tuple[str, ...] = ("desired_path", "desired_pose")
"""The namespaces of ``/controller/markers``."""

DEFAULT_MARKERS_RATE = 50.0
"""Default rate [Hz of simulated time] of the markers of the mechanism and the desired pose."""
MAX_MARKERS_RATE = 1000.0
"""Highest accepted markers rate [Hz]; a rate at or above 1 / dt draws every step."""

SINGULAR_COLOUR = (1.0, 0.0, 0.0, 1.0)
"""RGBA of the platform drawn while it is within eps of the drive singularity."""

_CYLINDER_COLOUR = (0.55, 0.57, 0.60, 1.0)
_PISTON_COLOUR = (0.30, 0.30, 0.33, 1.0)
_PLATFORM_COLOUR = (0.12, 0.47, 0.71, 1.0)
_JOINT_COLOUR = (0.10, 0.10, 0.10, 1.0)
_POINT_COLOUR = (1.0, 0.50, 0.05, 1.0)
_TEXT_COLOUR = (1.0, 1.0, 1.0, 1.0)
_LOCUS_COLOUR = (1.0, 0.0, 0.0, 0.4)
_DESIRED_COLOUR = (0.17, 0.63, 0.17, 0.8)

_CYLINDER_DIAMETER = 0.05
_PISTON_DIAMETER = 0.025
_LINE_WIDTH = 0.02
_SINGULAR_LINE_WIDTH = 0.03
_SINGULAR_LIFT = 0.001
"""Height [m] of the red platform over the plain one, so the two never z-fight."""
_JOINT_DIAMETER = 0.04
_POINT_DIAMETER = 0.035
_TEXT_HEIGHT = 0.06
_TEXT_OFFSET = 0.12
"""Distance [m] of the text above P (along +y)."""
_LOCUS_HALF_LENGTH = 1.5

Vector3 = tuple[float, float, float]


@dataclass(frozen=True)
class MarkerDescription:
    """One visualization_msgs/Marker as plain data (frame and stamp are added when it is sent).

    ``type`` is one of :data:`MARKER_TYPES`, ``action`` one of
    :data:`ACTIONS`; ``position`` [m] and ``orientation`` (quaternion x, y, z,
    w) form the marker's pose; ``scale`` is the type's scale (line width in
    x for lines, diameters x, y and length z for a cylinder, the text height
    in z); ``colour`` RGBA in [0, 1]; ``points`` [m] for lines, ``text`` for
    text.
    """

    namespace: str
    id: int
    type: str
    position: Vector3 = (0.0, 0.0, 0.0)
    orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    scale: Vector3 = (1.0, 1.0, 1.0)
    colour: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    points: tuple[Vector3, ...] = ()
    text: str = ""
    action: str = "ADD"


def marker_interval(rate: float, dt: float) -> int:
    """Control steps between two marker messages at ``rate`` [Hz of simulated time]; 0: none.

    round(1 / (rate dt)) steps of ``dt`` [s], at least 1; markers go out at
    the steps k that are multiples of it (k = 0 first), so the plant and the
    controller draw the same instants.  ``rate`` 0 turns them off.
    """
    if rate <= 0.0:
        return 0
    return max(1, round(1.0 / (rate * dt)))


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """The rotation by ``yaw`` [rad] about z as a quaternion (x, y, z, w), as in /platform/pose."""
    half_yaw = 0.5 * float(yaw)
    return (0.0, 0.0, math.sin(half_yaw), math.cos(half_yaw))


def _in_plane(points: np.ndarray, z: float = 0.0) -> tuple[Vector3, ...]:
    """Points (n, 2) [m] as (x, y, z) tuples."""
    return tuple((float(x), float(y), z) for x, y in points)


def _closed(polygon: np.ndarray) -> np.ndarray:
    """A polygon (n, 2) with its first point repeated at the end, for a closed LINE_STRIP."""
    return np.concatenate((polygon, polygon[:1]), axis=0)


def _segment_cylinder(
    namespace: str, marker_id: int, segment: np.ndarray, diameter: float, colour: tuple
) -> MarkerDescription:
    """A CYLINDER along a segment (2, 2) [m]: centred on it, its z axis along it."""
    (x0, y0), (x1, y1) = segment.tolist()  # plain floats: numpy scalars cost more here
    along_x, along_y = x1 - x0, y1 - y0
    # A CYLINDER's axis is its z axis: rotate z onto the x axis (pi/2 about y), then by
    # the segment's angle about z: q = q_z(angle) q_y(pi/2).
    half = 0.5 * math.atan2(along_y, along_x)
    r = math.sqrt(0.5)
    return MarkerDescription(
        namespace,
        marker_id,
        "CYLINDER",
        position=(0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.0),
        orientation=(
            -r * math.sin(half),
            r * math.cos(half),
            r * math.sin(half),
            r * math.cos(half),
        ),
        scale=(diameter, diameter, math.hypot(along_x, along_y)),
        colour=colour,
    )


def _sphere(
    namespace: str, marker_id: int, point: np.ndarray, diameter: float, colour: tuple
) -> MarkerDescription:
    return MarkerDescription(
        namespace,
        marker_id,
        "SPHERE",
        position=(float(point[0]), float(point[1]), 0.0),
        scale=(diameter, diameter, diameter),
        colour=colour,
    )


def _locus_segment(p: ManipulatorParams, theta3: float, near: np.ndarray) -> np.ndarray:
    """The segment (2, 2) of the singularity locus at theta3 centred on ``near``'s projection."""
    point, direction = singularity_locus(p, theta3)
    centre = point + float(np.dot(near - point, direction)) * direction
    return np.stack(
        (centre - _LOCUS_HALF_LENGTH * direction, centre + _LOCUS_HALF_LENGTH * direction)
    )


def plant_markers(
    p: ManipulatorParams, q: np.ndarray, eps: float, cylinder_length: float = CYLINDER_LENGTH
) -> list[MarkerDescription]:
    """The markers of ``/platform/markers`` at joint values q (5,) [rad, m, rad, m, rad].

    ``eps`` [rad] is the controller's switching threshold: the red platform
    (``singularity`` 0) is added exactly while singularity_distance(q) < eps
    and deleted otherwise.  See the module docstring for the namespaces.
    """
    q = np.asarray(q, dtype=float)
    m = mechanism_points(p, q, cylinder_length)
    distance = float(singularity_distance(q))
    singular = distance < eps
    platform = _in_plane(_closed(m.platform))
    return [
        _segment_cylinder("legs", 0, m.cylinder1, _CYLINDER_DIAMETER, _CYLINDER_COLOUR),
        _segment_cylinder("legs", 1, m.piston1, _PISTON_DIAMETER, _PISTON_COLOUR),
        _segment_cylinder("legs", 2, m.cylinder2, _CYLINDER_DIAMETER, _CYLINDER_COLOUR),
        _segment_cylinder("legs", 3, m.piston2, _PISTON_DIAMETER, _PISTON_COLOUR),
        MarkerDescription(
            "platform",
            0,
            "LINE_STRIP",
            scale=(_LINE_WIDTH, 0.0, 0.0),
            colour=_PLATFORM_COLOUR,
            points=platform,
        ),
        *(
            _sphere("joints", k, point, _JOINT_DIAMETER, _JOINT_COLOUR)
            for k, point in enumerate((m.A, m.C, m.B, m.D))
        ),
        MarkerDescription(
            "P",
            0,
            "SPHERE",
            position=(float(m.P[0]), float(m.P[1]), 0.0),
            orientation=yaw_quaternion(q[4]),
            scale=(_POINT_DIAMETER,) * 3,
            colour=_POINT_COLOUR,
        ),
        MarkerDescription(
            "singularity",
            0,
            "LINE_STRIP",
            position=(0.0, 0.0, _SINGULAR_LIFT),
            scale=(_SINGULAR_LINE_WIDTH, 0.0, 0.0),
            colour=SINGULAR_COLOUR,
            points=platform,
            action="ADD" if singular else "DELETE",
        ),
        MarkerDescription(
            "singularity",
            1,
            "TEXT_VIEW_FACING",
            position=(float(m.P[0]), float(m.P[1]) + _TEXT_OFFSET, 0.0),
            scale=(0.0, 0.0, _TEXT_HEIGHT),
            colour=SINGULAR_COLOUR if singular else _TEXT_COLOUR,
            text=f"{math.degrees(distance):.2f} deg",
        ),
        MarkerDescription(
            "singularity",
            2,
            "LINE_LIST",
            scale=(0.5 * _LINE_WIDTH, 0.0, 0.0),
            colour=_LOCUS_COLOUR,
            points=_in_plane(_locus_segment(p, float(q[4]), m.P)),
        ),
    ]


def desired_path_markers(poses: Sequence[Sequence[float]] | np.ndarray) -> list[MarkerDescription]:
    """The desired path: a LINE_STRIP through P of the poses (n, 3) [m, m, rad]."""
    poses = np.asarray(poses, dtype=float)
    return [
        MarkerDescription(
            "desired_path",
            0,
            "LINE_STRIP",
            scale=(0.5 * _LINE_WIDTH, 0.0, 0.0),
            colour=_DESIRED_COLOUR,
            points=_in_plane(poses[:, 0:2]),
        )
    ]


def desired_pose_markers(p: ManipulatorParams, x_d: np.ndarray) -> list[MarkerDescription]:
    """The desired pose x_d (3,) [m, m, rad]: the platform there and a SPHERE at its P."""
    x_d = np.asarray(x_d, dtype=float)
    return [
        MarkerDescription(
            "desired_pose",
            0,
            "LINE_STRIP",
            scale=(_LINE_WIDTH, 0.0, 0.0),
            colour=_DESIRED_COLOUR,
            points=_in_plane(_closed(platform_polygon_at_pose(p, x_d))),
        ),
        MarkerDescription(
            "desired_pose",
            1,
            "SPHERE",
            position=(float(x_d[0]), float(x_d[1]), 0.0),
            orientation=yaw_quaternion(x_d[2]),
            scale=(_POINT_DIAMETER,) * 3,
            colour=_DESIRED_COLOUR,
        ),
    ]
