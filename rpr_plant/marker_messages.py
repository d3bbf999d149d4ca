"""Marker descriptions (:mod:`rpr_plant.markers`) as a visualization_msgs/MarkerArray.

The one place that turns the plain-data markers into ROS messages, for the
nodes that publish them.  Every marker carries the frame it is given (the
plant's: its URDF's root link; by default :data:`rpr_interfaces.topics.FRAME_ID`)
and the stamp of the state it draws; neither viewer then needs /tf (Foxglove's
3D panel takes its frames from the markers, RViz needs Fixed Frame set to that
frame).
"""

from __future__ import annotations

from collections.abc import Iterable

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose, Quaternion, Vector3
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from rpr_interfaces.topics import FRAME_ID
from rpr_plant.markers import MarkerDescription

__all__ = ["marker_array"]

_NS_PER_S = 1_000_000_000


def _marker(description: MarkerDescription, header: Header) -> Marker:
    d = description
    return Marker(
        header=header,
        ns=d.namespace,
        id=d.id,
        type=getattr(Marker, d.type),
        action=getattr(Marker, d.action),
        pose=Pose(
            position=Point(x=d.position[0], y=d.position[1], z=d.position[2]),
            orientation=Quaternion(
                x=d.orientation[0], y=d.orientation[1], z=d.orientation[2], w=d.orientation[3]
            ),
        ),
        scale=Vector3(x=d.scale[0], y=d.scale[1], z=d.scale[2]),
        color=ColorRGBA(r=d.colour[0], g=d.colour[1], b=d.colour[2], a=d.colour[3]),
        points=[Point(x=x, y=y, z=z) for x, y, z in d.points],
        text=d.text,
    )


def marker_array(
    markers: Iterable[MarkerDescription], stamp_ns: int, frame_id: str = FRAME_ID
) -> MarkerArray:
    """A MarkerArray of the markers, each stamped ``stamp_ns`` [ns, >= 0] in frame ``frame_id``.

    Markers live until replaced or deleted (lifetime 0).  A stamp below zero
    raises ValueError naming it.
    """
    stamp_ns = int(stamp_ns)
    if stamp_ns < 0:
        raise ValueError(f"marker stamp {stamp_ns} ns must be >= 0")
    header = Header(
        stamp=Time(sec=stamp_ns // _NS_PER_S, nanosec=stamp_ns % _NS_PER_S), frame_id=frame_id
    )
    return MarkerArray(markers=[_marker(d, header) for d in markers])
